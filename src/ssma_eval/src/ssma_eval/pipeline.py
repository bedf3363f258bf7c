"""The whole paper, headless, in one command: ``ssma scenario`` (``make scenario``).

Worlds (each a procedurally generated world of its own seed, one collection run each):

- ``train-<seed>``: the supervised models learn from these: the LSTM from the Go/No-Go
  labeler's labels, the supervised CNN from the ground-truth (full) masks;
- ``proprio-<seed>``: camera-less drives (no rendering: cheap), more labeled windows for
  the LSTM (the No-Go classes are rare: a world gives a few dozen medium windows);
- ``ssl-<seed>``: the self-supervised drive: the online head learns from the LSTM's
  labels projected onto the BEV frames, nothing else (rviz snapshots are taken here);
- ``eval-<seed>``: never trained on by any model: every validation figure (Table 1's
  held-out windows together with the ssl world's, Table 2, Table 3) is scored here.

Stages, each a ``ssma`` subcommand with its log in ``logs/<stage>.log``; a stage whose
inputs are missing is skipped with the reason, and the report says what is missing:

1. ``collect``   the worlds' runs, ``jobs`` at a time (worlds/<name>/)
2. ``lstm``      ``ssma dataset`` (train worlds; held-out worlds) and ``ssma train-lstm
                 --test-dataset``: Table 1 (confusion.md), Fig. 13 (loss.png)
3. ``bev``       ``ssma bev-dataset`` of every world: BEV images, full and weak masks
4. ``cnn``       ``ssma train-cnn --labels full`` on the train worlds, validated on the
                 eval worlds' full and weak masks: Table 2's supervised-CNN columns, Fig. 19
5. ``ssl``       ``ssma train-ssl`` on the ssl world over the CNN's frozen feature
                 extractor: Table 2's combined columns, the learning-speed plot
6. ``lstm-score`` ``ssma score-lstm`` on the eval worlds: Table 2's supervised-LSTM columns
7. ``map``       ``ssma map-eval`` on the first eval world: Table 3, maps against the ground truth
8. ``vo``        ``ssma vo-export``, ``vo`` and ``vo-eval`` of the eval worlds: monocular visual
                 odometry against the ground truth (vo/vo.json, vo/vo.png; issue 18)
9. ``vo-learning`` (``--poses vo`` or ``both``, the default) the ssl world's odometry, ``ssma
                 vo-poses``, ``train-ssl --poses`` and ``map-eval --poses``: Table 2's combined
                 column and Table 3 on VO poses (ssl_vo/, map_vo/; with ``--poses vo`` the ssl
                 and map stages on ground-truth poses are skipped)
10. ``navigate``  ``ssma navigate`` of each evaluation world (with steep mounds) and arm (unaware,
                 oracle, aware: the planner on no costs, the ground truth's, the online combined
                 model's map), then ``ssma navigate-summary``: goals reached, No-Go per km by cause,
                 time and path (navigate/navigation.json, .png; issue 19)
11. ``report``   report.md and summary.json

This module is the command (its options, and run_pipeline, which runs the stages and writes
summary.json and report.md); the parts are modules of their own: scenario_stages
(PipelineConfig, QUICK, Stages), scenario_results (summary.json's figures), scenario_report
(report.md) and scenario_vo (the vo stage's steps and figures). Their public names are
importable from here too.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import pathlib
import shutil
import sys
import time

from ssma_eval.paths import repo_root
from ssma_eval.scenario import git_state, make_run_dir, point_latest
from ssma_eval.scenario_report import relpath, table2_markdown, write_report
from ssma_eval.scenario_results import (
    CLASSES,
    PAPER_TABLE2,
    collect_results,
    collection_summary,
    fingerprint,
    recall_row,
    snapshot_order,
)
from ssma_eval.scenario_stages import QUICK, PipelineConfig, Stages

__all__ = [
    "CLASSES",
    "PAPER_TABLE2",
    "QUICK",
    "PipelineConfig",
    "Stages",
    "add_arguments",
    "collect_results",
    "collection_summary",
    "config_from_args",
    "fingerprint",
    "recall_row",
    "run",
    "run_pipeline",
    "table2_markdown",
    "write_report",
]


def run_pipeline(config: PipelineConfig, results: pathlib.Path | None = None) -> int:
    root = repo_root()
    results = (results or root / "results").resolve()
    run_dir = make_run_dir(results, config.ssl_seed, datetime.datetime.now())
    point_latest(results, run_dir)
    print(f"ssma scenario: -> {run_dir} ({results / 'latest'})", flush=True)
    started = time.monotonic()
    stages = Stages(config, run_dir)
    worlds = {}
    try:
        worlds = stages.collect()
        stages.lstm()
        stages.bev()
        stages.cnn()
        stages.ssl()
        stages.lstm_score()
        stages.map()
        # After the paper's stages: it needs only the eval bags, so a VO problem cannot hold them
        # up; then the same learning on its poses (--poses vo or both).
        stages.vo()
        stages.vo_learning()
        # The planner's experiment: it needs the checkpoints and makes worlds of its own.
        stages.navigate()
    except KeyboardInterrupt:
        print("\nssma scenario: interrupted", file=sys.stderr)
        stages.status["interrupted"] = {"status": "failed", "wall_s": 0.0, "reason": "interrupted"}
    ssl_world = worlds.get(f"ssl-{config.ssl_seed}") or {}
    git = git_state(root)
    summary = {
        "sim": ssl_world.get("sim"),
        "seed": config.ssl_seed,
        "duration_s": config.duration,
        **git,
        "config": dataclasses.asdict(config),
        "fingerprint": fingerprint(root, config, worlds, git),
        "collection": collection_summary(worlds),
        "worlds": worlds,
        **collect_results(run_dir),
        "stages": stages.status,
        "wall_time_s": round(time.monotonic() - started, 1),
    }
    snaps = sorted(run_dir.glob("worlds/ssl-*/snapshots/*.png"), key=snapshot_order)
    summary["snapshots"] = [relpath(run_dir, p) for p in snaps]
    tmp = run_dir / ".summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    os.replace(tmp, run_dir / "summary.json")
    report = write_report(run_dir, summary)
    failed = [n for n, s in stages.status.items() if s["status"] != "ok"]
    print(f"ssma scenario: report {report}")
    print(f"ssma scenario: {len(stages.status) - len(failed)} stages ok, {len(failed)} not ({', '.join(failed)})")
    print(f"ssma scenario: {summary['wall_time_s']:.0f} s wall; results in {run_dir}")
    if "interrupted" in stages.status:
        return 130
    return 0 if not failed else 1


def _seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from err
    if not seeds:
        raise argparse.ArgumentTypeError("at least one seed")
    return seeds


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = PipelineConfig()
    parser.add_argument("--quick", action="store_true", help="smoke run: 3 worlds of 60 s, 1-2 epochs (minutes)")
    parser.add_argument("--duration", type=float, metavar="S", help=f"sim seconds per world (default {d.duration:g})")
    parser.add_argument(
        "--ssl-duration",
        type=float,
        metavar="S",
        help=f"sim seconds of the self-supervised drive (default {d.ssl_duration:g})",
    )
    parser.add_argument("--train-seeds", type=_seeds, metavar="A,B,..", help=f"default {d.train_seeds}")
    parser.add_argument(
        "--proprio-seeds", type=_seeds, metavar="A,B,..", help=f"camera-less LSTM worlds (default {d.proprio_seeds})"
    )
    parser.add_argument("--ssl-seed", type=int, metavar="N", help=f"the self-supervised world (default {d.ssl_seed})")
    parser.add_argument("--eval-seeds", type=_seeds, metavar="A,B,..", help=f"default {d.eval_seeds}")
    parser.add_argument("--jobs", type=int, metavar="N", help=f"collection runs at a time (default {d.jobs})")
    parser.add_argument("--threads", type=int, metavar="N", help=f"torch threads (default {d.threads})")
    parser.add_argument("--no-snapshots", action="store_true", help="no rviz snapshots")
    parser.add_argument(
        "--navigate-pairs",
        type=int,
        metavar="N",
        help=f"start-goal pairs per evaluation world of the navigate stage (default {d.navigate_pairs}; 0: none)",
    )
    parser.add_argument(
        "--poses",
        choices=("gt", "vo", "both"),
        help="poses the self-supervised head and Table 3's maps learn on: the simulator's, visual odometry's "
        f"(anchored at the start and each reset), or both side by side (default {d.poses})",
    )
    parser.add_argument(
        "--out", type=pathlib.Path, metavar="DIR", help="folder of the runs and of 'latest' (default results/)"
    )


def config_from_args(args: argparse.Namespace) -> PipelineConfig:
    config = QUICK if args.quick else PipelineConfig()
    changes = {
        "duration": args.duration,
        "ssl_duration": args.ssl_duration,
        "train_seeds": args.train_seeds,
        "proprio_seeds": args.proprio_seeds,
        "ssl_seed": args.ssl_seed,
        "eval_seeds": args.eval_seeds,
        "jobs": args.jobs,
        "threads": args.threads,
        "navigate_pairs": args.navigate_pairs,
        "poses": getattr(args, "poses", None),
    }
    config = dataclasses.replace(config, **{k: v for k, v in changes.items() if v is not None})
    if args.no_snapshots:
        config = dataclasses.replace(config, snapshots=False)
    if config.duration <= 0 or config.ssl_duration <= 0 or config.jobs < 1 or config.threads < 1:
        raise ValueError("--duration and --ssl-duration must be > 0, --jobs and --threads >= 1")
    if config.navigate_pairs < 0:
        raise ValueError("--navigate-pairs must be >= 0")
    seeds = [s for _, s in config.worlds()]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"a world seed is used twice ({seeds}): evaluation worlds must be unseen")
    return config


def run(args: argparse.Namespace) -> int:
    try:
        config = config_from_args(args)
    except ValueError as err:
        print(f"ssma scenario: {err}", file=sys.stderr)
        return 2
    if shutil.which("roslaunch") is None:
        print("ssma scenario: roslaunch not found: run `make scenario` or source scripts/env.sh", file=sys.stderr)
        return 2
    try:
        return run_pipeline(config, args.out)
    except RuntimeError as err:
        print(f"ssma scenario: {err}", file=sys.stderr)
        return 2
