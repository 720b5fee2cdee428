#!/usr/bin/python3
"""The table of a benchmarks/vo/feature_budget.sh sweep, in Markdown.

  benchmarks/vo/feature_budget_table.py RUNS.jsonl [BASELINE_SETTING]

One row per stretch, one column per setting (in the order they first appear), cells the
keyframes' RMS error vertical / horizontal (cm) / Sim(3) scale error (%); then the means over
the stretches every setting ran on, the vo stage's total wall time, and how many stretches
each setting has a lower 3-D error than BASELINE_SETTING (default: the first setting).
"""
import json
import sys


def main():
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    runs = [json.loads(line) for line in open(sys.argv[1]) if line.strip()]
    settings, stretches, cells = [], [], {}
    for run in runs:
        if run["setting"] not in settings:
            settings.append(run["setting"])
        if run["stretch"] not in stretches:
            stretches.append(run["stretch"])
        cells[run["stretch"], run["setting"]] = run
    baseline = sys.argv[2] if len(sys.argv) > 2 else settings[0]
    complete = [s for s in stretches if all((s, name) in cells for name in settings)]

    print("| stretch | path m | " + " | ".join(settings) + " |")
    print("|---|---:|" + "---:|" * len(settings))
    for stretch in stretches:
        row = []
        for name in settings:
            run = cells.get((stretch, name))
            if run is None:
                row.append("–")
                continue
            e = run["errors"]
            row.append("%.2f / %.2f / %+.3f" % (100 * e["rms_vertical_m"], 100 * e["rms_horizontal_m"],
                                                100 * e["sim3_scale_error"]))
        path = next(cells[stretch, n]["errors"]["path_m"] for n in settings if (stretch, n) in cells)
        print("| %s | %.0f | %s |" % (stretch, path, " | ".join(row)))

    def mean(name, key):
        return sum(cells[s, name]["errors"][key] for s in complete) / len(complete)

    print("| **mean over %d stretches** | | %s |" % (len(complete), " | ".join(
        "**%.2f / %.2f**" % (100 * mean(n, "rms_vertical_m"), 100 * mean(n, "rms_horizontal_m"))
        for n in settings)))
    print("| 3-D lower than %s | | %s |" % (baseline, " | ".join(
        "–" if n == baseline else "%d / %d" % (sum(
            cells[s, n]["errors"]["rms_3d_m"] < cells[s, baseline]["errors"]["rms_3d_m"]
            for s in complete), len(complete)) for n in settings)))
    print("| vo stage wall s (sum) | | %s |" % " | ".join(
        "%.0f" % sum(cells[s, n]["vo_wall_s"] for s in complete) for n in settings))


if __name__ == "__main__":
    main()
