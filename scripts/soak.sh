#!/usr/bin/env bash
# Soak test of the online stack (sim, driver, proprio, ssl, map) for HOURS of sim time:
# memory growth, topic rates, restarts, loadable saves; prints a table, exits 1 if it failed.
# Usage: scripts/soak.sh [HOURS] [ssma soak options]   (HOURS default 2; needs a scenario run
# for its checkpoints: results/latest, or --run DIR). `ssma soak --help` lists the options.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
case "${1:-}" in
  -h|--help) sed -n '2,5p' "$0"; exit 0 ;;
esac
hours="${1:-2}"
shift || true
exec "$root/scripts/ssma" soak --hours "$hours" "$@"
