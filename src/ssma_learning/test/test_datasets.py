"""Tests of features, the simulator dataset builder and the BorealTC-layout reader."""

import json
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_learning.csv_logs import CsvConfig, CsvError, read_columns, read_csv_dataset  # noqa: E402
from ssma_learning.datasets import (  # noqa: E402
    SimArrays,
    SimSource,
    build_sim_dataset,
    build_sim_windows,
    load_sim_dataset,
    wheel_surface_speed,
    window_features,
)
from ssma_learning.features import Normalization, SimFeatureConfig, roll_pitch, sliding_windows  # noqa: E402
from ssma_learning.labeling import GoNoGoLabeler, LabelerConfig, Mobility  # noqa: E402
from ssma_learning.timebase import hold, interpolate, sample_rate  # noqa: E402


def test_roll_pitch_of_known_quaternions():
    half = 0.25 / 2.0
    q = np.array([[0, 0, 0, 1], [np.sin(half), 0, 0, np.cos(half)], [0, np.sin(half), 0, np.cos(half)]])
    roll, pitch = roll_pitch(q)
    np.testing.assert_allclose(roll, [0.0, 0.25, 0.0], atol=1e-12)
    np.testing.assert_allclose(pitch, [0.0, 0.0, 0.25], atol=1e-12)


def test_hold_and_interpolate():
    t_src, v = np.array([0.0, 1.0, 2.0]), np.array([0.0, 10.0, 20.0])
    t = np.array([-1.0, 0.5, 1.0, 1.99, 5.0])
    np.testing.assert_allclose(hold(t_src, v, t), [0.0, 0.0, 10.0, 10.0, 20.0])
    np.testing.assert_allclose(interpolate(t_src, v, t), [0.0, 5.0, 10.0, 19.9, 20.0])
    two = interpolate(t_src, np.stack([v, -v], axis=1), t)
    np.testing.assert_allclose(two[:, 1], [0.0, -5.0, -10.0, -19.9, -20.0])
    assert sample_rate(np.arange(10) / 6.5) == pytest.approx(6.5)


def test_normalization_and_windows():
    x = np.array([[1.0, 5.0], [3.0, 5.0]])
    norm = Normalization.fit(x)
    np.testing.assert_allclose(norm.mean, [2.0, 5.0])
    np.testing.assert_allclose(norm.apply(x), [[-1.0, 0.0], [1.0, 0.0]])  # constant feature stays finite
    assert Normalization.from_dict(norm.to_dict()).std[0] == 1.0
    w = sliding_windows(np.arange(20.0).reshape(10, 2), length=4, stride=3)
    assert w.shape == (3, 4, 2) and w[2, 0, 0] == 12.0


def sim_arrays(stuck_at: float = 4.0, duration: float = 8.0) -> SimArrays:
    """Driving, then stuck at full torque from ``stuck_at``; IMU 100 Hz, state 50 Hz."""
    t_imu = np.arange(round(duration * 100)) / 100.0
    t_state = np.arange(round(duration * 50)) / 50.0
    vib = np.where(t_imu < stuck_at, 1.0, 0.05) * np.sqrt(2) * np.sin(2 * np.pi * 13 * t_imu)
    n = t_imu.size
    pitch = -0.1  # climbing
    imu = {
        "linear_acceleration": np.stack([np.full(n, 0.2), np.zeros(n), 9.81 + vib], axis=1),
        "angular_velocity": np.stack([np.zeros(n), np.zeros(n), np.full(n, 0.05)], axis=1),
        "orientation": np.tile([0.0, np.sin(pitch / 2), 0.0, np.cos(pitch / 2)], (n, 1)),
    }
    stuck = t_state >= stuck_at
    state = {
        "accelerator": np.where(stuck, 1.0, 0.3),
        "motor_torque": np.where(stuck, 10.5, 3.0),
        "wheel_rpm": np.tile(np.where(stuck, 0.0, 80.0)[:, None], (1, 4)),
    }
    return SimArrays(t_imu, imu, t_state, state)


def test_sim_windows_are_labeled_time_aligned_and_saved_with_statistics(tmp_path, capsys):
    def broken():
        raise RuntimeError("/bags/w2.bag: cannot read the bag (ROSBagException: unindexed)")

    sources = [
        SimSource("w0_run0", sim_arrays, group="w0", seed=11, path="/bags/w0.bag"),
        SimSource("w1_run0", lambda: sim_arrays(stuck_at=6.0), group="w1", seed=12, path="/bags/w1.bag"),
        SimSource("w2_run0", broken, group="w2", seed=13, path="/bags/w2.bag"),
    ]
    meta = build_sim_dataset(sources, tmp_path, LabelerConfig(), SimFeatureConfig(), rate=100.0, wheel_radius=0.17)
    assert "skipping w2_run0 (/bags/w2.bag): /bags/w2.bag: cannot read the bag" in capsys.readouterr().out
    assert [s["name"] for s in meta["sources"]] == ["w0_run0", "w1_run0"]
    assert meta["skipped"][0]["path"] == "/bags/w2.bag"
    assert meta["sources"][0]["class_counts"] == {"low": 7, "medium": 1, "high": 7}  # the window straddling the stop: medium
    assert meta["sources"][1]["class_counts"] == {"low": 3, "medium": 1, "high": 11}
    assert meta["sources"][0]["seed"] == 11 and len(meta["config_hash"]) == 16

    data = load_sim_dataset(tmp_path)
    assert data.features.shape == (30, 100, 9)
    assert data.feature_names == ("ax", "ay", "az", "wx", "wy", "wz", "pitch", "accelerator", "motor_torque")
    np.testing.assert_array_equal(data.groups[:15], ["w0"] * 15)
    first = data.features[:15]
    np.testing.assert_allclose(first[:, :, 6], -0.1, atol=1e-6)  # pitch
    np.testing.assert_allclose(first[8, :, 8], 10.5)  # held torque of a stuck window (4.0-5.0 s)
    np.testing.assert_allclose(first[7, :50, 7], 0.3)  # window 3.5-4.5 s: accelerator held, then 1
    np.testing.assert_allclose(first[7, 50:, 7], 1.0)
    assert data.labels[8] == Mobility.LOW and data.labels[7] == Mobility.MEDIUM  # 7: no drop yet, accelerator 1
    stored = json.loads((tmp_path / "dataset.json").read_text())["normalization"]
    np.testing.assert_allclose(stored["mean"][7], np.mean(data.features[:, :, 7]), rtol=1e-5)


def test_window_features_of_any_start_match_the_builder():
    arrays = sim_arrays()
    built = build_sim_windows(arrays, GoNoGoLabeler(), SimFeatureConfig(), rate=100.0)
    # Window 8 (4.0 s) as the builder cut it, and the newest one as an online node takes
    # it: 100 samples ending at the last IMU stamp (7.99 s).
    x = window_features(arrays, SimFeatureConfig(), np.array([4.0, 7.99 - 0.99]), 100, 100.0)
    np.testing.assert_allclose(x[0], built.features[8])
    np.testing.assert_allclose(x[1][:, 8], 10.5)  # stuck: full torque
    assert x.dtype == np.float32 and x.shape == (2, 100, 9)


def test_context_prepends_history_and_keeps_the_labels():
    arrays = sim_arrays()
    plain = build_sim_windows(arrays, GoNoGoLabeler(), SimFeatureConfig(), rate=100.0)
    ctx = build_sim_windows(arrays, GoNoGoLabeler(), SimFeatureConfig(context=1.0), rate=100.0)
    assert ctx.features.shape[1] == 200
    # Windows without a second of history before them are left out; the others keep
    # their label, and their last 100 rows are the plain window.
    keep = plain.start >= arrays.t_imu[0] + 1.0 - 0.005
    np.testing.assert_array_equal(ctx.start, plain.start[keep])
    np.testing.assert_array_equal(ctx.mobility, plain.mobility[keep])
    np.testing.assert_allclose(ctx.features[:, 100:], plain.features[keep])
    # Their first 100 rows are the window one w (1 s) earlier, where the builder has it.
    earlier = {round(t, 3): k for k, t in enumerate(plain.start)}
    pairs = [(k, earlier[round(t - 1.0, 3)]) for k, t in enumerate(ctx.start) if round(t - 1.0, 3) in earlier]
    assert pairs
    for k, j in pairs:
        np.testing.assert_allclose(ctx.features[k, :100], plain.features[j], atol=1e-5)
    with pytest.raises(ValueError, match="context"):
        SimFeatureConfig(context=-1.0)


def test_wheel_surface_speed():
    assert wheel_surface_speed(np.array([[60.0, 60.0, -60.0, 60.0]]), 0.5)[0] == pytest.approx(np.pi)


def write_run(folder: pathlib.Path, run: str, imu_rate: float, pro_rate: float, duration: float, level: float):
    """A BorealTC-layout run with columns in a shuffled order; signals encode ``level``."""
    folder.mkdir(parents=True, exist_ok=True)
    t = np.arange(round(duration * imu_rate)) / imu_rate
    imu = {"az": 9.8 + level * np.sin(40 * t), "time": t, "wx": np.full(t.size, level)}
    imu |= {"ay": np.zeros(t.size), "wz": np.zeros(t.size), "ax": np.zeros(t.size), "wy": np.zeros(t.size)}
    tp = np.arange(round(duration * pro_rate)) / pro_rate
    pro = {"velR": level + tp, "curL": np.full(tp.size, 2 * level), "time": tp, "curR": np.zeros(tp.size)}
    pro["velL"] = np.zeros(tp.size)
    for name, cols in ((f"imu_{run}.csv", imu), (f"pro_{run}.csv", pro)):
        header = list(cols)
        rows = np.stack([cols[h] for h in header], axis=1)
        np.savetxt(folder / name, rows, delimiter=",", header=",".join(header), comments="", fmt="%.6f")


def test_csv_reader_uses_header_names_and_rates_from_time(tmp_path, capsys):
    write_run(tmp_path / "GRASS", "00", imu_rate=200.0, pro_rate=10.0, duration=6.0, level=1.0)
    write_run(tmp_path / "GRASS", "01", imu_rate=200.0, pro_rate=10.0, duration=6.0, level=1.5)
    write_run(tmp_path / "ROCK", "00", imu_rate=200.0, pro_rate=10.0, duration=4.0, level=3.0)
    (tmp_path / "ROCK" / "pro_07.csv").write_text("time,curL,curR,velL,velR\n0,1,1,1,1\n")  # no imu_07
    bad = tmp_path / "ROCK" / "imu_02.csv"
    write_run(tmp_path / "ROCK", "02", imu_rate=200.0, pro_rate=10.0, duration=4.0, level=3.0)
    bad.write_text(bad.read_text()[:-30])  # truncated mid-row

    data = read_csv_dataset(tmp_path)
    out = capsys.readouterr().out
    assert f"skipping {tmp_path / 'ROCK' / 'pro_07.csv'}: no imu_07.csv beside it" in out
    assert f"skipping {bad}: corrupt or truncated" in out
    assert data.class_names == ("GRASS", "ROCK") and data.rate == 200.0
    assert [r.name for r in data.runs] == ["GRASS/00", "GRASS/01", "ROCK/00"]
    run = data.runs[1]
    names = data.feature_names
    assert names == ("wx", "wy", "wz", "ax", "ay", "az", "curL", "curR", "velL", "velR")
    np.testing.assert_allclose(run.features[:, names.index("wx")], 1.5, atol=1e-6)
    np.testing.assert_allclose(run.features[:, names.index("curL")], 3.0, atol=1e-6)
    # velR = level + t, sampled at 10 Hz, interpolated onto the 200 Hz IMU stamps.
    np.testing.assert_allclose(run.features[:, names.index("velR")], 1.5 + run.t, atol=1e-5)
    assert run.t[-1] == pytest.approx(5.9)  # the span both files cover


def test_csv_reader_can_hold_the_wheel_side(tmp_path):
    write_run(tmp_path / "GRASS", "00", imu_rate=100.0, pro_rate=10.0, duration=2.0, level=1.0)
    run = read_csv_dataset(tmp_path, CsvConfig(pro_resampling="hold"), log=lambda s: None).runs[0]
    np.testing.assert_allclose(run.features[:15, 9], [1.0] * 10 + [1.1] * 5, atol=1e-6)


def test_csv_errors_name_the_file(tmp_path):
    path = tmp_path / "imu_00.csv"
    path.write_text("time,wx\n0.0,1\n0.01,2\n")
    with pytest.raises(CsvError, match=r"imu_00.csv: no column az"):
        read_columns(path, ("wx", "az"), "time")
    path.write_text("time,wx\n0.0,1\n0.0,2\n")
    with pytest.raises(CsvError, match="not strictly increasing"):
        read_columns(path, ("wx",), "time")
    with pytest.raises(FileNotFoundError):
        read_csv_dataset(tmp_path / "nowhere")
