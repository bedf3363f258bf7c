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
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pathlib
import sys
import time

import numpy as np

from ssma_learning.bev import BevProjector
from ssma_learning.bev_labels import IGNORE
from ssma_learning.label_projection import FrameLabeler, PoseHistory, ProjectionConfig
from ssma_learning.offline.ssl_report import LabelStats, minutes_to_share, plot_curve, recalls_of
from ssma_learning.ros.drive_replay import make_estimator, replay_drive
from ssma_learning.ros.footprint import footprint_class
from ssma_learning.ros.poses import FrameSelector
from ssma_learning.segmentation import MIRROR_AVERAGE
from ssma_learning.ssl import RETRAIN, SelfSupervisedTrainer, SslConfig
from ssma_learning.vehicle import VEHICLE

#: validation frames a learning-curve point scores (the final figures score all of them)
CURVE_FRAMES = 300
#: camera frames held while the pose at their stamp is not known yet (~3 s at 10 Hz)
MAX_WAITING = 30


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


@dataclasses.dataclass
class _Inputs:
    """What train-ssl reads before any work: a bad file or argument stops it here."""

    source: object  #: the --extractor segmenter (its model, grid and meta)
    geometry: list  #: (K, size, T) of each RUN's camera
    truths: list  #: (ground truth, terrain heights) of each RUN (None, None without them)
    val: dict  #: the --val sets' images, valid cells, full and weak masks
    cfg: SslConfig
    proj_cfg: ProjectionConfig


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
    return _Inputs(source, geometry, truths, val, cfg, proj_cfg)


class _Session:
    """The head trained over all the drives, its evaluation on the --val sets (the learning
    curve, checkpoint.pt at each point) and what the results gather along the way."""

    def __init__(self, args: argparse.Namespace, inputs: _Inputs):
        self.args, self.bev, self.proj_cfg, self.val = args, inputs.source.bev, inputs.proj_cfg, inputs.val
        val = inputs.val
        self.trainer = trainer = SelfSupervisedTrainer(inputs.source.model, inputs.cfg)
        self.stats = LabelStats(None, self.bev)
        self.val_feats = trainer.encode(val["images"])
        # The features of the mirrored frames too: predictions average both views (MIRROR_AVERAGE).
        self.val_mirrored = trainer.encode(np.ascontiguousarray(val["images"][:, :, ::-1])) if MIRROR_AVERAGE else None
        self.n_val = n_val = len(val["images"])
        self.curve_idx = np.unique(np.linspace(0, n_val - 1, min(args.curve_frames or n_val, n_val)).astype(int))
        self.curve_set = (
            self.val_feats.select(self.curve_idx),
            None if self.val_mirrored is None else self.val_mirrored.select(self.curve_idx),
            {k: val[k][self.curve_idx] for k in ("full", "weak")},
        )
        self.meta = {
            "run": str(args.run_dirs[-1]),
            "runs": [str(d) for d in args.run_dirs],
            "lstm": str(args.lstm),
            "extractor": str(args.extractor),
            "extractor_meta": inputs.source.meta,
            "val": [str(p) for p in args.val],
            "seed": args.seed,
            "labels_from": args.labels,
            "spacing_m": args.spacing,
            "turn_rad": args.turn,
            "ssl_config": inputs.cfg.__dict__,
            "projection_config": inputs.proj_cfg.__dict__,
        }
        self.curve, self.label_samples, self.drives = [], [], []
        self.labeler_stats: dict[str, int] = {}
        self.lost_frames = self.pose_gaps = 0
        self.minutes_before, self.distance_before = 0.0, 0.0  # of the drives already replayed
        self.rec = self.pred = None  # the last drive's final figures and predictions

    def _recalls(self, pred, masks) -> dict:
        from ssma_learning.seg_train import confusion

        return {k: recalls_of(confusion(pred, masks[k])) for k in ("full", "weak")}

    def evaluate(self, minutes: float, distance: float, final: bool = False):
        """A learning-curve point (on the curve's frames); with ``final`` also the figures on every
        frame, whose prediction then gives the curve point too (the same head, not run twice)."""
        trainer = self.trainer
        feats, mirrored, masks = self.curve_set
        if final:
            pred = trainer.predict_features(self.val_feats, mirrored=self.val_mirrored)
            rec_all, rec = self._recalls(pred, self.val), self._recalls(pred[self.curve_idx], masks)
        else:
            rec = self._recalls(trainer.predict_features(feats, mirrored=mirrored), masks)
        self.curve.append(
            {
                "minutes": round(minutes, 3),
                "distance_m": round(distance, 1),
                "frames": trainer.frames_seen,
                "full_mean": rec["full"]["mean"],
                "weak_mean": rec["weak"]["mean"],
                "weak": rec["weak"],  # per class: which one a dip comes from
            }
        )
        trainer.save(self.args.out / "checkpoint.pt", self.bev, self.meta)
        return (rec_all, pred) if final else (rec, None)

    def train_on(self, frames) -> None:
        for f in frames:
            if self.trainer.add(f.payload[0], f.mask):
                self.stats.add(f)
                if len(self.label_samples) < 3 and (f.mask != IGNORE).mean() > 0.05:
                    self.label_samples.append((f.payload[0], f.mask, f.payload[1]))
        self.trainer.step()

    def finish_drive(self, run_dir: pathlib.Path, drive: _Drive) -> None:
        """The drive ended: what is pending trains, the final figures of the head so far, the drive's totals."""
        self.train_on(drive.labeler.flush())  # what is pending is all it will get
        minutes = ((drive.t_last if drive.t_last is not None else drive.t_start) - drive.t_start) / 60.0
        rec, pred = self.evaluate(self.minutes_before + minutes, self.distance_before + drive.distance, final=True)
        self.rec, self.pred = rec, pred
        self.drives.append(
            {
                "run": str(run_dir),
                "minutes": round(minutes, 3),
                "distance_m": round(drive.distance, 1),
                "frames": self.trainer.frames_seen,
                "full_mean": rec["full"]["mean"],
                "weak_mean": rec["weak"]["mean"],
            }
        )
        for k, v in drive.labeler.stats.items():
            self.labeler_stats[k] = self.labeler_stats.get(k, 0) + v
        self.pose_gaps += drive.poses.gaps
        self.minutes_before += minutes
        self.distance_before += drive.distance

    def metrics(self, wall0: float) -> dict:
        trainer, rec = self.trainer, self.rec
        label_summary = {
            **self.stats.summary(self.labeler_stats),
            "frames_without_pose": self.lost_frames,
            "pose_gaps": self.pose_gaps,
        }
        return {
            "full": rec["full"],
            "weak": rec["weak"],
            "curve": self.curve,
            "minutes_to_90pct": {k: minutes_to_share(self.curve, f"{k}_mean") for k in ("weak", "full")},
            "labels": label_summary,
            "val_frames": int(self.n_val),
            "curve_frames": int(len(self.curve_idx)),
            "drive": {"minutes": round(self.minutes_before, 3), "distance_m": round(self.distance_before, 1)},
            "drives": self.drives,
            "train": {
                "frames": trainer.frames_seen,
                "steps": trainer.steps,
                "class_weights": trainer.class_weights().tolist(),
            },
            "wall_s": round(time.monotonic() - wall0, 1),
            **self.meta,
        }


class _Drive:
    """One RUN replayed: its own clock, poses, pending frames and LSTM window (the head and its
    replay buffer are the session's, carried over from the drives before)."""

    def __init__(self, session: _Session, geometry, truth):
        args, (K, size, T), (gt, terrain) = session.args, geometry, truth
        self.session, self.gt = session, gt
        self.estimator = make_estimator(args.lstm)
        self.projector = BevProjector(K, T, size, session.bev, ground_z=args.ground_z)
        self.poses = PoseHistory()
        self.labeler = FrameLabeler(session.bev, self.poses, session.proj_cfg)
        self.selector = FrameSelector(args.spacing, args.turn)
        session.stats.gt, session.stats.terrain = gt, terrain
        self.waiting, self.t_start, self.t_last, self.next_eval = [], None, None, None
        self.distance, self.last_xy = 0.0, None

    def replay(self, bag: pathlib.Path, bar) -> None:
        """Every message of ``bag`` through the labeler into training; learning-curve points
        every --eval-every s. BagReadError when the bag cannot be read."""
        s, args = self.session, self.session.args
        for kind, t, value in replay_drive(bag, self.estimator, args.rate, odom_topic=args.odom_topic):
            if self.t_start is None:  # a later drive's first point would repeat the last one's final point
                self.t_start, self.next_eval = t, t + (args.eval_every if s.drives else 0.0)
            if kind == "pose":
                self._on_pose(t, value)
            elif kind == "image":
                self._on_image(t, value)
            else:
                self._on_estimate(value)
            if t >= self.next_eval:
                s.evaluate(s.minutes_before + (t - self.t_start) / 60.0, s.distance_before + self.distance)
                self.next_eval += args.eval_every
            if self.t_last is None or t - self.t_last >= 1.0:
                bar.update(round(t - (self.t_last if self.t_last is not None else self.t_start)))
                bar.set_postfix(drive=len(s.drives) + 1, frames=s.trainer.frames_seen, refresh=False)
                self.t_last = t

    def _on_pose(self, t: float, value) -> None:
        self.poses.add(t, *value)
        if self.last_xy is not None:
            step = math.hypot(value[0] - self.last_xy[0], value[1] - self.last_xy[1])
            self.distance += step if step < self.poses.max_speed * 0.5 else 0.0  # not across a teleport
        self.last_xy = value[:2]
        projector = self.projector
        while self.waiting and self.waiting[0][0] <= t:  # the pose at these frames' stamps is known now
            stamp, decode = self.waiting.pop(0)
            pose = self.poses.at(stamp)
            if pose is not None and self.selector.keep(pose):
                image = decode()
                if image is not None and image.shape[1::-1] == (projector.width, projector.height):
                    bev_img, valid = projector.project(image)
                    camera = (projector.camera_origin, projector.ground_z)
                    self.session.train_on(self.labeler.add_frame(stamp, (bev_img, valid), valid, pose, camera))

    def _on_image(self, t: float, decode) -> None:
        self.waiting.append((t, decode))
        if len(self.waiting) > MAX_WAITING:  # no pose for that long: the oldest frames are lost
            self.waiting.pop(0)
            self.session.lost_frames += 1

    def _on_estimate(self, est) -> None:
        label = est.label if self.session.args.labels == "lstm" else self._oracle_label(est)
        if label is not None:
            self.session.train_on(self.labeler.add_estimate(est.window_start, est.stamp, label, est.probabilities))

    def _oracle_label(self, est) -> int | None:
        """--labels ground-truth: RUN's class under the footprint at the window's middle."""
        pose = self.poses.at(0.5 * (est.window_start + est.stamp))
        fp = self.labeler.config
        return None if pose is None else footprint_class(self.gt, pose, fp.footprint_length, fp.footprint_width)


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
    except (SegCheckpointError, CheckpointError, BagReadError, OSError, ValueError, KeyError) as err:
        print(f"ssma train-ssl: {err}", file=sys.stderr)
        return 2
    session = _Session(args, inputs)
    args.out.mkdir(parents=True, exist_ok=True)
    bar = _progress_bar(args)
    for run_dir, bag, geometry, truth in zip(args.run_dirs, bags, inputs.geometry, inputs.truths, strict=True):
        # Each drive starts afresh (its own clock, poses, pending frames and LSTM windows);
        # the head and its replay buffer carry over from the drives before it.
        drive = _Drive(session, geometry, truth)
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
