# Sourced by the benchmark scripts. make_flight_view FLIGHT VIEW SECONDS [START_S]: a flight
# limited to SECONDS seconds from START_S (default 0), i.e. frames with START_S <= t <
# START_S + SECONDS: symlinks to the images and the ground truth, truncated frames.csv and
# gps.csv (the benchmark flights are read-only and never copied).
make_flight_view() {
  local flight="$1" view="$2" seconds="$3" start_s="${4:-0}"
  local keep='NR == 1 || ($1 + 0 >= s && $1 + 0 < s + t)'
  rm -rf "$view"
  mkdir -p "$view/groundtruth"
  ln -s "$(realpath "$flight/left")" "$view/left"
  ln -s "$(realpath "$flight/right")" "$view/right"
  cp "$flight/calibration.json" "$view/"
  for f in "$flight"/groundtruth/*; do ln -s "$(realpath "$f")" "$view/groundtruth/"; done
  awk -F, -v s="$start_s" -v t="$seconds" "$keep" "$flight/frames.csv" > "$view/frames.csv"
  if [ -f "$flight/gps.csv" ]; then
    awk -F, -v s="$start_s" -v t="$seconds" "$keep" "$flight/gps.csv" > "$view/gps.csv"
  fi
}
