#!/usr/bin/env bash
# Mobility-map benchmark on ONE core: point insertion at 0.1 m (and OctoMap's own
# insertPointCloud on the same clouds), class-evidence updates per second, tree memory per
# mapped square metre. Prints map_bench's JSON.
# Usage: scripts/bench_map.sh [SCANS]   (default 300 scans of 8000 points, 0.5 m apart)
# Targets (issue 6): >= 1,000,000 points/s; <= 4 KB per explored m^2 at 0.1 m.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[[ "${1:-}" == "-h" || "${1:-}" == "--help" ]] && { sed -n '2,6p' "$0"; exit 0; }
scans="${1:-300}"
bench="$root/devel/lib/ssma_map/map_bench"
[[ -x "$bench" ]] || { echo "bench_map: $bench is not built; run 'make setup' first" >&2; exit 2; }
echo "map_bench, config/map.yaml, ${scans} scans, pinned to CPU 0:"
taskset -c 0 "$bench" --config "$root/config/map.yaml" --scans "$scans" --baseline
