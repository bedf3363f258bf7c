"""ROS layer of the online proprioceptive estimator (nodes/proprio_node.py runs it).

Subscribes /imu/data and /vehicle/state; publishes /mobility/proprio
(ssma_msgs/MobilityEstimate) at ~rate Hz of ROS time, /mobility/go_nogo (ssma_msgs/GoNoGo)
when the labeler's condition changes, and /diagnostics. Parameters: ~checkpoint
(required), ~rate (10), ~frame_id (odom: the frame of the estimate's pose, looked up in
TF at the window's middle), ~learning_config (default the repository's learning.yaml).
"""

from __future__ import annotations

import math
import pathlib

import rospy
import tf2_ros
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import Imu

from ssma_learning.checkpoint import CheckpointError, load_checkpoint
from ssma_learning.config import ConfigError, default_config_path, from_mapping, load_yaml
from ssma_learning.labeling import GoNoGoLabeler, LabelerConfig
from ssma_learning.online import STATE_FIELDS, OnlineConfig, OnlineEstimator
from ssma_msgs.msg import GoNoGo, MobilityEstimate, VehicleState


def _param(name: str, default, kind):
    value = rospy.get_param(name, default)
    try:
        value = kind(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{rospy.resolve_name(name)}: expected {kind.__name__}, got {value!r}") from None
    return value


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
        self.published = 0
        self.tf = tf2_ros.Buffer(cache_time=rospy.Duration(30.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf)
        self.est_pub = rospy.Publisher("mobility/proprio", MobilityEstimate, queue_size=10)
        self.event_pub = rospy.Publisher("mobility/go_nogo", GoNoGo, queue_size=10)
        self.diag_pub = rospy.Publisher("/diagnostics", DiagnosticArray, queue_size=5)
        rospy.Subscriber("imu/data", Imu, self._on_imu, queue_size=500)
        rospy.Subscriber("vehicle/state", VehicleState, self._on_state, queue_size=500)

    def _on_imu(self, msg: Imu) -> None:
        a, w, q = msg.linear_acceleration, msg.angular_velocity, msg.orientation
        self.estimator.add_imu(msg.header.stamp.to_sec(), (a.x, a.y, a.z), (w.x, w.y, w.z), (q.x, q.y, q.z, q.w))

    def _on_state(self, msg: VehicleState) -> None:
        fields = {f: getattr(msg, f) for f in STATE_FIELDS}
        fields["wheel_rpm"] = tuple(msg.wheel_rpm)
        self.estimator.add_state(msg.header.stamp.to_sec(), fields)

    def _pose_at(self, stamp: float, out) -> None:
        try:
            tf = self.tf.lookup_transform(self.frame_id, "base_link", rospy.Time.from_sec(stamp))
        except (tf2_ros.LookupException, tf2_ros.ExtrapolationException, tf2_ros.ConnectivityException):
            try:  # the newest pose is a good stand-in within a window
                tf = self.tf.lookup_transform(self.frame_id, "base_link", rospy.Time(0))
            except tf2_ros.TransformException:
                out.orientation.w = 1.0
                return
        t = tf.transform
        out.position.x, out.position.y, out.position.z = t.translation.x, t.translation.y, t.translation.z
        out.orientation = t.rotation

    def tick(self, _event=None) -> None:
        est = self.estimator.estimate()
        if est is not None:
            msg = MobilityEstimate()
            msg.header.stamp = rospy.Time.from_sec(est.stamp)
            msg.header.frame_id = self.frame_id
            msg.label = est.label
            msg.probabilities = [float(p) for p in est.probabilities]
            msg.window_start = est.window_start
            msg.window_end = est.stamp
            self._pose_at(0.5 * (est.window_start + est.stamp), msg.pose)
            self.est_pub.publish(msg)
            self.published += 1
        for ev in self.estimator.new_events():
            out = GoNoGo(cause=int(ev.cause), mobility=int(ev.mobility), duration=ev.duration)
            out.header.stamp = rospy.Time.from_sec(ev.stamp)
            out.header.frame_id = self.frame_id
            self._pose_at(ev.stamp, out.pose)
            self.event_pub.publish(out)

    def publish_diagnostics(self, _event=None) -> None:
        status = DiagnosticStatus(name="ssma_learning: proprio_node", hardware_id="proprioception")
        status.level = DiagnosticStatus.WARN if self.estimator.dropped else DiagnosticStatus.OK
        status.message = "running" if self.published else "waiting for a full window"
        status.values = [
            KeyValue("estimates_published", str(self.published)),
            KeyValue("dropped_samples", str(self.estimator.dropped)),
            KeyValue("buffer_resets", str(self.estimator.resets)),
        ]
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = rospy.Time.now()
        self.diag_pub.publish(arr)

    def spin(self) -> None:
        while not rospy.is_shutdown() and rospy.Time.now().is_zero():
            rospy.sleep(0.05)  # wait for /clock
        rospy.Timer(rospy.Duration(1.0 / self.rate), self.tick)
        rospy.Timer(rospy.Duration(1.0), self.publish_diagnostics)
        rospy.spin()


def main() -> int:
    rospy.init_node("proprio")
    try:
        node = ProprioNode()
    except (ConfigError, CheckpointError) as err:
        rospy.logfatal(f"proprio: {err}")
        return 2
    node.spin()
    return 0
