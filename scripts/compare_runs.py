#!/usr/bin/env python3
"""Do two scenario runs give the same figures? Compares their summary.json.

Prints, for the figures (Table 1's LSTM, Table 2, minutes to 90 %, Table 3, the collection
record, the visual odometry's accuracy and lost frames, not its ms a frame) and for every world's drive (distance, No-Go events, frames; not its real-time
factor, a wall-clock figure), "same" or both values, and whether the fingerprints of the
inputs (code, config, settings, bags) agree. Exit 1 when a figure differs.

    scripts/compare_runs.py results/RUN_A results/RUN_B
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

FIGURES = ("lstm", "table2", "ssl", "table3", "collection", "vo")
#: wall-clock figures inside FIGURES: not expected to repeat
TIMINGS = ("ms_per_frame",)


def figures(value):
    """``value`` less its TIMINGS keys, at any depth."""
    if isinstance(value, dict):
        return {k: figures(v) for k, v in value.items() if k not in TIMINGS}
    if isinstance(value, list):
        return [figures(v) for v in value]
    return value


def load(run: pathlib.Path) -> dict:
    path = run / "summary.json" if run.is_dir() else run
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as error:
        sys.exit(f"compare_runs: cannot read {path}: {error}")


def drive(world: dict) -> dict:
    return {k: v for k, v in (world.get("sim") or {}).items() if k != "real_time_factor"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=pathlib.Path, metavar="RUN_A", help="a scenario run folder (or its summary.json)")
    parser.add_argument("b", type=pathlib.Path, metavar="RUN_B")
    args = parser.parse_args()
    a, b = load(args.a), load(args.b)
    differ = 0
    for key in FIGURES:
        same = figures(a.get(key)) == figures(b.get(key))
        differ += not same
        print(f"{key:24s} {'same' if same else 'DIFFERENT'}")
        if not same:
            print(f"  {args.a.name}: {json.dumps(a.get(key))}\n  {args.b.name}: {json.dumps(b.get(key))}")
    for name in sorted(set(a.get("worlds", {})) | set(b.get("worlds", {}))):
        da, db = drive(a.get("worlds", {}).get(name, {})), drive(b.get("worlds", {}).get(name, {}))
        differ += da != db
        print(f"drive {name:18s} {'same' if da == db else 'DIFFERENT'} ({da.get('distance_m')} m, {db.get('distance_m')} m)")
    fa, fb = a.get("fingerprint") or {}, b.get("fingerprint") or {}
    parts = [k for k in fa if k != "sha256" and fa.get(k) != fb.get(k)]
    print(f"fingerprint              {'same' if fa.get('sha256') == fb.get('sha256') else 'different: ' + ', '.join(parts)}")
    print(f"wall time                {a.get('wall_time_s')} s, {b.get('wall_time_s')} s")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
