"""Soak test of the online stack: does it run for hours without growing, slowing or breaking?

``ssma soak --hours H`` (``scripts/soak.sh H``) runs the full online stack on a master of
its own: sim_node with its camera and the driver in lockstep (launch/collect.launch, no
bag), proprio_node, ssl_node training online and map_node fusing both (launch/ssl.launch
with map:=true), with the LSTM and the feature extractor of a scenario run (``--run``,
default results/latest). A rospy node in this process samples, every ``--sample`` s of sim
time, each node's resident memory (by PID, from /proc) and the rates of the main topics
(messages per s of sim time over the last ``--window`` s), and every ``--save-every`` s it
saves the map (~save_map) and checks that the map and ssl_node's latest autosave load.

At the end it prints a table and writes ``soak.json``. It passes (exit 0) when, for every
node, RSS grew less than ``--max-growth`` (10 %) from the sample at ``--settle`` s (10 min)
to the end, no node restarted (same PID throughout), every topic's rate over the last window
is within ``--rate-tolerance`` (5 %) of its nominal rate, and every save loaded.

map_node's memory holds the map, which grows while the vehicle explores a new part of the
world: its RSS at the end is judged against the line RSS = a + b x explored area ("explored
area m2" on its /diagnostics, sampled with the RSS) fitted over the samples from --settle to
half the run, at the end's area: memory that grows with time and not with the map puts the
RSS above the line. (Net of the octree's own memoryUsage() it still grows with the area:
15-16 kB per m² explored in the 2-hour run of session 12, docs/experiments.md.) The table
gives the line, the area and the tree's memory. Each sample also records every node's CPU
seconds (``cpu_s``, utime + stime), and each printed line the CPU share of every node since
the previous sample. ``ssma soak --evaluate soak.json`` judges a finished run again.

The verdict (the nodes and topics watched, ``SoakConfig``, ``evaluate``, ``table``) is in
:mod:`ssma_eval.soak_verdict`; its names are importable from here too.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import subprocess
import sys
import threading
import time

from ssma_eval.launch_runner import LaunchRunner
from ssma_eval.paths import repo_root
from ssma_eval.scenario import free_port, ros_environment
from ssma_eval.soak_verdict import MAP_KEYS, MAP_NODE, NODES, TOPICS, SoakConfig, cpu_shares, evaluate, table

#: Rates printed with each sample (all of TOPICS go to soak.json's samples).
RATES_PRINTED = ("/camera/image_raw", "/mobility/proprio", "/mobility/visual_probs")


def rss_kb(pid: int) -> int | None:
    """Resident memory of a process in kB (None when it is gone)."""
    try:
        for line in pathlib.Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process in s (None when it is gone)."""
    try:
        fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


class _Monitor:
    """The rospy side: sim time, topic counts (raw, not deserialized), node PIDs, saves."""

    def __init__(self, config: SoakConfig, out: pathlib.Path):
        import rospy
        from rosgraph_msgs.msg import Clock

        self.config, self.out = config, out
        self.lock = threading.Lock()
        self.sim_time = 0.0
        self.arrivals: dict[str, list[float]] = {t: [] for t in TOPICS}
        rospy.init_node("ssma_soak", anonymous=True, disable_signals=True, disable_rosout=True)
        from diagnostic_msgs.msg import DiagnosticArray

        self.map_values: dict[str, float] = {}
        rospy.Subscriber("/clock", Clock, self._on_clock, queue_size=10)
        rospy.Subscriber("/diagnostics", DiagnosticArray, self._on_diagnostics, queue_size=50)
        for topic in TOPICS:
            rospy.Subscriber(topic, rospy.AnyMsg, self._on_message, callback_args=topic, queue_size=100)

    def _on_clock(self, msg) -> None:
        with self.lock:
            self.sim_time = max(self.sim_time, msg.clock.to_sec())

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name.startswith(MAP_NODE + ":"):
                values = {MAP_KEYS[kv.key]: kv.value for kv in status.values if kv.key in MAP_KEYS}
                try:
                    values = {k: round(float(v), 2) for k, v in values.items()}
                except ValueError:
                    continue
                with self.lock:
                    self.map_values.update(values)

    def map_sample(self) -> dict[str, float]:
        with self.lock:
            return dict(self.map_values)

    def _on_message(self, _msg, topic: str) -> None:
        with self.lock:
            arrivals = self.arrivals[topic]
            arrivals.append(self.sim_time)
            horizon = self.sim_time - self.config.window - 10.0
            if arrivals[0] < horizon:
                del arrivals[: next(i for i, t in enumerate(arrivals) if t >= horizon)]

    def now(self) -> float:
        with self.lock:
            return self.sim_time

    def rates(self) -> dict[str, float]:
        with self.lock:
            t1 = self.sim_time
            t0 = t1 - self.config.window
            return {topic: sum(1 for t in a if t0 < t <= t1) / self.config.window for topic, a in self.arrivals.items()}

    @staticmethod
    def pids() -> dict[str, int | None]:
        import rosgraph
        import xmlrpc.client

        master = rosgraph.Master("/ssma_soak")
        out = {}
        for name in NODES:
            try:
                code, _, pid = xmlrpc.client.ServerProxy(master.lookupNode(name)).getPid("/ssma_soak")
                out[name] = pid if code == 1 else None
            except Exception:  # a node that is gone or restarting
                out[name] = None
        return out

    def save_and_check(self, index: int) -> dict:
        """~save_map, then the map files and ssl_node's autosave must load."""
        import rospy
        from std_srvs.srv import Trigger

        record = {"t": round(self.now(), 1), "ok": False}
        try:
            res = rospy.ServiceProxy("/map/save_map", Trigger)()
            record["map_saved"] = bool(res.success)
            record["map"] = check_map(self.out / "map.ot", self.out / "map.bt")
            record["checkpoint"] = check_checkpoint(self.out / "ssl.pt")
            record["ok"] = res.success and record["map"] == "ok" and record["checkpoint"] == "ok"
        except Exception as error:
            record["error"] = f"{type(error).__name__}: {error}"
        return record


def check_map(ot: pathlib.Path, bt: pathlib.Path, timeout: float = 60.0) -> str:
    """"ok", or why a saved map does not load: the .bt by OctoMap's own tool, the .ot (with
    the classes) by a second map_node told to load it, in a namespace of its own: it refuses a
    bad file at start-up (and exits), and offers its services only once the file is loaded."""
    import rosgraph
    import rosservice

    if not ot.is_file() or not bt.is_file():
        return f"missing {ot.name} or {bt.name}"
    copy = bt.with_name(bt.stem + ".check.bt")
    tool = subprocess.run(["convert_octree", str(bt), str(copy)], capture_output=True, text=True)
    copy.unlink(missing_ok=True)
    if tool.returncode != 0:
        return f"{bt.name}: convert_octree: {(tool.stderr or tool.stdout).strip()[-200:]}"
    proc = subprocess.Popen(
        ["rosrun", "ssma_map", "map_node", "__ns:=/soak_check", f"_load_path:={ot}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                return f"{ot.name}: map_node refused it: {proc.stdout.read().strip()[-300:]}"
            try:
                if rosservice.get_service_uri("/soak_check/map/save_map"):
                    return "ok"
            except (rosservice.ROSServiceIOException, rosgraph.MasterException):
                pass
            time.sleep(0.5)
        return f"{ot.name}: map_node did not come up with it in {timeout:.0f} s"
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def check_checkpoint(path: pathlib.Path) -> str:
    if not path.is_file():
        return f"no autosave at {path}"
    from ssma_learning.seg_train import load_segmenter

    try:
        load_segmenter(path)
    except Exception as error:
        return f"{path.name}: {error}"
    return "ok"


def launch_command(port: int, out: pathlib.Path, run: pathlib.Path, config: SoakConfig) -> list[str]:
    return [
        "roslaunch",
        "-p",
        str(port),
        str(repo_root() / "launch" / "soak.launch"),
        f"seed:={config.seed}",
        f"duration:={config.hours * 3600.0 + 60.0}",
        f"real_time_factor:={config.real_time_factor}",
        f"out_dir:={out}",
        f"lstm:={run / 'lstm' / 'model' / 'fold_0' / 'checkpoint.pt'}",
        f"extractor:={run / 'cnn' / 'checkpoint.pt'}",
    ]


def run_soak(config: SoakConfig, run: pathlib.Path, out: pathlib.Path) -> int:
    for ckpt in (run / "lstm" / "model" / "fold_0" / "checkpoint.pt", run / "cnn" / "checkpoint.pt"):
        if not ckpt.is_file():
            print(f"ssma soak: no {ckpt} (run 'make scenario' first, or pass --run)", file=sys.stderr)
            return 2
    out.mkdir(parents=True, exist_ok=True)
    port = free_port()
    env = ros_environment(port, out)
    duration = config.hours * 3600.0
    runner = LaunchRunner(
        launch_command(port, out, run, config), env, out / "roslaunch.log", 600.0 + 3.0 * duration / config.real_time_factor, 30.0
    )
    for key in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOSTNAME"):
        os.environ[key] = env[key]
    print(f"ssma soak: {config.hours:g} h of sim time at {config.real_time_factor:g}x -> {out} (log {out / 'roslaunch.log'})")
    wall0 = time.monotonic()
    runner.start()
    samples, saves = [], []
    try:
        import rosgraph

        deadline = time.monotonic() + 120.0
        while True:
            try:
                rosgraph.Master("/ssma_soak").getPid()
                break
            except OSError:
                if time.monotonic() > deadline or not runner.running():
                    print("ssma soak: the master did not come up", file=sys.stderr)
                    return 1
                time.sleep(0.5)
        monitor = _Monitor(config, out)
        next_sample, next_save = config.sample, config.save_every
        while runner.running():
            t = monitor.now()
            if t >= next_sample:
                pids = monitor.pids()
                nodes = {n: (p, rss_kb(p) if p else None) for n, p in pids.items()}
                cpu = {n: cpu_seconds(p) if p else None for n, p in pids.items()}
                samples.append({"t": round(t, 1), "wall": round(time.monotonic() - wall0, 1), "nodes": nodes, "map": monitor.map_sample(), "cpu_s": cpu})
                rates = monitor.rates()
                samples[-1]["rates"] = {topic: round(hz, 2) for topic, hz in rates.items()}  # over the last window
                summary = ", ".join(f"{n} {(v[1] or 0) / 1024:.0f} MB" for n, v in samples[-1]["nodes"].items() if v)
                hz = ", ".join(f"{topic.rsplit('/', 1)[-1]} {rates[topic]:.2f}" for topic in RATES_PRINTED)
                print(f"ssma soak: {t / 3600:.2f} h: {summary}; Hz: {hz}; CPU {cpu_shares(samples)}", flush=True)
                next_sample += config.sample
            if t >= next_save:
                saves.append(monitor.save_and_check(len(saves)))
                print(f"ssma soak: save at {t:.0f} s: {'ok' if saves[-1]['ok'] else saves[-1]}", flush=True)
                next_save += config.save_every
            if t >= duration:
                break
            time.sleep(0.5)
        rates = monitor.rates()
        sim_s = monitor.now()
    finally:
        runner.stop()
    verdict = evaluate(samples, rates, saves, config)
    text = table(verdict, sim_s, time.monotonic() - wall0)
    print(text)
    report = {"config": dataclasses.asdict(config), "run": str(run), "sim_s": sim_s, "verdict": verdict, "samples": samples, "saves": saves}
    (out / "soak.json").write_text(json.dumps(report, indent=2) + "\n")
    (out / "soak.md").write_text(text + "\n")
    return 0 if verdict["ok"] else 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = SoakConfig()
    parser.add_argument("--hours", type=float, default=d.hours, help=f"hours of sim time (default {d.hours:g})")
    parser.add_argument("--real-time-factor", type=float, default=d.real_time_factor, help=f"of the simulator (default {d.real_time_factor:g})")
    parser.add_argument("--seed", type=int, default=d.seed, help=f"world seed (default {d.seed})")
    parser.add_argument(
        "--run",
        dest="scenario_run",
        type=pathlib.Path,
        metavar="RUN",
        help="scenario run with the LSTM and CNN checkpoints (default results/latest)",
    )
    parser.add_argument("--out", type=pathlib.Path, help="output folder (default results/soak-<time>)")
    parser.add_argument("--sample", type=float, default=d.sample, help=f"s of sim time between samples (default {d.sample:g})")
    parser.add_argument("--window", type=float, default=d.window, help=f"s of sim time of a rate (default {d.window:g})")
    parser.add_argument("--settle", type=float, default=d.settle, help=f"s of sim time before RSS growth counts (default {d.settle:g})")
    parser.add_argument("--save-every", type=float, default=d.save_every, help=f"s of sim time between save checks (default {d.save_every:g})")
    parser.add_argument(
        "--evaluate", type=pathlib.Path, metavar="SOAK_JSON", help="judge a finished run's soak.json again and print its table (runs nothing)"
    )


def evaluate_file(path: pathlib.Path) -> int:
    """The verdict of a finished run's soak.json by the current rules (its config, samples,
    final rates and saves); prints the table, exit 0 when it passes."""
    try:
        report = json.loads(path.read_text())
        config = SoakConfig(**report["config"])
        rates = {topic: t["hz"] for topic, t in report["verdict"]["topics"].items() if t["hz"] is not None}
        samples, saves = report["samples"], report["saves"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        print(f"ssma soak: {path}: not a soak.json ({type(error).__name__}: {error})", file=sys.stderr)
        return 2
    verdict = evaluate(samples, rates, saves, config)
    wall = samples[-1].get("wall", 0.0) if samples else 0.0
    print(table(verdict, report.get("sim_s", 0.0), wall))
    return 0 if verdict["ok"] else 1


def run(args: argparse.Namespace) -> int:
    if args.evaluate is not None:
        return evaluate_file(args.evaluate)
    try:
        config = SoakConfig(
            hours=args.hours,
            real_time_factor=args.real_time_factor,
            seed=args.seed,
            sample=args.sample,
            window=args.window,
            settle=args.settle,
            save_every=args.save_every,
        )
    except ValueError as error:
        print(f"ssma soak: {error}", file=sys.stderr)
        return 2
    root = repo_root()
    run_dir = (args.scenario_run or root / "results" / "latest").resolve()
    out = args.out or root / "results" / f"soak-{time.strftime('%Y%m%d-%H%M%S')}"
    return run_soak(config, run_dir, out.resolve())
