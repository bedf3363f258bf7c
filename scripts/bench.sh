#!/usr/bin/env bash
# Runs every benchmark script of the workspace and prints their figures.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[[ "${1:-}" == "-h" || "${1:-}" == "--help" ]] && { sed -n '2p' "$0"; exit 0; }
"$root/scripts/bench_sim.sh" "$@"
"$root/scripts/bench_map.sh"
"$root/scripts/bench_vo.sh"
"$root/scripts/bench_planner.sh"
# shellcheck disable=SC1091
set +u; set --; source "$root/scripts/env.sh"; set -u
python "$root/scripts/bench_cnn.py"
python "$root/scripts/bench_lstm.py"
python "$root/scripts/bench_vo_memory.py" --minutes 30
