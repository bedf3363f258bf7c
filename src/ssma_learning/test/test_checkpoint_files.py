"""Checkpoint files: every damaged or foreign file is refused with its path and what is wrong,
and a writer killed (SIGKILL) at random points of a save leaves the previous file whole."""

import os
import pathlib
import random
import signal
import sys
import time

import numpy as np
import pytest
import torch

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_learning.bev import BevConfig  # noqa: E402
from ssma_learning.checkpoint import CheckpointError, load_checkpoint, save_checkpoint  # noqa: E402
from ssma_learning.features import Normalization  # noqa: E402
from ssma_learning.lstm import PaperLSTMConfig, build_model  # noqa: E402
from ssma_learning.seg_train import SegCheckpointError, load_segmenter, save_segmenter  # noqa: E402
from ssma_learning.segmentation import MobileNetSegmenter, SegmentationConfig  # noqa: E402

FEATURES, CLASSES = ("a", "b", "c"), ("low", "medium", "high")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """An LSTM checkpoint and a segmenter checkpoint, as train-lstm and train-cnn write them."""
    d = tmp_path_factory.mktemp("checkpoints")
    torch.manual_seed(0)
    cfg = PaperLSTMConfig()
    lstm = build_model("paper_lstm", cfg, len(FEATURES), len(CLASSES))
    norm = Normalization(mean=np.zeros(3), std=np.ones(3))
    lstm_path = save_checkpoint(d / "lstm.pt", lstm, "paper_lstm", cfg, norm, FEATURES, CLASSES, 50)
    seg_path = save_segmenter(d / "seg.pt", MobileNetSegmenter(SegmentationConfig()).eval(), BevConfig())
    return {"lstm": lstm_path, "seg": seg_path}


def damaged(files, tmp_path):
    """(file, what its message must say) for each kind of bad file, from both checkpoints."""
    rng = random.Random(16)
    out = []
    for kind, path in files.items():
        good = path.read_bytes()
        cases = {
            "empty": (b"", "the file is empty"),
            "random": (rng.randbytes(len(good) // 3), "does not begin as the zip archive"),
            "half": (good[: len(good) // 2], "truncated or corrupt: the zip directory"),
            "last_byte_cut": (good[:-1], "truncated or corrupt"),
            "pk_then_noise": (b"PK\x03\x04" + rng.randbytes(4000), "truncated or corrupt"),
        }
        flipped = bytearray(good)
        flipped[len(good) // 2] ^= 0x01  # one bit inside a weight tensor
        cases["bit_flip"] = (bytes(flipped), "does not match its CRC-32")
        for cut in rng.sample(range(1, len(good)), 20):  # truncated anywhere
            cases[f"cut{cut}"] = (good[:cut], "truncated or corrupt")
        for name, (data, reason) in cases.items():
            p = tmp_path / f"{kind}_{name}.pt"
            p.write_bytes(data)
            out.append((kind, p, reason))
    return out


@pytest.mark.parametrize("loader, error", [(load_checkpoint, CheckpointError), (load_segmenter, SegCheckpointError)])
def test_damaged_files_are_refused_with_path_and_reason(files, tmp_path, loader, error):
    for _, path, reason in damaged(files, tmp_path):
        with pytest.raises(error) as caught:
            loader(path)
        message = str(caught.value)
        assert message.startswith(f"{path} is not a readable"), message
        assert reason in message, message
        assert "weights_only` set to `False`" not in message  # torch's advice to load unsafely is not passed on


def test_checkpoints_of_the_wrong_kind_say_what_they_are(files, tmp_path):
    with pytest.raises(SegCheckpointError) as caught:
        load_segmenter(files["lstm"])
    assert str(caught.value) == (
        f"{files['lstm']} is not an ssma_learning.segmentation/1 checkpoint: it is an ssma_learning.checkpoint/1 "
        "checkpoint, a proprioceptive classifier (train-lstm)"
    )
    with pytest.raises(CheckpointError, match="it is an ssma_learning.segmentation/1 checkpoint, a BEV segmenter"):
        load_checkpoint(files["seg"])
    # One error type: a segmenter's error is a CheckpointError too.
    with pytest.raises(CheckpointError):
        load_segmenter(files["lstm"])
    bare = tmp_path / "bare_state_dict.pt"
    torch.save(MobileNetSegmenter(SegmentationConfig()).state_dict(), bare)
    with pytest.raises(SegCheckpointError, match=f"{bare} is not an .*without a 'format' entry"):
        load_segmenter(bare)
    listed = tmp_path / "list.pt"
    torch.save([torch.zeros(2)], listed)
    with pytest.raises(CheckpointError, match="it is a PyTorch file holding a list"):
        load_checkpoint(listed)
    pickled = tmp_path / "object.pt"
    torch.save({"format": "ssma_learning.checkpoint/1", "model": pathlib.PurePosixPath("x")}, pickled)
    with pytest.raises(CheckpointError, match=r"object.pt is not a readable checkpoint: .*weights-only.*PurePosix"):
        load_checkpoint(pickled)
    with pytest.raises(CheckpointError, match="no checkpoint at .*nowhere.pt"):
        load_checkpoint(tmp_path / "nowhere.pt")


def test_damage_inside_the_payload_is_an_inconsistent_checkpoint(files, tmp_path):
    payload = torch.load(files["lstm"], weights_only=True)
    payload["state_dict"] = {k: v[:1] for k, v in payload["state_dict"].items()}
    torch.save(payload, tmp_path / "shapes.pt")
    with pytest.raises(CheckpointError, match=r"shapes.pt: inconsistent checkpoint: Error\(s\) in loading state_dict"):
        load_checkpoint(tmp_path / "shapes.pt")


def test_save_removes_the_temporaries_of_dead_writers_only(files, tmp_path):
    target = tmp_path / "model.pt"
    dead = _dead_pid()
    stale = tmp_path / f".model.pt.{dead}.tmp"
    stale.write_bytes(b"half a checkpoint")
    alive = tmp_path / f".model.pt.{os.getppid()}.tmp"  # pytest's parent: a live writer's
    alive.write_bytes(b"being written")
    other = tmp_path / f".other.pt.{dead}.tmp"  # another target's
    other.write_bytes(b"x")
    loaded = load_segmenter(files["seg"])
    save_segmenter(target, loaded.model, loaded.bev)
    assert not stale.exists() and alive.exists() and other.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["model.pt", alive.name, other.name])
    assert load_segmenter(target).bev == loaded.bev


def _dead_pid() -> int:
    pid = os.fork()
    if pid == 0:
        os._exit(0)
    os.waitpid(pid, 0)
    return pid


def _writer(path: pathlib.Path, model: MobileNetSegmenter, first: int, report: int) -> None:
    """In a forked child: saves generation after generation (its number in a bias and in
    meta), writing each number to ``report`` once the save has returned. Never returns."""
    try:
        for g in range(first, first + 10_000):
            with torch.no_grad():
                next(model.parameters()).view(-1)[0] = float(g)
            save_segmenter(path, model, BevConfig(), meta={"generation": g})
            os.write(report, g.to_bytes(4, "little"))
    finally:
        os._exit(0)


def _generation(path: pathlib.Path) -> int:
    loaded = load_segmenter(path)
    g = loaded.meta["generation"]
    assert float(next(loaded.model.parameters()).detach().view(-1)[0]) == float(g)  # weights of the same save
    return g


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_save_killed_at_random_points_leaves_the_old_or_the_new_file_whole(tmp_path, capsys):
    """A writer saving the real segmenter over and over is killed (SIGKILL) 25 times at
    random points (seeded); the checkpoint must then load as the last save the writer
    reported or the one after it, and the temporaries it left must not break the next save.
    The writer is a fork of this process, so the rounds do not pay torch's import."""
    torch.manual_seed(0)
    model = MobileNetSegmenter(SegmentationConfig()).eval()
    path = tmp_path / "checkpoint.pt"
    with torch.no_grad():
        next(model.parameters()).view(-1)[0] = 0.0
    t0 = time.monotonic()
    save_segmenter(path, model, BevConfig(), meta={"generation": 0})
    save_s = time.monotonic() - t0
    rng = random.Random(16)
    kills, generation, saves, mid_save, new, unreported = 25, 0, 0, 0, 0, 0
    for kill in range(kills):
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(read)
            _writer(path, model, generation + 1, write)
        os.close(write)
        time.sleep(rng.uniform(0.0, 3.0 * save_s))  # in the first save, or in a later one
        os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
        assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, "the writer ended by itself"
        reports = b""
        while chunk := os.read(read, 4096):
            reports += chunk
        os.close(read)
        reported = [int.from_bytes(reports[i : i + 4], "little") for i in range(0, len(reports), 4)]
        if (tmp_path / f".checkpoint.pt.{pid}.tmp").exists():
            mid_save += 1
        was = reported[-1] if reported else generation
        got = _generation(path)  # raises if the file is not whole
        assert got in (was, was + 1), f"kill {kill}: generation {got}, last reported {was}"
        saves += len(reported)
        new += got > generation
        unreported += got == was + 1  # killed between the rename and the report
        generation = got
    # The next save, with the last writer's temporary still there, works and removes it.
    save_segmenter(path, model, BevConfig(), meta={"generation": generation + 1})
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]
    assert load_segmenter(path).meta["generation"] == generation + 1
    with capsys.disabled():
        print(
            f"\ncheckpoint kill test: {kills} kills, {mid_save} mid-save (a temporary left), {saves} saves "
            f"reported, {new} times a newer file than before the writer started ({unreported} renamed but not "
            f"yet reported); checkpoint "
            f"{path.stat().st_size / 1e6:.2f} MB, one save {1e3 * save_s:.0f} ms"
        )
    assert mid_save >= kills // 3  # most kills land inside a save; if few did, the test proved little
