"""The navigation experiment's arms pooled: ``ssma navigate-summary DIR`` reads DIR/*/navigate.json
(``ssma navigate`` runs, one a world and arm), writes DIR/navigation.json (per arm: goals reached,
No-Go events per km by cause, time to goal and path of the goals reached, per world and pooled;
the issue's targets for the aware arm) and DIR/navigation.png (every arm's drives over each
world's ground-truth classes; No-Go per km by cause). The scenario's navigate stage runs it.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys

from ssma_eval.scenario_navigate import ARM_ORDER, navigation_summary, plot_navigation


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folder", type=pathlib.Path, help="a folder of ssma navigate runs (<arm>-<seed>/navigate.json)")


def run(args: argparse.Namespace) -> int:
    summary = navigation_summary(args.folder)
    if summary is None:
        print(f"ssma navigate-summary: no */navigate.json under {args.folder}", file=sys.stderr)
        return 2
    tmp = args.folder / ".navigation.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    os.replace(tmp, args.folder / "navigation.json")
    plot_navigation(args.folder, summary, args.folder / "navigation.png")
    for arm in ARM_ORDER:
        f = summary.get(arm)
        if f:
            print(
                f"ssma navigate-summary: {arm}: {f['goals_reached']}/{f['goals']} goals ({f['goals_reached_pct']} %), "
                f"{f['nogo_per_km']} No-Go/km {f['nogo_events']}, time {f['time_s']} s, path {f['path_m']} m"
            )
    for name, t in summary["targets"].items():
        print(f"ssma navigate-summary: target {name}: {t['value']} ({t['bound']}): {t['met']}")
    errors = [e for arm in ARM_ORDER for e in (summary.get(arm) or {}).get("errors", [])]
    for e in errors:
        print(f"ssma navigate-summary: run error: {e}", file=sys.stderr)
    return 0
