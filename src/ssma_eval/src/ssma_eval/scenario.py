"""Collect one headless run: simulator, driver, recording and rviz snapshots.

``ssma collect`` makes ``results/<YYYYmmdd-HHMMSS>-seed<N>/``, points ``results/latest``
at it, runs ``launch/scenario.launch`` on a ROS master of its own on a free loopback
port, shows the progress of sim time, and writes ``summary.json`` when the simulator
ends the run (its ``stop_after``).

The run's folder and environment are in :mod:`ssma_eval.run_env` (its names stay
importable from here), the progress display in :mod:`ssma_eval.scenario_progress`, the
record of the finished run in :mod:`ssma_eval.scenario_record`.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import pathlib
import signal
import sys
import threading
from xml.etree import ElementTree

from ssma_eval.bag_summary import SummaryError, read_stats
from ssma_eval.launch_runner import LaunchRunner
from ssma_eval.paths import repo_root
from ssma_eval.run_env import free_port, git_state, make_run_dir, point_latest, ros_environment
from ssma_eval.scenario_progress import ClockWatcher, Progress
from ssma_eval.scenario_record import collection_record, summarize_run


@dataclasses.dataclass(frozen=True)
class ScenarioConfig:
    """One scenario run. Defaults here; the command line overrides them."""

    seed: int = 1
    duration: float = 300.0  #: s of sim time
    snapshots: bool = True
    camera: bool = True  #: False: no camera rendering (proprioception only, ~20x faster)
    #: the sim's real-time factor when no snapshots are taken; 0: as fast as it runs (in
    #: lockstep the sim waits for the driver and records its own bag: nothing falls behind)
    real_time_factor: float = 0.0
    #: s of sim time of the rviz snapshots, for a run of reference_duration; other
    #: durations scale them
    snapshot_times: tuple[float, ...] = (20.0, 150.0, 290.0)
    reference_duration: float = 300.0
    #: s of wall time for roslaunch, the world generation and rviz to start
    startup_allowance: float = 180.0
    #: the wall-clock timeout assumes the sim runs at least this fast
    min_real_time_factor: float = 0.25
    shutdown_grace: float = 30.0  #: s between SIGINT and SIGKILL of roslaunch
    #: the sim's real-time factor while rviz takes snapshots (rviz cannot keep up with
    #: an unthrottled sim); passed where the launch file has a real_time_factor argument
    snapshot_real_time_factor: float = 4.0

    def scaled_snapshot_times(self) -> list[float]:
        scale = self.duration / self.reference_duration
        return [round(t * scale, 3) for t in self.snapshot_times]

    def wall_timeout(self) -> float:
        return self.startup_allowance + self.duration / self.min_real_time_factor


QUICK_DURATION = 60.0  # s of sim time of --quick


def launch_arguments(launch_file: pathlib.Path) -> set[str]:
    """Names of the arguments a launch file declares at its top level."""
    try:
        root = ElementTree.parse(launch_file).getroot()
    except (OSError, ElementTree.ParseError) as error:
        raise RuntimeError(f"cannot read {launch_file}: {error}") from error
    return {arg.get("name") for arg in root.findall("arg")}


def launch_command(
    launch_file: pathlib.Path, declared: set[str], port: int, run_dir: pathlib.Path, config: ScenarioConfig
) -> list[str]:
    """The roslaunch command line of a run; ``declared`` are the launch file's arguments."""
    times = ", ".join(str(t) for t in config.scaled_snapshot_times())
    command = [
        "roslaunch",
        "-p",
        str(port),
        str(launch_file),
        f"seed:={config.seed}",
        f"duration:={config.duration}",
        f"out_dir:={run_dir}",
        f"snapshot_times:=[{times}]",
        f"snapshots:={'true' if config.snapshots else 'false'}",
    ]
    if not config.camera and "camera" in declared:
        command.append("camera:=false")
    if config.snapshots and "real_time_factor" in declared:
        command.append(f"real_time_factor:={config.snapshot_real_time_factor}")
    elif config.real_time_factor > 0 and "real_time_factor" in declared:
        command.append(f"real_time_factor:={config.real_time_factor}")
    return command


def _interrupt(signum, frame) -> None:
    """SIGTERM ends a scenario the way Ctrl-C does: the run is stopped, not orphaned."""
    raise KeyboardInterrupt


def collect_run(
    config: ScenarioConfig,
    run_dir: pathlib.Path,
    timeout: float | None = None,
    show_progress: bool = True,
    quiet: bool = False,
) -> tuple[int, dict]:
    """One collection run into ``run_dir`` (which exists): roslaunch on a master of its
    own, then ``summary.json``. Returns the exit status (0 ok, 1 failed, 130 interrupted)
    and the summary. ``show_progress`` follows /clock from this process (one rospy node
    per process: off when runs go in parallel)."""
    root = repo_root()
    port = free_port()
    env = ros_environment(port, run_dir)
    launch_file = root / "launch" / "scenario.launch"
    runner = LaunchRunner(
        launch_command(launch_file, launch_arguments(launch_file), port, run_dir, config),
        env,
        run_dir / "roslaunch.log",
        timeout if timeout is not None else config.wall_timeout(),
        config.shutdown_grace,
    )
    say = (lambda *a, **k: None) if quiet else print
    say(f"ssma collect: seed {config.seed}, {config.duration:g} s of sim time -> {run_dir}")
    say(f"ssma collect: roslaunch on port {port}, log {run_dir / 'roslaunch.log'}")
    started = datetime.datetime.now().isoformat(timespec="seconds")
    clock = ClockWatcher(env) if show_progress else None
    progress = Progress(config.duration) if show_progress else None

    def tick() -> None:
        nonlocal clock
        if clock is None:
            return
        try:
            if clock.try_start():
                progress.update(clock.sim_time)
        except Exception as error:  # the progress display must never end the run
            print(f"ssma collect: no progress display: {error}", file=sys.stderr)
            clock = None

    interrupted = False
    previous_sigterm = None
    if threading.current_thread() is threading.main_thread():
        previous_sigterm = signal.signal(signal.SIGTERM, _interrupt)
    runner.start()
    try:
        result = runner.wait(tick)
    except KeyboardInterrupt:
        interrupted = True
        print("\nssma collect: interrupted; stopping the run", file=sys.stderr)
        # A second Ctrl-C must not leave roslaunch running without us.
        previous_sigint = None
        if threading.current_thread() is threading.main_thread():
            previous_sigint = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            runner.stop()
        finally:
            if previous_sigint is not None:
                signal.signal(signal.SIGINT, previous_sigint)
        result = runner.result()
    except BaseException:
        runner.stop()
        raise
    finally:
        if previous_sigterm is not None:
            signal.signal(signal.SIGTERM, previous_sigterm)
        if progress is not None:
            progress.close()
        if clock is not None:
            clock.stop()

    sim, error = summarize_run(root, run_dir)
    stats_path = run_dir / "sim_stats.json"
    try:
        sim_stats = read_stats(stats_path) if stats_path.is_file() else None
    except SummaryError as stats_error:
        sim_stats, error = None, error or str(stats_error)
    snapshots = sorted(p.name for p in (run_dir / "snapshots").glob("*.png"))
    collection = collection_record(run_dir, sim_stats)
    summary = {
        "sim": sim,
        "seed": config.seed,
        "duration_s": config.duration,
        **git_state(root),
        "sim_stats": sim_stats,
        "collection": collection,
        "snapshots": snapshots,
        "run": {
            "started": started,
            "roslaunch_returncode": result.returncode,
            "timed_out": result.timed_out,
            "interrupted": interrupted,
            "wall_time_s": round(result.wall_time_s, 1),
            "error": error,
        },
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not quiet:
        print(json.dumps(sim, indent=2) if sim is not None else f"ssma collect: {error}")
    if result.timed_out:
        print(f"ssma collect: {run_dir.name}: the run took longer than {runner.timeout:.0f} s and was stopped")
    if sim_stats is None:
        print(f"ssma collect: {run_dir.name}: the simulator wrote no stats (did it crash? see roslaunch.log)")
    if collection["lost_messages"]:
        print(f"ssma collect: {run_dir.name}: {collection['lost_messages']} messages missing from the bag: {collection['lost_by_topic']}")
    if collection["reproducible"] is False:
        print(f"ssma collect: {run_dir.name}: the simulator ran without its driver for a while: this run will not repeat exactly")
    if interrupted:
        return 130, summary
    ok = sim is not None and not result.timed_out and result.returncode == 0
    return (0 if ok else 1), summary


def run_scenario(
    config: ScenarioConfig,
    results: pathlib.Path | None = None,
    timeout: float | None = None,
) -> int:
    """``ssma collect``: one run in a new ``results/<time>-seed<N>/``, ``latest`` pointed at it."""
    root = repo_root()
    results = (results or root / "results").resolve()
    run_dir = make_run_dir(results, config.seed, datetime.datetime.now())
    point_latest(results, run_dir)
    code, _ = collect_run(config, run_dir, timeout)
    print(f"ssma collect: results in {run_dir} ({results / 'latest'})")
    return code


def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = ScenarioConfig()
    parser.add_argument("--seed", type=int, default=defaults.seed, help="world and driver seed")
    length = parser.add_mutually_exclusive_group()
    length.add_argument(
        "--duration",
        type=float,
        default=defaults.duration,
        metavar="S",
        help=f"seconds of sim time (default {defaults.duration:g})",
    )
    length.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_DURATION:g} s of sim time, snapshot times scaled to match",
    )
    parser.add_argument(
        "--out",
        type=pathlib.Path,
        metavar="DIR",
        help="folder of the run folders and of 'latest' (default: the repository's results/)",
    )
    parser.add_argument("--no-snapshots", action="store_true", help="no rviz snapshots")
    parser.add_argument(
        "--timeout",
        type=float,
        metavar="S",
        help=f"wall-clock limit of the run (default: startup allowance + duration / {defaults.min_real_time_factor:g})",
    )


def run(args: argparse.Namespace) -> int:
    if not args.quick and args.duration <= 0:
        print("ssma collect: --duration must be > 0", file=sys.stderr)
        return 2
    config = ScenarioConfig(
        seed=args.seed,
        duration=QUICK_DURATION if args.quick else args.duration,
        snapshots=not args.no_snapshots,
    )
    try:
        return run_scenario(config, args.out, args.timeout)
    except RuntimeError as error:
        print(f"ssma collect: {error}", file=sys.stderr)
        return 2
