"""Tests of the models, trainer, checkpoints, reports and protocol splits (tiny, synthetic)."""

import pathlib
import sys

import numpy as np
import pytest
import torch

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_learning.checkpoint import CheckpointError, load_checkpoint, save_checkpoint  # noqa: E402
from ssma_learning.csv_logs import CsvDataset, Run  # noqa: E402
from ssma_learning.features import Normalization  # noqa: E402
from ssma_learning.lstm import ConvGRU, ConvGRUConfig, PaperLSTM, PaperLSTMConfig  # noqa: E402
from ssma_learning.presets import preset  # noqa: E402
from ssma_learning.protocols import by_run_splits, kfold_splits, partition_runs, stratified_folds  # noqa: E402
from ssma_learning.report import confusion_markdown, confusion_matrix, metrics  # noqa: E402
from ssma_learning.train import Trainer, TrainerConfig, class_weights, loss_fn  # noqa: E402
from ssma_learning.windowsets import ArrayWindows, CroppedPartitions, StridedPartitions  # noqa: E402


def tones(n: int, length: int = 40, seed: int = 0):
    """Windows of 3 channels whose class (0, 1, 2) is the frequency of channel 0, plus noise."""
    rng = np.random.default_rng(seed)
    labels = rng.integers(0, 3, n)
    t = np.arange(length)[None, :]
    phase = rng.uniform(0, 2 * np.pi, (n, 1))
    x = 0.3 * rng.standard_normal((n, length, 3))
    x[:, :, 0] += np.sin(2 * np.pi * (0.05 + 0.1 * labels[:, None]) * t + phase)
    return x.astype(np.float32), labels


def small_conv() -> ConvGRU:
    return ConvGRU(3, 3, ConvGRUConfig(channels=(16, 16), kernels=(5, 3), strides=(2, 2), hidden=16))


def fit(model, epochs=3, seed=0, **cfg):
    x, y = tones(240)
    trainer = Trainer(TrainerConfig(epochs=epochs, batch_size=32, seed=seed, threads=1, **cfg))
    history = trainer.fit(model, ArrayWindows(x, y), ArrayWindows(*tones(120, seed=1)))
    return trainer, history


def test_training_is_deterministic_for_a_seed():
    states = []
    for seed in (0, 0, 1):
        torch.manual_seed(seed)
        model = small_conv()
        fit(model, epochs=2, seed=seed)
        states.append(model.state_dict())
    assert all(torch.equal(states[0][k], states[1][k]) for k in states[0])
    assert not all(torch.equal(states[0][k], states[2][k]) for k in states[0])


def test_default_style_model_learns_separable_classes():
    torch.manual_seed(0)
    model = small_conv()
    trainer, history = fit(model, epochs=12, learning_rate=3e-3, schedule="onecycle", label_smoothing=0.1)
    assert history.test_accuracy[-1] >= 95.0
    assert history.train_loss[-1] < history.train_loss[0]
    assert len(history.test_loss) == 12


def test_paper_lstm_with_mae_loss_learns_levels():
    # Class = the mean level of channel 0 (-1, 0, 1) under unit noise. MAE on
    # probabilities learns slowly (its gradient vanishes on confident mistakes): the
    # loss falls from ~0.44 (uniform) and accuracy rises well above chance (33 %).
    def levels(n, seed):
        rng = np.random.default_rng(seed)
        y = rng.integers(0, 3, n)
        x = rng.standard_normal((n, 40, 3)).astype(np.float32)
        x[:, :, 0] += y[:, None] - 1.0
        return x, y

    torch.manual_seed(0)
    model = PaperLSTM(3, 3, PaperLSTMConfig())
    trainer = Trainer(TrainerConfig(epochs=8, batch_size=32, loss="mae", learning_rate=1e-3, threads=1))
    history = trainer.fit(model, ArrayWindows(*levels(240, 0)), ArrayWindows(*levels(120, 1)))
    assert history.train_loss[0] == pytest.approx(0.44, abs=0.01)
    assert history.train_loss[-1] < 0.3
    assert history.test_accuracy[-1] >= 60.0


def test_mae_and_class_weights_known_values():
    cfg = TrainerConfig(loss="mae")
    loss = loss_fn(torch.zeros(2, 3), torch.tensor([0, 2]), cfg, None)  # |1/3 - 1| + 2 x 1/3, over 3
    assert float(loss) == pytest.approx(4.0 / 9.0)
    weights = class_weights(np.array([0, 0, 0, 1]), 2, "balanced")
    np.testing.assert_allclose(weights.numpy(), [2.0 / 3.0, 2.0])  # mean 1 over the items
    sqrt = class_weights(np.array([0, 0, 0, 0, 1]), 2, "sqrt")
    assert float(sqrt[1] / sqrt[0]) == pytest.approx(2.0)
    assert class_weights(np.array([0, 1]), 2, "none") is None


def test_checkpoint_round_trip_and_errors(tmp_path):
    torch.manual_seed(0)
    model = small_conv()
    x, _ = tones(4)
    norm = Normalization(mean=np.array([0.1, 0.0, 0.0]), std=np.array([2.0, 1.0, 1.0]))
    cfg = ConvGRUConfig(channels=(16, 16), kernels=(5, 3), strides=(2, 2), hidden=16)
    path = save_checkpoint(tmp_path / "m.pt", model, "conv_gru", cfg, norm, ("a", "b", "c"), ("l", "m", "h"), 40)
    assert not list(tmp_path.glob("*.tmp"))
    loaded = load_checkpoint(path)
    model.eval()
    with torch.no_grad():
        expected = model(torch.from_numpy(norm.apply(x))).softmax(dim=1).numpy()
    np.testing.assert_allclose(loaded.predict_proba(x), expected, atol=1e-6)
    np.testing.assert_allclose(loaded.predict_proba(x[0]), expected[0], atol=1e-6)
    assert loaded.class_names == ("l", "m", "h") and loaded.window == 40

    with pytest.raises(CheckpointError, match="no checkpoint at"):
        load_checkpoint(tmp_path / "missing.pt")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[:200])
    with pytest.raises(CheckpointError, match="truncated.pt is not a readable checkpoint"):
        load_checkpoint(truncated)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": 1}, foreign)
    with pytest.raises(CheckpointError, match="foreign.pt is not an"):
        load_checkpoint(foreign)


def test_confusion_matrix_percent_of_rows_and_metrics():
    counts = confusion_matrix(np.array([0, 0, 0, 0, 1, 1]), np.array([0, 0, 0, 1, 1, 0]), 3)
    np.testing.assert_array_equal(counts, [[3, 1, 0], [1, 1, 0], [0, 0, 0]])
    m = metrics(counts, ("low", "medium", "high"))
    assert m["accuracy"] == pytest.approx(400.0 / 6.0)
    assert m["recall"] == {"low": 75.0, "medium": 50.0, "high": 0.0}
    assert m["mean_recall"] == pytest.approx(62.5)  # over the classes present
    table = confusion_markdown(counts, ("low", "medium", "high"))
    assert "| low | 75.00 | 25.00 | 0.00 | 4 |" in table


def test_window_sets_cut_partitions():
    parts = np.arange(2 * 50 * 1, dtype=np.float32).reshape(2, 50, 1)
    strided = StridedPartitions(parts, np.array([0, 1]), length=17, stride=10)
    assert len(strided) == 8 and strided.per_partition == 4  # starts 0, 10, 20, 30
    x, y = strided.batch(np.array([3, 4]), None)
    assert float(x[0, 0, 0]) == 30.0 and float(x[1, 0, 0]) == 50.0 and y.tolist() == [0, 1]
    crops = CroppedPartitions(parts, np.array([0, 1]), length=17, crops=3)
    assert len(crops) == 6 and crops.labels.tolist() == [0, 0, 0, 1, 1, 1]
    x, _ = crops.batch(np.array([0, 5]), None)
    assert float(x[0, 0, 0]) == 16.0 and float(x[1, 0, 0]) == 66.0  # the centre window
    x, _ = crops.batch(np.arange(6), np.random.default_rng(0))
    starts = x[:, 0, 0].numpy() - np.repeat([0.0, 50.0], 3)
    assert ((starts >= 0) & (starts <= 33)).all()


def csv_dataset(runs_per_class=(7, 5), seconds=12.0, rate=10.0) -> CsvDataset:
    runs = []
    for label, count in enumerate(runs_per_class):
        for r in range(count):
            t = np.arange(int(seconds * rate)) / rate
            runs.append(Run(label, f"C{label}/{r:02d}", t, np.full((t.size, 2), label, dtype=np.float32)))
    return CsvDataset(runs, ("C0", "C1"), ("f0", "f1"), rate, [])


def test_partitions_and_stratified_folds():
    parts = partition_runs(csv_dataset(), length=50)  # two whole 5 s partitions per 12 s run
    assert parts.x.shape == (24, 50, 2) and np.bincount(parts.labels).tolist() == [14, 10]
    folds = stratified_folds(parts.labels, 5, seed=0)
    assert sorted(np.concatenate(folds).tolist()) == list(range(24))
    for c, total in ((0, 14), (1, 10)):
        per_fold = [int((parts.labels[f] == c).sum()) for f in folds]
        assert sum(per_fold) == total and max(per_fold) - min(per_fold) <= 1
    for train, test in kfold_splits(parts, 5, seed=0):
        assert np.intersect1d(train, test).size == 0 and train.size + test.size == 24


def test_by_run_holds_whole_runs_out_and_tests_every_class():
    parts = partition_runs(csv_dataset(), length=50)
    for train, test in by_run_splits(parts, 5, seed=0):
        assert np.intersect1d(parts.runs[train], parts.runs[test]).size == 0
        assert set(parts.labels[test].tolist()) == {0, 1}


def test_presets():
    paper = preset("paper")
    assert (paper.model.hidden, paper.trainer.loss, paper.trainer.epochs, paper.trainer.batch_size) == (
        50,
        "mae",
        50,
        72,
    )
    assert preset("default", epochs=3, seed=7).trainer.epochs == 3
    with pytest.raises(ValueError, match="unknown preset"):
        preset("huge")
