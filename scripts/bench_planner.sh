#!/usr/bin/env bash
# Planner benchmark (ssma_planner's bench_planner, both cores): Hybrid A* on a 100 m x 100 m
# map at 0.25 m, and the 9 tilt passes of the timed elastic band in the 10 Hz loop with 200
# obstacle cells around the band. Prints median / p95 / max ms of each.
# Usage: scripts/bench_planner.sh [--runs N] [--cycles N] [--threads N] [--seed S]
# Targets: global planner <= 100 ms; all 9 passes <= 25 ms a cycle on 2 cores.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[[ "${1:-}" == "-h" || "${1:-}" == "--help" ]] && { sed -n '2,6p' "$0"; exit 0; }
bin="$root/devel/lib/ssma_planner/bench_planner"
[[ -x "$bin" ]] || { echo "bench_planner: not built; run 'make setup' first" >&2; exit 2; }
exec "$bin" "$@"
