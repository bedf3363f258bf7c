"""ssl_node's parameters (``SslNodeConfig`` and the ``~ssl/*``, ``~projection/*`` sections read
with ``config_from_params``) and the checks of the estimates it labels with (``estimate_problem``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ssma_learning.config import ConfigError, from_mapping
from ssma_learning.segmentation import MIRROR_AVERAGE
from ssma_learning.stamp_guard import StampLimits
from ssma_learning.vehicle import VEHICLE

ESTIMATE_REASONS = ("nan_estimate", "bad_probabilities", "bad_label", "bad_window")
#: estimates refused for their stamp (StampGuard's reasons, prefixed)
ESTIMATE_STAMP_REASONS = ("estimate_no_clock", "estimate_stale_stamp", "estimate_future_stamp")


@dataclasses.dataclass(frozen=True)
class SslNodeConfig:
    """ssl_node's own parameters (defaults here only; the trainer's and labeler's are theirs)."""

    extractor: str = ""  #: train-cnn checkpoint whose feature blocks are frozen (required)
    checkpoint_path: str = ""  #: where ~save, ~load and autosave go ("": $ROS_HOME/ssl_node.pt)
    autosave_period: float = 0.0  #: s of ROS time between automatic saves (0: off)
    #: load checkpoint_path at start when it exists (a respawned node goes on from its last
    #: save); only an explicit checkpoint_path, not the $ROS_HOME default another run may have left
    resume: bool = True
    map_frame: str = "map"  #: the pose history's fixed frame
    base_frame: str = "base_link"  #: the vehicle's frame, and the frame of the BEV outputs
    pose_rate: float = 50.0  #: Hz of ROS time at which TF map_frame -> base_frame is sampled
    #: s without a new pose after which the pose history starts afresh (no path is
    #: interpolated across a gap; ``PoseHistory.max_gap``); at least two pose periods
    max_pose_gap: float = 0.5
    spacing: float = 0.5  #: m driven between frames handed to the labeler (as ssma train-ssl)
    turn: float = 0.2  #: or rad turned
    ground_z: float = VEHICLE.ground_z  #: m, flat ground in base_frame (base_link at axle height)
    max_window: float = 10.0  #: s, longest estimate window accepted
    train_budget: float = 0.5  #: share of one core the training thread may use (CPU time)
    train_queue: int = 32  #: labeled frames waiting for training at most (frames retire in bursts)
    mirror_average: bool = MIRROR_AVERAGE  #: as visual_node's ~mirror_average
    max_stamp_age: float = StampLimits.max_stamp_age  #: s; older images and estimates are dropped
    max_stamp_lead: float = StampLimits.max_stamp_lead  #: s; so are those stamped this far ahead

    def __post_init__(self):
        StampLimits(self.max_stamp_age, self.max_stamp_lead)  # ValueError names the field
        for name in ("pose_rate", "max_pose_gap", "spacing", "turn", "max_window", "autosave_period", "ground_z"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
        if self.pose_rate <= 0 or self.spacing < 0 or self.turn < 0 or self.max_window <= 0:
            raise ValueError("pose_rate and max_window must be > 0, spacing and turn >= 0")
        if self.max_pose_gap < 2.0 / self.pose_rate:
            raise ValueError(
                f"max_pose_gap ({self.max_pose_gap} s) must be at least two periods of pose_rate "
                f"({self.pose_rate} Hz): every pose would start the history afresh"
            )
        if self.autosave_period < 0:
            raise ValueError(f"autosave_period must be >= 0 (0: off), got {self.autosave_period}")
        if not 0 < self.train_budget <= 1:
            raise ValueError(f"train_budget must be in (0, 1] (share of one core), got {self.train_budget}")
        if self.train_queue < 1:
            raise ValueError(f"train_queue must be >= 1, got {self.train_queue}")


def config_from_params(cls, mapping, namespace: str):
    """``from_mapping`` with errors naming the key as a parameter (``/node/ssl/lr``, not ``ssl.lr``)."""
    try:
        return from_mapping(cls, mapping, namespace)
    except ConfigError as err:
        raise ConfigError(str(err).replace(f"{namespace}.", f"{namespace}/")) from None


def estimate_problem(msg, num_classes: int, max_window: float) -> str | None:
    """Why an ssma_msgs/MobilityEstimate cannot label frames (one of ESTIMATE_REASONS), or None."""
    p = np.asarray(msg.probabilities, float)
    if not (np.isfinite(p).all() and math.isfinite(msg.window_start) and math.isfinite(msg.window_end)):
        return "nan_estimate"
    if len(p) != num_classes or (p < 0).any() or abs(p.sum() - 1.0) > 0.01:
        return "bad_probabilities"
    if msg.label >= num_classes:
        return "bad_label"
    if msg.header.stamp.is_zero() or not 0 <= msg.window_end - msg.window_start <= max_window:
        return "bad_window"
    return None
