"""Score the LSTM's online estimates of drives against the ground truth: Table 2's "Supervised LSTM" columns.

    ssma score-lstm RUN... --lstm CKPT --out DIR

Each RUN/collect.bag is replayed as ``ssma train-ssl`` does (``ssma_learning.ros.drive_replay``):
IMU and vehicle state feed an ``OnlineEstimator`` with the --lstm checkpoint, asked for an
estimate at --rate Hz (10, proprio_node's rate) of sim time. What is scored against what:

- one count per estimate: its label (the argmax class) against the class under the
  vehicle's footprint (config/vehicle.yaml, TRACER X 1.30 m x 0.77 m, centred on base_link, sampled every
  0.1 m) at the pose of the estimate's time (the window's end, from /ground_truth/odom);
  the footprint's class is the majority class of its labeled samples;
- full: the footprint looked up in RUN/ground_truth (terrain_class.png);
- weak: looked up in the world's weak annotation, ``weak_class_map`` with seed = the
  world's seed (sim_stats.json, 0 if unknown), as ``ssma bev-dataset`` draws it;
- an estimate is not scored where no footprint sample is labeled (obstacle, off the
  map, or a weak map's unannotated gap), nor while no pose is known;
- "moving": the same over the estimates whose window saw the vehicle move at least
  --min-move m (a standing vehicle's estimate is scored in the main figures too).

metrics.json under --out: "full" and "weak" {low, medium, high, mean} recall in percent
over all runs, their confusion matrices (rows the truth, columns the LSTM), "moving", and
the same per run under "runs".
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys

import numpy as np

from ssma_learning.ros.footprint import footprint_class
from ssma_learning.vehicle import VEHICLE


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="+", type=pathlib.Path, metavar="RUN", help="scenario run folders")
    parser.add_argument("--lstm", type=pathlib.Path, required=True, metavar="CKPT", help="train-lstm checkpoint")
    parser.add_argument("--out", type=pathlib.Path, required=True, metavar="DIR")
    parser.add_argument("--rate", type=float, default=10.0, metavar="HZ", help="estimates per s (default 10)")
    parser.add_argument("--min-move", type=float, default=0.1, metavar="M", help="'moving' subset (default 0.1)")
    parser.add_argument("--footprint-length", type=float, default=VEHICLE.length, metavar="M")
    parser.add_argument("--footprint-width", type=float, default=VEHICLE.width, metavar="M")
    parser.add_argument("--threads", type=int, default=1, metavar="N", help="torch CPU threads (default 1)")


def _recalls(cm: np.ndarray) -> dict:
    from ssma_learning.seg_train import metrics_of

    m = metrics_of(cm)
    return {**{k: v["recall"] for k, v in m["classes"].items()}, "mean": m["mean_recall"]}


def score_run(run: pathlib.Path, lstm: pathlib.Path, args) -> dict:
    from ssma_learning.bev_labels import GroundTruthMap, WeakLabelConfig, weak_class_map
    from ssma_learning.label_projection import PoseHistory
    from ssma_learning.ros.bag_source import run_seed
    from ssma_learning.ros.drive_replay import make_estimator, replay_drive

    bag = run / "collect.bag"
    gt = GroundTruthMap.load(run / "ground_truth")
    maps = {"full": gt, "weak": weak_class_map(gt, WeakLabelConfig(seed=run_seed(bag) or 0))}
    estimator = make_estimator(lstm)
    poses = PoseHistory()
    cms = {k: np.zeros((3, 3), np.int64) for k in ("full", "weak", "moving_full", "moving_weak")}
    waiting, estimates = [], 0
    for kind, t, value in replay_drive(bag, estimator, args.rate, images=False):
        if kind == "pose":
            poses.add(t, *value)
            while waiting and waiting[0].stamp <= t:  # the pose at the window's end is known now
                est = waiting.pop(0)
                pose = poses.at(est.stamp)
                start = poses.at(est.window_start)
                if pose is None:
                    continue
                moving = start is not None and math.hypot(pose[0] - start[0], pose[1] - start[1]) >= args.min_move
                for name, grid in maps.items():
                    truth = footprint_class(grid, pose, args.footprint_length, args.footprint_width)
                    if truth is None:
                        continue
                    cms[name][truth, est.label] += 1
                    if moving:
                        cms[f"moving_{name}"][truth, est.label] += 1
        elif kind == "estimate":
            estimates += 1
            waiting.append(value)
            if len(waiting) > 100:  # 10 s without a pose: give the oldest up (not scored)
                waiting.pop(0)
    return {"estimates": estimates, "confusion": {k: cm.tolist() for k, cm in cms.items()}}


def summarize(cms: dict[str, np.ndarray], estimates: int) -> dict:
    return {
        "full": _recalls(cms["full"]),
        "weak": _recalls(cms["weak"]),
        "moving": {"full": _recalls(cms["moving_full"]), "weak": _recalls(cms["moving_weak"])},
        "estimates": estimates,
        "scored": {k: int(cm.sum()) for k, cm in cms.items()},
        "confusion": {k: np.asarray(cm).tolist() for k, cm in cms.items()},
    }


def run(args: argparse.Namespace) -> int:
    import torch

    from ssma_learning.checkpoint import CheckpointError
    from ssma_learning.ros.bag_source import BagReadError

    torch.set_num_threads(max(1, args.threads))

    total = {k: np.zeros((3, 3), np.int64) for k in ("full", "weak", "moving_full", "moving_weak")}
    per_run, n_est, failed = {}, 0, 0
    for r in args.runs:
        try:
            res = score_run(r, args.lstm, args)
        except CheckpointError as err:
            print(f"ssma score-lstm: {err}", file=sys.stderr)
            return 2
        except (BagReadError, ValueError, OSError) as err:
            print(f"ssma score-lstm: skipping {r}: {err}", file=sys.stderr)
            failed += 1
            continue
        cms = {k: np.asarray(v) for k, v in res["confusion"].items()}
        for k in total:
            total[k] += cms[k]
        n_est += res["estimates"]
        per_run[r.name] = summarize(cms, res["estimates"])
        print(
            f"{r}: {res['estimates']} estimates, mean recall full {per_run[r.name]['full']['mean']} %, "
            f"weak {per_run[r.name]['weak']['mean']} %"
        )
    if failed == len(args.runs):
        return 1
    metrics = {**summarize(total, n_est), "runs": per_run, "lstm": str(args.lstm), "rate_hz": args.rate}
    args.out.mkdir(parents=True, exist_ok=True)
    tmp = args.out / ".metrics.json.tmp"
    tmp.write_text(json.dumps(metrics, indent=2))
    tmp.replace(args.out / "metrics.json")
    for name in ("weak", "full"):
        m = metrics[name]
        print(
            f"LSTM vs {name} ground truth under the footprint: mean recall {m['mean']} % "
            f"(low {m['low']}, medium {m['medium']}, high {m['high']}; {metrics['scored'][name]} estimates)"
        )
    print(f"ssma score-lstm: results in {args.out}")
    return 0 if failed == 0 else 1
