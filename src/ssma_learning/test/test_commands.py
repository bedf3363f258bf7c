"""Tests of `ssma train-lstm` end to end on tiny synthetic datasets (a few seconds)."""

import argparse
import json
import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from test_datasets import sim_arrays, write_run  # noqa: E402

from ssma_learning import commands  # noqa: E402
from ssma_learning.checkpoint import load_checkpoint  # noqa: E402
from ssma_learning.datasets import SimSource, build_sim_dataset  # noqa: E402
from ssma_learning.features import SimFeatureConfig  # noqa: E402
from ssma_learning.labeling import LabelerConfig  # noqa: E402


@pytest.fixture(scope="module")
def csv_root(tmp_path_factory):
    """Two classes x 5 runs of 11 s (two 5 s partitions each), IMU 50 Hz, wheels 10 Hz;
    the classes differ by their level (current 2 A against 6 A, vibration)."""
    root = tmp_path_factory.mktemp("csv")
    for name, level in (("FIRM", 1.0), ("SOFT", 3.0)):
        for run in range(5):
            write_run(root / name, f"{run:02d}", imu_rate=50.0, pro_rate=10.0, duration=11.0, level=level)
    return root


def train(*argv: str) -> int:
    return commands.main([*argv, "--threads", "1", "--seed", "0"])


def test_kfold5_writes_metrics_figures_and_checkpoints(csv_root, tmp_path, capsys):
    out = tmp_path / "kfold"
    assert train("--csv-dataset", str(csv_root), "--protocol", "kfold5", "--out", str(out), "--epochs", "4") == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["accuracy"] == 100.0
    assert metrics["recall"] == {"FIRM": 100.0, "SOFT": 100.0}
    assert metrics["partitions"] == 20 and metrics["runs"] == 10 and metrics["rate"] == 50.0
    assert metrics["windows"] == 20 * 34  # (250 - 85) / 5 + 1 windows of 1.7 s every 0.1 s per partition
    assert len(metrics["folds"]) == 5
    for name in ("loss.png", "confusion.png", "confusion.md", "fold_4/metrics.json", "fold_4/loss.png"):
        assert (out / name).is_file(), name
    assert "| FIRM | 100.00 | 0.00 | 340 |" in (out / "confusion.md").read_text()
    classifier = load_checkpoint(out / "fold_0" / "checkpoint.pt")
    assert classifier.window == 85 and classifier.class_names == ("FIRM", "SOFT")
    assert classifier.feature_names[-1] == "velR"
    assert "accuracy 100.00 %" in capsys.readouterr().out


def test_by_run_with_the_paper_preset(csv_root, tmp_path):
    out = tmp_path / "byrun"
    argv = ["--csv-dataset", str(csv_root), "--protocol", "by-run", "--preset", "paper", "--out", str(out)]
    assert train(*argv, "--epochs", "1", "--max-folds", "2") == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["protocol"] == "by-run" and metrics["preset"] == "paper" and len(metrics["folds"]) == 2
    assert metrics["windows"] == 2 * 2 * 2 * 34  # 2 folds x 2 held-out runs x 2 partitions
    # The pooled figures are those of the folds' held-out windows together.
    folds = metrics["folds"]
    pooled = sum(f["accuracy"] * f["windows"] for f in folds) / sum(f["windows"] for f in folds)
    assert metrics["accuracy"] == pytest.approx(pooled)
    assert sum(map(sum, metrics["confusion"])) == metrics["windows"]
    assert metrics["epochs"] == 1


def test_simulator_dataset_by_world(tmp_path):
    sources = [SimSource(f"w{k}", lambda k=k: sim_arrays(stuck_at=3.0 + k), group=f"w{k}", seed=k) for k in range(3)]
    build_sim_dataset(sources, tmp_path / "data", LabelerConfig(), SimFeatureConfig(), log=lambda s: None)
    out = tmp_path / "sim"
    assert train("--dataset", str(tmp_path / "data"), "--out", str(out), "--epochs", "1") == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["groups"] == ["w0", "w1", "w2"] and len(metrics["folds"]) == 3
    assert metrics["windows"] == 45 and set(metrics["recall"]) == {"low", "medium", "high"}
    assert load_checkpoint(out / "fold_0" / "checkpoint.pt").window == 100


def test_errors_are_reported_not_raised(tmp_path, capsys):
    assert train("--csv-dataset", str(tmp_path / "none"), "--out", str(tmp_path / "o")) == 2
    assert "no dataset folder" in capsys.readouterr().err
    (tmp_path / "data").mkdir()
    assert train("--dataset", str(tmp_path / "data"), "--protocol", "kfold5", "--out", str(tmp_path / "o")) == 2
    assert "use --protocol by-run" in capsys.readouterr().err


def test_register_adds_the_subcommand():
    parser = argparse.ArgumentParser(prog="ssma")
    register_into = parser.add_subparsers(dest="command")
    sub = commands.register(register_into)
    args = parser.parse_args(["train-lstm", "--csv-dataset", "d", "--out", "o", "--epochs", "3"])
    assert args.run is commands.run and args.epochs == 3 and args.preset == "default" and args.protocol is None
    assert "--csv-dataset" in sub.format_help() and "kfold5" in sub.format_help()
    with pytest.raises(SystemExit):
        parser.parse_args(["train-lstm", "--csv-dataset", "d", "--dataset", "e", "--out", "o"])


def test_cli_style_module_interface():
    # ssma_eval.cli's COMMANDS take a module with add_arguments(parser) and run(args).
    parser = argparse.ArgumentParser()
    commands.add_arguments(parser)
    args = parser.parse_args(["--dataset", "d", "--out", "o"])
    assert args.dataset == pathlib.Path("d") and args.seed == 0 and args.threads == 2
