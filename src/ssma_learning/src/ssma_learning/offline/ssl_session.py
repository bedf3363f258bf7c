"""The state of one ``ssma train-ssl`` (:mod:`ssma_learning.offline.ssl_command`): what it reads
before any work (``_Inputs``), the head trained over all the drives with its evaluation on the
--val sets and the results it gathers (``_Session``), and one RUN replayed into it (``_Drive``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import time

import numpy as np

from ssma_learning.bev import BevProjector
from ssma_learning.bev_labels import IGNORE
from ssma_learning.label_projection import FrameLabeler, PoseHistory, ProjectionConfig
from ssma_learning.offline.ssl_report import LabelStats, minutes_to_share, recalls_of
from ssma_learning.ros.drive_replay import make_estimator, replay_drive
from ssma_learning.ros.footprint import footprint_class
from ssma_learning.ros.poses import FrameSelector
from ssma_learning.segmentation import MIRROR_AVERAGE
from ssma_learning.ssl import SelfSupervisedTrainer, SslConfig

#: camera frames held while the pose at their stamp is not known yet (~3 s at 10 Hz)
MAX_WAITING = 30


@dataclasses.dataclass
class _Inputs:
    """What train-ssl reads before any work: a bad file or argument stops it here."""

    source: object  #: the --extractor segmenter (its model, grid and meta)
    geometry: list  #: (K, size, T) of each RUN's camera
    truths: list  #: (ground truth, terrain heights) of each RUN (None, None without them)
    val: dict  #: the --val sets' images, valid cells, full and weak masks
    cfg: SslConfig
    proj_cfg: ProjectionConfig
    #: each RUN's --poses file (a PoseFile), or None: its bag's odometry
    poses: list = dataclasses.field(default_factory=list)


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
            "poses": [str(p) for p in args.poses] if args.poses else args.odom_topic,
            "ssl_config": inputs.cfg.__dict__,
            "projection_config": inputs.proj_cfg.__dict__,
        }
        self.curve, self.label_samples, self.drives = [], [], []
        self.labeler_stats: dict[str, int] = {}
        self.lost_frames = self.pose_gaps = 0
        self.poses_missing = 0  #: odometry stamps a --poses file had no pose for (dropped)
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
        self.poses_missing += drive.pose_file.missing if drive.pose_file is not None else 0
        self.minutes_before += minutes
        self.distance_before += drive.distance

    def metrics(self, wall0: float) -> dict:
        trainer, rec = self.trainer, self.rec
        label_summary = {
            **self.stats.summary(self.labeler_stats),
            "frames_without_pose": self.lost_frames,
            "pose_gaps": self.pose_gaps,
            "poses_missing": self.poses_missing,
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

    def __init__(self, session: _Session, geometry, truth, poses=None):
        args, (K, size, T), (gt, terrain) = session.args, geometry, truth
        self.pose_file = poses  #: a PoseFile in place of the bag's odometry, or None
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
        for kind, t, value in replay_drive(
            bag, self.estimator, args.rate, odom_topic=args.odom_topic, poses=self.pose_file
        ):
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
