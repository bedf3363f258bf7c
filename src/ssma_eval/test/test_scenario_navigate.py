"""Tests of the navigate stage's ROS-free parts: its steps, the arms pooled, the targets, the plot
and the report section (ssma_eval.scenario_navigate, navigate.arm_figures)."""

import json
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_eval import cli  # noqa: E402
from ssma_eval.navigate import arm_figures, track_of  # noqa: E402
from ssma_eval.scenario_navigate import (  # noqa: E402
    NavigateStageConfig,
    navigate_steps,
    navigation_summary,
    plot_navigation,
    verdicts,
)
from ssma_eval.scenario_report import navigate_section  # noqa: E402


def a_goal(pair, result, path_m, time_s, traction=0, torque=0):
    return {
        "pair": pair,
        "result": result,
        "path_m": path_m,
        "time_s": time_s,
        "nogo": {"traction": traction, "torque": torque},
        "start_x": 0.0,
        "start_y": 0.0,
        "goal_x": 40.0,
        "goal_y": 10.0,
        "track": [[0.0, 0.0], [20.0, 5.0], [path_m / 2, 10.0]],
    }


def write_run(folder, arm, seed, goals, **extra):
    d = folder / f"{arm}-{seed}"
    d.mkdir(parents=True)
    record = {"arm": arm, "world_seed": seed, "obstacles": "ground_truth", "steep_mounds": 4, "goal_timeout_s": 150.0}
    record.update(extra)
    record.update({"wall_s": 10.0, "error": None, "goals": goals, "figures": arm_figures(goals)})
    (d / "navigate.json").write_text(json.dumps(record))


def test_steps_run_every_world_and_arm_then_the_summary(tmp_path):
    ck = {k: tmp_path / f"{k}.pt" for k in ("lstm", "extractor", "head")}
    steps = navigate_steps([31, 32], tmp_path / "nav", ck, NavigateStageConfig(pairs=3))
    assert [s[0] for s in steps] == ["navigate"] * 6 + ["navigate-summary"]
    assert [(s[2], s[4]) for s in steps[:-1]] == [(str(w), a) for w in (31, 32) for a in ("unaware", "oracle", "aware")]
    aware = [s for s in steps if "aware" in s]
    assert all(f"--head={ck['head']}" in s and "--pairs" in s for s in aware)
    assert sum("--snapshot-time" in s for s in steps) == 1  # the aware arm's first world only
    assert "--lstm" not in " ".join(steps[0])  # the camera-less arms need no checkpoint
    for argv in (steps[0], aware[-1], steps[-1]):  # every step parses as its subcommand
        args = cli.build_parser(argv[0]).parse_args(argv)
        assert callable(args.run)


def test_arm_figures_count_every_goal_and_time_only_the_reached():
    goals = [a_goal(0, "reached", 50.0, 40.0), a_goal(1, "aborted", 150.0, 90.0, traction=3, torque=1)]
    f = arm_figures(goals)
    assert (f["goals"], f["goals_reached"], f["goals_reached_pct"]) == (2, 1, 50.0)
    assert f["km"] == 0.2 and f["nogo_per_km"] == 20.0
    assert f["nogo_per_km_by_cause"] == {"traction": 15.0, "torque": 5.0}
    assert (f["time_s"], f["path_m"]) == (40.0, 50.0)
    empty = arm_figures([])
    assert empty["goals_reached_pct"] is None and empty["nogo_per_km"] is None and empty["time_s"] is None


def test_track_is_thinned_and_keeps_its_ends():
    xy = np.stack([np.linspace(0, 10, 101), np.zeros(101)], axis=1)
    t = track_of(xy, 1.0)
    assert t[0] == [0.0, 0.0] and t[-1] == [10.0, 0.0] and len(t) == 11
    assert track_of(np.zeros((0, 2))) == []
    teleported = np.concatenate([[[50.0, 50.0]], xy])  # where the last goal ended, then the reset
    assert track_of(teleported, 1.0) == t


def test_summary_pools_the_worlds_and_judges_the_targets(tmp_path):
    for seed in (31, 32):
        write_run(
            tmp_path, "unaware", seed, [a_goal(0, "reached", 50, 40.0, traction=2), a_goal(1, "aborted", 50, 90, 3)]
        )
        write_run(tmp_path, "oracle", seed, [a_goal(0, "reached", 60, 50.0), a_goal(1, "reached", 60, 50)])
        write_run(tmp_path, "aware", seed, [a_goal(0, "reached", 60, 48.0), a_goal(1, "reached", 70, 60, traction=1)])
    s = navigation_summary(tmp_path)
    assert set(s) >= {"unaware", "oracle", "aware", "targets"}
    u, o, a = s["unaware"], s["oracle"], s["aware"]
    assert (u["goals"], u["goals_reached"], u["nogo_per_km"]) == (4, 2, 50.0)  # 10 events over 0.2 km
    assert (o["goals_reached_pct"], o["nogo_per_km"]) == (100.0, 0.0)
    assert a["nogo_per_km"] == pytest.approx(2 / 0.26, abs=0.01)
    assert set(u["worlds"]) == {"31", "32"} and u["wall_s"] == 20.0
    assert a["time_ratio_to_unaware"] == pytest.approx(48.0 / 40.0)  # pair 0 of both worlds: both reached
    t = s["targets"]
    assert t["nogo_reduction_pct"]["met"] and t["nogo_reduction_pct"]["value"] == pytest.approx(84.6, abs=0.1)
    assert t["goals_reached_pct"]["met"] and t["time_ratio"]["met"]
    assert t["oracle_margin"]["met"] is False  # the oracle had none: 25 % of 0 allows none
    assert (s["world_seeds"], s["pairs_per_world"], s["obstacles"]) == ([31, 32], 2, ["ground_truth"])
    assert navigation_summary(tmp_path / "none") is None


def test_targets_not_measurable_without_the_arms():
    t = verdicts({"aware": {"nogo_per_km": 1.0, "goals_reached_pct": 100.0}, "unaware": {"nogo_per_km": 0.0}})
    assert t["nogo_reduction_pct"]["met"] is None and t["time_ratio"]["met"] is None
    assert t["oracle_margin"]["met"] is None


def test_plot_and_report_section(tmp_path):
    write_run(tmp_path / "navigate", "unaware", 31, [a_goal(0, "aborted", 30, 90, traction=2)])
    write_run(tmp_path / "navigate", "aware", 31, [a_goal(0, "reached", 60, 48.0)], map_memory="world")
    s = navigation_summary(tmp_path / "navigate")
    assert s["aware"]["map_memory"] == ["world"]
    png = plot_navigation(tmp_path / "navigate", s, tmp_path / "navigate" / "navigation.png")
    assert png.is_file() and png.stat().st_size > 10000
    text = "\n".join(navigate_section(tmp_path, s))
    assert "| unaware | 0/1 | 0.0 | 66.67 |" in text and "| aware | 1/1 | 100.0 | 0.00 |" in text
    assert "navigate/navigation.png" in text and "not measurable" in text
    assert "cleared at a world's first goal, then kept over its goals" in text
    assert navigate_section(tmp_path, None)[-1].startswith("Not produced")


def test_record_planning_asks_the_launch_file_for_its_bag(tmp_path):
    # --record-planning: navigate.launch's planning_bag (costmaps and plans), which it declares.
    from ssma_eval.navigate import NavigateConfig, launch_command

    root = pathlib.Path(__file__).resolve().parents[3]
    plain = launch_command(root, 1, tmp_path, NavigateConfig())
    assert not any(a.startswith("planning_bag:=") for a in plain)
    cmd = launch_command(root, 1, tmp_path, NavigateConfig(record_planning=True))
    assert f"planning_bag:={tmp_path / 'planning.bag'}" in cmd
    launch = (root / "launch" / "navigate.launch").read_text()
    assert '<arg name="planning_bag" default=""/>' in launch
    args = cli.build_parser("navigate").parse_args(["navigate", "--out", str(tmp_path), "--record-planning"])
    assert args.record_planning


@pytest.mark.parametrize("memory, cleared", [("world", [0]), ("goal", [0, 1, 2])])
def test_the_aware_map_is_cleared_at_the_first_goal_and_kept_over_the_world_unless_asked(
    monkeypatch, tmp_path, memory, cleared
):
    # --map-memory: the reset of every goal clears the aware arm's map with "goal", only the
    # first's with "world" (the default); the camera-less arms have no map to clear.
    from types import SimpleNamespace

    from ssma_eval.navigate import Driver, NavigateConfig, main_config
    from ssma_eval.navigate_pairs import Pair

    for key in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOSTNAME"):  # restored after the test
        monkeypatch.setenv(key, "http://127.0.0.1:1" if key == "ROS_MASTER_URI" else "127.0.0.1")
    env = {"ROS_MASTER_URI": "http://127.0.0.1:1", "ROS_IP": "127.0.0.1", "ROS_HOSTNAME": "127.0.0.1"}
    pair = Pair(0.0, 0.0, 0.0, 40.0, 0.0, 5.0)
    for aware in (True, False):
        driver = Driver(env, aware, memory == "goal")
        goal, calls = [0], []
        driver._reset = lambda **kw: SimpleNamespace(success=True, message="")
        driver._clear = lambda goal=goal, calls=calls: calls.append(goal[0])
        for i in range(3):
            goal[0] = i
            assert driver.reset(pair, None, first=i == 0) == ""
        assert calls == (cleared if aware else [])
    assert NavigateConfig().map_memory == "world"
    args = cli.build_parser("navigate").parse_args(["navigate", "--out", str(tmp_path), "--map-memory", memory])
    assert main_config(args).map_memory == memory


def test_the_launch_command_names_absolute_paths(tmp_path, monkeypatch):
    """The nodes run in ROS_HOME: `ssma navigate --out runs/x` must not hand them runs/x (the
    sim wrote its ground truth under ~/.ros and the goals never came)."""
    from ssma_eval.navigate import NavigateConfig, launch_command

    monkeypatch.chdir(tmp_path)
    cmd = launch_command(pathlib.Path("/repo"), 1, pathlib.Path("runs/x"), NavigateConfig(arm="oracle"))
    paths = dict(a.split(":=", 1) for a in cmd if "runs/x" in a)
    assert paths["ground_truth_dir"] == str(tmp_path / "runs/x/ground_truth")
    assert paths["heights_dir"] == str(tmp_path / "runs/x/ground_truth")
    assert all(pathlib.Path(p).is_absolute() for p in paths.values()), paths


def test_a_snapshot_throttles_the_sim_only_until_it_is_taken():
    from ssma_eval.navigate import NavigateConfig, launch_command

    def args(**kw):
        cmd = launch_command(pathlib.Path("/repo"), 1, pathlib.Path("/o"), NavigateConfig(arm="aware", **kw))
        return dict(a.split(":=", 1) for a in cmd if ":=" in a)

    shot = args(snapshot_time=30.0)
    assert shot["real_time_factor"] == "2.0" and shot["snapshot_release_real_time_factor"] == "0.0"
    assert "snapshot_release_real_time_factor" not in args()  # no rviz, no throttle
    slow = args(snapshot_time=30.0, real_time_factor=1.0)  # already slower than rviz needs
    assert slow["real_time_factor"] == "1.0" and "snapshot_release_real_time_factor" not in slow
