"""Tests of ``ssma vo-eval`` on synthetic trajectories whose errors are known by hand."""

import json
import math
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

pytest.importorskip("evo")

from ssma_eval import vo_eval  # noqa: E402 - after the skip above
from ssma_eval.vo_eval import EvalError, evaluate, evaluate_many  # noqa: E402

RADIUS = 20.0  # m
N_CIRCLE = 600  # poses, one loop (the last short of the first)


def yaw_quats(yaw):
    yaw = np.asarray(yaw, float)
    return np.column_stack((np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)))


def write_tum(path, t, xyz, quat):
    rows = np.column_stack((t, xyz, quat))
    path.write_text("".join(" ".join(f"{v:.9f}" for v in row) + "\n" for row in rows))
    return path


def circle():
    """One loop of a 20 m circle at 10 Hz, heading along it: (t, xyz, quat xyzw)."""
    a = 2 * math.pi * np.arange(N_CIRCLE) / N_CIRCLE
    xyz = np.column_stack((RADIUS * np.cos(a), RADIUS * np.sin(a), np.full_like(a, 0.5)))
    return 100.0 + 0.1 * np.arange(N_CIRCLE), xyz, yaw_quats(a + math.pi / 2)


def rotation_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def quat_product(q, r):
    """q * r of (x, y, z, w) quaternions, r an array of them."""
    x1, y1, z1, w1 = q
    x2, y2, z2, w2 = np.asarray(r).T
    return np.column_stack(
        (
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        )
    )


@pytest.fixture
def gt_circle(tmp_path):
    return write_tum(tmp_path / "gt.txt", *circle())


def test_half_scale_rotated_estimate_fits_in_sim3_only(tmp_path, gt_circle):
    t, xyz, quat = circle()
    angle = math.radians(35.0)
    est_xyz = 0.5 * xyz @ rotation_z(angle).T + (4.0, -7.0, 1.5)
    est_quat = quat_product((0, 0, math.sin(angle / 2), math.cos(angle / 2)), quat)
    est = write_tum(tmp_path / "est.txt", t, est_xyz, est_quat)
    r = evaluate(est, gt_circle, plot=tmp_path / "paths.png", label="half")
    assert r["label"] == "half" and r["poses"] == r["est_poses"] == N_CIRCLE
    assert r["ape_sim3_m"] < 1e-5
    assert r["sim3_scale"] == pytest.approx(2.0, rel=1e-6)
    # Rigidly aligned, each point of the half-size loop is half its radius from the truth.
    assert r["ape_se3_m"] == pytest.approx(0.5 * RADIUS, rel=1e-4)
    path = 2 * math.pi * RADIUS * (N_CIRCLE - 1) / N_CIRCLE * math.sin(math.pi / N_CIRCLE) / (math.pi / N_CIRCLE)
    assert r["path_m"] == pytest.approx(path, rel=1e-6)
    assert r["ape_se3_pct"] == pytest.approx(100 * 0.5 * RADIUS / path, rel=1e-4)
    # Every 10 m of arc the estimate moves half the chord: the error is half a 0.5 rad chord.
    assert r["rpe_10m_pct"] == pytest.approx(100 * 0.5 * 2 * RADIUS * math.sin(0.25) / 10.0, abs=0.3)
    assert r["duration_s"] == pytest.approx(59.9, abs=1e-6)
    png = (tmp_path / "paths.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_rigidly_moved_estimate_has_no_error(tmp_path, gt_circle):
    t, xyz, quat = circle()
    angle = math.radians(-60.0)
    est_xyz = xyz @ rotation_z(angle).T + (3.0, -2.0, 0.5)
    est_quat = quat_product((0, 0, math.sin(angle / 2), math.cos(angle / 2)), quat)
    r = evaluate(write_tum(tmp_path / "est.txt", t, est_xyz, est_quat), gt_circle)
    assert r["ape_se3_m"] < 1e-5 and r["ape_sim3_m"] < 1e-5 and r["rpe_10m_pct"] < 1e-4
    assert r["sim3_scale"] == pytest.approx(1.0, abs=1e-6)
    # Without any alignment the offset would be all of it: the error is not zero by accident.
    offset = evaluate(write_tum(tmp_path / "off.txt", t, xyz + (3.0, -2.0, 0.5), quat), gt_circle)
    assert offset["ape_se3_m"] < 1e-5


def straight_line(tmp_path, drift):
    """99.95 m along x at 1 m/s, 10 Hz; the estimate drifts ``drift`` m sideways per m. The last
    pose is half a step after the one before, so that no segment is at evo's tolerance edge. Both
    jitter by 1 um in z: evo's Umeyama refuses points on one line."""
    t = np.append(np.arange(1000) * 0.1, 99.95)
    x = t.copy()
    z = 1e-6 * (-1.0) ** np.arange(len(x))
    gt = write_tum(tmp_path / "gt_line.txt", t, np.column_stack((x, 0 * x, z)), yaw_quats(0 * x))
    est = write_tum(tmp_path / "est_line.txt", t, np.column_stack((x, drift * x, z)), yaw_quats(0 * x))
    return est, gt, x


def test_lateral_drift_gives_the_rpe_worked_by_hand(tmp_path):
    drift = 0.02
    est, gt, x = straight_line(tmp_path, drift)
    r = evaluate(est, gt, delta_m=10.0)
    # A segment of L m ends drift * L to the side (heading unchanged). From the first 900 poses
    # there are 10 m segments; from the next 10 the last pose, 9.95 to 9.05 m on (evo keeps a
    # segment within 10 % of delta), and none from the rest.
    lengths = np.append(np.full(900, 10.0), 9.95 - 0.1 * np.arange(10))
    assert r["rpe_segments"] == len(lengths)
    want = 100 * math.sqrt(np.mean((drift * lengths) ** 2)) / 10.0
    assert r["rpe_10m_pct"] == pytest.approx(want, abs=1e-5)
    assert 1.99 < want < 2.0
    # Rotated onto the line, the estimate is sqrt(1 + drift^2) times too long about its middle.
    assert r["ape_se3_m"] == pytest.approx((math.sqrt(1 + drift**2) - 1) * np.std(x), rel=1e-3)
    assert r["sim3_scale"] == pytest.approx(1 / math.sqrt(1 + drift**2), rel=1e-6)
    assert r["path_m"] == pytest.approx(99.95, abs=1e-6)
    r20 = evaluate(est, gt, delta_m=20.0)
    lengths = np.append(np.full(800, 20.0), 19.95 - 0.1 * np.arange(20))
    want = 100 * math.sqrt(np.mean((drift * lengths) ** 2)) / 20.0
    assert r20["rpe_10m_pct"] == pytest.approx(want, abs=1e-5) and r20["rpe_delta_m"] == 20.0


def test_a_path_shorter_than_delta_has_no_rpe(tmp_path):
    t = np.arange(50) * 0.1  # 4.9 m
    xyz = np.column_stack((t, 0.1 * np.sin(t), 0 * t))
    gt = write_tum(tmp_path / "gt.txt", t, xyz, yaw_quats(0 * t))
    r = evaluate(write_tum(tmp_path / "est.txt", t, xyz + 1.0, yaw_quats(0 * t)), gt)
    assert r["rpe_10m_pct"] is None and r["rpe_segments"] == 0
    assert r["ape_se3_m"] < 1e-6


def test_drives_pool_their_errors(tmp_path, gt_circle):
    t, xyz, quat = circle()
    half = write_tum(tmp_path / "half.txt", t, 0.5 * xyz, quat)
    exact = write_tum(tmp_path / "exact.txt", t, xyz, quat)
    est_line, gt_line, _ = straight_line(tmp_path, 0.02)
    pairs = [(half, gt_circle, "half"), (exact, gt_circle), (est_line, gt_line)]
    result = evaluate_many(pairs, plot=tmp_path / "p.png")
    drives, total = result["drives"], result["total"]
    assert [d["label"] for d in drives] == ["half", "exact", "est_line"]
    assert total["path_m"] == pytest.approx(sum(d["path_m"] for d in drives), abs=1e-5)
    assert total["poses"] == 2 * N_CIRCLE + 1001
    se3 = [d["ape_se3_m"] for d in drives]
    counts = [N_CIRCLE, N_CIRCLE, 1001]
    pooled = math.sqrt(sum(n * e**2 for n, e in zip(counts, se3, strict=False)) / sum(counts))
    assert total["ape_se3_m"] == pytest.approx(pooled, rel=1e-4)
    assert total["ape_se3_pct"] == pytest.approx(100 * pooled / total["path_m"], rel=1e-4)
    segments = [d["rpe_segments"] for d in drives]
    rpe = math.sqrt(sum(n * d["rpe_10m_pct"] ** 2 for n, d in zip(segments, drives, strict=False)) / sum(segments))
    assert total["rpe_10m_pct"] == pytest.approx(rpe, rel=1e-4)
    assert (tmp_path / "p.png").stat().st_size > 10_000


def test_malformed_missing_and_unpaired_files_are_named(tmp_path, gt_circle):
    lines = gt_circle.read_text().splitlines()
    bad = tmp_path / "bad.txt"
    bad.write_text("# stamp x y z qx qy qz qw\n" + "\n".join(lines[:2]) + "\n" + lines[2].rsplit(" ", 1)[0] + "\n")
    with pytest.raises(EvalError, match=r"bad\.txt:4: 7 fields"):
        evaluate(bad, gt_circle)
    fields = lines[1].split()
    bad.write_text(lines[0] + "\n" + " ".join(fields[:3] + ["zero"] + fields[4:]) + "\n")
    with pytest.raises(EvalError, match=r"bad\.txt:2: not a number"):
        evaluate(gt_circle, bad)
    bad.write_text(lines[1] + "\n" + lines[0] + "\n")
    with pytest.raises(EvalError, match=r"bad\.txt:2: stamp .* is not after"):
        evaluate(bad, gt_circle)
    with pytest.raises(EvalError, match=r"nothing\.txt: no such trajectory file"):
        evaluate(tmp_path / "nothing.txt", gt_circle)
    t, xyz, quat = circle()
    later = write_tum(tmp_path / "later.txt", t + 1000.0, xyz, quat)
    with pytest.raises(EvalError, match=r"1100\.000 to 1159\.900 s.*100\.000 to 159\.900 s"):
        evaluate(later, gt_circle)


def test_command_prints_and_writes_the_figures(tmp_path, gt_circle, capsys):
    t, xyz, quat = circle()
    est = write_tum(tmp_path / "est.txt", t, 0.5 * xyz, quat)
    out = tmp_path / "r" / "vo.json"
    assert vo_eval.main(["--est", str(est), "--gt", str(gt_circle), "--json", str(out), "--label", "x"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads(out.read_text())
    assert printed["label"] == "x" and printed["sim3_scale"] == pytest.approx(2.0, rel=1e-6)
    assert vo_eval.main(["--est", str(tmp_path / "none.txt"), "--gt", str(gt_circle)]) == 1
    assert "none.txt: no such trajectory file" in capsys.readouterr().err


def test_ground_truth_jumps_are_counted_and_warned_of(tmp_path, capsys):
    t = np.arange(200) * 0.1
    x = t + np.where(t >= 10.0, 25.0, 0.0)  # 1 m/s, and a 25 m reset at 10 s
    xyz = np.column_stack((x, 0.1 * np.sin(t), 0 * t))
    gt = write_tum(tmp_path / "gt.txt", t, xyz, yaw_quats(0 * t))
    est = write_tum(tmp_path / "est.txt", t, xyz + 2.0, yaw_quats(0 * t))
    r = evaluate(est, gt)
    assert r["gt_jumps"] == 1 and r["gt_jump_m"] == pytest.approx(25.1, abs=0.01)
    assert r["path_m"] == pytest.approx(r["gt_jump_m"] + 19.9, abs=0.1)
    assert vo_eval.main(["--est", str(est), "--gt", str(gt)]) == 0
    assert "jumps 1 times (vehicle resets, 25.1 m of path_m)" in capsys.readouterr().err


def test_split_resets_aligns_each_stretch_on_its_own(tmp_path):
    # The circle, teleported 50 m after its first half; the estimate follows each half with a
    # rigid offset of its own (a re-initialised odometry): no drift within either stretch.
    t, xyz, quat = circle()
    half = N_CIRCLE // 2
    gt_xyz = xyz.copy()
    gt_xyz[half:] += (50.0, 0.0, 0.0)
    gt = write_tum(tmp_path / "gt.txt", t, gt_xyz, quat)
    est_xyz = xyz.copy()
    est_xyz[:half] += (1.0, 2.0, 0.0)
    est_xyz[half:] = xyz[half:] @ rotation_z(0.4).T + (-3.0, 1.0, 0.0)
    est_quat = quat.copy()
    est_quat[half:] = quat_product((0, 0, math.sin(0.2), math.cos(0.2)), quat[half:])
    est = write_tum(tmp_path / "est.txt", t, est_xyz, est_quat)
    whole = evaluate(est, gt)
    assert whole["gt_jumps"] == 1 and whole["ape_se3_m"] > 5.0
    split = evaluate(est, gt, split_resets=True)
    assert len(split["drives"]) == 2
    assert split["drives"][1]["poses"] == N_CIRCLE - half - vo_eval.EvalConfig.settle_poses
    assert split["total"]["ape_se3_m"] < 1e-6 and split["total"]["gt_jumps"] == 0
    # Both stretches' paths (299 and 294 steps of the loop), the teleport left out.
    assert split["total"]["path_m"] == pytest.approx(2 * math.pi * RADIUS * (N_CIRCLE - 2 - 5) / N_CIRCLE, rel=1e-3)
