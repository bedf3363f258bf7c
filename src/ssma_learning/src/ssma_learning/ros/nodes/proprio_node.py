"""ROS layer of the online proprioceptive estimator (nodes/proprio_node.py runs it).

Subscribes /imu/data and /vehicle/state; publishes /mobility/proprio
(ssma_msgs/MobilityEstimate) at ~rate Hz of the data's time (an estimate of the window that
ends at the first IMU sample at or past each multiple of 1 / ~rate: the rate holds whatever
the load, as long as the node keeps up on average), /mobility/go_nogo (ssma_msgs/GoNoGo)
when the labeler's condition changes, and /diagnostics. Parameters: ~checkpoint
(required), ~rate (10), ~frame_id (odom: the frame of the estimate's pose, looked up in
TF at the window's middle), ~learning_config (default the repository's learning.yaml),
~max_stamp_age and ~max_stamp_lead (s, ``StampLimits``).

Faults, each counted by name on /diagnostics: samples with NaN/inf (``dropped_nan``), stamped
more than ~max_stamp_age behind or ~max_stamp_lead ahead of the clock, or not after the
previous sample of their topic (``dropped_stale_stamp``, ``dropped_future_stamp``,
``dropped_out_of_order``) are not used; when the clock goes back (``time_jumped_back``) the
buffer starts afresh. An estimate goes out once per new window (none while the IMU is
silent) and only for windows over which /vehicle/state had no gap longer than
``OnlineConfig.max_gap`` (``estimates_without_state``). Without a transform near the window
(``estimates_without_pose``), the estimate goes out with an empty header.frame_id and a
zero pose: its classes hold, its place is unknown (map_node skips it).
"""

from __future__ import annotations

import collections
import math
import pathlib
import threading

import rospy
import tf2_ros
import torch
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import Imu

from ssma_learning.checkpoint import CheckpointError, load_checkpoint
from ssma_learning.config import ConfigError, default_config_path, from_mapping, load_yaml
from ssma_learning.labeling import GoNoGoLabeler, LabelerConfig
from ssma_learning.online import STATE_FIELDS, OnlineConfig, OnlineEstimator
from ssma_learning.ros.messages import mobility_estimate_msg, window_middle
from ssma_learning.stamp_guard import STAMP_REASONS, StampGuard, StampLimits
from ssma_msgs.msg import GoNoGo, MobilityEstimate, VehicleState


def _param(name: str, default, kind):
    value = rospy.get_param(name, default)
    try:
        value = kind(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{rospy.resolve_name(name)}: expected {kind.__name__}, got {value!r}") from None
    return value


def _stamp_limits() -> StampLimits:
    values = {}
    for name in ("max_stamp_age", "max_stamp_lead"):
        values[name] = _param(f"~{name}", getattr(StampLimits, name), float)
        if not (math.isfinite(values[name]) and values[name] > 0):
            raise ConfigError(f"{rospy.resolve_name('~' + name)}: must be a finite number > 0, got {values[name]}")
    return StampLimits(**values)


class ProprioNode:
    def __init__(self):
        checkpoint = _param("~checkpoint", "", str)
        if not checkpoint:
            raise ConfigError(f"{rospy.resolve_name('~checkpoint')}: required (path to a train-lstm checkpoint.pt)")
        self.rate = _param("~rate", 10.0, float)
        if not (math.isfinite(self.rate) and 0 < self.rate <= 100):
            raise ConfigError(f"{rospy.resolve_name('~rate')}: {self.rate} is outside (0, 100] Hz")
        self.frame_id = _param("~frame_id", "odom", str)
        config_path = _param("~learning_config", str(default_config_path() or ""), str)
        config = load_yaml(pathlib.Path(config_path) if config_path else None)
        labeler = GoNoGoLabeler(from_mapping(LabelerConfig, config.get("labeler"), "labeler"))
        classifier = load_checkpoint(checkpoint)  # CheckpointError names the path
        rate = float(classifier.meta.get("rate", 100.0))
        self.estimator = OnlineEstimator(classifier, labeler, OnlineConfig(rate=rate))
        self.guard = StampGuard(_stamp_limits(), rospy.get_time)
        # The callbacks and the timer run in threads of their own; the estimator's buffers are not
        # safe to read while another thread appends to them.
        self.lock = threading.Lock()
        self.faults = collections.Counter()
        self.published = 0
        self.last_published = -math.inf  # stamp of the newest estimate sent
        self.next_estimate = -math.inf  # s: the IMU sample at or past this ends the next window
        self.last_imu = -math.inf  # stamp of the newest IMU sample used
        self.last_state = -math.inf  # stamp of the newest state sample used
        self.state_gaps = collections.deque(maxlen=16)  # (from, to) s: /vehicle/state silent > max_gap
        self.tf = tf2_ros.Buffer(cache_time=rospy.Duration(30.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf)
        # 10 s of estimates: a map in stamp order (map_node's ordered) waits for the camera's too
        self.est_pub = rospy.Publisher("mobility/proprio", MobilityEstimate, queue_size=100)
        self.event_pub = rospy.Publisher("mobility/go_nogo", GoNoGo, queue_size=10)
        self.diag_pub = rospy.Publisher("/diagnostics", DiagnosticArray, queue_size=5)

    def _accept(self, stamp: float, stream: str) -> bool:
        """The stamp's checks (under self.lock); a jump of the clock back empties the buffer."""
        reason, jumped = self.guard.check(stamp, stream)
        if jumped:
            self._restart()
        if reason:
            self.faults[reason] += 1
            rospy.logwarn_throttle(5.0, f"proprio: {stream} sample stamped {stamp:.3f} s dropped ({reason})")
        return reason is None

    def _restart(self) -> None:
        rospy.logwarn("proprio: ROS time went back; the sample buffer starts afresh")
        self.estimator.reset()
        self.last_published = self.last_state = self.last_imu = self.next_estimate = -math.inf
        self.state_gaps.clear()

    def _state_covers(self, start: float, end: float) -> bool:
        """Whether /vehicle/state ran without a gap longer than max_gap over [start, end]
        (the IMU and state callbacks run in their own threads: either may be the later)."""
        if self.last_state < end - self.estimator.config.max_gap:
            return False
        return not any(g0 < end and g1 > start for g0, g1 in self.state_gaps)

    def _on_imu(self, msg: Imu) -> None:
        a, w, q = msg.linear_acceleration, msg.angular_velocity, msg.orientation
        t = msg.header.stamp.to_sec()
        out = None
        with self.lock:
            if self._accept(t, "imu") and self.estimator.add_imu(t, (a.x, a.y, a.z), (w.x, w.y, w.z), (q.x, q.y, q.z, q.w)):
                self.last_imu = t
                out = self._estimate_if_due()
        if out is not None:
            self._publish(*out)

    def _on_state(self, msg: VehicleState) -> None:
        fields = {f: getattr(msg, f) for f in STATE_FIELDS}
        fields["wheel_rpm"] = tuple(msg.wheel_rpm)
        t = msg.header.stamp.to_sec()
        out = None
        with self.lock:
            if self._accept(t, "state") and self.estimator.add_state(t, fields):
                if t - self.last_state > self.estimator.config.max_gap and self.last_state > -math.inf:
                    self.state_gaps.append((self.last_state, t))
                self.last_state = t
                out = self._estimate_if_due()
        if out is not None:
            self._publish(*out)

    def _estimate_if_due(self):
        """The estimate and events once the IMU has passed the next multiple of 1 / ~rate and
        /vehicle/state has caught up with it (the two arrive on connections and threads of their
        own: under load one lags), or has been silent too long to wait for (under self.lock)."""
        if self.last_imu < self.next_estimate:
            return None
        # The window ends at the first IMU sample at or past the multiple (IMU samples that came
        # since do not move it: the estimate does not depend on which callback asks).
        t = self.estimator.first_imu_at_or_after(self.next_estimate)
        if self.last_state < t and t - self.last_state <= self.estimator.config.max_gap:
            return None  # the state's callback calls again when it has passed the window's end
        self.next_estimate = (math.floor(t * self.rate + 1e-6) + 1) / self.rate
        return self._estimate(t)

    def _pose_at(self, stamp: float, tolerance: float, out) -> bool:
        """``out`` <- base_link in ~frame_id at ``stamp``, or the newest pose when it is at most
        ``tolerance`` s away (a good stand-in within a window); False (and a zero pose) without."""
        try:
            tf = self.tf.lookup_transform(self.frame_id, "base_link", rospy.Time.from_sec(stamp))
        except (tf2_ros.LookupException, tf2_ros.ExtrapolationException, tf2_ros.ConnectivityException):
            try:
                tf = self.tf.lookup_transform(self.frame_id, "base_link", rospy.Time(0))
            except tf2_ros.TransformException:
                tf = None
            if tf is not None and not tf.header.stamp.is_zero() and abs(tf.header.stamp.to_sec() - stamp) > tolerance:
                tf = None
        if tf is None:
            out.orientation.w = 1.0
            return False
        t = tf.transform
        out.position.x, out.position.y, out.position.z = t.translation.x, t.translation.y, t.translation.z
        out.orientation = t.rotation
        return True

    def _estimate(self, end: float):
        """(estimate or None, Go/No-Go events) of the window ending at ``end`` (under self.lock)."""
        est = self.estimator.estimate(end)
        if est is not None and est.stamp <= self.last_published:
            est = None  # no new samples since the last estimate: nothing new to say
        elif est is not None and not self._state_covers(est.window_start, est.stamp):
            self.faults["estimates_without_state"] += 1  # /vehicle/state stopped: its fields are old
            est = None
        if est is not None:
            self.last_published = est.stamp
        return est, self.estimator.new_events()

    def _publish(self, est, events) -> None:
        if est is not None:
            msg = mobility_estimate_msg(est, self.frame_id)
            length = est.stamp - est.window_start
            if not self._pose_at(window_middle(est), length, msg.pose):
                msg.header.frame_id = ""
                self.faults["estimates_without_pose"] += 1
            self.est_pub.publish(msg)
            self.published += 1
        for ev in events:
            out = GoNoGo(cause=int(ev.cause), mobility=int(ev.mobility), duration=ev.duration)
            out.header.stamp = rospy.Time.from_sec(ev.stamp)
            out.header.frame_id = self.frame_id
            if not self._pose_at(ev.stamp, 1.0, out.pose):
                out.header.frame_id = ""
            self.event_pub.publish(out)

    def publish_diagnostics(self, _event=None) -> None:
        with self.lock:
            _, jumped = self.guard.now()  # the clock went back while no sample came
            if jumped:
                self._restart()
            nan = self.estimator.dropped
            faults = dict(self.faults)
            resets = self.estimator.resets
        dropped = nan + sum(faults.get(k, 0) for k in STAMP_REASONS)
        status = DiagnosticStatus(name="ssma_learning: proprio_node", hardware_id="proprioception")
        status.level = DiagnosticStatus.WARN if dropped or self.guard.jumps_back else DiagnosticStatus.OK
        status.message = "running" if self.published else "waiting for a full window"
        limits = self.guard.limits
        status.values = [
            KeyValue("estimates_published", str(self.published)),
            KeyValue("dropped_samples", str(dropped)),  # all reasons
            KeyValue("dropped_nan", str(nan)),
            *(KeyValue(f"dropped_{k}", str(faults.get(k, 0))) for k in STAMP_REASONS),
            KeyValue("time_jumped_back", str(self.guard.jumps_back)),
            KeyValue("buffer_resets", str(resets)),
            KeyValue("estimates_without_state", str(faults.get("estimates_without_state", 0))),
            KeyValue("estimates_without_pose", str(faults.get("estimates_without_pose", 0))),
            KeyValue("max_stamp_age", f"{limits.max_stamp_age:g}"),
            KeyValue("max_stamp_lead", f"{limits.max_stamp_lead:g}"),
        ]
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = rospy.Time.now()
        self.diag_pub.publish(arr)

    def spin(self) -> None:
        while not rospy.is_shutdown() and rospy.Time.now().is_zero():
            rospy.rostime.wallsleep(0.05)  # wait for /clock
        # Subscribed once the clock runs: no sample is judged against a clock that has not started.
        rospy.Subscriber("imu/data", Imu, self._on_imu, queue_size=500)
        rospy.Subscriber("vehicle/state", VehicleState, self._on_state, queue_size=500)
        # reset=True: a rospy timer without it dies when ROS time goes back (rosbag play --loop).
        rospy.Timer(rospy.Duration(1.0), self.publish_diagnostics, reset=True)
        rospy.spin()


def main() -> int:
    rospy.init_node("proprio")
    # One thread: a window's LSTM is a few small products, and torch's default (a thread per
    # core) kept both cores busy waiting on each other beside the simulator.
    torch.set_num_threads(1)
    try:
        node = ProprioNode()
    except (ConfigError, CheckpointError) as err:
        rospy.logfatal(f"proprio: {err}")
        return 2
    node.spin()
    return 0
