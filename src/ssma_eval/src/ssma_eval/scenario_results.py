"""The figures of a scenario run, read from its stages' files: summary.json's parts
(collect_results, collection_summary, fingerprint, vo_results), the paper's Table 2
(PAPER_TABLE2), and what the report words (pose_gaps, mask_kind, label_kind, retrain_kind).
No wording here: that is :mod:`ssma_eval.scenario_report`'s."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib
import subprocess
from typing import TYPE_CHECKING, NamedTuple

from ssma_eval.scenario_vo import vo_summary

if TYPE_CHECKING:
    from ssma_eval.scenario_stages import PipelineConfig

CLASSES = ("low", "medium", "high")


def collection_summary(worlds: dict) -> dict:
    """summary.json's ``collection``: messages the simulators published that are not in
    their bags (``lost_messages``, 0 when nothing was lost; None when a world could not be
    checked), and whether every world's drive repeats exactly (lockstep held throughout)."""
    per = {name: (w.get("collection") or {}) for name, w in worlds.items()}
    lost = [c.get("lost_messages") for c in per.values()]
    return {
        "lost_messages": None if not per or any(n is None for n in lost) else int(sum(lost)),
        "reproducible": bool(per) and all(c.get("reproducible") is True for c in per.values()),
        "worlds": {
            name: {k: c.get(k) for k in ("lost_messages", "reproducible", "bag_sha256")} for name, c in per.items()
        },
    }


def _sha256_of_files(paths: list[pathlib.Path], root: pathlib.Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(paths):
        digest.update(f"{path.relative_to(root)}\n".encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def fingerprint(root: pathlib.Path, config: PipelineConfig, worlds: dict, git: dict) -> dict:
    """What a run's figures are a function of: the code (commit, and a hash of what tracked
    files differed from it by), the shipped configuration (every file under config/), the scenario's
    settings, and the content of every world's bag. Two runs with the same fingerprint must
    give the same figures; ``sha256`` is one hash of it all."""
    config_files = [p for p in (root / "config").rglob("*") if p.is_file()]
    diff = None
    if git.get("git_dirty"):
        try:  # what the tracked files differ from the commit by
            out = subprocess.run(
                ["git", "-C", str(root), "diff", "HEAD", "--binary"], capture_output=True, timeout=60, check=True
            ).stdout
            diff = hashlib.sha256(out).hexdigest()
        except (OSError, subprocess.SubprocessError):
            diff = "unknown"
    record = {
        "git_commit": git.get("git_commit"),
        "git_dirty": git.get("git_dirty"),
        "git_diff_sha256": diff,
        "config_sha256": _sha256_of_files(config_files, root),
        "settings_sha256": hashlib.sha256(json.dumps(dataclasses.asdict(config), sort_keys=True).encode()).hexdigest(),
        "bags_sha256": {name: (w.get("collection") or {}).get("bag_sha256") for name, w in worlds.items()},
    }
    record["sha256"] = hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()
    return record


def read_json(path: pathlib.Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def recall_row(block: dict | None) -> dict | None:
    """{low, medium, high, mean} in percent from any of our metrics layouts: the
    segmentation's ({"classes": {c: {"recall"}}, "mean_recall"}), the LSTM's
    ({"recall": {c: ..}, "mean_recall"}) or already flat ({c: .., "mean"})."""
    if not isinstance(block, dict):
        return None
    if "classes" in block:
        row = {c: block["classes"].get(c, {}).get("recall") for c in CLASSES}
        row["mean"] = block.get("mean_recall")
    elif "recall" in block and isinstance(block["recall"], dict):
        row = {c: block["recall"].get(c) for c in CLASSES}
        row["mean"] = block.get("mean_recall", block["recall"].get("mean"))
    elif all(c in block for c in CLASSES):
        row = {c: block[c] for c in CLASSES}
        row["mean"] = block.get("mean")
    else:
        return None
    if row["mean"] is None:
        values = [v for c, v in row.items() if c != "mean" and v is not None]
        row["mean"] = sum(values) / len(values) if values else None
    return {k: None if v is None else round(float(v), 2) for k, v in row.items()}


def collect_results(run_dir: pathlib.Path) -> dict:
    """The figures of every stage that produced them, in summary.json's layout."""
    out: dict = {}
    lstm = read_json(run_dir / "lstm" / "model" / "metrics.json")
    if lstm:
        out["lstm"] = {"accuracy": round(float(lstm["accuracy"]), 2), "recall": recall_row(lstm)}
    cnn = read_json(run_dir / "cnn" / "metrics.json") or {}
    ssl = read_json(run_dir / "ssl" / "metrics.json") or {}
    score = read_json(run_dir / "lstm_score" / "metrics.json") or {}
    table2 = {}
    for masks in ("weak", "full"):
        table2[masks] = {
            "cnn": recall_row(cnn.get(masks)),
            "lstm": recall_row(score.get(masks)),
            "combined": recall_row(ssl.get(masks)),
        }
    if any(v for row in table2.values() for v in row.values()):
        out["table2"] = table2
    if ssl:
        minutes = ssl.get("minutes_to_90pct")
        if isinstance(minutes, dict):  # per mask set: the weak masks' (the paper's headline)
            out["ssl"] = {"minutes_to_90pct": minutes.get("weak"), "minutes_to_90pct_by_masks": minutes}
        else:
            out["ssl"] = {"minutes_to_90pct": minutes}
    table3 = read_json(run_dir / "map" / "table3.json")
    if table3:
        out["table3"] = {k: table3.get(k) for k in ("cnn", "lstm", "combined")}
    # The same on visual odometry's poses: the supervised CNN and the LSTM's scores use no pose
    # (the CNN learns ground-truth masks, the LSTM is scored under the true footprint), so
    # Table 2's cnn and lstm columns are the ground-truth run's; its combined column and every
    # map of Table 3 are the VO run's.
    ssl_vo = read_json(run_dir / "ssl_vo" / "metrics.json")
    if ssl_vo:
        out["table2_vo"] = {
            masks: {**table2.get(masks, {}), "combined": recall_row(ssl_vo.get(masks))} for masks in ("weak", "full")
        }
    table3_vo = read_json(run_dir / "map_vo" / "table3.json")
    if table3_vo:
        out["table3_vo"] = {k: table3_vo.get(k) for k in ("cnn", "lstm", "combined")}
    poses = vo_pose_results(run_dir / "poses_vo")
    if poses:
        out["vo_poses"] = poses
    vo = vo_results(run_dir / "vo")
    if vo:
        out["vo"] = vo
    navigation = read_json(run_dir / "navigate" / "navigation.json")
    if navigation:
        out["navigation"] = navigation
    return out


def vo_pose_results(poses_dir: pathlib.Path) -> dict | None:
    """Per world of the vo-learning stage: its poses' anchors and error against the truth (vo-poses'
    poses.json); None without the stage's folder or any such file."""
    if not poses_dir.is_dir():
        return None
    out = {}
    for world in sorted(d for d in poses_dir.iterdir() if d.is_dir()):
        poses = read_json(world / "poses.json")
        if poses:
            keep = ("poses", "anchors", "resets", "path_m", "position_rmse_m", "position_max_m")
            out[world.name] = {k: poses.get(k) for k in keep}
    return out or None


def vo_results(vo_dir: pathlib.Path) -> dict | None:
    """summary.json's ``vo`` (:func:`~ssma_eval.scenario_vo.vo_summary`) from the vo stage's files:
    the pooled vo.json and, per drive, <world>/stats.json and <world>/eval.json; None without vo.json."""
    pooled = read_json(vo_dir / "vo.json")
    if not pooled or "total" not in pooled:
        return None
    drives = []
    for world in sorted(d for d in vo_dir.iterdir() if d.is_dir()):
        stats, evaluation = read_json(world / "stats.json"), read_json(world / "eval.json")
        if stats and evaluation:
            drives.append((world.name, stats, evaluation.get("total", evaluation)))
    return vo_summary(drives, pooled["total"])


PAPER_TABLE2 = {
    "weak": {
        "cnn": (78.17, 89.72, 80.12, 82.67),
        "lstm": (83.43, 81.45, 92.33, 85.74),
        "combined": (95.84, 96.56, 94.42, 94.61),
    },
    "full": {
        "cnn": (91.44, 89.23, 85.12, 88.60),
        "lstm": (91.43, 87.45, 81.33, 86.74),
        "combined": (87.45, 89.30, 90.11, 88.95),
    },
}


def snapshot_order(path: pathlib.Path) -> tuple:
    """snapshot_20s.png before snapshot_150s.png: by the number in the name."""
    digits = "".join(c if c.isdigit() else " " for c in path.stem).split()
    return (int(digits[-1]) if digits else 0, path.name)


class PoseGaps(NamedTuple):
    """What the BEV datasets of one kind of world lost to gaps of the recorded odometry."""

    gaps: int  #: gaps of the odometry longer than ``max_gap``
    seconds: float  #: s: their length in all
    frames: int  #: camera frames without a pose (in a gap, or outside the odometry's span): not used
    max_gap: float  #: s: what is a gap (PoseTrack's ``max_gap_s``)


def pose_gaps(run_dir: pathlib.Path, kind: str) -> PoseGaps:
    """What the BEV datasets of ``kind`` ("train", "eval") lost to gaps of the recorded odometry."""
    gaps = seconds = frames = 0
    max_gap = 0.5  # PoseTrack's default, for datasets that do not say
    for meta in sorted((run_dir / "bev").glob(f"{kind}-*.json")):
        info = read_json(meta) or {}
        odometry = info.get("odometry_gaps") or {}
        gaps += odometry.get("count", 0)
        seconds += odometry.get("total_s", 0.0)
        max_gap = odometry.get("max_gap_s", max_gap)
        frames += info.get("frames_without_pose", 0)
    return PoseGaps(gaps, seconds, frames, max_gap)


def mask_kind(run_dir: pathlib.Path) -> str:
    """How the evaluation BEVs' masks take each cell's class (bev-dataset's "masks"):
    "terrain ray cast" or "planar" when every evaluation dataset says so (one that does not
    say: planar), else "mixed" (they differ, or there is none)."""
    kinds = {(read_json(m) or {}).get("masks", "planar") for m in (run_dir / "bev").glob("eval-*.json")}
    if kinds == {"terrain ray cast"}:
        return "terrain ray cast"
    if kinds == {"planar"}:
        return "planar"
    return "mixed"


def label_kind(run_dir: pathlib.Path) -> str:
    """Where the self-supervised labels went in each frame (train-ssl's projection_config):
    "camera rays" (the cells whose camera rays meet the footprint) or "planar"."""
    ssl = read_json(run_dir / "ssl" / "metrics.json") or {}
    if (ssl.get("projection_config") or {}).get("camera_rays", False):  # runs before the option: planar
        return "camera rays"
    return "planar"


def retrain_kind(run_dir: pathlib.Path) -> str:
    """ssl_config.retrain of train-ssl's metrics: what part of the CNN the online head retrained."""
    ssl = read_json(run_dir / "ssl" / "metrics.json") or {}
    return (ssl.get("ssl_config") or {}).get("retrain", "head")  # runs before the option: the head
