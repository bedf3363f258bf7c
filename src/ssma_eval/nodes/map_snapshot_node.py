#!/usr/bin/env python3
"""The rviz snapshot of ``ssma map-eval --snapshots``: the learned map beside the ground truth.

Idle until ~take (std_srvs/Trigger), so that rviz takes no CPU from the replay. Then: reads
the latched markers of ~map_markers (the combined map_node's mobility/markers) for the area
they cover, lays the scene out (ssma_eval.map_snapshot), publishes the ground truth of that
area (~ground_truth, a terrain.yaml), the titles and the legend on ~scene (latched) and the
static transform map -> ssma_ground_truth that puts the ground truth beside the map, starts
its own Xvfb and rviz (~rviz_template, the view fitted to the scene), grabs the screen until
two grabs in a row show the same palette pixels (rviz has drawn everything), and stops them.
Writes ~out_dir/map_snapshot.png and ~out_dir/snapshots.json; the response's message is that
JSON. Failures are reported in the response, never fatal: the node stays up.
"""

import json
import pathlib
import sys
import threading
import time

import rospy
import tf2_ros
from geometry_msgs.msg import Point, TransformStamped
from std_msgs.msg import ColorRGBA
from std_srvs.srv import Trigger, TriggerResponse
from visualization_msgs.msg import Marker, MarkerArray

from ssma_eval.map_snapshot import (
    GROUND_TRUTH_FRAME,
    MARKER_BGR,
    SNAPSHOT_NAME,
    ground_truth_triangles,
    layout,
    legend_entries,
    marker_bounds,
    rgba,
    rviz_config,
    panel_counts,
)
from ssma_eval.snapshots import OffscreenRviz, SnapshotConfig, SnapshotError, is_blank
from ssma_eval.table3 import ClassGrid


class MapSnapshotNode:
    def __init__(self):
        p = rospy.get_param("~", {})
        self.out_dir = pathlib.Path(p["out_dir"])
        self.ground_truth = pathlib.Path(p["ground_truth"])
        self.map_markers = p.get("map_markers", "/combined/mobility/markers")
        self.template = pathlib.Path(p["rviz_template"])
        self.screen = p.get("screen", "1600x1000x24")
        self.markers_timeout = float(p.get("markers_timeout", 10.0))
        self.render_timeout = float(p.get("render_timeout", 120.0))
        self.margin = float(p.get("margin", 2.0))
        self.scene_pub = rospy.Publisher("~scene", MarkerArray, queue_size=1, latch=True)
        # map_node builds its markers only while someone subscribes: subscribed from the start,
        # the latched copy that take() and rviz get is that of the final map.
        self.interest = rospy.Subscriber(self.map_markers, MarkerArray, lambda _msg: None, queue_size=1)
        self.static_tf = tf2_ros.StaticTransformBroadcaster()
        self.lock = threading.Lock()
        rospy.Service("~take", Trigger, self.on_take)

    def on_take(self, _req) -> TriggerResponse:
        with self.lock:  # one snapshot at a time
            started = time.monotonic()
            try:
                result = self.take()
                ok = result["complete"] and not result["blank"]
            except (SnapshotError, OSError, ValueError, KeyError) as error:
                result, ok = {"error": str(error)}, False
                rospy.logerr("map snapshot: %s", error)
            result["wall_s"] = round(time.monotonic() - started, 1)
            self.out_dir.mkdir(parents=True, exist_ok=True)
            (self.out_dir / "snapshots.json").write_text(json.dumps(result, indent=2) + "\n")
            return TriggerResponse(success=ok, message=json.dumps(result))

    def take(self) -> dict:
        gt = ClassGrid.load(self.ground_truth.parent, self.ground_truth.name)
        try:
            markers = rospy.wait_for_message(self.map_markers, MarkerArray, timeout=self.markers_timeout)
        except rospy.ROSException:
            markers = None
            rospy.logwarn("map snapshot: no markers on %s in %g s", self.map_markers, self.markers_timeout)
        cubes = [m for m in (markers.markers if markers else []) if m.action == Marker.ADD and m.points]
        bounds = marker_bounds([[(q.x, q.y) for q in m.points] for m in cubes])
        width, height = (int(v) for v in self.screen.split("x")[:2])
        area = layout(bounds, gt, (width, height), margin=self.margin)
        self.publish_scene(gt, area)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        config_path = self.out_dir / "map_snapshot.rviz"
        rviz_config(self.template, config_path, area, self.map_markers, rospy.resolve_name("~scene"), self.screen)
        session = OffscreenRviz(
            SnapshotConfig(out_dir=str(self.out_dir), rviz_config=str(config_path), screen=self.screen, warmup=0.0)
        )
        try:
            session.start()
            panels = area.panels((width, height))
            path, counts, complete, grabs = self.settle(session, panels)
        finally:
            session.stop()
        return {
            "file": SNAPSHOT_NAME,
            "blank": is_blank(path),
            "complete": complete,
            "grabs": grabs,
            "panels_px": panels,
            "pixels": counts,
            "markers_topic": self.map_markers,
            "markers_stamp": markers.markers[0].header.stamp.to_sec() if markers and markers.markers else None,
            "map_cubes": sum(len(m.points) for m in cubes),
            "area_m": [round(v, 2) for v in (area.x0, area.y0, area.x1, area.y1)],
            "ground_truth_offset_m": round(area.offset, 2),
            "scale_px_per_m": round(area.scale, 3),
            "ground_truth": str(self.ground_truth),
        }

    def settle(self, session: OffscreenRviz, panels: dict):
        """Grabs the screen once a second until two grabs in a row have the same palette
        pixels in both panels (and some in the ground truth's); the last grab stays."""
        deadline = time.monotonic() + self.render_timeout
        previous, grabs = None, 0
        import cv2

        while True:
            time.sleep(1.0)
            path = session.capture(SNAPSHOT_NAME)
            grabs += 1
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            counts = panel_counts(image, panels)
            drawn = sum(counts["ground_truth"].values()) > 0
            if drawn and counts == previous:
                return path, counts, True, grabs
            if time.monotonic() > deadline:
                rospy.logwarn("map snapshot: rviz not settled after %g s; keeping the last grab", self.render_timeout)
                return path, counts, False, grabs
            previous = counts

    def publish_scene(self, gt: ClassGrid, area) -> None:
        t = TransformStamped()
        t.header.stamp = rospy.Time.now()
        t.header.frame_id, t.child_frame_id = "map", GROUND_TRUTH_FRAME
        t.transform.translation.x = area.offset
        t.transform.rotation.w = 1.0
        self.static_tf.sendTransform([t])
        scene = MarkerArray()
        vertices, colours = ground_truth_triangles(gt, area)
        m = Marker()
        m.header.frame_id = GROUND_TRUTH_FRAME
        m.ns, m.id = "ground_truth", 0
        m.type = Marker.TRIANGLE_LIST
        m.action = Marker.ADD if len(vertices) else Marker.DELETE
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 1.0
        m.color = ColorRGBA(1.0, 1.0, 1.0, 1.0)
        palette = [ColorRGBA(*rgba(bgr)) for bgr in MARKER_BGR]
        m.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in vertices]
        m.colors = [palette[c] for c in colours]
        scene.markers.append(m)
        for k, (text, (x, y), bgr) in enumerate(legend_entries(area)):
            m = Marker()
            m.header.frame_id = "map"
            m.ns, m.id = "legend", k
            m.type = Marker.TEXT_VIEW_FACING
            m.action = Marker.ADD
            m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, 2.0
            m.pose.orientation.w = 1.0
            m.scale.z = area.text_height
            m.color = ColorRGBA(*rgba(bgr))
            m.text = text
            scene.markers.append(m)
        self.scene_pub.publish(scene)


def main() -> int:
    rospy.init_node("map_snapshot")
    try:
        MapSnapshotNode()
    except KeyError as error:
        rospy.logfatal("map snapshot: parameter ~%s is required", error.args[0])
        return 1
    rospy.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
