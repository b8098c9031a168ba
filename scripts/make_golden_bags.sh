#!/usr/bin/env bash
# Regenerate the golden bags in bags/: one small bag per built-in scenario (or the ones named),
# seed 0, through the same path as `lsmetro simulate` (real DDS), with --golden (capped
# scanner clouds, 1 s clock ticks, sparse diagnostics, zstd chunks).  Each must stay under
# 2 MB; a scenario that needs a shorter plan gets an --end-time in END_TIME below.
#
#   scripts/make_golden_bags.sh                 # every built-in scenario
#   scripts/make_golden_bags.sh rlshs-mnct      # just one
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
PY=${PY:-.venv/bin/python}
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-61}"

declare -A END_TIME=()          # scenario -> sim seconds (empty: the whole plan)
MAX_BYTES=$((2 * 1024 * 1024))

if [ $# -gt 0 ]; then
  scenarios=("$@")
else
  mapfile -t scenarios < <("$PY" -c 'from lsmetro_ros.sim.scenario import list_scenarios
print("\n".join(list_scenarios()))')
fi

for s in "${scenarios[@]}"; do
  extra=()
  if [ -n "${END_TIME[$s]:-}" ]; then extra+=(--end-time "${END_TIME[$s]}"); fi
  echo "golden: $s" >&2
  "$PY" -m lsmetro_ros simulate "$s" --out "bags/$s" --seed 0 --golden --rate 200 --force \
    --quiet "${extra[@]}" 2> >(grep -v '\[INFO\]' >&2)
  size=$(du -sb "bags/$s" | cut -f1)
  if [ "$size" -ge "$MAX_BYTES" ]; then
    echo "error: bags/$s is $size bytes (>= 2 MB): give it an END_TIME in $0" >&2
    exit 1
  fi
  "$PY" -m lsmetro_ros bag info "bags/$s" | sed -n '1,5p'
done
