"""The lockstep player of the map replay (:mod:`ssma_eval.map_replay`): ``_Replay``, a rospy node in
this process that plays the estimates bag into the map_nodes of ``launch/map_replay.launch``: each
estimate goes out once the transforms after its stamp are out, and the next only when every
map_node fed by it has acknowledged it (``~inputs_processed``); then it runs the clock on past the
bag, saves the maps and asks for the snapshot. Also what each map is fed (``MAP_INPUTS``), the
replay's timeouts (``ReplayConfig``), its error and its log. Re-exported by
:mod:`ssma_eval.map_replay`, whose docstring says why the replay is in lockstep.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import sys
import time

from ssma_eval.launch_runner import LaunchRunner
from ssma_eval.table3 import MAPS


class MapEvalError(RuntimeError):
    """Something map-eval cannot go on without; the message says what."""


def log(msg: str) -> None:
    print(f"ssma map-eval: {msg}", file=sys.stderr, flush=True)


#: What each map is fed (the launch file's wiring), for the input accounting.
MAP_INPUTS = {
    "cnn": {"visual": "/cnn/visual_probs"},
    "lstm": {"proprio": "/mobility/proprio"},
    "combined": {"proprio": "/mobility/proprio", "visual": "/combined/visual_probs"},
}


@dataclasses.dataclass(frozen=True)
class ReplayConfig:
    #: s of bag time of transforms sent ahead of an estimate (the newest /tf after its stamp
    #: must be in the map_node's buffer for the lookup at the stamp)
    tf_lead: float = 0.1
    #: s of wall time a map_node may take to acknowledge one input before the replay fails
    ack_timeout: float = 60.0
    startup_timeout: float = 60.0  #: s for roslaunch and the map_nodes to come up
    flush_timeout: float = 30.0  #: s for the map_nodes to work off their queues after the bag
    snapshot_timeout: float = 240.0  #: s (wall) for the snapshot node to take its snapshot
    shutdown_grace: float = 10.0  #: s between SIGINT and SIGKILL of roslaunch


class _Replay:
    """A rospy node in this process that drives map_replay.launch: plays the bag into the
    maps in lockstep once they are up, lets them finish and saves them."""

    def __init__(self, env: dict[str, str]):
        self.env = env
        self.diagnostics: dict[str, dict] = {}  # node name -> (stamp, values) of its latest status
        self.sim_time = 0.0

    def start(self, runner: LaunchRunner, timeout: float, start_time: float, services: tuple[str, ...] = ()) -> None:
        """Waits for the master and every map_node's ~save_map (publishing the first /clock, on
        which they start), then for each of ``services``."""
        import rosgraph
        import rospy
        from diagnostic_msgs.msg import DiagnosticArray
        from rosgraph_msgs.msg import Clock

        for key in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOSTNAME"):
            os.environ[key] = self.env[key]
        self._wait(lambda: self._master_up(rosgraph), runner, timeout, "the ROS master")
        rospy.init_node("ssma_map_eval", anonymous=True, disable_signals=True, disable_rosout=True)
        rospy.Subscriber("/diagnostics", DiagnosticArray, self._on_diagnostics, queue_size=50)
        rospy.Subscriber("/clock", Clock, self._on_clock, queue_size=1)
        # The map_nodes start on the first /clock: this node is the replay's clock.
        self.clock_pub = rospy.Publisher("/clock", Clock, queue_size=100, tcp_nodelay=True)
        first = Clock(clock=rospy.Time.from_sec(max(start_time, 1e-3)))

        def up(service: str) -> bool:
            self.clock_pub.publish(first)
            return self._service_up(service)

        for service in [f"/{name}/map/save_map" for name in MAPS] + list(services):
            self._wait(lambda s=service: up(s), runner, timeout, f"service {service}")

    @staticmethod
    def _master_up(rosgraph) -> bool:
        try:
            rosgraph.Master("/ssma_map_eval").getPid()
            return True
        except OSError:
            return False

    @staticmethod
    def _service_up(name: str) -> bool:
        import rosservice

        try:
            return rosservice.get_service_uri(name) is not None
        except rosservice.ROSServiceIOException:
            return False

    @staticmethod
    def _wait(ready, runner: LaunchRunner, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not ready():
            if not runner.running():
                raise MapEvalError(f"roslaunch ended before {what} was up (exit {runner.result().returncode})")
            if time.monotonic() > deadline:
                raise MapEvalError(f"{what} not up after {timeout:.0f} s")
            time.sleep(0.2)

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            node, _, kind = status.name.partition(": ")
            if kind == "inputs":
                values = {kv.key: kv.value for kv in status.values}
                self.diagnostics[node] = {"stamp": msg.header.stamp.to_sec(), "values": values}

    def _on_clock(self, msg) -> None:
        self.sim_time = msg.clock.to_sec()

    def play(self, bag_path: pathlib.Path, start: float, end: float, runner: LaunchRunner, config: ReplayConfig) -> None:
        """Plays the bag into the map_nodes in lockstep (see the module's docstring)."""
        import collections
        import threading

        import rosbag
        import rospy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import UInt64
        from tf2_msgs.msg import TFMessage

        consumers = collections.defaultdict(list)  # topic -> the maps fed by it
        for name, inputs in MAP_INPUTS.items():
            for topic in inputs.values():
                consumers[topic].append(name)
        acks = {name: 0 for name in MAPS}
        sent = {name: 0 for name in MAPS}
        lock = threading.Condition()

        def on_ack(msg, name):
            with lock:
                acks[name] = max(acks[name], int(msg.data))
                lock.notify_all()

        ack_subs = [
            rospy.Subscriber(
                f"/{name}/map/inputs_processed", UInt64, on_ack, callback_args=name, queue_size=1000, tcp_nodelay=True
            )
            for name in MAPS
        ]
        clock_pub = self.clock_pub
        tf_pub = rospy.Publisher("/tf", TFMessage, queue_size=1000, tcp_nodelay=True)
        static_pub = rospy.Publisher("/tf_static", TFMessage, queue_size=10, latch=True)
        publishers = {}
        clock = [max(start, 1e-3)]

        def tick(t: float) -> None:
            if t > clock[0]:
                clock[0] = t
                clock_pub.publish(Clock(clock=rospy.Time.from_sec(t)))

        def connected(pub, n: int, what: str) -> None:
            deadline = time.monotonic() + config.startup_timeout
            while pub.get_num_connections() < n:
                if not runner.running():
                    raise MapEvalError(f"roslaunch ended before {what} connected")
                if time.monotonic() > deadline:
                    raise MapEvalError(f"{what}: {pub.get_num_connections()} of {n} subscribers after {config.startup_timeout:.0f} s")
                time.sleep(0.02)

        def send(topic: str, msg, stamp: float) -> None:
            pub = publishers.get(topic)
            if pub is None:
                pub = publishers[topic] = rospy.Publisher(topic, type(msg), queue_size=100, tcp_nodelay=True)
                connected(pub, len(consumers[topic]), topic)
            tick(stamp)
            with lock:
                for name in consumers[topic]:
                    sent[name] += 1
            pub.publish(msg)
            # A map_node waiting for a transform sleeps in sim time: move the clock on by a
            # millisecond now and then until it has taken the input (its lookup is at the
            # input's stamp, so the clock does not change what it finds).
            deadline = time.monotonic() + config.ack_timeout
            with lock:
                while any(acks[n] < sent[n] for n in consumers[topic]):
                    if not lock.wait(timeout=0.02):
                        if time.monotonic() > deadline:
                            late = [n for n in consumers[topic] if acks[n] < sent[n]]
                            raise MapEvalError(f"{', '.join(late)} map: no acknowledgement of {topic} at {stamp:.3f} s")
                        tick(clock[0] + 0.001)

        # Nothing may go out before every map_node hears it: a transform or an acknowledgement
        # lost at the start would change the maps or stall the replay.
        connected(clock_pub, len(MAPS), "/clock")
        connected(tf_pub, len(MAPS), "/tf")
        deadline = time.monotonic() + config.startup_timeout
        while not all(sub.get_num_connections() > 0 for sub in ack_subs):
            if time.monotonic() > deadline:
                raise MapEvalError("a map_node's ~inputs_processed did not connect (is ~acknowledge set?)")
            time.sleep(0.02)
        tick(start)
        pending = collections.deque()  # estimates waiting for the transforms after their stamp
        next_line, count = 0.1, 0
        from ssma_learning.bag_layout import layout_problem

        problem = layout_problem(bag_path)
        if problem is not None:
            raise MapEvalError(f"cannot read bag {bag_path}: {problem}")
        with rosbag.Bag(str(bag_path), "r") as bag:
            for topic, msg, t in bag.read_messages():
                now = t.to_sec()
                while pending and pending[0][0] + config.tf_lead <= now:
                    stamp, ptopic, pmsg = pending.popleft()
                    send(ptopic, pmsg, stamp)
                count += 1
                if topic == "/tf_static":
                    static_pub.publish(msg)
                elif topic == "/tf":
                    tick(now)
                    tf_pub.publish(msg)
                elif topic in consumers:
                    pending.append((msg.header.stamp.to_sec(), topic, msg))
                done = (now - start) / max(end - start, 1e-9)
                if done >= next_line:
                    log(f"replay: {now - start:.0f}/{end - start:.0f} s of bag time")
                    while next_line <= done:
                        next_line += 0.1
                if not runner.running():
                    raise MapEvalError(f"roslaunch ended during the replay (exit {runner.result().returncode})")
        while pending:
            stamp, ptopic, pmsg = pending.popleft()
            send(ptopic, pmsg, stamp)

    def finish(self, end: float, timeout: float) -> None:
        """Runs the clock on past the bag's end until every map_node has published its input
        counts from after it (its queue is worked off before a timer fires), so that the
        counts are final."""
        import rospy
        from rosgraph_msgs.msg import Clock

        pub = self.clock_pub
        t, deadline = max(end, self.sim_time), time.monotonic() + timeout
        nodes = [f"/{name}/map" for name in MAPS]
        while not all(self.diagnostics.get(n, {}).get("stamp", 0.0) > end + 1.0 for n in nodes):
            if time.monotonic() > deadline:
                late = [n for n in nodes if self.diagnostics.get(n, {}).get("stamp", 0.0) <= end + 1.0]
                log(f"warning: no final input counts from {', '.join(late)}")
                return
            t += 0.1
            pub.publish(Clock(clock=rospy.Time.from_sec(t)))
            time.sleep(0.05)

    def save(self) -> dict[str, str]:
        """Calls every ~save_map; raises MapEvalError naming a map that could not be saved."""
        import rospy
        from std_srvs.srv import Trigger

        messages = {}
        for name in MAPS:
            res = rospy.ServiceProxy(f"/{name}/map/save_map", Trigger)()
            if not res.success:
                raise MapEvalError(f"{name} map: save_map failed: {res.message}")
            messages[name] = res.message
        return messages

    def settle(self, period: float, timeout: float) -> None:
        """Runs the clock on by ``period`` + 2 s (the combined map_node's products are due in
        that time) and waits for a diagnostics of that map_node from the last second of it:
        its timers run in order on one queue, so its markers are then those of the final map."""
        import rospy
        from rosgraph_msgs.msg import Clock

        t = self.sim_time
        target = t + period + 2.0
        deadline = time.monotonic() + timeout
        while self.diagnostics.get("/combined/map", {}).get("stamp", 0.0) < target - 1.0:
            if time.monotonic() > deadline:
                log("warning: the combined map_node published no diagnostics after its last products")
                return
            # coarse steps, then fine ones for the last 3 s (a timer fires once a step)
            if t < target - 3.0:
                t = min(t + 10.0, target - 3.0)
            else:
                t = min(t + 0.25, target) if t < target else t + 0.1
            self.clock_pub.publish(Clock(clock=rospy.Time.from_sec(t)))
            time.sleep(0.02)

    def snapshot(self, timeout: float) -> dict:
        """Calls /map_snapshot/take; what the node answered (its snapshots.json), or the error."""
        import threading

        import rospy
        from std_srvs.srv import Trigger

        try:
            rospy.wait_for_service("/map_snapshot/take", timeout=30.0)
        except rospy.ROSException:
            return {"error": "the snapshot node is not up (see map_replay.log)"}
        answer: dict = {}

        def call() -> None:
            try:
                res = rospy.ServiceProxy("/map_snapshot/take", Trigger)()
                answer.update(json.loads(res.message) if res.message.startswith("{") else {"error": res.message})
            except (rospy.ServiceException, ValueError) as err:
                answer["error"] = f"take failed: {err}"

        caller = threading.Thread(target=call, daemon=True)
        caller.start()
        caller.join(timeout)
        if caller.is_alive():
            return {"error": f"no snapshot after {timeout:.0f} s"}
        return answer

    def stop(self) -> None:
        """Shuts the node down (rospy allows one node per process: one replay per process)."""
        import rospy

        if rospy.core.is_initialized():
            rospy.signal_shutdown("map-eval finished")
