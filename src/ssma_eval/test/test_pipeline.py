"""Tests of the scenario pipeline's ROS-free parts: configuration, stage bookkeeping, results, report."""

import argparse
import json
import pathlib
import re
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_eval import cli, pipeline  # noqa: E402
from ssma_eval.scenario_report import (  # noqa: E402
    label_words,
    mask_words,
    pose_gap_words,
    retrained_words,
    table2_markdown,
    vo_learning_verdicts,
    write_report,
)
from ssma_eval.scenario_results import (  # noqa: E402
    PoseGaps,
    collect_results,
    label_kind,
    mask_kind,
    pose_gaps,
    recall_row,
    retrain_kind,
)
from ssma_eval.scenario_stages import PipelineConfig, Stages  # noqa: E402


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


def test_the_learning_on_vo_poses_sits_beside_the_ground_truths(tmp_path):
    """table2_vo: Table 2's shape, the cnn and lstm columns the ground-truth run's (they use no
    pose), combined from ssl_vo; table3_vo from map_vo; the report sets both side by side with
    the verdicts of issue 18's targets."""
    seg = {"classes": {c: {"recall": 80.0} for c in ("low", "medium", "high")}, "mean_recall": 80.0}
    write(tmp_path / "cnn/metrics.json", {"full": seg, "weak": seg})
    write(tmp_path / "ssl/metrics.json", {"full": {"low": 95, "medium": 94, "high": 93}, "weak": seg})
    write(tmp_path / "ssl_vo/metrics.json", {"full": {"low": 93, "medium": 92, "high": 91}, "weak": seg})
    write(tmp_path / "map/table3.json", {"combined": {"low": 0.01, "medium": 0.02, "high": 0.03, "mean": 0.02}})
    write(tmp_path / "map_vo/table3.json", {"combined": {"low": 0.05, "medium": 0.06, "high": 0.07, "mean": 0.06}})
    figures = {"poses": 6000, "anchors": 3, "resets": 2, "path_m": 410.5, "position_rmse_m": 1.2, "position_max_m": 3.4}
    write(tmp_path / "poses_vo/ssl-21/poses.json", {**figures, "est": "x"})
    out = collect_results(tmp_path)
    assert out["table2_vo"]["full"]["cnn"] == out["table2"]["full"]["cnn"]
    assert out["table2_vo"]["full"]["combined"]["mean"] == 92.0 and out["table2"]["full"]["combined"]["mean"] == 94.0
    assert out["table3_vo"]["combined"]["mean"] == 0.06 and out["vo_poses"] == {"ssl-21": figures}
    summary = {"config": json.loads(json.dumps(PipelineConfig().__dict__)), "stages": {}, "wall_time_s": 1.0, **out}
    assert vo_learning_verdicts(summary) == {"table2_points": False, "table3_combined": False}
    text = write_report(tmp_path, summary).read_text()
    section = text[text.index("## The learning on visual odometry's poses") :]
    assert "| Table 2 combined, full masks (recall %) | 95.00 / 93.00 | 94.00 / 92.00" in section
    assert "| Table 3 combined map (error) | 0.010 / 0.050 |" in section
    assert "| ssl-21 | 410.5 | 3 (2) | 1.20 | 3.40 |" in section
    assert "not met" in section and "VO minus ground truth: weak +0.00, full -2.00" in section
    summary["table2_vo"]["full"]["combined"]["mean"] = 93.5
    summary["table3_vo"]["combined"]["mean"] = 0.05
    assert vo_learning_verdicts(summary) == {"table2_points": True, "table3_combined": True}
    del summary["table3_vo"]
    assert vo_learning_verdicts(summary)["table3_combined"] is None


def test_poses_choose_the_stages(tmp_path, monkeypatch):
    monkeypatch.setenv("SSMA_ROOT", str(pathlib.Path(__file__).resolve().parents[3]))
    assert parse().poses == "both" and parse("--poses", "vo").poses == "vo"
    with pytest.raises(SystemExit):
        parse("--poses", "slam")
    only_vo = Stages(PipelineConfig(poses="vo"), tmp_path)
    assert not only_vo.ssl() and "--poses vo" in only_vo.status["ssl"]["reason"]
    assert not only_vo.map() and "--poses vo" in only_vo.status["map"]["reason"]
    only_gt = Stages(PipelineConfig(poses="gt"), tmp_path)
    assert not only_gt.vo_learning() and only_gt.status["vo-learning"]["reason"] == "--poses gt"
    both = Stages(PipelineConfig(), tmp_path)
    assert not both.vo_learning() and "the ssl world" in both.status["vo-learning"]["reason"]


def test_stages_skip_without_inputs_and_record_failures(tmp_path, monkeypatch):
    monkeypatch.setenv("SSMA_ROOT", str(pathlib.Path(__file__).resolve().parents[3]))
    stages = Stages(PipelineConfig(), tmp_path)
    assert not stages.lstm() and stages.status["lstm"]["status"] == "skipped"
    assert not stages.map() and "checkpoints" in stages.status["map"]["reason"]
    assert not stages.vo() and "eval worlds" in stages.status["vo"]["reason"]
    assert not stages.navigate() and "lstm, extractor, head" in stages.status["navigate"]["reason"]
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
    text = write_report(tmp_path, summary).read_text()
    assert "| cnn | skipped | 0 | r |" in text
    assert "| train-11 | 11 | 100 | 2 |" in text
    assert text.count("Not produced") == 6  # Tables 1, 2 and 3, the visual odometry (alone, learning), the navigation


def test_the_pipeline_module_keeps_its_names_and_the_command():
    for name in pipeline.__all__:
        assert hasattr(pipeline, name), name
    assert (pipeline.PipelineConfig, pipeline.Stages) == (PipelineConfig, Stages)
    assert (pipeline.collect_results, pipeline.write_report) == (collect_results, write_report)
    args = cli.build_parser("scenario").parse_args(["scenario", "--quick", "--jobs", "1"])
    assert args.run is pipeline.run and pipeline.config_from_args(args).jobs == 1


def figures(text: str) -> list[str]:
    """The numbers in a text, in order."""
    return re.findall(r"\d+(?:\.\d+)?", text)


def gappy_bevs(run_dir: pathlib.Path) -> None:
    """Eval datasets with 2 + 1 gaps (4.4 + 1.0 s, 44 + 9 frames without pose); train ones without."""
    for name, count, seconds, frames in (("eval-31", 2, 4.4, 44), ("eval-32", 1, 1.0, 9)):
        meta = {"odometry_gaps": {"count": count, "total_s": seconds}, "frames_without_pose": frames}
        write(run_dir / "bev" / f"{name}.json", meta)
    write(run_dir / "bev" / "train-11.json", {"odometry_gaps": {"count": 0, "total_s": 0.0}, "frames_without_pose": 7})
    write(run_dir / "bev" / "train-12.json", {"samples": 3})  # written before the gaps were recorded


def test_pose_gaps_add_up_the_datasets_of_one_kind(tmp_path):
    gappy_bevs(tmp_path)
    assert pose_gaps(tmp_path, "eval") == PoseGaps(gaps=3, seconds=pytest.approx(5.4), frames=53, max_gap=0.5)
    assert pose_gaps(tmp_path, "train") == (0, 0.0, 7, 0.5)  # train-12 says nothing: adds nothing
    assert pose_gaps(tmp_path, "ssl") == (0, 0, 0, 0.5)  # no dataset: PoseTrack's default threshold
    write(tmp_path / "bev" / "eval-33.json", {"odometry_gaps": {"count": 1, "total_s": 2.0, "max_gap_s": 1.0}})
    assert pose_gaps(tmp_path, "eval") == (4, pytest.approx(7.4), 53, 1.0)  # the threshold the datasets say


def test_pose_gap_words_carry_the_figures():
    assert figures(pose_gap_words(PoseGaps(3, 5.44, 53, 0.5))) == ["3", "0.5", "5.4", "53"]
    assert figures(pose_gap_words(PoseGaps(1, 0.6, 2, 0.75))) == ["1", "0.75", "0.6", "2"]
    assert figures(pose_gap_words(PoseGaps(0, 0.0, 7, 0.5))) == ["0.5"]  # no gap: only the threshold


def test_mask_kind_is_the_evaluation_datasets_one(tmp_path):
    assert mask_kind(tmp_path) == "mixed"  # no evaluation dataset: neither
    write(tmp_path / "bev" / "eval-31.json", {})  # does not say: planar
    write(tmp_path / "bev" / "eval-32.json", {"masks": "planar"})
    write(tmp_path / "bev" / "train-11.json", {"masks": "terrain ray cast"})  # not an evaluation dataset
    assert mask_kind(tmp_path) == "planar"
    write(tmp_path / "bev" / "eval-31.json", {"masks": "terrain ray cast"})
    assert mask_kind(tmp_path) == "mixed"
    write(tmp_path / "bev" / "eval-32.json", {"masks": "terrain ray cast"})
    assert mask_kind(tmp_path) == "terrain ray cast"


def test_label_and_retrain_kinds_are_the_self_supervised_drives(tmp_path):
    assert (label_kind(tmp_path), retrain_kind(tmp_path)) == ("planar", "head")  # no metrics: runs before the options
    write(tmp_path / "ssl" / "metrics.json", {"projection_config": {"camera_rays": False}, "ssl_config": {}})
    assert (label_kind(tmp_path), retrain_kind(tmp_path)) == ("planar", "head")
    metrics = {"projection_config": {"camera_rays": True}, "ssl_config": {"retrain": "fuse"}}
    write(tmp_path / "ssl" / "metrics.json", metrics)
    assert (label_kind(tmp_path), retrain_kind(tmp_path)) == ("camera rays", "fuse")


def test_each_kind_has_words_of_its_own():
    masks = {k: mask_words(k) for k in ("terrain ray cast", "planar", "mixed")}
    assert len(set(masks.values())) == 3
    assert "6-DoF" in masks["terrain ray cast"] and "6-DoF" not in masks["planar"] and "flat" in masks["planar"]
    labels = {k: label_words(k) for k in ("camera rays", "planar")}
    assert len(set(labels.values())) == 2 and "6-DoF" in labels["camera rays"] and "planar" in labels["planar"]
    retrained = {k: retrained_words(k) for k in ("classifier", "fuse", "head", "other")}
    assert len(set(retrained.values())) == 4 and "'other'" in retrained["other"]


def test_report_words_the_figures_and_kinds_of_its_run(tmp_path):
    gappy_bevs(tmp_path)
    row = {"low": 1.0, "medium": 2.0, "high": 3.0, "mean": 2.0}
    summary = {
        "config": json.loads(json.dumps(PipelineConfig().__dict__)),
        "stages": {},
        "wall_time_s": 1.0,
        "worlds": {},
        "table2": {m: {"cnn": row, "lstm": row, "combined": row} for m in ("weak", "full")},
    }
    text = write_report(tmp_path, summary).read_text()
    (line,) = [line for line in text.splitlines() if "recorded odometry" in line]
    # frame spacing; the eval drives' gaps, threshold, seconds, frames; the train drives' threshold
    assert figures(line) == ["0.25", "3", "0.5", "5.4", "53", "0.5"] and "5.4 s" in line
    assert mask_words("planar") in text and label_words("planar") in text and retrained_words("head") in text
    for name in ("eval-31", "eval-32"):
        meta = json.loads((tmp_path / "bev" / f"{name}.json").read_text())
        write(tmp_path / "bev" / f"{name}.json", {**meta, "masks": "terrain ray cast"})
    metrics = {"projection_config": {"camera_rays": True}, "ssl_config": {"retrain": "fuse"}}
    write(tmp_path / "ssl" / "metrics.json", metrics)
    text = write_report(tmp_path, summary).read_text()
    assert mask_words("terrain ray cast") in text and mask_words("planar") not in text
    assert label_words("camera rays") in text and label_words("planar") not in text
    assert retrained_words("fuse") in text and retrained_words("head") not in text
