#!/usr/bin/env python3
"""Plots of a `pavemap evaluate` directory (the paper's Figures 5 and 6, and errors in time).

    plot_evaluation.py EVAL_DIR [--output DIR] [--formats png,pdf]

Reads EVAL_DIR/ate.csv (written by pavemap evaluate / reconstruct) and writes into
EVAL_DIR/plots (or --output):
  trajectory_xy.{png,pdf}   estimates (aligned) and reference in the horizontal plane (Fig. 6)
  z_vs_time.{png,pdf}       height of estimates and reference against time (Fig. 5)
  error_vs_time.{png,pdf}   horizontal ATE (solid) and vertical ATE (dotted) against time
Needs Debian's python3-matplotlib. Every file is written under a temporary name and renamed,
so an interrupted run never leaves a truncated plot.
"""

import argparse
import csv
import math
import os
import sys
import tempfile

# Exit status 3 = this interpreter has no matplotlib: pavemap then tries its next python.
NO_MATPLOTLIB = 3
try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: E402  (after choosing the backend)
except ImportError as error:
    print(f"plot_evaluation.py: {error} (Debian: apt install python3-matplotlib)", file=sys.stderr)
    sys.exit(NO_MATPLOTLIB)


def read_samples(path):
    """{estimate: dict of column lists}, reference columns taken from the first estimate."""
    estimates = {}
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        required = {"estimate", "timestamp_s", "segment", "estimate_x_m", "estimate_y_m",
                    "estimate_z_m", "reference_x_m", "reference_y_m", "reference_z_m",
                    "ate_horizontal_m", "ate_vertical_m"}
        missing = required - set(reader.fieldnames or [])
        if missing:
            sys.exit(f"{path}: missing columns {sorted(missing)}")
        for line, row in enumerate(reader, start=2):
            columns = estimates.setdefault(row["estimate"], {key: [] for key in required})
            try:
                for key in required - {"estimate"}:
                    columns[key].append(float(row[key]))
            except ValueError as error:
                sys.exit(f"{path}:{line}: {error}")
    return estimates


def with_breaks(columns, *keys):
    """The columns with NaN inserted between segments, so lines are not drawn across gaps."""
    out = [[] for _ in keys]
    previous = None
    for i, segment in enumerate(columns["segment"]):
        if previous is not None and segment != previous:
            for values in out:
                values.append(math.nan)
        for values, key in zip(out, keys):
            values.append(columns[key][i])
        previous = segment
    return out


def default_file_mode():
    """0666 minus the umask: what open() would give (mkstemp's temporary files are 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def save(figure, output_dir, stem, formats):
    mode = default_file_mode()
    for extension in formats:
        final = os.path.join(output_dir, f"{stem}.{extension}")
        handle, temporary = tempfile.mkstemp(prefix=f".{stem}.", suffix=f".{extension}",
                                             dir=output_dir)
        os.close(handle)
        try:
            figure.savefig(temporary, format=extension, dpi=150, bbox_inches="tight")
            os.chmod(temporary, mode)
            os.replace(temporary, final)
        finally:
            if os.path.exists(temporary):
                os.remove(temporary)
    plt.close(figure)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("eval_dir")
    parser.add_argument("--output", help="output directory (default EVAL_DIR/plots)")
    parser.add_argument("--formats", default="png,pdf")
    args = parser.parse_args()
    estimates = read_samples(os.path.join(args.eval_dir, "ate.csv"))
    if not estimates:
        sys.exit(f"{args.eval_dir}/ate.csv has no samples")
    output_dir = args.output or os.path.join(args.eval_dir, "plots")
    os.makedirs(output_dir, exist_ok=True)
    formats = [f for f in args.formats.split(",") if f]
    first = next(iter(estimates.values()))

    figure, axes = plt.subplots(figsize=(6, 6))
    x, y = with_breaks(first, "reference_x_m", "reference_y_m")
    axes.plot(x, y, "k--", linewidth=1.2, label="reference")
    for name, columns in estimates.items():
        x, y = with_breaks(columns, "estimate_x_m", "estimate_y_m")
        axes.plot(x, y, linewidth=1.0, label=name)
    axes.set_xlabel("x / east (m)")
    axes.set_ylabel("y / north (m)")
    axes.set_aspect("equal", adjustable="datalim")
    axes.grid(True, alpha=0.3)
    axes.legend()
    axes.set_title("Trajectory, horizontal plane")
    save(figure, output_dir, "trajectory_xy", formats)

    figure, axes = plt.subplots(figsize=(8, 3.5))
    t, z = with_breaks(first, "timestamp_s", "reference_z_m")
    axes.plot(t, z, "k--", linewidth=1.2, label="reference")
    for name, columns in estimates.items():
        t, z = with_breaks(columns, "timestamp_s", "estimate_z_m")
        axes.plot(t, z, linewidth=1.0, label=name)
    axes.set_xlabel("time (s)")
    axes.set_ylabel("z / up (m)")
    axes.grid(True, alpha=0.3)
    axes.legend()
    axes.set_title("Height against time")
    save(figure, output_dir, "z_vs_time", formats)

    figure, axes = plt.subplots(figsize=(8, 3.5))
    for index, (name, columns) in enumerate(estimates.items()):
        color = f"C{index}"
        t, horizontal, vertical = with_breaks(columns, "timestamp_s", "ate_horizontal_m",
                                              "ate_vertical_m")
        axes.plot(t, horizontal, color=color, linewidth=1.0, label=f"{name} horizontal")
        axes.plot(t, vertical, color=color, linewidth=0.8, linestyle=":",
                  label=f"{name} vertical")
    axes.set_xlabel("time (s)")
    axes.set_ylabel("ATE (m)")
    axes.grid(True, alpha=0.3)
    axes.legend()
    axes.set_title("Absolute trajectory error against time")
    save(figure, output_dir, "error_vs_time", formats)


if __name__ == "__main__":
    main()
