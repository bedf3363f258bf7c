#!/usr/bin/env bash
# Simulator benchmark: real-time factor on ONE core with the camera on (default
# resolution) and off, camera frames per wall-second, and peak resident memory.
# Usage: scripts/bench_sim.sh [SIM_SECONDS]   (default 120)
# Targets (issue 2): >= 3x real time with the camera, >= 20x without, RSS < 1 GB.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[[ "${1:-}" == "-h" || "${1:-}" == "--help" ]] && { sed -n '2,5p' "$0"; exit 0; }
seconds="${1:-120}"
bench="$root/devel/lib/ssma_sim/sim_bench"
[[ -x "$bench" ]] || { echo "bench_sim: $bench is not built; run 'make setup' first" >&2; exit 2; }
# One core for everything, llvmpipe included.
export LP_NUM_THREADS=1 EGL_PLATFORM=surfaceless
echo "sim_bench, ${seconds} s of sim time, default world (seed 1), pinned to CPU 0:"
for cam in on off; do
  taskset -c 0 "$bench" "$root/config" --seconds "$seconds" --camera "$cam"
done
