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
import json
import math
import pathlib
import sys
import time

import numpy as np

from ssma_learning.bev_labels import IGNORE
from ssma_learning.label_projection import ProjectionConfig
from ssma_learning.segmentation import MIRROR_AVERAGE
from ssma_learning.ssl import RETRAIN, SslConfig

#: minutes_to_90pct: the first curve point reaching this share of the final mean recall
SHARE_OF_FINAL = 0.9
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
    parser.add_argument("--ground-z", type=float, default=-0.17, help="flat ground's z in base_link (m)")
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


def yaw_of(q) -> float:
    from ssma_learning.label_projection import euler_of

    return euler_of(q.x, q.y, q.z, q.w)[2]


def pose_of(position, q) -> tuple[float, float, float, float, float, float]:
    """(x, y, yaw, z, roll, pitch) of a geometry_msgs position (or translation) and quaternion:
    PoseHistory.add's order."""
    from ssma_learning.label_projection import euler_of

    roll, pitch, yaw = euler_of(q.x, q.y, q.z, q.w)
    return position.x, position.y, yaw, position.z, roll, pitch


def make_estimator(lstm_path: pathlib.Path):
    """The OnlineEstimator proprio_node builds: the checkpoint's classifier, learning.yaml's labeler."""
    from ssma_learning.checkpoint import load_checkpoint
    from ssma_learning.config import default_config_path, from_mapping, load_yaml
    from ssma_learning.labeling import GoNoGoLabeler, LabelerConfig
    from ssma_learning.online import OnlineConfig, OnlineEstimator

    classifier = load_checkpoint(lstm_path)  # CheckpointError names the path
    config = load_yaml(default_config_path())
    labeler = GoNoGoLabeler(from_mapping(LabelerConfig, config.get("labeler"), "labeler"))
    return OnlineEstimator(classifier, labeler, OnlineConfig(rate=float(classifier.meta.get("rate", 100.0))))


def replay_drive(
    bag_path: pathlib.Path,
    estimator,
    rate: float = 10.0,
    images: bool = True,
    imu_topic: str = "/imu/data",
    state_topic: str = "/vehicle/state",
    odom_topic: str = "/ground_truth/odom",
    image_topic: str = "/camera/image_raw",
):
    """Replays a bag in recorded order; yields (kind, stamp, value):

    - ("pose", t, (x, y, yaw, z, roll, pitch)) for every odometry message,
    - ("image", t, decode) for every camera image, ``decode()`` giving the RGB array (images
      are deserialised only when asked for: most are skipped),
    - ("estimate", t, Estimate) at ``rate`` Hz of IMU time, as proprio_node's timer asks.
    """
    from ssma_learning.online import STATE_FIELDS
    from ssma_learning.ros.bag_source import open_bag

    topics = [imu_topic, state_topic, odom_topic] + ([image_topic] if images else [])
    period, next_tick = 1.0 / rate, None
    bag = open_bag(bag_path)  # BagReadError names the path and what is wrong
    with bag:
        for topic, raw, _ in bag.read_messages(topics=topics, raw=True):
            pytype = raw[4]
            if topic == image_topic:
                msg = pytype()
                msg.deserialize(raw[1])
                yield "image", msg.header.stamp.to_sec(), _decoder(msg)
                continue
            msg = pytype()
            msg.deserialize(raw[1])
            t = msg.header.stamp.to_sec()
            if topic == odom_topic:
                p = msg.pose.pose
                yield "pose", t, pose_of(p.position, p.orientation)
            elif topic == state_topic:
                fields = {f: getattr(msg, f) for f in STATE_FIELDS}
                fields["wheel_rpm"] = tuple(msg.wheel_rpm)
                estimator.add_state(t, fields)
            else:
                a, w, q = msg.linear_acceleration, msg.angular_velocity, msg.orientation
                estimator.add_imu(t, (a.x, a.y, a.z), (w.x, w.y, w.z), (q.x, q.y, q.z, q.w))
                if next_tick is None or t < next_tick - 10 * period:  # first sample, or time went back
                    next_tick = t
                if t >= next_tick:
                    next_tick = next_tick + period if t < next_tick + period else t + period  # no burst after a gap
                    est = estimator.estimate()
                    if est is not None:
                        yield "estimate", t, est


def _decoder(msg):
    """The image's RGB array, decoded on demand (None for encodings other than rgb8/bgr8)."""

    def decode():
        if msg.encoding not in ("rgb8", "bgr8") or msg.height == 0:
            return None
        img = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3)
        return img if msg.encoding == "rgb8" else img[..., ::-1]

    return decode


class FrameSelector:
    """Keeps a frame every ``spacing`` m driven or ``turn`` rad turned since the last one kept."""

    def __init__(self, spacing: float, turn: float):
        self.spacing, self.turn, self.last = spacing, turn, None

    def keep(self, pose) -> bool:
        if self.last is not None:
            moved = math.hypot(pose[0] - self.last[0], pose[1] - self.last[1])
            turned = abs(math.remainder(pose[2] - self.last[2], 2 * math.pi))
            if moved < self.spacing and turned < self.turn:
                return False
        self.last = pose
        return True


def _load_val(paths, bev):
    from ssma_learning.bev_dataset import load_bev_samples

    sets = [load_bev_samples(p) for p in paths]
    images = np.concatenate([s.images for s in sets])
    if images.shape[1:3] != (bev.rows, bev.cols):
        raise ValueError(f"--val BEVs are {images.shape[1:3]}, the extractor's grid is {(bev.rows, bev.cols)}")
    return {k: np.concatenate([getattr(s, k) for s in sets]) for k in ("images", "valid", "full", "weak")}


def _recalls(cm) -> dict:
    from ssma_learning.seg_train import metrics_of

    m = metrics_of(cm)
    return {**{k: v["recall"] for k, v in m["classes"].items()}, "mean": m["mean_recall"]}


def minutes_to_share(curve: list[dict], key: str, share: float = SHARE_OF_FINAL) -> float | None:
    """Minutes at which ``key`` first reaches ``share`` of its final (last) value, counting only
    points after the head has trained on a frame: a random head over discriminative frozen
    features can score well above chance, and that is not learning."""
    trained = [p for p in curve if p.get("frames", 1) > 0 and p.get(key) is not None]
    if not trained or curve[-1].get(key) is None:
        return None
    target = share * curve[-1][key]
    return next((p["minutes"] for p in trained if p[key] >= target), None)


class LabelStats:
    """Projected labels per class and their agreement with the run's ground truth (a sanity figure):
    the class where each cell's camera ray meets the terrain when the world has its heights
    (``terrain``) and the frame was labeled along the rays, else the class under its flat point."""

    def __init__(self, gt, bev, terrain=None):
        self.gt, self.bev, self.terrain = gt, bev, terrain
        self.pixels = np.zeros(3, np.int64)
        self.cm = np.zeros((3, 3), np.int64)  # rows: ground truth, columns: projected label
        self.frames = 0

    def add(self, frame) -> None:
        from ssma_learning.bev_labels import cells_on_terrain, full_mask
        from ssma_learning.seg_train import confusion

        self.frames += 1
        labeled = frame.mask != IGNORE
        self.pixels += np.bincount(frame.mask[labeled], minlength=3)[:3]
        if self.gt is not None:
            cells, rays = None, frame.rays
            if self.terrain is not None and rays is not None:
                cells = cells_on_terrain(self.bev, rays.base, rays.camera, self.terrain, rays.ground_z)
            truth = full_mask(self.gt, self.bev, frame.pose, cells=cells)
            both = labeled & (truth != IGNORE)
            self.cm += confusion(frame.mask[both], truth[both])

    def summary(self, labeler_stats: dict) -> dict:
        from ssma_learning.segmentation import CLASS_NAMES

        out = {
            **labeler_stats,
            "trained_frames": self.frames,
            "pixels": {n: int(v) for n, v in zip(CLASS_NAMES, self.pixels, strict=True)},
        }
        if self.gt is not None and self.cm.sum():
            out["agreement_with_ground_truth"] = round(float(np.trace(self.cm) / self.cm.sum() * 100), 2)
            out["agreement_per_label"] = {
                n: (round(float(self.cm[k, k] / self.cm[:, k].sum() * 100), 2) if self.cm[:, k].sum() else None)
                for k, n in enumerate(CLASS_NAMES)
            }
            out["confusion_truth_by_label"] = self.cm.tolist()
        return out


def plot_curve(path: pathlib.Path, curve: list[dict], drive_ends: list[float] = ()) -> None:
    """The learning curve; ``drive_ends``: minutes at which all drives but the last ended (grey lines)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    trained = [p for p in curve if p["frames"] > 0]
    untrained = [p for p in curve if p["frames"] == 0][:1]
    for key, label in (("weak_mean", "weak masks"), ("full_mean", "full masks")):
        values = [np.nan if p[key] is None else p[key] for p in trained]
        (line,) = ax.plot([p["minutes"] for p in trained], values, marker="o", ms=3, label=f"mean recall, {label}")
        if untrained and untrained[0][key] is not None:  # the random head before any label: not learning
            ax.plot([0.0], [untrained[0][key]], marker="x", color=line.get_color(), ls="none")
        if curve and curve[-1][key] is not None:
            ax.axhline(SHARE_OF_FINAL * curve[-1][key], color=line.get_color(), ls=":", lw=1)
    for minute in drive_ends:
        ax.axvline(minute, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("minutes of simulated driving" + (" (dashed: the next drive starts)" if drive_ends else ""))
    ax.set_ylabel("mean recall on validation worlds (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title("self-supervised head (x: untrained head; dotted: 90 % of final)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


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


def run(args: argparse.Namespace) -> int:
    import cv2
    import torch
    from tqdm import tqdm

    from ssma_learning.bev import BevProjector
    from ssma_learning.checkpoint import CheckpointError
    from ssma_learning.label_projection import FrameLabeler, PoseHistory
    from ssma_learning.ros.bag_source import BagReadError, read_camera_geometry
    from ssma_learning.ros.lstm_score_command import footprint_class
    from ssma_learning.seg_train import SegCheckpointError, confusion, load_segmenter, overlay
    from ssma_learning.ssl import SelfSupervisedTrainer

    wall0 = time.monotonic()
    torch.set_num_threads(max(1, args.threads))
    bags = [d / "collect.bag" for d in args.run_dirs]
    try:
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
    except (SegCheckpointError, CheckpointError, BagReadError, OSError, ValueError, KeyError) as err:
        print(f"ssma train-ssl: {err}", file=sys.stderr)
        return 2
    trainer = SelfSupervisedTrainer(source.model, cfg)
    stats = LabelStats(None, bev)
    val_feats = trainer.encode(val["images"])
    # The features of the mirrored frames too: predictions average both views (MIRROR_AVERAGE).
    val_mirrored = trainer.encode(np.ascontiguousarray(val["images"][:, :, ::-1])) if MIRROR_AVERAGE else None
    n_val = len(val["images"])
    curve_idx = np.unique(np.linspace(0, n_val - 1, min(args.curve_frames or n_val, n_val)).astype(int))
    curve_set = (
        val_feats.select(curve_idx),
        None if val_mirrored is None else val_mirrored.select(curve_idx),
        {k: val[k][curve_idx] for k in ("full", "weak")},
    )
    meta = {
        "run": str(args.run_dirs[-1]),
        "runs": [str(d) for d in args.run_dirs],
        "lstm": str(args.lstm),
        "extractor": str(args.extractor),
        "extractor_meta": source.meta,
        "val": [str(p) for p in args.val],
        "seed": args.seed,
        "labels_from": args.labels,
        "spacing_m": args.spacing,
        "turn_rad": args.turn,
        "ssl_config": cfg.__dict__,
        "projection_config": proj_cfg.__dict__,
    }
    curve, label_samples, drives = [], [], []
    labeler_stats: dict[str, int] = {}
    lost_frames = pose_gaps = 0
    minutes_before, distance_before = 0.0, 0.0  # of the drives already replayed

    def recalls(pred, masks):
        return {k: _recalls(confusion(pred, masks[k])) for k in ("full", "weak")}

    def evaluate(minutes, distance, final=False):
        """A learning-curve point (on the curve's frames); with ``final`` also the figures on every
        frame, whose prediction then gives the curve point too (the same head, not run twice)."""
        feats, mirrored, masks = curve_set
        if final:
            pred = trainer.predict_features(val_feats, mirrored=val_mirrored)
            rec_all, rec = recalls(pred, val), recalls(pred[curve_idx], masks)
        else:
            rec = recalls(trainer.predict_features(feats, mirrored=mirrored), masks)
        curve.append(
            {
                "minutes": round(minutes, 3),
                "distance_m": round(distance, 1),
                "frames": trainer.frames_seen,
                "full_mean": rec["full"]["mean"],
                "weak_mean": rec["weak"]["mean"],
                "weak": rec["weak"],  # per class: which one a dip comes from
            }
        )
        trainer.save(args.out / "checkpoint.pt", bev, meta)
        return (rec_all, pred) if final else (rec, None)

    def train_on(frames):
        for f in frames:
            if trainer.add(f.payload[0], f.mask):
                stats.add(f)
                if len(label_samples) < 3 and (f.mask != IGNORE).mean() > 0.05:
                    label_samples.append((f.payload[0], f.mask, f.payload[1]))
        trainer.step()

    args.out.mkdir(parents=True, exist_ok=True)
    # In a log file (no terminal) the bar is written every 15 s, not on every update.
    bar = tqdm(
        desc="train-ssl",
        unit="sim s",
        file=sys.stderr,
        disable=args.no_progress,
        total=None,
        mininterval=1.0 if sys.stderr.isatty() else 15.0,
    )
    rec = pred = None
    for run_dir, bag, (K, size, T), (gt, terrain) in zip(args.run_dirs, bags, geometry, truths, strict=True):
        # Each drive starts afresh (its own clock, poses, pending frames and LSTM windows);
        # the head and its replay buffer carry over from the drives before it.
        estimator = make_estimator(args.lstm)
        projector = BevProjector(K, T, size, bev, ground_z=args.ground_z)
        poses = PoseHistory()
        labeler = FrameLabeler(bev, poses, proj_cfg)
        selector = FrameSelector(args.spacing, args.turn)
        stats.gt, stats.terrain = gt, terrain
        waiting, t_start, t_last, next_eval = [], None, None, None
        distance, last_xy = 0.0, None

        def oracle_label(est, gt=gt, poses=poses, labeler=labeler):
            pose = poses.at(0.5 * (est.window_start + est.stamp))
            fp = labeler.config
            return None if pose is None else footprint_class(gt, pose, fp.footprint_length, fp.footprint_width)

        try:
            for kind, t, value in replay_drive(bag, estimator, args.rate, odom_topic=args.odom_topic):
                if t_start is None:  # a later drive's first point would repeat the last one's final point
                    t_start, next_eval = t, t + (args.eval_every if drives else 0.0)
                if kind == "pose":
                    poses.add(t, *value)
                    if last_xy is not None:
                        step = math.hypot(value[0] - last_xy[0], value[1] - last_xy[1])
                        distance += step if step < poses.max_speed * 0.5 else 0.0  # not across a teleport
                    last_xy = value[:2]
                    while waiting and waiting[0][0] <= t:  # the pose at these frames' stamps is known now
                        stamp, decode = waiting.pop(0)
                        pose = poses.at(stamp)
                        if pose is not None and selector.keep(pose):
                            image = decode()
                            if image is not None and image.shape[1::-1] == (projector.width, projector.height):
                                bev_img, valid = projector.project(image)
                                camera = (projector.camera_origin, projector.ground_z)
                                train_on(labeler.add_frame(stamp, (bev_img, valid), valid, pose, camera))
                elif kind == "image":
                    waiting.append((t, value))
                    if len(waiting) > MAX_WAITING:  # no pose for that long: the oldest frames are lost
                        waiting.pop(0)
                        lost_frames += 1
                else:
                    label = value.label if args.labels == "lstm" else oracle_label(value)
                    if label is not None:
                        train_on(labeler.add_estimate(value.window_start, value.stamp, label, value.probabilities))
                if t >= next_eval:
                    evaluate(minutes_before + (t - t_start) / 60.0, distance_before + distance)
                    next_eval += args.eval_every
                if t_last is None or t - t_last >= 1.0:
                    bar.update(round(t - (t_last if t_last is not None else t_start)))
                    bar.set_postfix(drive=len(drives) + 1, frames=trainer.frames_seen, refresh=False)
                    t_last = t
        except BagReadError as err:
            print(f"ssma train-ssl: {err}", file=sys.stderr)
            return 2
        if t_start is None:
            print(f"ssma train-ssl: {bag} has no messages on the replayed topics", file=sys.stderr)
            return 2
        train_on(labeler.flush())  # the drive ended: what is pending is all it will get
        minutes = ((t_last if t_last is not None else t_start) - t_start) / 60.0
        rec, pred = evaluate(minutes_before + minutes, distance_before + distance, final=True)
        drives.append(
            {
                "run": str(run_dir),
                "minutes": round(minutes, 3),
                "distance_m": round(distance, 1),
                "frames": trainer.frames_seen,
                "full_mean": rec["full"]["mean"],
                "weak_mean": rec["weak"]["mean"],
            }
        )
        for k, v in labeler.stats.items():
            labeler_stats[k] = labeler_stats.get(k, 0) + v
        pose_gaps += poses.gaps
        minutes_before += minutes
        distance_before += distance
    bar.close()
    label_summary = {**stats.summary(labeler_stats), "frames_without_pose": lost_frames, "pose_gaps": pose_gaps}
    metrics = {
        "full": rec["full"],
        "weak": rec["weak"],
        "curve": curve,
        "minutes_to_90pct": {k: minutes_to_share(curve, f"{k}_mean") for k in ("weak", "full")},
        "labels": label_summary,
        "val_frames": int(n_val),
        "curve_frames": int(len(curve_idx)),
        "drive": {"minutes": round(minutes_before, 3), "distance_m": round(distance_before, 1)},
        "drives": drives,
        "train": {
            "frames": trainer.frames_seen,
            "steps": trainer.steps,
            "class_weights": trainer.class_weights().tolist(),
        },
        "wall_s": round(time.monotonic() - wall0, 1),
        **meta,
    }
    tmp = args.out / ".metrics.json.tmp"
    tmp.write_text(json.dumps(metrics, indent=2))
    tmp.replace(args.out / "metrics.json")
    ends = np.cumsum([d["minutes"] for d in drives])[:-1]
    plot_curve(args.out / "learning_speed.png", curve, [float(m) for m in ends])
    pick = np.linspace(0, len(val["images"]) - 1, min(args.overlays, len(val["images"]))).astype(int)
    for i, k in enumerate(pick):
        img = overlay(val["images"][k], pred[k], val["valid"][k])
        cv2.imwrite(str(args.out / f"overlay_{i:02d}.png"), img[..., ::-1])
    for i, (image, mask, valid) in enumerate(label_samples):
        # Left the BEV as seen, right its projected labels (grey: never driven over, no label).
        seen = overlay(image, np.minimum(mask, 2), valid)[:, : image.shape[1] + 4]
        labels = overlay(image, np.minimum(mask, 2), valid & (mask != IGNORE))[:, image.shape[1] + 4 :]
        cv2.imwrite(str(args.out / f"labels_{i:02d}.png"), np.concatenate([seen, labels], axis=1)[..., ::-1])
    for name in ("weak", "full"):
        r = metrics[name]
        print(
            f"validation ({name} masks): mean recall {r['mean']} % (low {r['low']}, medium {r['medium']}, "
            f"high {r['high']}); 90 % of it after {metrics['minutes_to_90pct'][name]} min"
        )
    agree = label_summary.get("agreement_with_ground_truth")
    print(
        f"ssma train-ssl: {trainer.frames_seen} labeled frames, {trainer.steps} steps, projected labels agree "
        f"with ground truth on {agree} % of pixels; {metrics['wall_s']} s; results in {args.out}"
    )
    return 0
