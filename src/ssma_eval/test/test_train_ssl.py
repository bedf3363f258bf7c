"""End to end: ``ssma bev-dataset`` and ``ssma train-ssl`` on a short drive the simulator records.

A 40 s drive of world 8 (the random-goal driver crosses high- and medium-mobility patches
in its first minute) is collected by ``collect_run``, the scenario's own collection (a
roslaunch on a master of its own). No model can be trained in the test's time, so the
LSTM is a randomly initialised one (its estimates arrive as a trained one's would) and
the labels come from ``--labels ground-truth``; the extractor is a random MobileNetV2
(its frozen features still separate the terrain looks, as ssl_node's rostest relies on).

Checked: the same drive given twice is driven twice, the head and its buffer carrying over
(more frames, a learning curve whose minutes run on), and the head scores the drive's own
BEV views well above chance on the classes it drove over; LSTM labels flow through the
same path; a missing run and a bad option are refused with a message naming them.
"""

import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import torch

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_eval.scenario import ScenarioConfig, collect_run  # noqa: E402
from ssma_learning.bev import BevConfig  # noqa: E402
from ssma_learning.checkpoint import save_checkpoint  # noqa: E402
from ssma_learning.features import Normalization, SimFeatureConfig  # noqa: E402
from ssma_learning.lstm import PaperLSTM, PaperLSTMConfig  # noqa: E402
from ssma_learning.seg_train import save_segmenter  # noqa: E402
from ssma_learning.segmentation import MobileNetSegmenter, SegmentationConfig  # noqa: E402

SEED, DRIVE = 8, 40.0


def ssma(*argv) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ssma_eval.cli", *map(str, argv)], capture_output=True, text=True, timeout=600
    )


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    root = tmp_path_factory.mktemp("train_ssl")
    run = root / "world-8"
    run.mkdir()
    code, summary = collect_run(
        ScenarioConfig(seed=SEED, duration=DRIVE, snapshots=False), run, show_progress=False, quiet=True
    )
    assert code == 0 and (run / "collect.bag").is_file(), (run / "roslaunch.log").read_text()[-3000:]

    torch.manual_seed(0)
    names = SimFeatureConfig().names
    model = PaperLSTM(len(names), 3, PaperLSTMConfig()).eval()
    norm = Normalization(mean=np.zeros(len(names)), std=np.ones(len(names)))
    lstm = save_checkpoint(
        root / "lstm.pt", model, "paper_lstm", PaperLSTMConfig(), norm, names, ("low", "medium", "high"), 100
    )
    extractor = root / "extractor.pt"
    save_segmenter(extractor, MobileNetSegmenter(SegmentationConfig()).eval(), BevConfig())

    bev = ssma("bev-dataset", run, "--out", root / "bev", "--spacing", "1.0")
    assert bev.returncode == 0, bev.stderr[-2000:]
    val = root / "bev" / f"{run.name}.npz"
    assert val.is_file()
    # The simulator saved the terrain's heights: the masks follow the camera rays onto them.
    assert json.loads(val.with_suffix(".json").read_text())["masks"] == "terrain ray cast"
    return {"root": root, "run": run, "lstm": lstm, "extractor": extractor, "val": val}


def train_ssl(d, out, *runs, extra=()):
    out = d["root"] / out
    argv = [*runs, "--lstm", d["lstm"], "--extractor", d["extractor"], "--val", d["val"], "--threads", "2"]
    res = ssma("train-ssl", *argv, "--no-progress", "--out", out, *extra)
    return res, (json.loads((out / "metrics.json").read_text()) if res.returncode == 0 else None)


def test_two_drives_train_one_head_that_learns_what_it_drove_over(drive):
    res, m = train_ssl(
        drive,
        "two",
        drive["run"],
        drive["run"],
        # The whole head: the random extractor's head layers hold nothing a new classifier could use.
        extra=("--labels", "ground-truth", "--eval-every", "20", "--retrain", "head"),
    )
    assert res.returncode == 0, res.stderr[-3000:]
    out = drive["root"] / "two"
    for name in ("checkpoint.pt", "learning_speed.png", "overlay_00.png"):
        assert (out / name).is_file(), name
    # The labels are the ground truth's: they agree with it but for the footprint's edges.
    assert m["labels"]["agreement_with_ground_truth"] > 90
    # The head scores the drive's own views (full masks) far above a guess (33 %) on each class
    # it was given labels for (a class only seen, never driven over, cannot be learned).
    pixels = m["labels"]["pixels"]
    trained = [c for c, n in pixels.items() if n >= 0.05 * sum(pixels.values())]
    assert trained and all(m["full"][c] > 55 for c in trained), (pixels, m["full"])

    first, second = m["drives"]
    assert first["frames"] > 20 and m["train"]["steps"] > 0
    assert second["frames"] > first["frames"]  # the second drive adds its frames to the same head
    assert first["minutes"] == pytest.approx(DRIVE / 60, abs=0.1)
    minutes = [p["minutes"] for p in m["curve"]]
    assert minutes == sorted(minutes) and len(set(minutes)) == len(minutes)  # minutes run on, no repeats
    # Each figure is rounded to 1e-3 min: the sum of two rounded drives may differ from the rounded total by 1e-3.
    assert m["drive"]["minutes"] == pytest.approx(first["minutes"] + second["minutes"], abs=1.5e-3)
    assert minutes[-1] == pytest.approx(m["drive"]["minutes"], abs=1e-3)
    assert m["runs"] == [str(drive["run"])] * 2
    assert m["labels"]["trained_frames"] == second["frames"]


def test_lstm_labels_train_through_the_same_path(drive):
    extra = ("--steps-per-frame", "1", "--eval-every", "60", "--curve-frames", "5")
    res, m = train_ssl(drive, "lstm", drive["run"], extra=extra)
    assert res.returncode == 0, res.stderr[-3000:]
    # The curve scores 5 of the validation frames; the final figures all of them.
    assert m["curve_frames"] == 5 and m["val_frames"] > 5
    assert all(set(p["weak"]) == {"low", "medium", "high", "mean"} for p in m["curve"])  # per class too
    assert m["labels_from"] == "lstm" and m["labels"]["estimates"] > 100
    assert m["train"]["frames"] > 0 and sum(m["labels"]["pixels"].values()) > 0
    assert len(m["drives"]) == 1 and m["runs"] == [str(drive["run"])]


def test_bad_input_is_refused_by_name(drive):
    missing = drive["root"] / "no-such-run"
    res, _ = train_ssl(drive, "bad", drive["run"], missing)
    assert res.returncode == 2 and str(missing) in res.stderr
    res, _ = train_ssl(drive, "bad", drive["run"], extra=("--min-confidence", "1.5"))
    assert res.returncode == 2 and "min_confidence" in res.stderr
    res, _ = train_ssl(drive, "bad", drive["run"], extra=("--min-share", "1.0"))
    assert res.returncode == 2 and "min_share" in res.stderr
    res, _ = train_ssl(drive, "bad", drive["run"], extra=("--curve-frames", "-1"))
    assert res.returncode == 2 and "--curve-frames" in res.stderr


def _odometry_tum(bag_path: pathlib.Path, until: float | None = None) -> str:
    """The bag's /ground_truth/odom as TUM lines (up to ``until`` s of its stamps)."""
    import rosbag

    lines = []
    with rosbag.Bag(str(bag_path)) as bag:
        for _, msg, _ in bag.read_messages(topics=["/ground_truth/odom"]):
            t, p = msg.header.stamp.to_sec(), msg.pose.pose
            if until is None or t <= until:
                o = p.orientation
                lines.append(f"{t:.9f} {p.position.x} {p.position.y} {p.position.z} {o.x} {o.y} {o.z} {o.w}\n")
    return "".join(lines)


def test_poses_of_a_file_replace_the_bags_odometry(drive):
    """--poses: the same poses in a file label exactly what the bag's odometry labels; a file
    that stops half-way labels only the first half (the rest of the odometry is dropped)."""
    bag = drive["run"] / "collect.bag"
    full, half = drive["root"] / "poses_full.txt", drive["root"] / "poses_half.txt"
    full.write_text(_odometry_tum(bag))
    stamps = np.loadtxt(full)[:, 0]
    half.write_text(_odometry_tum(bag, until=float(stamps[0] + 0.5 * (stamps[-1] - stamps[0]))))
    extra = ("--labels", "ground-truth", "--steps-per-frame", "1", "--eval-every", "60", "--curve-frames", "5")
    runs = {}
    for name, poses in (("odom", None), ("full", full), ("half", half)):
        res, m = train_ssl(drive, f"poses_{name}", drive["run"], extra=extra + (("--poses", poses) if poses else ()))
        assert res.returncode == 0, res.stderr[-3000:]
        runs[name] = m
    odom, same, cut = runs["odom"], runs["full"], runs["half"]
    assert same["labels"]["pixels"] == odom["labels"]["pixels"] and same["train"]["frames"] == odom["train"]["frames"]
    assert same["poses"] == [str(full)] and odom["poses"] == "/ground_truth/odom"
    assert same["labels"]["poses_missing"] == 0 < cut["labels"]["poses_missing"]
    assert 0 < cut["train"]["frames"] < 0.75 * odom["train"]["frames"]
    bad = drive["root"] / "poses_bad.txt"
    bad.write_text("1 2 3\n")
    res, _ = train_ssl(drive, "poses_bad", drive["run"], extra=("--poses", bad))
    assert res.returncode == 2 and f"{bad}:1: 3 fields" in res.stderr
    res, _ = train_ssl(drive, "poses_bad", drive["run"], extra=("--poses", full, full))
    assert res.returncode == 2 and "--poses: 2 files for 1 RUNs" in res.stderr
