"""Tests of the scenario's vo stage: its steps, the camera height, summary.json's ``vo`` from
synthetic stage files, and the report's section. No simulator, no vo_run."""

import json
import math
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_eval import scenario_stages  # noqa: E402
from ssma_eval.scenario_report import vo_section, vo_verdicts, write_report  # noqa: E402
from ssma_eval.scenario_results import collect_results, vo_results  # noqa: E402
from ssma_eval.scenario_stages import PipelineConfig, Stages  # noqa: E402
from ssma_eval.scenario_vo import (  # noqa: E402
    VoStageConfig,
    camera_height,
    delete_frames,
    lost_frames,
    targets_met,
    vo_steps,
    vo_summary,
)
from ssma_learning.config import ConfigError  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[3]


def write(path: pathlib.Path, data) -> pathlib.Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def vo_stats(frames, initializing, lost, rejected, ms_mean, losses=0) -> dict:
    """vo_run's stats.json, as it writes it."""
    status = {"tracking": frames - initializing - lost - rejected, "still": 0}
    status.update(initializing=initializing, lost=lost, rejected=rejected)
    return {
        "frames": frames,
        "ms_mean": ms_mean,
        "ms_p95": 2 * ms_mean,
        "width": 320,
        "height": 240,
        "status": status,
        "tracking_losses": losses,
        "initialisations": losses + 1,
        "issues": {},
    }


def evaluation(path_m, se3_m, sim3_m, rpe_pct, drives=1) -> dict:
    """The ``total`` of a vo-eval (its keys as vo_eval writes them)."""
    return {
        "drives": drives,
        "path_m": path_m,
        "ape_se3_m": se3_m,
        "ape_se3_pct": 100 * se3_m / path_m,
        "ape_sim3_m": sim3_m,
        "ape_sim3_pct": 100 * sim3_m / path_m,
        "rpe_10m_pct": rpe_pct,
    }


def test_the_camera_height_is_the_mount_above_the_axle_plus_the_wheel_radius(tmp_path):
    assert camera_height(ROOT) == pytest.approx(0.78 + 0.17)  # config/sensors.yaml, config/vehicle.yaml
    write(tmp_path / "config/vehicle.yaml", "length: 1.0\nwidth: 0.6\nwheel_radius: 0.2\n")
    write(tmp_path / "config/sensors.yaml", "camera:\n  mount_z: 0.5\n")
    assert camera_height(tmp_path) == pytest.approx(0.7)
    write(tmp_path / "config/sensors.yaml", "camera:\n  mount_x: 0.5\n")
    with pytest.raises(ConfigError, match="camera/mount_z"):
        camera_height(tmp_path)


def test_steps_export_run_and_evaluate_each_drive_then_pool_them(tmp_path):
    worlds = [tmp_path / "worlds" / "eval-31", tmp_path / "worlds" / "eval-32"]
    out = tmp_path / "vo"
    steps = vo_steps(worlds, out, 0.95)
    assert [s[0] for s in steps] == ["vo-export", "vo", "vo-eval"] * 2 + ["vo-eval"]
    export, run, own = steps[:3]
    assert export == ["vo-export", "--bag", str(worlds[0] / "collect.bag"), "--out", str(out / "eval-31")]
    flags = dict(zip(run[1::2], run[2::2], strict=False))
    assert (flags["--camera-height"], flags["--scale"], flags["--images"]) == ("0.95", "ground", str(out / "eval-31"))
    assert run[-1] == "--quiet" and flags["--stats"] == str(out / "eval-31" / "stats.json")
    assert "--split-resets" in own and own[own.index("--json") + 1] == str(out / "eval-31" / "eval.json")
    pooled = steps[-1]
    assert "--split-resets" in pooled and pooled[pooled.index("--delta") + 1] == "10"
    assert [pooled[i + 1] for i, a in enumerate(pooled) if a == "--label"] == ["eval-31", "eval-32"]
    assert pooled[pooled.index("--plot") + 1] == str(out / "vo.png")
    assert pooled[pooled.index("--json") + 1] == str(out / "vo.json")
    assert vo_steps(worlds[:1], out, 1.2, VoStageConfig(scale="both"))[1][5:7] == ["--scale", "both"]


def test_summary_figures_are_summed_and_weighted_over_the_drives():
    drives = [
        ("eval-31", vo_stats(3000, 10, 5, 15, 8.0, losses=2), evaluation(400.0, 2.0, 1.0, 1.5, drives=3)),
        ("eval-32", vo_stats(1000, 20, 0, 0, 12.0), evaluation(100.0, 3.0, 0.2, 2.5)),
    ]
    total = evaluation(500.0, 2.5, 0.8, 1.8, drives=4)
    vo = vo_summary(drives, total)
    assert lost_frames(drives[0][1]) == 30  # initializing + lost + rejected, not still
    assert (vo["lost_frames"], vo["frames"], vo["lost_frames_pct"]) == (50, 4000, 1.25)
    assert vo["ms_per_frame"] == pytest.approx((3000 * 8.0 + 1000 * 12.0) / 4000)  # 9, not the plain mean 10
    assert (vo["tracking_losses"], vo["stretches"], vo["image_size"]) == (2, 4, [320, 240])
    # the pooled figures are vo-eval's (RMSE over every pose), not a mean of the drives'
    assert (vo["path_m"], vo["ape_se3_m"], vo["ape_se3_pct"], vo["ape_sim3_m"]) == (500.0, 2.5, 0.5, 0.8)
    assert (vo["ape_sim3_pct"], vo["rpe_10m_pct"]) == (0.16, 1.8)
    first, second = vo["drives"]
    assert first == {
        "world": "eval-31",
        "path_m": 400.0,
        "ape_se3_m": 2.0,
        "ape_se3_pct": 0.5,
        "ape_sim3_m": 1.0,
        "ape_sim3_pct": 0.25,
        "rpe_10m_pct": 1.5,
        "frames": 3000,
        "lost_frames": 30,
        "lost_frames_pct": 1.0,
        "ms_per_frame": 8.0,
        "tracking_losses": 2,
        "stretches": 3,
    }
    assert (second["world"], second["lost_frames_pct"], second["ape_se3_pct"]) == ("eval-32", 2.0, 3.0)
    met = targets_met(vo)
    assert met == {"ape_se3_pct": True, "ape_sim3_pct": True, "lost_frames_pct": False, "ms_per_frame": True}
    assert targets_met({"ape_se3_pct": 1.0})["ape_se3_pct"] is True and targets_met({})["ms_per_frame"] is None


def write_tum(path: pathlib.Path, t, xyz) -> pathlib.Path:
    rows = np.column_stack((t, xyz, np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))))
    return write(path, "".join(" ".join(f"{v:.9f}" for v in row) + "\n" for row in rows))


def arc(n: int, jump_at: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A quarter of a 20 m circle at 10 Hz (31.4 m), teleported 50 m at pose ``jump_at``."""
    a = 0.5 * math.pi * np.arange(n) / n
    xyz = np.column_stack((20 * np.cos(a), 20 * np.sin(a), np.full(n, 0.95)))
    if jump_at is not None:
        xyz[jump_at:, 0] += 50.0
    return 100.0 + 0.1 * np.arange(n), xyz


def test_summary_is_read_from_the_stages_files(tmp_path):
    """vo-eval's own files (evo on two synthetic drives, one with a reset) through vo_results."""
    pytest.importorskip("evo")
    from ssma_eval.vo_eval import evaluate, evaluate_many

    vo_dir, pairs = tmp_path / "vo", []
    for world, jump_at in (("eval-31", None), ("eval-32", 150)):
        t, xyz = arc(300, jump_at)
        d = vo_dir / world
        gt, est = write_tum(d / "groundtruth.txt", t, xyz), write_tum(d / "trajectory.txt", t, 1.02 * xyz)
        write(d / "eval.json", evaluate(est, gt, label=world, split_resets=True))
        write(d / "stats.json", vo_stats(300, 3, 0, 0, 5.0))
        (d / "image_0").mkdir()
        pairs.append((est, gt, world))
    write(vo_dir / "vo.json", evaluate_many(pairs, split_resets=True))
    write(vo_dir / "eval-33" / "stats.json", vo_stats(10, 0, 0, 0, 1.0))  # no eval.json: not a drive
    vo = collect_results(tmp_path)["vo"]
    assert vo == vo_results(vo_dir)
    assert [d["world"] for d in vo["drives"]] == ["eval-31", "eval-32"]
    assert [d["stretches"] for d in vo["drives"]] == [1, 2] and vo["stretches"] == 3  # the reset splits eval-32
    one, two = vo["drives"]
    assert one["path_m"] == pytest.approx(0.5 * math.pi * 20 * 299 / 300, abs=0.01)
    assert vo["path_m"] == pytest.approx(one["path_m"] + two["path_m"], abs=0.002)
    assert one["ape_sim3_m"] < 1e-3 < one["ape_se3_m"]  # 2 % too long: only Sim(3) takes the scale out
    assert (vo["frames"], vo["lost_frames"], vo["ms_per_frame"]) == (600, 6, 5.0)
    assert delete_frames(vo_dir) == 2 and not list(vo_dir.glob("*/image_0"))
    assert (vo_dir / "eval-31" / "groundtruth.txt").is_file()
    assert vo_results(tmp_path / "nothing") is None


def test_the_stage_skips_without_eval_worlds_and_runs_the_steps(tmp_path, monkeypatch):
    monkeypatch.setenv("SSMA_ROOT", str(ROOT))
    stages = Stages(PipelineConfig(), tmp_path)
    monkeypatch.setattr(scenario_stages, "vo_run_binary", lambda: "/bin/true")
    assert not stages.vo() and stages.status["vo"]["reason"] == "needs collected eval worlds"
    for world in ("eval-31", "eval-32", "train-11"):
        write(tmp_path / "worlds" / world / "collect.bag", "")
    calls = []

    def command(name, *steps):
        calls.append((name, steps))
        for step in steps:  # what vo-export leaves: the frames
            if step[0] == "vo-export":
                (pathlib.Path(step[-1]) / "image_0").mkdir(parents=True)
        return stages._record(name, "ok", 0.0)

    monkeypatch.setattr(stages, "command", command)
    assert stages.vo()
    ((name, steps),) = calls
    want = vo_steps(stages.worlds("eval"), tmp_path / "vo", 0.95, config_file=stages.root / "config" / "vo.yaml")
    assert name == "vo" and list(steps) == want
    assert ["--config", str(stages.root / "config" / "vo.yaml")] == steps[1][7:9]
    assert not list((tmp_path / "vo").glob("*/image_0"))  # deleted once the stage ran
    monkeypatch.setattr(scenario_stages, "vo_run_binary", lambda: str(tmp_path / "no_vo_run"))
    assert not stages.vo() and "not built" in stages.status["vo"]["reason"]


def test_targets_are_judged_on_the_pool_and_on_every_drive():
    """Pooling divides the RMSE by a longer path: 2 drives of 1.5 m RMSE over 100 m are 0.75 % pooled."""
    drives = [
        ("eval-31", vo_stats(1000, 0, 0, 0, 8.0), evaluation(100.0, 1.5, 0.2, 1.0)),
        ("eval-32", vo_stats(1000, 0, 20, 0, 12.0), evaluation(100.0, 1.5, 0.4, 1.0)),
    ]
    vo = vo_summary(drives, evaluation(200.0, 1.5, 0.32, 1.0, drives=2))
    assert vo["ape_se3_pct"] == 0.75 and vo["ms_per_frame"] == 10.0
    assert vo_verdicts(vo) == (
        "APE SE(3) **missed** (eval-31, eval-32), APE Sim(3) met, frames lost **missed** (eval-32), "
        "ms a frame **missed** (eval-32)"
    )
    vo = vo_summary(drives, evaluation(200.0, 2.2, 0.32, 1.0, drives=2))
    assert vo_verdicts(vo).startswith("APE SE(3) **missed** (all, eval-31, eval-32), ")
    assert vo_verdicts({"ape_se3_pct": 0.5}) == (
        "APE SE(3) met, APE Sim(3) not measured, frames lost not measured, ms a frame not measured"
    )


def test_the_report_tables_the_drives_against_the_targets(tmp_path):
    drives = [("eval-31", vo_stats(3000, 10, 5, 15, 8.0), evaluation(400.0, 2.0, 1.0, 1.5, drives=3))]
    vo = vo_summary(drives, evaluation(400.0, 2.0, 1.0, 1.5, drives=3))
    text = "\n".join(vo_section(tmp_path, vo))
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    assert rows[2] == "| eval-31 | 400 | 2.00 | 0.50 | 1.00 | 0.25 | 1.50 | 30 of 3000 | 1.00 | 8.00 |"
    assert rows[3].startswith("| **all** | 400 | 2.00 | 0.50 |")
    assert rows[4] == "| target | | | <= 1 | | <= 0.5 | | | <= 1 | <= 10 |"
    assert "Targets: APE SE(3) met, APE Sim(3) met, frames lost met, ms a frame met." in text  # 1.00 %: at the limit
    assert "(320x240)" in text and "(3 long enough" in text and "still the simulator's ground truth" in text
    assert "vo.png" not in text
    write(tmp_path / "vo" / "vo.png", "")
    assert "![visual odometry against the ground truth](vo/vo.png)" in "\n".join(vo_section(tmp_path, vo))
    assert vo_section(tmp_path, None)[-1].startswith("Not produced")
    summary = {"config": json.loads(json.dumps(PipelineConfig().__dict__)), "stages": {}, "wall_time_s": 1.0}
    report = write_report(tmp_path, {**summary, "vo": vo}).read_text()
    assert "## Visual odometry on the evaluation drives" in report and "| eval-31 | 400 |" in report
