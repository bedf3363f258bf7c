"""Self-supervised training of the BEV segmenter's head from a recorded drive (the paper's Fig. 16, offline).

    ssma train-ssl RUN [RUN...] --lstm CKPT --extractor CKPT --val NPZ... --out DIR

Each RUN/collect.bag is replayed in time order through the same pieces an online node uses:
IMU and vehicle state feed an ``OnlineEstimator`` (the LSTM of --lstm), asked for an
estimate at --rate Hz of sim time as proprio_node does; /ground_truth/odom feeds a
``PoseHistory`` (on the robot: TF map -> base_link); camera frames become BEVs with a
``BevProjector`` (camera geometry from the bag, the grid of the --extractor checkpoint)
and wait in a ``FrameLabeler`` until the estimates of the ground they show arrive;
retired frames train a fresh head over the frozen extractor of --extractor (a
``train-cnn`` checkpoint of other worlds) in a ``SelfSupervisedTrainer``. Frames are
kept every --spacing m driven or --turn rad turned (a standing vehicle sees nothing new).
Several RUNs are driven one after the other, as a robot that drove them on successive
days: each drive starts with a fresh pose history, labeler and LSTM window, while the
head and its replay buffer carry over; the learning curve's minutes run on across them.

Every --eval-every s of sim time the current head is scored on the --val sets (worlds
neither model saw), full and weak masks: the learning curve, on --curve-frames evenly spaced
validation frames (a fifth of the cost of all of them; the final figures use every frame).
Under --out: metrics.json (final per-class recall and mean, the learning curve,
minutes_to_90pct, label statistics with the projected labels' agreement with RUN's ground
truth), learning_speed.png, overlay_XX.png
(Fig. 19, validation frames), labels_XX.png (projected partial masks on driven frames)
and checkpoint.pt (load_segmenter / visual_node; also rewritten at every evaluation).
The ground truth of a RUN is read only for the agreement figure; it never trains, except
with ``--labels ground-truth``: a diagnostic that replaces each estimate's label with
RUN's class under the footprint, to tell the LSTM's share of the error from the rest.

The session over all the drives and each drive's replay are in
:mod:`ssma_learning.offline.ssl_session`.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

import numpy as np

from ssma_learning.bev_labels import IGNORE
from ssma_learning.label_projection import ProjectionConfig
from ssma_learning.offline.ssl_report import plot_curve
from ssma_learning.offline.ssl_session import _Drive, _Inputs, _Session
from ssma_learning.pose_file import PoseFile, PoseFileError
from ssma_learning.ros.drive_replay import make_estimator
from ssma_learning.ssl import RETRAIN, SslConfig
from ssma_learning.vehicle import VEHICLE

#: validation frames a learning-curve point scores (the final figures score all of them)
CURVE_FRAMES = 300


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "run_dirs",
        type=pathlib.Path,
        nargs="+",
        metavar="RUN",
        help="scenario run folders (collect.bag); several: driven one after the other, the head learning over all",
    )
    parser.add_argument("--lstm", type=pathlib.Path, required=True, metavar="CKPT", help="train-lstm checkpoint")
    parser.add_argument(
        "--extractor", type=pathlib.Path, required=True, metavar="CKPT", help="train-cnn checkpoint of other worlds"
    )
    parser.add_argument("--val", type=pathlib.Path, nargs="+", required=True, metavar="NPZ", help="bev-dataset runs")
    parser.add_argument("--out", type=pathlib.Path, required=True, metavar="DIR")
    parser.add_argument("--eval-every", type=float, default=30.0, metavar="S", help="s of sim time (default 30)")
    parser.add_argument(
        "--curve-frames",
        type=int,
        default=CURVE_FRAMES,
        metavar="N",
        help=f"validation frames (evenly spaced) each learning-curve point scores; 0: all (default {CURVE_FRAMES})",
    )
    parser.add_argument("--rate", type=float, default=10.0, metavar="HZ", help="LSTM estimates per s (default 10)")
    parser.add_argument("--spacing", type=float, default=0.5, metavar="M", help="m driven between frames (0.5)")
    parser.add_argument("--turn", type=float, default=0.2, metavar="RAD", help="or rad turned (default 0.2)")
    parser.add_argument("--buffer", type=int, default=SslConfig.buffer_size, metavar="N", help="replay buffer frames")
    parser.add_argument(
        "--steps-per-frame", type=int, default=SslConfig.steps_per_frame, metavar="N", help="Adam steps per frame"
    )
    parser.add_argument("--lr", type=float, default=SslConfig.lr, help="head learning rate (Adam)")
    parser.add_argument(
        "--retrain",
        choices=sorted(RETRAIN),
        default=SslConfig.retrain,
        help="the part of the head re-initialised and trained; the rest is the extractor's, frozen "
        f"(default {SslConfig.retrain})",
    )
    parser.add_argument(
        "--ema-decay",
        type=float,
        default=SslConfig.ema_decay,
        metavar="D",
        help=f"per step; > 0: predict with and save a moving average of the head (default {SslConfig.ema_decay})",
    )
    parser.add_argument(
        "--min-confidence",
        type=float,
        default=ProjectionConfig.min_confidence,
        metavar="P",
        help=f"estimates whose top probability is lower label nothing (default {ProjectionConfig.min_confidence})",
    )
    parser.add_argument(
        "--min-share",
        type=float,
        default=ProjectionConfig.min_share,
        metavar="S",
        help="a cell's label needs more than this share of the votes of the estimates painting it "
        f"(default {ProjectionConfig.min_share})",
    )
    parser.add_argument(
        "--ground-z", type=float, default=VEHICLE.ground_z, help="flat ground's z in base_link (m; config/vehicle.yaml)"
    )
    parser.add_argument(
        "--planar-labels",
        action="store_true",
        help="paint the footprints at their planar place in each frame, not where the camera's rays meet "
        "them under the 6-DoF poses (ProjectionConfig.camera_rays)",
    )
    parser.add_argument(
        "--odom-topic", default="/ground_truth/odom", help="nav_msgs/Odometry of the poses (e.g. /vo/odom)"
    )
    parser.add_argument(
        "--poses",
        type=pathlib.Path,
        nargs="+",
        metavar="TUM",
        help="one a RUN: base_link's poses in odom (TUM: t x y z qx qy qz qw, e.g. ssma vo-poses' visual "
        "odometry) in place of --odom-topic's, at each of its stamps",
    )
    parser.add_argument("--threads", type=int, default=1, metavar="N", help="torch CPU threads (default 1)")
    parser.add_argument("--seed", type=int, default=0, metavar="N")
    parser.add_argument("--overlays", type=int, default=6, metavar="N", help="Fig. 19 overlays written (default 6)")
    parser.add_argument(
        "--labels",
        choices=("lstm", "ground-truth"),
        default="lstm",
        help="lstm (default): the self-supervised system; ground-truth: a diagnostic upper bound, each "
        "estimate's label replaced by RUN's class under the footprint at the window's middle",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _load_val(paths, bev):
    from ssma_learning.bev_dataset import load_bev_samples

    sets = [load_bev_samples(p) for p in paths]
    images = np.concatenate([s.images for s in sets])
    if images.shape[1:3] != (bev.rows, bev.cols):
        raise ValueError(f"--val BEVs are {images.shape[1:3]}, the extractor's grid is {(bev.rows, bev.cols)}")
    return {k: np.concatenate([getattr(s, k) for s in sets]) for k in ("images", "valid", "full", "weak")}


def _load_ground_truth(run_dir: pathlib.Path, required: bool):
    """RUN's ground-truth class map and terrain heights (None for an older world), or (None, None)
    for a real robot's bag (no agreement figure)."""
    from ssma_learning.bev_labels import GroundTruthMap, TerrainHeights

    try:
        gt = GroundTruthMap.load(run_dir / "ground_truth")
    except ValueError as err:
        if required:
            raise ValueError(f"--labels ground-truth: {err}") from err
        return None, None
    return gt, TerrainHeights.load(run_dir / "ground_truth")


def _load_inputs(args: argparse.Namespace, bags: list[pathlib.Path]) -> _Inputs:
    from ssma_learning.ros.bag_source import read_camera_geometry
    from ssma_learning.seg_train import load_segmenter

    source = load_segmenter(args.extractor)
    bev = source.bev
    make_estimator(args.lstm)  # a bad checkpoint stops here, before any work
    geometry = [read_camera_geometry(b) for b in bags]
    truths = [_load_ground_truth(d, args.labels == "ground-truth") for d in args.run_dirs]
    val = _load_val(args.val, bev)
    cfg = SslConfig(
        buffer_size=args.buffer,
        steps_per_frame=args.steps_per_frame,
        lr=args.lr,
        ema_decay=args.ema_decay,
        seed=args.seed,
        retrain=args.retrain,
    )
    proj_cfg = ProjectionConfig(
        min_confidence=args.min_confidence, min_share=args.min_share, camera_rays=not args.planar_labels
    )
    if args.curve_frames < 0:
        raise ValueError(f"--curve-frames must be >= 0, not {args.curve_frames}")
    if args.poses and len(args.poses) != len(args.run_dirs):
        raise ValueError(f"--poses: {len(args.poses)} files for {len(args.run_dirs)} RUNs (one a RUN)")
    poses = [PoseFile(p) for p in args.poses] if args.poses else [None] * len(args.run_dirs)
    return _Inputs(source, geometry, truths, val, cfg, proj_cfg, poses)


def _progress_bar(args: argparse.Namespace):
    from tqdm import tqdm

    # In a log file (no terminal) the bar is written every 15 s, not on every update.
    return tqdm(
        desc="train-ssl",
        unit="sim s",
        file=sys.stderr,
        disable=args.no_progress,
        total=None,
        mininterval=1.0 if sys.stderr.isatty() else 15.0,
    )


def _write_results(args: argparse.Namespace, session: _Session, metrics: dict) -> None:
    """metrics.json, learning_speed.png, overlay_XX.png and labels_XX.png under --out."""
    import cv2

    from ssma_learning.seg_train import overlay

    val, pred = session.val, session.pred
    tmp = args.out / ".metrics.json.tmp"
    tmp.write_text(json.dumps(metrics, indent=2))
    tmp.replace(args.out / "metrics.json")
    ends = np.cumsum([d["minutes"] for d in session.drives])[:-1]
    plot_curve(args.out / "learning_speed.png", session.curve, [float(m) for m in ends])
    pick = np.linspace(0, len(val["images"]) - 1, min(args.overlays, len(val["images"]))).astype(int)
    for i, k in enumerate(pick):
        img = overlay(val["images"][k], pred[k], val["valid"][k])
        cv2.imwrite(str(args.out / f"overlay_{i:02d}.png"), img[..., ::-1])
    for i, (image, mask, valid) in enumerate(session.label_samples):
        # Left the BEV as seen, right its projected labels (grey: never driven over, no label).
        seen = overlay(image, np.minimum(mask, 2), valid)[:, : image.shape[1] + 4]
        labels = overlay(image, np.minimum(mask, 2), valid & (mask != IGNORE))[:, image.shape[1] + 4 :]
        cv2.imwrite(str(args.out / f"labels_{i:02d}.png"), np.concatenate([seen, labels], axis=1)[..., ::-1])


def _print_summary(args: argparse.Namespace, trainer, metrics: dict) -> None:
    for name in ("weak", "full"):
        r = metrics[name]
        print(
            f"validation ({name} masks): mean recall {r['mean']} % (low {r['low']}, medium {r['medium']}, "
            f"high {r['high']}); 90 % of it after {metrics['minutes_to_90pct'][name]} min"
        )
    agree = metrics["labels"].get("agreement_with_ground_truth")
    print(
        f"ssma train-ssl: {trainer.frames_seen} labeled frames, {trainer.steps} steps, projected labels agree "
        f"with ground truth on {agree} % of pixels; {metrics['wall_s']} s; results in {args.out}"
    )


def run(args: argparse.Namespace) -> int:
    import torch

    from ssma_learning.checkpoint import CheckpointError
    from ssma_learning.ros.bag_source import BagReadError
    from ssma_learning.seg_train import SegCheckpointError

    wall0 = time.monotonic()
    torch.set_num_threads(max(1, args.threads))
    bags = [d / "collect.bag" for d in args.run_dirs]
    try:
        inputs = _load_inputs(args, bags)
    except (SegCheckpointError, CheckpointError, BagReadError, PoseFileError, OSError, ValueError, KeyError) as err:
        print(f"ssma train-ssl: {err}", file=sys.stderr)
        return 2
    session = _Session(args, inputs)
    args.out.mkdir(parents=True, exist_ok=True)
    bar = _progress_bar(args)
    runs = zip(args.run_dirs, bags, inputs.geometry, inputs.truths, inputs.poses, strict=True)
    for run_dir, bag, geometry, truth, poses in runs:
        # Each drive starts afresh (its own clock, poses, pending frames and LSTM windows);
        # the head and its replay buffer carry over from the drives before it.
        drive = _Drive(session, geometry, truth, poses)
        try:
            drive.replay(bag, bar)
        except BagReadError as err:
            print(f"ssma train-ssl: {err}", file=sys.stderr)
            return 2
        if drive.t_start is None:
            print(f"ssma train-ssl: {bag} has no messages on the replayed topics", file=sys.stderr)
            return 2
        session.finish_drive(run_dir, drive)
    bar.close()
    metrics = session.metrics(wall0)
    _write_results(args, session, metrics)
    _print_summary(args, session.trainer, metrics)
    return 0
