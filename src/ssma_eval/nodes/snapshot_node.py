#!/usr/bin/env python3
"""Takes rviz snapshots off-screen at given sim times.

Starts its own Xvfb and rviz (~rviz_config) at once, saves ~out_dir/snapshot_<t>s.png at each
sim time in ~times and an index snapshots.json, and publishes its state on
diagnostics. Failures are reported, never fatal to the launch: the node then idles
until shutdown. With ~release_real_time_factor (a factor >= 0; 0: as fast as it runs), once
rviz is stopped (the last snapshot taken, or a failure) it sends that factor to the simulator
(std_msgs/Float64, latched, on ~release_topic, default /sim/set_real_time_factor): a sim
throttled for rviz's sake runs on at the launch's own pace.
"""

import json
import math
import pathlib
import sys
import time

import rospy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Float64

from ssma_eval.snapshots import (
    OffscreenRviz,
    SnapshotConfig,
    SnapshotConfigError,
    SnapshotError,
    is_blank,
    snapshot_name,
)

POLL = 0.1  # s of wall time between looks at the sim clock


class SnapshotNode:
    def __init__(self, config: SnapshotConfig, release: float | None = None, release_topic: str = ""):
        self._config = config
        self._release = release  # the sim's real-time factor once rviz is gone (None: none sent)
        self._release_pub = rospy.Publisher(release_topic, Float64, queue_size=1, latch=True) if release_topic else None
        self._released = False
        self._pending = list(config.times)
        self._taken = []
        self._error = None
        self._rviz = OffscreenRviz(config)
        self._diag_pub = rospy.Publisher("diagnostics", DiagnosticArray, queue_size=1)
        self._last_diagnostics = 0.0
        rospy.on_shutdown(self._rviz.stop)

    def run(self) -> None:
        try:
            self._rviz.start()
            rospy.loginfo("snapshots: rviz on display %s", self._rviz.display)
        except SnapshotError as error:
            self._fail(str(error))
        while not rospy.is_shutdown():
            if self._error is None:
                self._take_due()
            if self._error is None and not self._pending:
                self._rviz.stop()  # done: give the CPU back to the sim
            if (self._error is not None or not self._pending) and not self._released:
                self._release_sim()
            self._publish_diagnostics()
            time.sleep(POLL)

    def _take_due(self) -> None:
        problem = self._rviz.problem() if self._pending else None
        if problem is not None:
            self._fail(problem)
            return
        now = rospy.get_time()
        if now <= 0.0:
            return  # no /clock yet
        while self._pending and self._pending[0] <= now and self._rviz.warmed_up():
            requested = self._pending.pop(0)
            try:
                path = self._rviz.capture(snapshot_name(requested))
            except SnapshotError as error:
                if not rospy.is_shutdown():  # at shutdown rviz and Xvfb are going away
                    self._fail(str(error))
                return
            blank = is_blank(path)
            if blank:
                rospy.logwarn("snapshots: %s is blank: rviz drew nothing", path)
            rospy.loginfo("snapshots: %s at sim time %.1f s", path, now)
            self._taken.append(
                {
                    "file": path.name,
                    "requested_s": requested,
                    "sim_time_s": now,
                    "blank": blank,
                }
            )
            index = pathlib.Path(self._config.out_dir) / "snapshots.json"
            index.write_text(json.dumps(self._taken, indent=2) + "\n")

    def _release_sim(self) -> None:
        self._released = True
        if self._release is None or self._release_pub is None:
            return
        self._release_pub.publish(Float64(self._release))
        rospy.loginfo("snapshots: rviz is gone: the sim's real-time factor back to %g", self._release)

    def _fail(self, reason: str) -> None:
        self._error = reason
        rospy.logerr(
            "snapshots: %s; no more snapshots (%d not taken)",
            reason,
            len(self._pending),
        )
        self._rviz.stop()

    def _publish_diagnostics(self) -> None:
        if time.monotonic() - self._last_diagnostics < 1.0:
            return
        self._last_diagnostics = time.monotonic()
        status = DiagnosticStatus(name="snapshots", hardware_id="ssma_eval")
        if self._error is not None:
            status.level, status.message = DiagnosticStatus.ERROR, self._error
        elif any(s["blank"] for s in self._taken):
            status.level, status.message = DiagnosticStatus.WARN, "blank snapshots"
        else:
            status.level = DiagnosticStatus.OK
            status.message = "done" if not self._pending else "waiting"
        status.values = [
            KeyValue(key="taken", value=str(len(self._taken))),
            KeyValue(key="pending", value=" ".join(f"{t:g}" for t in self._pending)),
            KeyValue(key="display", value=str(self._rviz.display)),
        ]
        array = DiagnosticArray(status=[status])
        array.header.stamp = rospy.Time.now()
        self._diag_pub.publish(array)


def main() -> int:
    rospy.init_node("snapshots")
    params = dict(rospy.get_param("~", {}))
    release = params.pop("release_real_time_factor", None)  # this node's own, not rviz's
    topic = params.pop("release_topic", "/sim/set_real_time_factor")
    try:
        config = SnapshotConfig.from_params(params)
    except SnapshotConfigError as error:
        rospy.logfatal("snapshots: parameter ~%s: %s", error.key, error.reason)
        return 1
    if release is not None and (
        isinstance(release, bool) or not isinstance(release, (int, float)) or not math.isfinite(release) or release < 0
    ):
        rospy.logfatal("snapshots: parameter ~release_real_time_factor: %r is not a factor >= 0", release)
        return 1
    # rviz starts at once, so that it is up by the time the simulator's clock runs.
    SnapshotNode(config, None if release is None else float(release), topic).run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
