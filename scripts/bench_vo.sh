#!/usr/bin/env bash
# Visual odometry benchmark on ONE core (taskset -c 0): vo_run over 300 simulator frames at
# 320x240 and at 1241x376 (KITTI's size), rendered by the simulator on first use and kept in
# build/bench_vo/. Prints ms per frame (mean, 95th percentile) and frames per second of each.
# Usage: scripts/bench_vo.sh [--frames N] [--from-bag BAG] [--work DIR]   (scripts/bench_vo.py --help)
# Targets: <= 10 ms a frame at 320x240, <= 25 ms at 1241x376.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[[ "${1:-}" == "-h" || "${1:-}" == "--help" ]] && { sed -n '2,6p' "$0"; exit 0; }
[[ -x "$root/devel/lib/ssma_vo/vo_run" ]] || { echo "bench_vo: vo_run is not built; run 'make setup' first" >&2; exit 2; }
args=("$@")
# ROS's setup scripts read unset variables, and parse the arguments of whoever sources them.
set +u; set --; source "$root/scripts/env.sh"; set -u
python "$root/scripts/bench_vo.py" "${args[@]+"${args[@]}"}"
