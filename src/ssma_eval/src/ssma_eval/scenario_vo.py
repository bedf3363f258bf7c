"""The scenario's ``vo`` stage (issue 18): monocular visual odometry along the evaluation drives,
against their ground truth.

For each evaluation world, into ``vo/<world>/``: ``ssma vo-export`` (its camera frames in the
KITTI layout, ``groundtruth.txt``: the camera's ground truth), ``ssma vo`` (vo_run, metric scale
from the ground plane under the camera's height: ``trajectory.txt``, ``stats.json``) and
``ssma vo-eval --split-resets`` (``eval.json``); then one ``ssma vo-eval`` of every drive pooled
(``vo/vo.json``, ``vo/vo.png``). The frames are deleted afterwards; what evaluates the run stays.

Here: those steps (:func:`vo_steps`), the camera height they use (:func:`camera_height`) and
summary.json's ``vo`` from their files (:func:`vo_summary`), with the issue's targets
(``TARGETS``).
"""

from __future__ import annotations

import dataclasses
import pathlib
import shutil

from ssma_learning.config import ConfigError, load_yaml
from ssma_learning.vehicle import load_vehicle


@dataclasses.dataclass(frozen=True)
class VoStageConfig:
    #: vo_run's --scale: the ground plane under the known camera height; the wheels slip
    #: where mobility is low (src/ssma_vo/README.md)
    scale: str = "ground"
    delta_m: float = 10.0  #: m of ground-truth path of an RPE segment (vo_eval's EvalConfig.delta_m)
    keep_frames: bool = False  #: keep vo/<world>/image_0/ (70 MB of a 300 s drive, 10 Hz 320x240 PNGs)


#: The issue's targets: summary.json's ``vo`` key -> its largest acceptable value.
TARGETS = {
    "ape_se3_pct": 1.0,  #: % of the path: the metric result
    "ape_sim3_pct": 0.5,  #: % of the path, the scale fitted
    "lost_frames_pct": 1.0,  #: % of the frames initialising, lost or rejected
    "ms_per_frame": 10.0,  #: ms of a 320x240 frame, one core
}

#: vo_run's frame statuses (stats.json's ``status``) that give no tracked pose
LOST_STATUSES = ("initializing", "lost", "rejected")


def camera_height(root: pathlib.Path) -> float:
    """m of the camera above flat ground: config/sensors.yaml's camera mount_z (above base_link)
    plus config/vehicle.yaml's wheel radius (base_link is at the axle), so that the VO's scale
    and the simulator's camera cannot disagree. ConfigError names the file and key."""
    path = root / "config" / "sensors.yaml"
    mount_z = (load_yaml(path).get("camera") or {}).get("mount_z")
    if isinstance(mount_z, bool) or not isinstance(mount_z, (int, float)):
        raise ConfigError(f"{path}: camera/mount_z must be a number, got {mount_z!r}")
    height = float(mount_z) + load_vehicle(root / "config" / "vehicle.yaml").wheel_radius
    if not height > 0:
        raise ConfigError(f"{path}: camera/mount_z puts the camera {height:g} m above the ground")
    return height


def vo_steps(
    worlds: list[pathlib.Path],
    out: pathlib.Path,
    height: float,
    config: VoStageConfig = VoStageConfig(),
    config_file: pathlib.Path = pathlib.Path("config/vo.yaml"),
) -> list[list[str]]:
    """The ``ssma`` subcommands of the stage for the collected ``worlds`` (their run folders);
    ``config_file``: the odometry's parameters (vo_node's config/vo.yaml)."""
    delta = f"{config.delta_m:g}"
    steps, pooled = [], []
    for world in worlds:
        d = out / world.name
        steps += [
            *odometry_steps(world, d, height, config, config_file),
            ["vo-eval", *_drive(d, world.name), "--split-resets", "--delta", delta, "--json", str(d / "eval.json")],
        ]
        pooled += _drive(d, world.name)
    plot = ["--plot", str(out / "vo.png"), "--json", str(out / "vo.json")]
    steps.append(["vo-eval", *pooled, "--split-resets", "--delta", delta, *plot])
    return steps


def odometry_steps(
    world: pathlib.Path, d: pathlib.Path, height: float, config: VoStageConfig, config_file: pathlib.Path
) -> list[list[str]]:
    """``vo-export`` of a collected world's bag into ``d`` and ``vo`` over it: d/trajectory.txt,
    d/stats.json, d/frames.txt (each frame's status)."""
    return [
        ["vo-export", "--bag", str(world / "collect.bag"), "--out", str(d)],
        ["vo", "--images", str(d), "--camera-height", f"{height:g}", "--scale", config.scale]
        + ["--config", str(config_file)]
        + ["--out", str(d / "trajectory.txt"), "--stats", str(d / "stats.json")]
        + ["--frame-log", str(d / "frames.txt"), "--quiet"],
    ]


def poses_step(d: pathlib.Path, out: pathlib.Path) -> list[str]:
    """``vo-poses`` of the odometry in ``d`` (a vo-export folder with trajectory.txt): base_link's
    poses in out/poses.txt (anchored at the start and each reset), their error in out/poses.json."""
    return ["vo-poses", "--est", str(d / "trajectory.txt"), "--camera", str(d / "camera.yaml")] + [
        "--gt",
        str(d / "groundtruth_base.txt"),
        "--out",
        str(out / "poses.txt"),
        "--json",
        str(out / "poses.json"),
    ]


def _drive(d: pathlib.Path, label: str) -> list[str]:
    return ["--est", str(d / "trajectory.txt"), "--gt", str(d / "groundtruth.txt"), "--label", label]


def delete_frames(out: pathlib.Path) -> int:
    """Removes the exported frames (image_0/, image_2/) of every drive under ``out``; how many folders."""
    folders = [f for f in sorted(out.glob("*/image_[02]")) if f.is_dir()]
    for folder in folders:
        shutil.rmtree(folder)
    return len(folders)


def lost_frames(stats: dict) -> int:
    """Frames of a vo_run without a tracked pose (initialising, lost or rejected)."""
    status = stats.get("status") or {}
    return int(sum(status.get(k, 0) for k in LOST_STATUSES))


def _round(value, digits: int = 3):
    return None if value is None else round(float(value), digits)


def _pct(part: float, whole: float) -> float | None:
    return 100.0 * part / whole if whole > 0 else None


def _figures(evaluation: dict) -> dict:
    """The APE and RPE figures of one vo-eval total, rounded."""
    keys = ("path_m", "ape_se3_m", "ape_se3_pct", "ape_sim3_m", "ape_sim3_pct", "rpe_10m_pct")
    return {k: _round(evaluation.get(k)) for k in keys}


def vo_summary(drives: list[tuple[str, dict, dict]], total: dict) -> dict:
    """summary.json's ``vo``: ``drives`` are (world, its vo_run stats.json, the ``total`` of its
    own vo-eval), ``total`` the pooled vo-eval's. Frames, lost frames and tracking losses are
    summed over the drives; ms_per_frame is vo_run's mean weighted by the drives' frames."""
    rows = []
    for world, stats, evaluation in drives:
        frames, lost = int(stats.get("frames", 0)), lost_frames(stats)
        rows.append(
            {
                "world": world,
                **_figures(evaluation),
                "frames": frames,
                "lost_frames": lost,
                "lost_frames_pct": _round(_pct(lost, frames)),
                "ms_per_frame": _round(stats.get("ms_mean")),
                "tracking_losses": int(stats.get("tracking_losses", 0)),
                "stretches": int(evaluation.get("drives", 1)),
            }
        )
    frames = sum(r["frames"] for r in rows)
    lost = sum(r["lost_frames"] for r in rows)
    timed = [(r["frames"], r["ms_per_frame"]) for r in rows if r["ms_per_frame"] is not None]
    ms = sum(n * m for n, m in timed) / sum(n for n, _ in timed) if sum(n for n, _ in timed) else None
    sizes = {(s.get("width"), s.get("height")) for _, s, _ in drives}
    return {
        **_figures(total),
        "lost_frames": lost,
        "lost_frames_pct": _round(_pct(lost, frames)),
        "ms_per_frame": _round(ms),
        "frames": frames,
        "tracking_losses": sum(r["tracking_losses"] for r in rows),
        "stretches": int(total.get("drives", len(rows))),
        "image_size": list(sizes.pop()) if len(sizes) == 1 else None,
        "drives": rows,
    }


def targets_met(figures: dict) -> dict[str, bool | None]:
    """For each of TARGETS: whether ``figures`` (summary.json's ``vo`` or one of its drives)
    meets it; None when the figure is missing."""
    return {k: None if figures.get(k) is None else figures[k] <= limit for k, limit in TARGETS.items()}
