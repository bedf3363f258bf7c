"""Tests of the scenario pipeline's ROS-free parts: configuration, stage bookkeeping, results, report."""

import argparse
import json
import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_eval import pipeline  # noqa: E402
from ssma_eval.pipeline import PipelineConfig, Stages, collect_results, recall_row, table2_markdown  # noqa: E402


def parse(*argv):
    parser = argparse.ArgumentParser()
    pipeline.add_arguments(parser)
    return pipeline.config_from_args(parser.parse_args(list(argv)))


def test_worlds_are_named_by_role_and_seed():
    cfg = PipelineConfig(train_seeds=(1, 2), proprio_seeds=(3,), ssl_seed=5, eval_seeds=(7,))
    assert cfg.worlds() == [("train-1", 1), ("train-2", 2), ("proprio-3", 3), ("ssl-5", 5), ("eval-7", 7)]


def test_each_role_gets_its_collection_run():
    cfg = PipelineConfig(duration=300.0, ssl_duration=600.0, proprio_real_time_factor=12.0)
    runs = {name: cfg.scenario(name, seed) for name, seed in cfg.worlds()}
    ssl, proprio, train, ev = runs["ssl-21"], runs["proprio-41"], runs["train-11"], runs["eval-31"]
    assert (ssl.seed, ssl.duration, ssl.snapshots, ssl.camera) == (21, 600.0, True, True)
    assert (proprio.duration, proprio.camera, proprio.snapshots, proprio.real_time_factor) == (
        300.0,
        False,
        False,
        12.0,
    )
    for run in (train, ev):
        assert (run.duration, run.camera, run.snapshots, run.real_time_factor) == (300.0, True, False, 0.0)
    assert not PipelineConfig(snapshots=False).scenario("ssl-21", 21).snapshots


def test_options_override_the_defaults_and_quick():
    assert parse() == PipelineConfig()
    quick = parse("--quick")
    assert quick.duration == quick.ssl_duration == 60.0 and len(quick.worlds()) == 3
    assert parse("--ssl-duration", "120").ssl_duration == 120.0 and PipelineConfig().ssl_duration == 600.0
    cfg = parse("--train-seeds", "3,4", "--eval-seeds", "9", "--ssl-seed", "8", "--jobs", "1", "--no-snapshots")
    assert (cfg.train_seeds, cfg.eval_seeds, cfg.ssl_seed, cfg.jobs, cfg.snapshots) == ((3, 4), (9,), 8, 1, False)
    assert parse("--quick", "--duration", "30").duration == 30.0


def test_a_world_seed_used_twice_is_refused():
    with pytest.raises(ValueError, match="used twice"):
        parse("--train-seeds", "3,4", "--eval-seeds", "4")
    with pytest.raises(ValueError, match="--duration"):
        parse("--duration", "0")
    with pytest.raises(ValueError, match="--ssl-duration"):
        parse("--ssl-duration", "-1")
    with pytest.raises(SystemExit):
        parse("--train-seeds", "a,b")


def test_recall_rows_from_every_metrics_layout():
    classes = {"low": {"recall": 90.0}, "medium": {"recall": 80.0}, "high": {"recall": 70.0}}
    seg = {"classes": classes, "mean_recall": 80}
    assert recall_row(seg) == {"low": 90.0, "medium": 80.0, "high": 70.0, "mean": 80.0}
    lstm = {"recall": {"low": 50.0, "medium": 60.0, "high": 70.0}, "mean_recall": 60.0}
    assert recall_row(lstm)["mean"] == 60.0
    flat = {"low": 1.0, "medium": 2.0, "high": 3.0}
    assert recall_row(flat) == {"low": 1.0, "medium": 2.0, "high": 3.0, "mean": 2.0}
    missing = {"classes": {"low": {"recall": 90.0}, "medium": {"recall": None}, "high": {"recall": 70.0}}}
    assert recall_row(missing)["mean"] == 80.0
    assert recall_row(None) is None and recall_row({"x": 1}) is None


def test_table2_has_the_papers_layout_and_values():
    table = table2_markdown({"weak": {"cnn": {"low": 1.0, "medium": 2.0, "high": 3.0, "mean": 2.0}}})
    lines = table.strip().splitlines()
    assert len(lines) == 2 + 4 and lines[-1].startswith("| **MEAN** |")
    assert "1.00 (78.17)" in lines[2] and "— (95.84)" in lines[2]  # ours, then the paper's
    assert "(94.61)" in lines[-1] and "(88.95)" in lines[-1]


def write(path: pathlib.Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))


def test_results_are_gathered_from_the_stage_outputs(tmp_path):
    write(tmp_path / "lstm/model/metrics.json", {"accuracy": 91.234, "recall": {"low": 90, "medium": 91, "high": 92}})
    seg = {"classes": {c: {"recall": 80.0} for c in ("low", "medium", "high")}, "mean_recall": 80.0}
    write(tmp_path / "cnn/metrics.json", {"full": seg, "weak": seg})
    write(tmp_path / "ssl/metrics.json", {"full": {"low": 95, "medium": 94, "high": 93}, "minutes_to_90pct": 3.5})
    write(tmp_path / "map/table3.json", {"cnn": {"mean": 0.1}, "lstm": {"mean": 0.05}, "combined": {"mean": 0.04}})
    out = collect_results(tmp_path)
    assert out["lstm"] == {"accuracy": 91.23, "recall": {"low": 90.0, "medium": 91.0, "high": 92.0, "mean": 91.0}}
    assert out["table2"]["full"]["cnn"]["mean"] == 80.0 and out["table2"]["full"]["combined"]["mean"] == 94.0
    assert out["table2"]["weak"]["lstm"] is None and out["table2"]["weak"]["combined"] is None
    assert out["ssl"] == {"minutes_to_90pct": 3.5}
    write(tmp_path / "ssl/metrics.json", {"minutes_to_90pct": {"weak": 2.0, "full": 3.0}})
    assert collect_results(tmp_path)["ssl"]["minutes_to_90pct"] == 2.0
    assert out["table3"]["combined"] == {"mean": 0.04}
    assert collect_results(tmp_path / "nothing") == {}


def test_stages_skip_without_inputs_and_record_failures(tmp_path, monkeypatch):
    monkeypatch.setenv("SSMA_ROOT", str(pathlib.Path(__file__).resolve().parents[3]))
    stages = Stages(PipelineConfig(), tmp_path)
    assert not stages.lstm() and stages.status["lstm"]["status"] == "skipped"
    assert not stages.map() and "checkpoints" in stages.status["map"]["reason"]
    # A real subcommand that fails (no such bag): its exit status and log are kept.
    assert not stages.command("dataset", ["dataset", str(tmp_path / "missing.bag"), "--out", str(tmp_path / "d")])
    failed = stages.status["dataset"]
    assert failed["status"] == "failed" and failed["exit"] != 0
    assert (tmp_path / "logs" / "dataset.log").read_text().startswith("$ ssma dataset")


def test_report_says_what_is_missing(tmp_path):
    summary = {
        "config": json.loads(json.dumps(PipelineConfig().__dict__)),
        "stages": {
            "collect": {"status": "ok", "wall_s": 10.0},
            "cnn": {"status": "skipped", "wall_s": 0, "reason": "r"},
        },
        "wall_time_s": 12.0,
        "worlds": {"train-11": {"seed": 11, "sim": {"distance_m": 100.0, "nogo_events": {"traction": 2}}}},
        "git_commit": "abc",
    }
    text = pipeline.write_report(tmp_path, summary).read_text()
    assert "| cnn | skipped | 0 | r |" in text
    assert "| train-11 | 11 | 100 | 2 |" in text
    assert text.count("Not produced") == 3  # Tables 1, 2 and 3


def test_report_says_what_the_bev_datasets_lost_to_gaps_of_the_odometry(tmp_path):
    bev = tmp_path / "bev"
    bev.mkdir()
    for name, count, seconds, frames in (("eval-31", 2, 4.4, 44), ("eval-32", 1, 1.0, 9)):
        meta = {"odometry_gaps": {"count": count, "total_s": seconds}, "frames_without_pose": frames}
        (bev / f"{name}.json").write_text(json.dumps(meta))
    (bev / "train-11.json").write_text(json.dumps({"odometry_gaps": {"count": 0, "total_s": 0.0}}))
    (bev / "train-12.json").write_text(json.dumps({"samples": 3}))  # written before the gaps were recorded
    row = {"low": 1.0, "medium": 2.0, "high": 3.0, "mean": 2.0}
    summary = {
        "config": json.loads(json.dumps(PipelineConfig().__dict__)),
        "stages": {},
        "wall_time_s": 1.0,
        "worlds": {},
        "table2": {m: {"cnn": row, "lstm": row, "combined": row} for m in ("weak", "full")},
    }
    text = pipeline.write_report(tmp_path, summary).read_text()
    assert "evaluation drives had 3 gaps of the recorded odometry longer than 0.5 s (5.4 s in all)" in text
    assert "53 camera frames had no pose (in them, or outside the odometry's span) and are not used" in text
    assert "the train drives: no gap of the recorded odometry" in text
    assert "takes the class under the cell's flat point" in text  # datasets that do not say: planar
    for name in ("eval-31", "eval-32"):
        meta = json.loads((bev / f"{name}.json").read_text())
        (bev / f"{name}.json").write_text(json.dumps({**meta, "masks": "terrain ray cast"}))
    text = pipeline.write_report(tmp_path, summary).read_text()
    assert "takes the class where the cell's camera ray meets the terrain" in text
    assert "at the footprint's planar place in each frame" in text  # train-ssl did not say: planar
    (tmp_path / "ssl").mkdir()
    (tmp_path / "ssl" / "metrics.json").write_text(json.dumps({"projection_config": {"camera_rays": True}}))
    text = pipeline.write_report(tmp_path, summary).read_text()
    assert "on the cells whose camera rays meet the footprint under the 6-DoF poses" in text
