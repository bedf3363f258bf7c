"""Table 3 of the paper: maps built from CNN-only, LSTM-only and combined estimates of a run
against its ground truth.

``ssma map-eval RUN --lstm CKPT --cnn CKPT --combined-cnn CKPT --out DIR``:

1. ``DIR/estimates.bag``: the run's transforms and the networks' estimates (see
   ssma_eval.estimates_bag: the LSTM at 10 Hz, both CNNs on the camera's BEV at --visual-rate).
2. ``launch/map_replay.launch`` on a ROS master of its own: ``rosbag play --clock`` of that
   bag into three map_nodes (cnn: visual only, lstm: proprioceptive only, combined: both);
   when the bag has ended, each ~save_map writes ``DIR/maps/<name>.ot``, ``.bt`` and
   ``<name>_grid/``.
3. ``DIR/table3.json``, ``DIR/table3.md`` and ``DIR/map_vs_gt.png`` from the saved class
   grids against RUN/ground_truth (formula: ssma_eval.table3).

With ``--snapshots``, once the maps are saved, ``DIR/snapshots/map_snapshot.png``: rviz
showing the combined map_node's markers beside RUN's ground truth, both in the report's
palette, with titles and a legend (ssma_eval.map_snapshot; ``snapshots.json`` says how it
went). A failed snapshot is a warning: the table does not depend on it.

Progress goes to stderr; the table to stdout.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

from ssma_eval.map_replay import MapEvalError, ReplayConfig, input_accounting, log, replay_maps, tree_stats
from ssma_eval.table3 import FORMULA, MAPS, PAPER_TABLE3, ClassGrid, comparison_figure, evaluate_maps, markdown


def load_maps(maps_dir: pathlib.Path, gt: ClassGrid) -> dict:
    """Each saved class grid on the ground-truth lattice (all unexplored when a map saved none:
    map_node writes no grid for an empty map)."""
    import numpy as np

    from ssma_eval.table3 import UNEXPLORED

    maps = {}
    for name in MAPS:
        grid_dir = maps_dir / f"{name}_grid"
        if (grid_dir / "mobility.yaml").is_file():
            maps[name] = ClassGrid.load(grid_dir, "mobility.yaml").on_lattice_of(gt)
        else:
            log(f"warning: {name} map has no class grid ({grid_dir}): nothing explored")
            maps[name] = np.full(gt.classes.shape, UNEXPLORED, np.uint8)
    return maps


def write_table3(run: pathlib.Path, out: pathlib.Path, extra: dict, path_xy=None) -> dict:
    """table3.json, table3.md and map_vs_gt.png from out/maps against run/ground_truth."""
    import cv2

    gt = ClassGrid.load(run / "ground_truth", "terrain.yaml")
    maps = load_maps(out / "maps", gt)
    result = evaluate_maps(maps, gt)
    table = {
        **{name: result["errors"][name] for name in MAPS},
        "formula": FORMULA,
        "explored_cells": result["explored_cells"],
        "explored_area_m2": result["explored_area_m2"],
        "cell_size_m": gt.resolution,
        "maps": result["maps"],
        "paper": PAPER_TABLE3,
        **extra,
    }
    (out / "table3.json").write_text(json.dumps(table, indent=2) + "\n")
    (out / "table3.md").write_text(markdown(result, run.name))
    cv2.imwrite(str(out / "map_vs_gt.png"), comparison_figure(gt, maps, result["errors"], path_xy))
    return table


# ---- the command ---------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ssma_eval.estimates_bag import EstimatesConfig

    est = EstimatesConfig()
    parser.add_argument(
        "run_dir", type=pathlib.Path, metavar="RUN", help="scenario run folder (collect.bag, ground_truth/)"
    )
    parser.add_argument("--lstm", type=pathlib.Path, required=True, metavar="CKPT", help="train-lstm checkpoint")
    parser.add_argument("--cnn", type=pathlib.Path, required=True, metavar="CKPT", help="CNN of the CNN-only map")
    parser.add_argument(
        "--combined-cnn",
        type=pathlib.Path,
        required=True,
        metavar="CKPT",
        help="CNN of the combined map (the self-supervised one, train-ssl)",
    )
    parser.add_argument("--out", type=pathlib.Path, required=True, metavar="DIR", help="where results go")
    parser.add_argument("--threads", type=int, default=1, metavar="N", help="torch CPU threads (default 1)")
    parser.add_argument(
        "--visual-rate",
        type=float,
        default=est.visual_rate,
        metavar="HZ",
        help=f"camera frames segmented per second of the run (default {est.visual_rate:g})",
    )
    parser.add_argument(
        "--reuse-estimates",
        action="store_true",
        help="replay an existing DIR/estimates.bag (same checkpoints) instead of writing it again",
    )
    parser.add_argument(
        "--poses",
        type=pathlib.Path,
        metavar="TUM",
        help="base_link's poses in odom (TUM: t x y z qx qy qz qw, e.g. ssma vo-poses' visual odometry) "
        "in place of the bag's odom -> base_link transforms",
    )
    parser.add_argument("--delete-bag", action="store_true", help="remove DIR/estimates.bag when done")
    parser.add_argument(
        "--snapshots",
        action="store_true",
        help="rviz snapshot of the combined map beside the ground truth, DIR/snapshots/map_snapshot.png "
        "(Xvfb, rviz and ImageMagick's import; ~10-60 s)",
    )


def _check_inputs(args: argparse.Namespace) -> None:
    if not (args.run_dir / "collect.bag").is_file():
        raise MapEvalError(f"{args.run_dir}: no collect.bag (is it a scenario run folder?)")
    if not (args.run_dir / "ground_truth" / "terrain.yaml").is_file():
        raise MapEvalError(f"{args.run_dir}: no ground_truth/terrain.yaml")
    for flag, path in (("--lstm", args.lstm), ("--cnn", args.cnn), ("--combined-cnn", args.combined_cnn)):
        if not path.is_file():
            raise MapEvalError(f"{flag} {path}: no such checkpoint file")
    if getattr(args, "poses", None) is not None and not args.poses.is_file():
        raise MapEvalError(f"--poses {args.poses}: no such pose file")
    if args.threads < 1 or not (args.visual_rate > 0):
        raise MapEvalError("--threads and --visual-rate must be > 0")


def run(args: argparse.Namespace) -> int:
    from ssma_eval.estimates_bag import EstimatesConfig, EstimatesError

    t0 = time.monotonic()
    try:
        _check_inputs(args)
        out = args.out.resolve()
        out.mkdir(parents=True, exist_ok=True)
        bag = out / "estimates.bag"
        info_path = out / "estimates.json"
        if args.reuse_estimates and bag.is_file() and info_path.is_file():
            info = json.loads(info_path.read_text())
            if info.get("inputs") != _inputs(args):
                raise MapEvalError(f"--reuse-estimates: {bag} was made from other inputs ({info_path})")
            log(f"estimates: reusing {bag}")
        else:
            info = _write_estimates(args, bag, EstimatesConfig(visual_rate=args.visual_rate))
            info_path.write_text(json.dumps(info) + "\n")
        t1 = time.monotonic()
        snapshots = getattr(args, "snapshots", False)
        snapshot_gt = (args.run_dir / "ground_truth" / "terrain.yaml").resolve() if snapshots else None
        saved, diagnostics = replay_maps(
            bag, out, info["start"], info["end"], info["geometry"], ReplayConfig(), snapshot_gt
        )
        t2 = time.monotonic()
        snapshot = _snapshot_result(out) if snapshots else None
        accounting = input_accounting(diagnostics, info["counts"])
        for name, inputs in accounting.items():
            for kind, c in inputs.items():
                lost = [f"{k} {c[k]}" for k in ("dropped", "skipped_no_transform", "skipped_malformed") if c[k]]
                if lost or c["received"] is None:
                    log(f"warning: {name} map, {kind} input: {', '.join(lost) or 'no counts'} of {c['in_bag']}")
        extra = {
            "run": str(args.run_dir.resolve()),
            "checkpoints": {"lstm": str(args.lstm), "cnn": str(args.cnn), "combined_cnn": str(args.combined_cnn)},
            "visual_rate_hz": info["visual_rate"],
            "poses": str(args.poses) if getattr(args, "poses", None) else "bag",
            "replay": "lockstep",
            "input_counts": accounting,
            "trees": tree_stats(diagnostics),
            "saved": saved,
        }
        if snapshot is not None:
            extra["snapshot"] = snapshot
        import numpy as np

        table = write_table3(args.run_dir, out, extra, np.asarray(info["path_xy"], float).reshape(-1, 2))
        t3 = time.monotonic()
        snapshot_s = (snapshot or {}).get("settle_s", 0.0) + (snapshot or {}).get("take_s", 0.0)
        table["wall_s"] = {
            "estimates": round(t1 - t0, 1),
            "replay": round(t2 - t1 - snapshot_s, 1),
            **({"snapshots": round(snapshot_s, 1)} if snapshot is not None else {}),
            "table3": round(t3 - t2, 1),
            "total": round(t3 - t0, 1),
        }
        (out / "table3.json").write_text(json.dumps(table, indent=2) + "\n")
    except (MapEvalError, EstimatesError, ValueError, OSError) as err:
        log(f"error: {err}")
        return 2
    if args.delete_bag:
        bag.unlink(missing_ok=True)
    print((out / "table3.md").read_text())
    log(f"done in {t3 - t0:.0f} s (estimates {t1 - t0:.0f} s, replay {t2 - t1:.0f} s); results in {out}")
    return 0


def _snapshot_result(out: pathlib.Path) -> dict:
    """out/snapshots/snapshots.json (written by the replay), or why there is none."""
    try:
        return json.loads((out / "snapshots" / "snapshots.json").read_text())
    except (OSError, ValueError) as err:
        return {"error": f"no snapshot result: {err}"}


def _inputs(args: argparse.Namespace) -> dict:
    """What an estimates bag is made from: files by path and modification time, the frame rate."""

    def ident(path: pathlib.Path) -> list:
        path = path.resolve()
        return [str(path), path.stat().st_mtime_ns]

    return {
        "collect_bag": ident(args.run_dir / "collect.bag"),
        "lstm": ident(args.lstm),
        "cnn": ident(args.cnn),
        "combined_cnn": ident(args.combined_cnn),
        "visual_rate": args.visual_rate,
        **({"poses": ident(args.poses)} if getattr(args, "poses", None) else {}),
    }


def _write_estimates(args: argparse.Namespace, bag: pathlib.Path, config) -> dict:
    import torch

    from ssma_eval.estimates_bag import write_estimates_bag

    torch.set_num_threads(args.threads)

    def progress(t: float, start: float, end: float) -> None:
        log(f"estimates: {t - start:.0f}/{end - start:.0f} s of the run")

    from ssma_learning.pose_file import PoseFile, PoseFileError

    try:
        poses = PoseFile(args.poses) if getattr(args, "poses", None) else None
    except PoseFileError as err:
        raise MapEvalError(f"--poses: {err}") from err
    log(f"estimates: {args.run_dir / 'collect.bag'} -> {bag}" + (f", poses of {args.poses}" if poses else ""))
    res = write_estimates_bag(
        args.run_dir / "collect.bag",
        bag,
        args.lstm,
        {"cnn": args.cnn, "combined": args.combined_cnn},
        config,
        progress=progress,
        poses=poses,
    )
    log(f"estimates: {res.counts} in {res.wall_s:.0f} s")
    return {
        "start": res.start,
        "end": res.end,
        "counts": {k: v for k, v in res.counts.items() if k not in ("late", "in_tf_gap", "tf_without_pose")},
        "late": res.counts["late"],
        "in_tf_gap": res.counts["in_tf_gap"],
        "tf_without_pose": res.counts["tf_without_pose"],
        "geometry": res.geometry,
        "visual_rate": config.visual_rate,
        "inputs": _inputs(args),
        "path_xy": [[round(x, 2), round(y, 2)] for x, y in res.path_xy],
    }
