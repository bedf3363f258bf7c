"""The recorded run as the estimates bag (:mod:`ssma_eval.estimates_bag`) reads it: its messages
in header-stamp order (``stamp_order``: a recording's receive times trail the stamps) and its
transforms, for the estimates' poses and the driven path (``_TfTrack``). Re-exported by
:mod:`ssma_eval.estimates_bag`.
"""

from __future__ import annotations

import heapq
import math


class _TfTrack:
    """The bag's transforms, for the estimates' poses and the driven path."""

    def __init__(self):
        import rospy
        import tf2_py

        self.buffer = tf2_py.BufferCore(rospy.Duration(60.0))

    def add(self, msg, static: bool) -> None:
        for tf in msg.transforms:
            if static:
                self.buffer.set_transform_static(tf, "bag")
            else:
                self.buffer.set_transform(tf, "bag")

    def pose_at(self, target: str, source: str, stamp: float, out) -> None:
        """proprio_node._pose_at: the pose at ``stamp``, else the newest, else identity."""
        import rospy
        import tf2_py

        try:
            tf = self.buffer.lookup_transform_core(target, source, rospy.Time.from_sec(stamp))
        except (tf2_py.LookupException, tf2_py.ExtrapolationException, tf2_py.ConnectivityException):
            try:
                tf = self.buffer.lookup_transform_core(target, source, rospy.Time(0))
            except tf2_py.TransformException:
                out.orientation.w = 1.0
                return
        t = tf.transform
        out.position.x, out.position.y, out.position.z = t.translation.x, t.translation.y, t.translation.z
        out.orientation = t.rotation

    def xy(self, target: str, source: str, stamp: float) -> tuple[float, float] | None:
        import rospy
        import tf2_py

        try:
            t = self.buffer.lookup_transform_core(target, source, rospy.Time.from_sec(stamp)).transform.translation
        except tf2_py.TransformException:
            return None
        return t.x, t.y


def stamp_order(messages, max_lag: float, late: dict):
    """(stamp, topic, msg, bag time, header) of bag messages in header-stamp order.

    A recording's receive times (its bag times) trail the stamps by a varying lag (up to
    ~2 s on a loaded machine), so in bag order a camera frame can come before the transforms
    of its stamp. Messages wait in a heap until the bag time is ``max_lag`` past their stamp;
    one later than that, older than what its topic already gave, is dropped and counted in
    ``late[topic]`` (the estimator would take an older sample for a restarted stream).
    """
    heap, seq, released = [], 0, {}
    for topic, msg, t, header in messages:
        stamp = _stamp(topic, msg, t)
        heapq.heappush(heap, (stamp, seq, topic, msg, t, header))
        seq += 1
        now = t.to_sec()
        while heap and heap[0][0] <= now - max_lag:
            yield from _release(heapq.heappop(heap), released, late)
    while heap:
        yield from _release(heapq.heappop(heap), released, late)


def _stamp(topic, msg, t) -> float:
    if hasattr(msg, "header"):
        return msg.header.stamp.to_sec()
    if topic == "/tf_static":
        return -math.inf  # first: every lookup needs it
    if getattr(msg, "transforms", None):
        return msg.transforms[0].header.stamp.to_sec()
    return t.to_sec()


def _release(item, released: dict, late: dict):
    stamp, _, topic, msg, t, header = item
    if stamp < released.get(topic, -math.inf):
        late[topic] = late.get(topic, 0) + 1
        return
    released[topic] = stamp
    yield stamp, topic, msg, t, header
