"""The map replay of ``ssma map-eval``: ``launch/map_replay.launch`` on a ROS master of its own
(``rosbag play --clock`` of an estimates bag into the cnn, lstm and combined map_nodes),
driven by a rospy node in this process: the bag is unpaused once the maps are up, the maps
are saved when it has ended, and their input counts and tree sizes are read from
/diagnostics.
"""

from __future__ import annotations

import dataclasses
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


#: What each map is fed (the launch file's wiring), for the input accounting.
MAP_INPUTS = {
    "cnn": {"visual": "/cnn/visual_probs"},
    "lstm": {"proprio": "/mobility/proprio"},
    "combined": {"proprio": "/mobility/proprio", "visual": "/combined/visual_probs"},
}


@dataclasses.dataclass(frozen=True)
class ReplayConfig:
    #: bag time per wall second of the replay. The three map_nodes then take about 0.6 of a
    #: core; the accounting below reports any input a map_node dropped or skipped.
    play_rate: float = 10.0
    startup_timeout: float = 60.0  #: s for roslaunch and the map_nodes to come up
    flush_timeout: float = 30.0  #: s for the map_nodes to work off their queues after the bag
    shutdown_grace: float = 10.0  #: s between SIGINT and SIGKILL of roslaunch


class _Replay:
    """A rospy node in this process that drives map_replay.launch: unpauses the bag once the
    maps are up, waits for its end, lets the maps finish and saves them."""

    def __init__(self, env: dict[str, str]):
        self.env = env
        self.diagnostics: dict[str, dict] = {}  # node name -> (stamp, values) of its latest status
        self.sim_time = 0.0

    def start(self, runner: LaunchRunner, timeout: float) -> None:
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
        services = [f"/{name}/map/save_map" for name in MAPS] + ["/play/pause_playback"]
        for service in services:
            self._wait(lambda s=service: self._service_up(s), runner, timeout, f"service {service}")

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

    def play(self, start: float, end: float, runner: LaunchRunner, timeout: float) -> None:
        """Unpauses the bag and waits until rosbag play has ended."""
        import rosgraph
        import rospy
        from std_srvs.srv import SetBool

        rospy.ServiceProxy("/play/pause_playback", SetBool)(False)
        master = rosgraph.Master("/ssma_map_eval")
        deadline = time.monotonic() + timeout
        next_line = 0.1
        while True:
            try:
                master.lookupNode("/play")
            except rosgraph.MasterException:
                break  # rosbag play has ended
            if not runner.running():
                raise MapEvalError(f"roslaunch ended during the replay (exit {runner.result().returncode})")
            if time.monotonic() > deadline:
                raise MapEvalError(f"the replay took longer than {timeout:.0f} s")
            done = (self.sim_time - start) / max(end - start, 1e-9)
            if done >= next_line:
                log(f"replay: {self.sim_time - start:.0f}/{end - start:.0f} s of bag time")
                while next_line <= done:
                    next_line += 0.1
            time.sleep(0.25)

    def finish(self, end: float, timeout: float) -> None:
        """Runs the clock on past the bag's end until every map_node has published its input
        counts from after it (its queue is worked off before a timer fires), so that the
        counts are final."""
        import rospy
        from rosgraph_msgs.msg import Clock

        pub = rospy.Publisher("/clock", Clock, queue_size=10)
        t, deadline = end, time.monotonic() + timeout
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
    launch: pathlib.Path, port: int, bag: pathlib.Path, maps_dir: pathlib.Path, geometry: dict[str, dict], rate: float
) -> list[str]:
    cmd = [
        "roslaunch",
        "-p",
        str(port),
        str(launch),
        f"bag:={bag}",
        f"out_dir:={maps_dir}",
        f"rate:={rate!r}",
        "pause:=true",
    ]
    for name, prefix in (("cnn", ""), ("combined", "combined_")):
        for key, value in geometry[name].items():
            cmd.append(f"{prefix}visual_{key}:={float(value)!r}")
    return cmd


def replay_maps(
    bag: pathlib.Path, out: pathlib.Path, start: float, end: float, geometry: dict, config: ReplayConfig
) -> tuple[dict, dict]:
    """Runs map_replay.launch over ``bag``; the maps land in out/maps. Returns the save
    messages and the map_nodes' final diagnostics."""
    maps_dir = out / "maps"
    if maps_dir.exists():
        shutil.rmtree(maps_dir)  # a map that is not saved this time must not be read from before
    maps_dir.mkdir(parents=True)
    port = free_port()
    env = ros_environment(port, out)
    launch = repo_root() / "launch" / "map_replay.launch"
    play_timeout = (end - start) / config.play_rate * 3.0 + 60.0
    runner = LaunchRunner(
        launch_command(launch, port, bag, maps_dir, geometry, config.play_rate),
        env,
        out / "map_replay.log",
        config.startup_timeout + play_timeout + config.flush_timeout + 120.0,
        config.shutdown_grace,
    )
    log(f"replay: roslaunch on port {port}, log {out / 'map_replay.log'}")
    replay = _Replay(env)
    runner.start()
    try:
        replay.start(runner, config.startup_timeout)
        replay.play(start, end, runner, play_timeout)
        replay.finish(end, config.flush_timeout)
        saved = replay.save()
    finally:
        replay.stop()  # before the master goes, so that the node unregisters
        runner.stop()
    return saved, replay.diagnostics
