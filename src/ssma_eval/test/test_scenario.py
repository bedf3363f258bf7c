"""Tests of the scenario runner's ROS-free parts: run folders, launch, timeouts."""

import datetime
import os
import pathlib
import signal
import sys
import time

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_eval import cli, scenario
from ssma_eval.launch_runner import LaunchRunner, descendants
from ssma_eval.scenario import (
    ScenarioConfig,
    launch_arguments,
    launch_command,
    make_run_dir,
    point_latest,
    ros_environment,
)

NOW = datetime.datetime(2024, 5, 17, 9, 3, 7)


def test_run_dirs_are_named_by_time_and_seed(tmp_path):
    first = make_run_dir(tmp_path / "results", 7, NOW)
    second = make_run_dir(tmp_path / "results", 7, NOW)
    assert first.name == "20240517-090307-seed7"
    assert second.name == "20240517-090307-seed7-2"
    assert first.is_dir() and second.is_dir()


def test_latest_is_a_relative_link_replaced_in_place(tmp_path):
    results = tmp_path / "results"
    first = make_run_dir(results, 1, NOW)
    latest = point_latest(results, first)
    assert os.readlink(latest) == first.name
    second = make_run_dir(results, 2, NOW)
    point_latest(results, second)
    assert os.readlink(latest) == second.name
    assert latest.resolve() == second.resolve()
    assert sorted(p.name for p in results.iterdir()) == [
        first.name,
        second.name,
        "latest",
    ]


def test_snapshot_times_and_timeout_scale_with_the_duration():
    assert ScenarioConfig().scaled_snapshot_times() == [20.0, 150.0, 290.0]
    assert ScenarioConfig(duration=60.0).scaled_snapshot_times() == [4.0, 30.0, 58.0]
    assert ScenarioConfig(duration=60.0).wall_timeout() == pytest.approx(180.0 + 240.0)


def test_launch_command_and_environment(tmp_path):
    launch = pathlib.Path("/repo/launch/scenario.launch")
    config = ScenarioConfig(seed=5, duration=60.0, snapshots=False)
    command = launch_command(launch, {"seed", "real_time_factor"}, 12345, tmp_path, config)
    assert command == [
        "roslaunch",
        "-p",
        "12345",
        "/repo/launch/scenario.launch",
        "seed:=5",
        "duration:=60.0",
        f"out_dir:={tmp_path}",
        "snapshot_times:=[4.0, 30.0, 58.0]",
        "snapshots:=false",
    ]
    env = ros_environment(12345, tmp_path)
    assert env["ROS_MASTER_URI"] == "http://127.0.0.1:12345"
    assert env["ROS_IP"] == env["ROS_HOSTNAME"] == "127.0.0.1"
    assert env["ROS_LOG_DIR"] == str(tmp_path / "logs")


def test_snapshots_throttle_the_sim_where_the_launch_file_allows(tmp_path):
    launch = tmp_path / "scenario.launch"
    launch.write_text(
        '<launch>\n  <arg name="seed" default="1"/>\n  <arg name="real_time_factor" default="0.0"/>\n'
        '  <group><arg name="inner" default="1"/></group>\n</launch>\n'
    )
    declared = launch_arguments(launch)
    assert declared == {"seed", "real_time_factor"}
    command = launch_command(launch, declared, 1, tmp_path, ScenarioConfig())
    assert command[-1] == "real_time_factor:=4.0"
    assert not any(
        a.startswith("real_time_factor") for a in launch_command(launch, {"seed"}, 1, tmp_path, ScenarioConfig())
    )
    # The repository's launch file parses, and takes every argument the scenario passes.
    repo_launch = pathlib.Path(__file__).resolve().parents[3] / "launch" / "scenario.launch"
    repo_args = launch_arguments(repo_launch)
    passed = {a.split(":=")[0] for a in launch_command(repo_launch, repo_args, 1, tmp_path, ScenarioConfig())[4:]}
    assert passed <= repo_args


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead; only its parent has not collected it yet.
    stat = pathlib.Path(f"/proc/{pid}/stat").read_text()
    return stat.rpartition(")")[2].split()[0] != "Z"


def test_timeout_ends_a_launch_that_ignores_sigint(tmp_path):
    # Like roslaunch with nodes in sessions of their own: a child in a new session
    # that ignores SIGINT too. Both must be gone after timeout + grace.
    script = tmp_path / "launch.sh"
    script.write_text(
        f"trap '' INT\nsetsid bash -c 'trap \"\" INT; echo $$ > {tmp_path}/child.pid; sleep 60' &\nsleep 60\n"
    )
    runner = LaunchRunner(["bash", str(script)], dict(os.environ), tmp_path / "log", timeout=1.0, grace=0.5)
    start = time.monotonic()
    runner.start()
    result = runner.wait(poll=0.1)
    elapsed = time.monotonic() - start
    assert result.timed_out
    assert result.returncode == -signal.SIGKILL
    assert 1.0 <= elapsed < 4.0
    child = int((tmp_path / "child.pid").read_text())
    deadline = time.monotonic() + 2.0
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(child)


def test_a_launch_that_ends_on_sigint_is_not_killed(tmp_path):
    script = tmp_path / "launch.sh"
    script.write_text("trap 'exit 3' INT\nwhile true; do sleep 0.05; done\n")
    runner = LaunchRunner(["bash", str(script)], dict(os.environ), tmp_path / "log", timeout=0.5, grace=5.0)
    runner.start()
    result = runner.wait(poll=0.1)
    assert result.timed_out and result.returncode == 3
    assert result.wall_time_s < 3.0


def test_launch_that_finishes_reports_its_code(tmp_path):
    ticks = []
    runner = LaunchRunner(
        ["bash", "-c", "echo hello; sleep 0.3; exit 4"],
        dict(os.environ),
        tmp_path / "log",
        timeout=10.0,
        grace=1.0,
    )
    runner.start()
    result = runner.wait(tick=lambda: ticks.append(1), poll=0.05)
    assert (result.returncode, result.timed_out) == (4, False)
    assert len(ticks) >= 3
    assert (tmp_path / "log").read_text() == "hello\n"


def test_descendants_finds_grandchildren(tmp_path):
    runner = LaunchRunner(
        ["bash", "-c", "bash -c 'sleep 30' & sleep 30"],
        dict(os.environ),
        tmp_path / "log",
        timeout=10.0,
        grace=1.0,
    )
    runner.start()
    try:

        def names():
            out = []
            for pid in descendants(runner.pid):
                try:
                    out.append(pathlib.Path(f"/proc/{pid}/comm").read_text().strip())
                except OSError:  # gone meanwhile
                    pass
            return out

        # A forked child is named "bash" until it has exec'd sleep, and the grandchild may not be
        # forked yet: wait for both, the name and the count.
        deadline = time.monotonic() + 5.0
        while not ("sleep" in (found := names()) and len(found) >= 2) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert "sleep" in found and len(found) >= 2, found
    finally:
        runner.stop()
    assert not runner.running()


def test_scenario_options(monkeypatch):
    seen = {}

    def fake_run_scenario(config, results, timeout):
        seen.update(config=config, results=results, timeout=timeout)
        return 0

    monkeypatch.setattr(scenario, "run_scenario", fake_run_scenario)
    assert cli.main(["collect", "--quick", "--seed", "3", "--no-snapshots"]) == 0
    assert seen["config"] == ScenarioConfig(seed=3, duration=60.0, snapshots=False)
    assert cli.main(["collect", "--duration", "120", "--out", "/tmp/x", "--timeout", "9"]) == 0
    assert seen["config"].duration == 120.0 and seen["config"].snapshots
    assert (str(seen["results"]), seen["timeout"]) == ("/tmp/x", 9.0)
    with pytest.raises(SystemExit):
        cli.main(["collect", "--quick", "--duration", "10"])
    assert cli.main(["collect", "--duration", "0"]) == 2


@pytest.mark.parametrize("command", [[], ["scenario"], ["collect"], ["summary"]])
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as done:
        cli.main([*command, "--help"])
    assert done.value.code == 0
    assert "usage: ssma" in capsys.readouterr().out
