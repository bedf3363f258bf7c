"""The map replay of ``ssma map-eval``: ``launch/map_replay.launch`` on a ROS master of its own
(the cnn, lstm and combined map_nodes), driven by a rospy node in this process that plays the
estimates bag into them in lockstep: each estimate goes out once the transforms after its
stamp are out, and the next only when every map_node fed by it has acknowledged it
(``~inputs_processed``). A map's class evidence saturates, so the order in which a map_node
takes its inputs changes the map; played in lockstep, the order is the bag's on any load, and
Table 3 is the same on every run. (``player:=rosbag`` in the launch file is ``rosbag play``,
for a user watching the maps grow.) The maps are saved when the bag has ended, and their
input counts and tree sizes are read from /diagnostics. With a ground truth to show
(``snapshot_gt``), the combined map_node also publishes its markers, and once the maps are
saved nodes/map_snapshot_node.py takes the rviz snapshot of the combined map beside the
ground truth (ssma_eval.map_snapshot) into out/snapshots/.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import shutil
import sys
import time

from ssma_eval.launch_runner import LaunchRunner
from ssma_eval.paths import repo_root
from ssma_eval.scenario import free_port, ros_environment
from ssma_eval.table3 import MAPS


class MapEvalError(RuntimeError):
    """Something map-eval cannot go on without; the message says what."""


def log(msg: str) -> None:
    print(f"ssma map-eval: {msg}", file=sys.stderr, flush=True)


#: s of sim time between two publications of the combined map's products (its markers) when
#: a snapshot is to be taken, the longest map_node allows (publish_rate >= 0.01 Hz): 3 in a
#: 300 s drive (at the launch file's 0.2 Hz, 60 of up to 5 MB cost the replay ~12 % more wall
#: time), and one when the clock runs on past the bag (_Replay.settle)
SNAPSHOT_PUBLISH_PERIOD = 100.0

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

    def start(self, runner: LaunchRunner, timeout: float, start_time: float) -> None:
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

        for service in [f"/{name}/map/save_map" for name in MAPS]:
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


def input_accounting(diagnostics: dict[str, dict], written: dict[str, int]) -> dict:
    """Per map and input: messages in the bag, received, used, and lost (dropped from a full
    queue = in the bag but not received; skipped = received but not used: no transform or
    malformed)."""

    def count(values: dict, key: str) -> int | None:
        v = values.get(key)
        return None if v is None else int(float(v))

    out = {}
    for name, inputs in MAP_INPUTS.items():
        values = diagnostics.get(f"/{name}/map", {}).get("values", {})
        out[name] = {}
        for kind, topic in inputs.items():
            received = count(values, f"{kind} received")
            out[name][kind] = {
                "in_bag": written.get(topic, 0),
                "received": received,
                "used": count(values, f"{kind} used"),
                "skipped_no_transform": count(values, f"{kind} skipped no transform"),
                "skipped_malformed": count(values, f"{kind} skipped malformed"),
                "dropped": None if received is None else written.get(topic, 0) - received,
            }
    return out


def tree_stats(diagnostics: dict[str, dict]) -> dict:
    """Tree size per map from its last diagnostics: nodes, MB, areas and KB per explored m^2."""
    out = {}
    for name in MAPS:
        values = diagnostics.get(f"/{name}/map", {}).get("values", {})
        try:
            mb, area = float(values["tree memory MB"]), float(values["explored area m2"])
            out[name] = {
                "tree_nodes": int(float(values["tree nodes"])),
                "tree_memory_mb": round(mb, 3),
                "explored_area_m2": round(area, 2),
                "mapped_area_m2": round(float(values["mapped area m2"]), 2),
                "kb_per_explored_m2": round(mb * 1e3 / area, 2) if area > 0 else None,
            }
        except (KeyError, ValueError):
            out[name] = None
    return out


def launch_command(
    launch: pathlib.Path,
    port: int,
    bag: pathlib.Path,
    maps_dir: pathlib.Path,
    geometry: dict[str, dict],
    snapshot_gt: pathlib.Path | None = None,
    snapshot_dir: pathlib.Path | None = None,
) -> list[str]:
    cmd = [
        "roslaunch",
        "-p",
        str(port),
        str(launch),
        f"bag:={bag}",
        f"out_dir:={maps_dir}",
        "player:=lockstep",
    ]
    for name, prefix in (("cnn", ""), ("combined", "combined_")):
        for key, value in geometry[name].items():
            cmd.append(f"{prefix}visual_{key}:={float(value)!r}")
    if snapshot_gt is not None:
        cmd += ["snapshots:=true", f"ground_truth:={snapshot_gt}", f"snapshot_dir:={snapshot_dir}"]
        cmd.append(f"combined_publish_rate:={1.0 / SNAPSHOT_PUBLISH_PERIOD!r}")
    return cmd


def replay_maps(
    bag: pathlib.Path,
    out: pathlib.Path,
    start: float,
    end: float,
    geometry: dict,
    config: ReplayConfig,
    snapshot_gt: pathlib.Path | None = None,
) -> tuple[dict, dict]:
    """Runs map_replay.launch over ``bag``; the maps land in out/maps. Returns the save
    messages and the map_nodes' final diagnostics. With ``snapshot_gt`` (a ground truth's
    terrain.yaml), out/snapshots/map_snapshot.png shows the combined map beside it and
    out/snapshots/snapshots.json says how it went (with ``settle_s`` and ``take_s``, the wall
    time it added); a failed snapshot is a warning, not an error."""
    maps_dir = out / "maps"
    snapshot_dir = out / "snapshots"
    for old in (maps_dir, snapshot_dir):
        if old.exists():
            shutil.rmtree(old)  # a map that is not saved this time must not be read from before
    maps_dir.mkdir(parents=True)
    port = free_port()
    env = ros_environment(port, out)
    launch = repo_root() / "launch" / "map_replay.launch"
    # ~2 ms a message in lockstep; the limit is for a replay that stalls on a slow machine
    play_timeout = (end - start) * 2.0 + 300.0
    if snapshot_gt is not None:
        play_timeout += config.snapshot_timeout + 60.0
    runner = LaunchRunner(
        launch_command(launch, port, bag, maps_dir, geometry, snapshot_gt, snapshot_dir),
        env,
        out / "map_replay.log",
        config.startup_timeout + play_timeout + config.flush_timeout + 120.0,
        config.shutdown_grace,
    )
    log(f"replay: roslaunch on port {port}, log {out / 'map_replay.log'}")
    replay = _Replay(env)
    runner.start()
    try:
        replay.start(runner, config.startup_timeout, start)
        if snapshot_gt is not None:
            # The snapshot node subscribes to the combined map's markers before it offers ~take:
            # map_node builds its markers for subscribers only, so it must be there first.
            replay._wait(
                lambda: replay._service_up("/map_snapshot/take"), runner, config.startup_timeout, "/map_snapshot/take"
            )
        replay.play(bag, start, end, runner, config)
        replay.finish(end, config.flush_timeout)
        if snapshot_gt is not None:
            t0 = time.monotonic()
            replay.settle(SNAPSHOT_PUBLISH_PERIOD, config.flush_timeout)
            t1 = time.monotonic()
        saved = replay.save()
        if snapshot_gt is not None:
            t2 = time.monotonic()
            log(f"snapshot: rviz, the combined map beside {snapshot_gt}")
            result = replay.snapshot(config.snapshot_timeout)
            result.update(settle_s=round(t1 - t0, 1), take_s=round(time.monotonic() - t2, 1))
            snapshot_dir.mkdir(parents=True, exist_ok=True)
            (snapshot_dir / "snapshots.json").write_text(json.dumps(result, indent=2) + "\n")
            if result.get("error") or not result.get("complete") or result.get("blank"):
                log(f"warning: snapshot: {result.get('error') or 'incomplete or blank'} (see {snapshot_dir})")
            else:
                log(f"snapshot: {snapshot_dir / result['file']} in {result['take_s']:.0f} s")
    finally:
        replay.stop()  # before the master goes, so that the node unregisters
        runner.stop()
    return saved, replay.diagnostics
