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

The lockstep player (``_Replay``), ``ReplayConfig`` and ``MAP_INPUTS`` are in
:mod:`ssma_eval.map_lockstep` (importable from here); this module launches the replay and
accounts for its inputs.
"""

from __future__ import annotations

import json
import pathlib
import shutil
import time

from ssma_eval.launch_runner import LaunchRunner
from ssma_eval.map_lockstep import MAP_INPUTS, MapEvalError, ReplayConfig, _Replay, log
from ssma_eval.paths import repo_root
from ssma_eval.scenario import free_port, ros_environment
from ssma_eval.table3 import MAPS

__all__ = [
    "MAP_INPUTS",
    "SNAPSHOT_PUBLISH_PERIOD",
    "MapEvalError",
    "ReplayConfig",
    "input_accounting",
    "launch_command",
    "log",
    "replay_maps",
    "tree_stats",
]


#: s of sim time between two publications of the combined map's products (its markers) when
#: a snapshot is to be taken, the longest map_node allows (publish_rate >= 0.01 Hz): 3 in a
#: 300 s drive (at the launch file's 0.2 Hz, 60 of up to 5 MB cost the replay ~12 % more wall
#: time), and one when the clock runs on past the bag (_Replay.settle)
SNAPSHOT_PUBLISH_PERIOD = 100.0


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
        # The snapshot node subscribes to the combined map's markers before it offers ~take:
        # map_node builds its markers for subscribers only, so it must be there first.
        services = ("/map_snapshot/take",) if snapshot_gt is not None else ()
        replay.start(runner, config.startup_timeout, start, services)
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
