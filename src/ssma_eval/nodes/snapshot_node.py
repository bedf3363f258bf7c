#!/usr/bin/env python3
"""Takes rviz snapshots off-screen at given sim times.

Starts its own Xvfb and rviz (~rviz_config) at once, saves ~out_dir/snapshot_<t>s.png at each
sim time in ~times and an index snapshots.json, and publishes its state on
diagnostics. Failures are reported, never fatal to the launch: the node then idles
until shutdown.
"""

import json
import pathlib
import sys
import time

import rospy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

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
    def __init__(self, config: SnapshotConfig):
        self._config = config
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
    try:
        config = SnapshotConfig.from_params(rospy.get_param("~", {}))
    except SnapshotConfigError as error:
        rospy.logfatal("snapshots: parameter ~%s: %s", error.key, error.reason)
        return 1
    # rviz starts at once, so that it is up by the time the simulator's clock runs.
    SnapshotNode(config).run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
