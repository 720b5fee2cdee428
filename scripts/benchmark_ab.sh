#!/usr/bin/env bash
# A/B timing of two pavemap binaries: `reconstruct FLIGHT --force` alternately with each, so that
# a drift of the machine's speed (a shared VM) falls on both alike.
#   scripts/benchmark_ab.sh BINARY_A BINARY_B FLIGHT [ROUNDS] [WORK_DIR]
# (ROUNDS default 3, WORK_DIR default /tmp/pavemap-ab). Prints one line per run: wall time,
# frames/s, peak RSS and the stages' wall times (from report.json); extra environment (e.g.
# a `--set` experiment through PAVEMAP_AB_ARGS) applies to both.
set -euo pipefail
if [[ $# -lt 3 ]]; then
  sed -n '2,7p' "$0"
  exit 2
fi
binaries=("$1" "$2")
flight="$3"
rounds="${4:-3}"
work="${5:-/tmp/pavemap-ab}"
extra_args=(${PAVEMAP_AB_ARGS:-})
mkdir -p "$work"
for binary in "${binaries[@]}"; do
  [[ -x "$binary" ]] || { echo "not an executable: $binary" >&2; exit 2; }
done
echo "flight $flight, $rounds rounds, $(nproc) cores, $(date -u '+%F %T') UTC"
for round in $(seq 1 "$rounds"); do
  for side in 0 1; do
    binary="${binaries[$side]}"
    label=$([[ $side == 0 ]] && echo A || echo B)
    out="$work/${label}_$round"
    load=$(cut -d' ' -f1-3 /proc/loadavg)
    "$binary" reconstruct "$flight" -o "$out" --force --threads 0 "${extra_args[@]}" \
      > "$out.log" 2>&1
    python3 - "$out/report.json" "$label" "$round" "$load" <<'EOF'
import json, sys
report = json.load(open(sys.argv[1]))
stages = ', '.join('%s %.1f' % (name, stage['summary'].get('wall_s', 0))
                   for name, stage in report['stages'].items())
print('%s round %s (load before %s): wall %.1f s, %.2f frames/s, peak %.0f MiB; %s'
      % (sys.argv[2], sys.argv[3], sys.argv[4], report['wall_s'], report['frames_per_s'],
         report['peak_rss_mib'], stages))
EOF
  done
done
