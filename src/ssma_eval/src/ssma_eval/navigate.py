"""One arm of the navigation experiment on one world: goals reached, No-Go events per km.

``ssma navigate --seed 31 --arm unaware --out DIR`` runs launch/navigate.launch on a ROS master
of its own (a world of config/world.yaml with ``--steep-mounds`` mounds the motor cannot
climb), draws the start-goal pairs from the world's ground truth (ssma_eval.navigate_pairs:
the same pairs for every arm), and for each pair puts the vehicle at the start facing the
goal (/sim/reset_vehicle), clears the aware arm's mobility map at the first goal (nothing known in
advance; ``--map-memory goal``: at every goal, else it keeps what the earlier goals showed),
sends the goal on the move_base action and waits for its result. The sim is in lockstep with
the planner, which holds it at its first idle tick after a goal (``idle_hold``): the reset is
stamped with that tick and the goal starts a settling second after it, so that every run drives
the same ticks, however fast the machine (a goal that could not be synchronised so is marked
``"synchronised": false``). The planner frees a stuck
vehicle as the collection driver does and aborts a goal it gave up on, could not plan to for
10 s or did not reach in ``--goal-timeout`` s: the same rule for every arm. Then it reads the
simulator's own bag: per goal the distance driven and the No-Go episodes by cause
(ssma_eval.stuck: the labeler's rule, as ``ssma summary`` counts them). Writes DIR/navigate.json.

Arms: ``aware`` (costs from the online combined model: ssl_node + map_node on the camera and
proprioception; needs --lstm, --extractor, --head), ``unaware`` (the same planner, mobility
costs off: the paper's navigation), ``oracle`` (the simulator's ground-truth classes).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import re
import shutil
import sys
import threading
import time

import yaml

from ssma_eval.launch_runner import LaunchRunner
from ssma_eval.navigate_pairs import Pair, PairConfig, make_pairs
from ssma_eval.paths import repo_root
from ssma_eval.run_env import free_port, ros_environment

ARMS = {"aware": "costmap", "unaware": "none", "oracle": "ground_truth"}
#: the aware arm's models: ``frozen`` (the default): visual_node segments every frame with the
#: self-supervised head as the ssl stage left it, map_node takes its inputs in stamp order and
#: the planner waits for each tick's costmap: the sim runs as fast as that chain keeps up and a
#: run repeats exactly; ``online``: ssl_node goes on training the head while driving, beside the
#: sim (not in its lockstep), so the sim runs at real time and runs differ
AWARE_MODELS = ("frozen", "online")
#: what the aware arm's mobility map keeps between goals: ``goal`` (cleared at every goal: nothing
#: known of the world at any start) or ``world`` (kept over a world's goals: what the vehicle saw
#: on the earlier goals of the run, nothing before the first)
MAP_MEMORIES = ("goal", "world")
#: the online aware arm's sim runs at real time: an unthrottled sim outruns ssl_node and map_node
AWARE_REAL_TIME_FACTOR = 1.0


@dataclasses.dataclass(frozen=True)
class NavigateConfig:
    seed: int = 31  #: world seed
    arm: str = "unaware"
    pairs: PairConfig = PairConfig()
    steep_mounds: int = 4  #: mounds the motor cannot climb (config/world.yaml has none)
    goal_timeout: float = 150.0  #: s of sim time on one goal before the planner aborts it
    real_time_factor: float = 0.0  #: 0: as fast as it runs (lockstep: the sim waits for the planner)
    lockstep: float = 0.1  #: s, the planner's 10 Hz
    #: s of wall time the planner holds the sim at its first idle tick for the next reset and goal
    #: (planner.yaml idle_hold): they then happen at the same ticks every run
    #: (navigate.launch lets the sim wait that long plus a minute: the driver is not silent)
    idle_hold: float = 120.0
    startup_timeout: float = 180.0  #: s of wall time for roslaunch and the world
    lstm: str = ""
    extractor: str = ""
    head: str = ""
    model: str = "frozen"  #: the aware arm's (AWARE_MODELS)
    map_memory: str = "world"  #: the aware arm's (MAP_MEMORIES)
    planner_config: str = ""  #: "": config/planner.yaml
    #: s of sim time of an rviz snapshot (config/rviz/navigate.rviz) into out/snapshots; 0: none
    snapshot_time: float = 0.0
    #: the sim's real-time factor while rviz is up (it cannot keep up with an unthrottled sim);
    #: once the snapshot is taken the sim goes back to real_time_factor (snapshot_node.py)
    snapshot_real_time_factor: float = 2.0
    #: rosbag record the costmaps and the planner's paths into out/planning.bag (the sim's bag has
    #: only what the sim publishes)
    record_planning: bool = False


def world_config(root: pathlib.Path, out: pathlib.Path, steep_mounds: int) -> pathlib.Path:
    """config/world.yaml with the experiment's steep mounds, written into ``out``."""
    world = yaml.safe_load((root / "config" / "world.yaml").read_text())
    world["steep_mounds"] = int(steep_mounds)
    path = out / "world.yaml"
    path.write_text("# config/world.yaml with the navigation experiment's steep mounds\n" + yaml.safe_dump(world))
    return path


def launch_command(root: pathlib.Path, port: int, out: pathlib.Path, config: NavigateConfig) -> list[str]:
    out = out.resolve()  # the nodes run in ROS_HOME: a relative path would name a folder there
    rtf = config.real_time_factor
    if config.snapshot_time > 0 and (rtf <= 0 or rtf > config.snapshot_real_time_factor):
        rtf = config.snapshot_real_time_factor
    cmd = [
        "roslaunch",
        "-p",
        str(port),
        str(root / "launch" / "navigate.launch"),
        f"seed:={config.seed}",
        f"costs:={ARMS[config.arm]}",
        f"camera:={'true' if config.arm == 'aware' else 'false'}",
        f"world_config:={out / 'world.yaml'}",
        f"real_time_factor:={rtf}",
        f"lockstep:={config.lockstep}",
        f"bag:={out / 'navigate.bag'}",
        f"ground_truth_dir:={out / 'ground_truth'}",
        f"stats_file:={out / 'sim_stats.json'}",
        f"goal_timeout:={config.goal_timeout}",
        f"idle_hold:={config.idle_hold}",
    ]
    if config.planner_config:
        cmd.append(f"planner_config:={config.planner_config}")
    if config.snapshot_time > 0:
        cmd += ["snapshots:=true", f"snapshot_times:=[{config.snapshot_time}]", f"out_dir:={out}"]
        if rtf != config.real_time_factor:  # throttled for rviz: the arm's own pace once it is done
            cmd.append(f"snapshot_release_real_time_factor:={config.real_time_factor}")
    if config.record_planning:
        cmd.append(f"planning_bag:={out / 'planning.bag'}")
    if config.arm == "oracle":  # the upper bound knows the ground's heights too
        cmd.append(f"heights_dir:={out / 'ground_truth'}")
    if config.arm == "aware":
        cmd += [f"lstm:={config.lstm}", f"extractor:={config.extractor}", f"head:={config.head}"]
        cmd.append(f"model:={config.model}")
    return cmd


class Driver:
    """The experiment's rospy side: resets, goals, their results."""

    def __init__(self, env: dict[str, str], aware: bool, clear_every_goal: bool = True):
        import rosgraph

        for key in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOSTNAME"):
            os.environ[key] = env[key]
        self._master = rosgraph.Master("/ssma_navigate", master_uri=env["ROS_MASTER_URI"])
        self._aware = aware
        self._clear_every_goal = clear_every_goal
        self._lock = threading.Lock()
        self._sim_time = 0.0

    def wait_master(self, deadline: float) -> None:
        while time.monotonic() < deadline:
            try:
                self._master.getPid()
                return
            except OSError:
                time.sleep(0.2)
        raise RuntimeError("the run's ROS master did not start")

    def start(self, deadline: float) -> None:
        import actionlib
        import rospy
        from move_base_msgs.msg import MoveBaseAction
        from nav_msgs.msg import Path
        from rosgraph_msgs.msg import Clock

        rospy.init_node("ssma_navigate", disable_signals=True, disable_rosout=True)
        rospy.Subscriber("/clock", Clock, self._on_clock, queue_size=1)
        from std_msgs.msg import Time

        self._held = None
        rospy.Subscriber("/planner/idle_hold", Time, self._on_held, queue_size=10)
        self._plans: list[list[tuple[float, float]]] = []
        rospy.Subscriber("/planner/global_plan", Path, self._on_plan, queue_size=10)
        self._costmap = None
        if self._aware:
            from nav_msgs.msg import OccupancyGrid

            rospy.Subscriber("/mobility/costmap", OccupancyGrid, self._on_costmap, queue_size=1)
        self.client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
        while time.monotonic() < deadline:
            if self.client.wait_for_server(rospy.Duration(0.5)):
                break
        else:
            raise RuntimeError("no move_base action server (planner_node)")
        from ssma_msgs.srv import ResetVehicle

        rospy.wait_for_service("/sim/reset_vehicle", timeout=max(1.0, deadline - time.monotonic()))
        self._reset = rospy.ServiceProxy("/sim/reset_vehicle", ResetVehicle)
        if self._aware:
            from std_srvs.srv import Trigger

            rospy.wait_for_service("/map/clear_map", timeout=max(1.0, deadline - time.monotonic()))
            self._clear = rospy.ServiceProxy("/map/clear_map", Trigger)

    def _on_plan(self, msg) -> None:
        with self._lock:
            self._plans.append([(round(p.pose.position.x, 2), round(p.pose.position.y, 2)) for p in msg.poses[::4]])

    def _on_costmap(self, msg) -> None:
        with self._lock:
            self._costmap = msg

    def costmap(self):
        """The last /mobility/costmap (aware arm), or None."""
        with self._lock:
            return self._costmap

    def _on_clock(self, msg) -> None:
        with self._lock:
            self._sim_time = msg.clock.to_sec()

    def sim_time(self) -> float:
        with self._lock:
            return self._sim_time

    def _on_held(self, msg) -> None:
        with self._lock:
            self._held = msg.data.to_sec()

    def wait_held(self, after: float, wall_limit: float) -> float | None:
        """The tick the planner holds the sim at (planner/idle_hold), the first after ``after``
        s of sim time, or None when there is none within ``wall_limit`` s of wall time."""
        deadline = time.monotonic() + wall_limit
        while time.monotonic() < deadline:
            with self._lock:
                held = self._held
            if held is not None and held > after + 1e-6:
                return held
            time.sleep(0.02)
        return None

    def reset(self, pair: Pair, held: float | None, first: bool = True) -> str:
        """The vehicle to the pair's start: stamped with the ``held`` tick (the sim waits for its
        command, a period later), so that it happens now, at the same tick every run; without
        one at once. The aware arm's map is cleared at the ``first`` goal (what the camera saw
        where the vehicle was spawned is not the experiment's) and, unless kept over the world's
        goals, at every one."""
        import rospy

        stamp = rospy.Time() if held is None else rospy.Time.from_sec(held)
        response = self._reset(random=False, x=pair.start_x, y=pair.start_y, yaw=pair.start_yaw, stamp=stamp)
        if not response.success:
            return response.message or "reset failed"
        if self._aware and (first or self._clear_every_goal):
            self._clear()
        return ""

    def drive(self, pair: Pair, wall_timeout: float, t0: float | None = None) -> dict:
        """Sends the goal; its result, the sim time ``t0`` (the reset's; default: now) and the
        tick it ended at (the planner's result says; else the clock when the result came)."""
        import rospy
        from move_base_msgs.msg import MoveBaseGoal

        g = MoveBaseGoal()
        g.target_pose.header.frame_id = "map"
        g.target_pose.pose.position.x = pair.goal_x
        g.target_pose.pose.position.y = pair.goal_y
        g.target_pose.pose.orientation.w = 1.0
        t0 = self.sim_time() if t0 is None else t0
        with self._lock:
            self._plans = []
        self.client.send_goal(g)
        finished = False
        deadline = time.monotonic() + wall_timeout
        while time.monotonic() < deadline:
            if self.client.wait_for_result(rospy.Duration(0.2)):
                finished = True
                break
        if not finished:
            self.client.cancel_goal()
        from actionlib_msgs.msg import GoalStatus

        state = self.client.get_state()
        names = {GoalStatus.SUCCEEDED: "reached", GoalStatus.ABORTED: "aborted", GoalStatus.PREEMPTED: "preempted"}
        with self._lock:
            plans = list(self._plans)
        text = self.client.get_goal_status_text()
        ended = re.search(r"\(ended at ([0-9.]+) s\)", text)
        return {
            "plans": len(plans),
            "first_plan": plans[0] if plans else [],
            "last_plan": plans[-1] if plans else [],
            "result": names.get(state, "no result") if finished else "wall timeout",
            "text": text,
            "t_start": round(t0, 3),
            "t_end": round(float(ended.group(1)) if ended else self.sim_time(), 3),
            "synchronised": ended is not None,
        }

    def stop(self) -> None:
        import rospy

        rospy.signal_shutdown("navigate finished")


def save_costmap(msg, path: pathlib.Path) -> None:
    """The aware arm's costmap at a goal's end (cost 0-100, -1 unexplored; row 0 at the smallest
    y) with its origin and resolution, for looking at where the map stood when the goal ended."""
    if msg is None:
        return
    import numpy as np

    path.parent.mkdir(parents=True, exist_ok=True)
    info = msg.info
    np.savez_compressed(
        path,
        cost=np.array(msg.data, dtype=np.int8).reshape(info.height, info.width),
        origin=np.array([info.origin.position.x, info.origin.position.y]),
        resolution=np.array(info.resolution),
        stamp=np.array(msg.header.stamp.to_sec()),
    )


def track_of(xy, spacing: float = 0.5, jump: float = 1.0) -> list[list[float]]:
    """The positions of a drive thinned to one every ``spacing`` m (first and last kept), rounded
    to cm, from after its last step longer than ``jump`` m (odometry comes at 50 Hz): what the
    report draws."""
    import numpy as np

    if len(xy) == 0:
        return []
    steps = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
    jumps = np.flatnonzero(steps > jump)
    if len(jumps):  # a reset's teleport (the sample before it is where the last goal ended)
        xy = xy[jumps[-1] + 1 :]
    keep, last = [0], xy[0]
    for i in range(1, len(xy)):
        if np.hypot(*(xy[i] - last)) >= spacing:
            keep.append(i)
            last = xy[i]
    if keep[-1] != len(xy) - 1:
        keep.append(len(xy) - 1)
    return [[round(float(xy[i][0]), 2), round(float(xy[i][1]), 2)] for i in keep]


def analyse(bag: pathlib.Path, vehicle_yaml: pathlib.Path, goals: list[dict]) -> dict:
    """Per goal (into each goal's dict) the distance driven, the No-Go episodes by cause, the time
    and the track driven; returns the arm's figures (:func:`arm_figures`)."""
    from ssma_eval.bag_summary import SummaryConfig, distance_driven, read_bag, read_motor_max_torque
    from ssma_eval.stuck import StateSamples, count_by_cause, detect_stuck

    cfg = SummaryConfig()
    contents = read_bag(bag, cfg)
    torque = read_motor_max_torque(vehicle_yaml)
    s = contents.state
    for g in goals:
        a, b = g["t_start"], g["t_end"]
        om = (contents.odom_t >= a) & (contents.odom_t <= b)
        g["path_m"] = round(distance_driven(contents.odom_t[om], contents.odom_xy[om], cfg.teleport_speed), 2)
        g["track"] = track_of(contents.odom_xy[om])
        sm = (s.t >= a) & (s.t <= b)
        window = StateSamples.from_arrays(s.t[sm], s.accelerator[sm], s.speed[sm], s.motor_torque[sm], s.wheel_slip[sm])
        counts = count_by_cause(detect_stuck(window, torque, cfg.stuck))
        g["nogo"] = {"traction": counts["traction"], "torque": counts["torque"]}
        g["time_s"] = round(b - a, 2)
    return arm_figures(goals)


def arm_figures(goals: list[dict]) -> dict:
    """An arm's figures over its goals (those :func:`analyse` has measured; one world's or several
    pooled): goals reached, No-Go events per km driven by cause (every goal's distance and events,
    reached or not), and the mean time and path of the goals reached."""
    import numpy as np

    n = len(goals)
    reached = [g for g in goals if g["result"] == "reached"]
    km = sum(g["path_m"] for g in goals) / 1000.0
    traction = sum(g["nogo"]["traction"] for g in goals)
    torque_events = sum(g["nogo"]["torque"] for g in goals)
    mean = lambda v: round(float(np.mean(v)), 2) if v else None  # noqa: E731
    per_km = lambda k: round(k / km, 2) if km > 0 else None  # noqa: E731
    return {
        "goals": n,
        "goals_reached": len(reached),
        "goals_reached_pct": round(100.0 * len(reached) / n, 1) if n else None,
        "nogo_events": {"traction": traction, "torque": torque_events},
        "nogo_per_km": per_km(traction + torque_events),
        "nogo_per_km_by_cause": {"traction": per_km(traction), "torque": per_km(torque_events)},
        "km": round(km, 3),
        "time_s": mean([g["time_s"] for g in reached]),
        "path_m": mean([g["path_m"] for g in reached]),
    }


def run_arm(config: NavigateConfig, out: pathlib.Path, quiet: bool = False) -> tuple[int, dict]:
    """One arm on one world into ``out``; exit status and the record."""
    from ssma_learning.bev_labels import GroundTruthMap, TerrainHeights

    root = repo_root()
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    (out / "logs").mkdir(exist_ok=True)
    world_config(root, out, config.steep_mounds)
    port = free_port()
    env = ros_environment(port, out)
    per_goal = config.goal_timeout / max(config.real_time_factor or 1.0, 0.25) + 120.0
    timeout = config.startup_timeout + config.pairs.pairs * per_goal * 2
    runner = LaunchRunner(launch_command(root, port, out, config), env, out / "roslaunch.log", timeout, 30.0)
    say = (lambda *a, **k: None) if quiet else print
    say(f"ssma navigate: arm {config.arm}, world {config.seed}, roslaunch on port {port} -> {out}", flush=True)
    started = time.monotonic()
    runner.start()
    driver = Driver(env, config.arm == "aware", config.map_memory == "goal")
    goals: list[dict] = []
    error = None
    try:
        deadline = time.monotonic() + config.startup_timeout
        driver.wait_master(deadline)
        driver.start(deadline)
        gt_dir = out / "ground_truth"
        while not (gt_dir / "terrain.yaml").is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        gt = GroundTruthMap.load(gt_dir)
        heights = TerrainHeights.load(gt_dir)
        pairs = make_pairs(
            gt.classes,
            None if heights is None else heights.heights,
            (gt.origin_x, gt.origin_y),
            gt.resolution,
            config.pairs,
        )
        if len(pairs) < config.pairs.pairs:
            raise RuntimeError(f"only {len(pairs)} of {config.pairs.pairs} start-goal pairs in world {config.seed}")
        ended = 0.0
        for i, pair in enumerate(pairs):
            held = driver.wait_held(ended, config.idle_hold)
            why = driver.reset(pair, held, first=i == 0)
            if why:
                raise RuntimeError(f"pair {i}: reset failed: {why}")
            reset_at = None if held is None else held + config.lockstep  # when the reset happened
            g = {"pair": i, **dataclasses.asdict(pair), **driver.drive(pair, per_goal, reset_at)}
            g["synchronised"] = g["synchronised"] and held is not None
            ended = g["t_end"]
            goals.append(g)
            save_costmap(driver.costmap(), out / "costmaps" / f"goal_{i:02d}.npz")
            say(
                f"ssma navigate: [{config.arm} {config.seed}] pair {i}: {g['result']} after "
                f"{g['t_end'] - g['t_start']:.0f} s ({g['text']})",
                flush=True,
            )
    except Exception as err:  # the record says what went wrong; the run is stopped below
        error = f"{type(err).__name__}: {err}"
        print(f"ssma navigate: {error}", file=sys.stderr)
    finally:
        try:
            driver.stop()
        except Exception:
            pass
        runner.stop()
        runner.result()
    record = {
        "arm": config.arm,
        "costs": ARMS[config.arm],
        "model": config.model if config.arm == "aware" else None,
        "map_memory": config.map_memory if config.arm == "aware" else None,
        "obstacles": "ground_truth",
        "heights": "ground_truth" if config.arm == "oracle" else "pitch while driving",
        "world_seed": config.seed,
        "steep_mounds": config.steep_mounds,
        "goal_timeout_s": config.goal_timeout,
        "wall_s": round(time.monotonic() - started, 1),
        "error": error,
        "goals": goals,
    }
    if goals and (out / "navigate.bag").is_file():
        try:
            record["figures"] = analyse(out / "navigate.bag", root / "config" / "vehicle.yaml", goals)
        except Exception as err:
            record["error"] = record["error"] or f"analysis: {err}"
    tmp = out / "navigate.json.tmp"
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    os.replace(tmp, out / "navigate.json")
    return (0 if error is None and "figures" in record else 1), record


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = NavigateConfig()
    parser.add_argument("--seed", type=int, default=d.seed, help=f"world seed (default {d.seed})")
    parser.add_argument("--arm", choices=sorted(ARMS), default=d.arm, help=f"(default {d.arm})")
    parser.add_argument("--pairs", type=int, default=d.pairs.pairs, help=f"start-goal pairs (default {d.pairs.pairs})")
    parser.add_argument("--pair-seed", type=int, default=d.pairs.seed, help="seed of the pairs' draw (default 0)")
    parser.add_argument("--steep-mounds", type=int, default=d.steep_mounds, help=f"(default {d.steep_mounds})")
    parser.add_argument("--goal-timeout", type=float, default=d.goal_timeout, help="s of sim time a goal")
    parser.add_argument(
        "--real-time-factor",
        type=float,
        help=f"0: as fast as it runs (default: {d.real_time_factor:g}; the online aware arm "
        f"{AWARE_REAL_TIME_FACTOR:g}: its camera chain does not keep the sim's lockstep)",
    )
    parser.add_argument("--lstm", default="", help="aware arm: ssma train-lstm checkpoint.pt")
    parser.add_argument("--extractor", default="", help="aware arm: ssma train-cnn checkpoint.pt")
    parser.add_argument("--head", default="", help="aware arm: ssma train-ssl checkpoint.pt (copied into --out)")
    parser.add_argument(
        "--model",
        choices=AWARE_MODELS,
        default=NavigateConfig.model,
        help="aware arm: frozen (the head as trained, the sim in lockstep with the camera chain: runs repeat "
        "exactly) or online (ssl_node goes on training, at real time: runs differ); default %(default)s",
    )
    parser.add_argument(
        "--map-memory",
        choices=MAP_MEMORIES,
        default=NavigateConfig.map_memory,
        help="aware arm: the mobility map cleared at every goal (goal) or kept over the world's goals (world); "
        "default %(default)s",
    )
    parser.add_argument("--planner-config", default="", help="planner_node's parameters (default config/planner.yaml)")
    parser.add_argument(
        "--snapshot-time", type=float, default=0.0, help="s of sim time of an rviz snapshot into OUT/snapshots"
    )
    parser.add_argument(
        "--record-planning",
        action="store_true",
        help="also record the costmaps, the global plan and the band into OUT/planning.bag",
    )
    parser.add_argument("--out", required=True, help="folder for navigate.json, the bag and the logs")
    parser.add_argument("--quiet", action="store_true")


def main_config(args: argparse.Namespace) -> NavigateConfig:
    if args.pairs < 1:
        raise SystemExit("ssma navigate: --pairs must be at least 1")
    if args.arm == "aware":
        for flag in ("lstm", "extractor", "head"):
            if not getattr(args, flag) or not pathlib.Path(getattr(args, flag)).is_file():
                raise SystemExit(f"ssma navigate: --arm aware needs --{flag} (a checkpoint file)")
    head = ""
    if args.arm == "aware":
        out = pathlib.Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        head = str(out / "ssl_head.pt")
        shutil.copyfile(args.head, head)  # ssl_node resumes from it and may save over it
    return NavigateConfig(
        seed=args.seed,
        arm=args.arm,
        pairs=dataclasses.replace(PairConfig(), pairs=args.pairs, seed=args.pair_seed),
        steep_mounds=args.steep_mounds,
        goal_timeout=args.goal_timeout,
        real_time_factor=(
            args.real_time_factor
            if args.real_time_factor is not None
            else (
                AWARE_REAL_TIME_FACTOR
                if args.arm == "aware" and args.model == "online"
                else NavigateConfig.real_time_factor
            )
        ),
        lstm=str(pathlib.Path(args.lstm).resolve()) if args.lstm else "",
        extractor=str(pathlib.Path(args.extractor).resolve()) if args.extractor else "",
        head=head,
        model=args.model,
        map_memory=args.map_memory,
        planner_config=str(pathlib.Path(args.planner_config).resolve()) if args.planner_config else "",
        snapshot_time=max(0.0, args.snapshot_time),
        record_planning=args.record_planning,
    )


def run(args: argparse.Namespace) -> int:
    code, record = run_arm(main_config(args), pathlib.Path(args.out), args.quiet)
    f = record.get("figures") or {}
    print(
        f"ssma navigate: {args.arm}: {f.get('goals_reached', 0)}/{f.get('goals', 0)} goals, "
        f"{f.get('nogo_per_km')} No-Go/km {f.get('nogo_events')}, time {f.get('time_s')} s, path {f.get('path_m')} m"
    )
    return code
