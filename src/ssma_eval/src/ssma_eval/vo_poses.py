"""Visual odometry as base_link poses for the learning and the map (``--poses vo``, issue 18).

``ssma vo-poses --est trajectory.txt --camera camera.yaml --gt groundtruth_base.txt --out poses.txt``
turns vo_run's trajectory (``odom -> camera_optical_frame``, its odom frame being base_link at the
first frame) into base_link's poses in the world's odom frame, which ``ssma train-ssl --poses``
and ``ssma map-eval --poses`` replay in place of the simulator's ground truth:

- base_link = camera pose x the camera mount's inverse (camera.yaml's ``base_to_camera``);
- **anchors**: the drive's first pose is the ground truth's (a robot is told where it starts,
  as a map's origin is chosen), and so is the pose after each vehicle reset (the simulator's
  driver teleports a stuck vehicle: a person carrying the robot to a known place). Between
  anchors every pose is the odometry's, moved rigidly by the anchor: its drift stays in.
  Resets are the ground truth's steps faster than 10 m/s (as ``vo-eval --split-resets``).
  ``--anchor start`` anchors only the first pose: a reset is then driven over as the odometry
  saw it.

``--json FILE``: how far these poses are from the truth (position RMSE and largest error, m,
over the frames paired with ground truth), the anchors, the path. Files are written whole or
not at all. Exit status 2 names a file that cannot be used.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys

import numpy as np

from ssma_eval.bag_summary import SummaryConfig
from ssma_eval.vo_files import jump_indices, tum_text, write_text_atomic


class VoPosesError(RuntimeError):
    """An input that cannot be used; the message names it."""


@dataclasses.dataclass(frozen=True)
class VoPosesConfig:
    max_diff_s: float = 0.01  #: an odometry pose and a ground-truth pose this close in time are paired
    teleport_speed: float = SummaryConfig.teleport_speed  #: m/s: a faster ground-truth step is a reset
    anchor: str = "resets"  #: "resets": the first pose and each reset's; "start": the first only


def _matrices(xyz: np.ndarray, quat: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    m = np.tile(np.eye(4), (len(xyz), 1, 1))
    m[:, :3, :3] = Rotation.from_quat(quat).as_matrix()
    m[:, :3, 3] = xyz
    return m


def read_mount(path: pathlib.Path) -> np.ndarray:
    """camera.yaml's ``base_to_camera`` (translation, rotation x y z w) as a 4x4 matrix."""
    import yaml

    try:
        doc = yaml.safe_load(path.read_text())
        mount = doc["base_to_camera"]
        t, q = np.asarray(mount["translation"], float), np.asarray(mount["rotation"], float)
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        raise VoPosesError(f"{path}: no base_to_camera translation and rotation ({type(err).__name__}: {err})") from err
    if t.shape != (3,) or q.shape != (4,) or not np.all(np.isfinite(np.r_[t, q])) or np.linalg.norm(q) < 1e-6:
        raise VoPosesError(f"{path}: base_to_camera must be 3 finite numbers and a non-zero quaternion")
    return _matrices(t[None], (q / np.linalg.norm(q))[None])[0]


def anchored_poses(
    t_est: np.ndarray,
    cam: np.ndarray,
    mount: np.ndarray,
    t_gt: np.ndarray,
    gt: np.ndarray,
    config: VoPosesConfig = VoPosesConfig(),
) -> tuple[np.ndarray, np.ndarray, dict]:
    """(stamps, base_link poses (n, 4, 4) in odom, figures) of the odometry's camera poses ``cam``
    at ``t_est``, anchored on the ground-truth base_link poses ``gt`` at ``t_gt`` (see the module)."""
    base = cam @ np.linalg.inv(mount)
    j = np.clip(np.searchsorted(t_gt, t_est), 1, len(t_gt) - 1)
    nearest = np.where(np.abs(t_gt[j - 1] - t_est) <= np.abs(t_gt[j] - t_est), j - 1, j)
    paired = np.abs(t_gt[nearest] - t_est) <= config.max_diff_s
    if not paired.any():
        raise VoPosesError(f"no odometry pose is within {config.max_diff_s} s of a ground-truth pose")
    idx = np.flatnonzero(paired)
    first = int(idx[0])  # the odometry before the ground truth starts has no anchor
    resets = idx[jump_indices(t_est[idx], gt[nearest[idx], :3, 3], config.teleport_speed)]
    anchors = [first] + ([int(k) for k in resets] if config.anchor == "resets" else [])
    out = np.empty_like(base[first:])
    bounds = anchors + [len(base)]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        lift = gt[nearest[a]] @ np.linalg.inv(base[a])
        out[a - first : b - first] = lift @ base[a:b]
    keep = paired[first:]
    err = np.linalg.norm(out[keep, :3, 3] - gt[nearest[first:][keep], :3, 3], axis=1)
    steps = np.linalg.norm(np.diff(gt[nearest[idx], :3, 3], axis=0), axis=1)
    moving = np.ones(len(steps), bool)
    if len(resets):
        moving[np.searchsorted(idx, resets) - 1] = False  # a teleport is not driven
    figures = {
        "poses": int(len(out)),
        "paired": int(keep.sum()),
        "anchor": config.anchor,
        "anchors": len(anchors),
        "resets": int(len(resets)),
        "path_m": round(float(steps[moving].sum()), 2),
        "position_rmse_m": round(float(np.sqrt(np.mean(err**2))), 3),
        "position_max_m": round(float(err.max()), 3),
    }
    return t_est[first:], out, figures


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--est", type=pathlib.Path, required=True, metavar="TUM", help="vo_run's trajectory")
    parser.add_argument(
        "--camera", type=pathlib.Path, required=True, metavar="YAML", help="vo-export's camera.yaml (the mount)"
    )
    parser.add_argument(
        "--gt", type=pathlib.Path, required=True, metavar="TUM", help="vo-export's groundtruth_base.txt (anchors)"
    )
    parser.add_argument("--out", type=pathlib.Path, required=True, metavar="TUM", help="base_link's poses in odom")
    parser.add_argument(
        "--anchor",
        choices=("resets", "start"),
        default=VoPosesConfig.anchor,
        help="ground-truth poses taken at the start and after each vehicle reset (default), or at the start only",
    )
    parser.add_argument("--json", type=pathlib.Path, metavar="FILE", help="the poses' error against the truth")


def run(args: argparse.Namespace) -> int:
    from ssma_learning.pose_file import PoseFileError, read_tum

    try:
        t_est, xyz, q = read_tum(args.est)
        t_gt, gxyz, gq = read_tum(args.gt)
        mount = read_mount(args.camera)
        stamps, poses, figures = anchored_poses(
            t_est, _matrices(xyz, q), mount, t_gt, _matrices(gxyz, gq), VoPosesConfig(anchor=args.anchor)
        )
    except (PoseFileError, VoPosesError) as err:
        print(f"ssma vo-poses: {err}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, tum_text(stamps, poses))
    figures = {"est": str(args.est), "gt": str(args.gt), "out": str(args.out), **figures}
    if args.json is not None:
        write_text_atomic(args.json, json.dumps(figures, indent=2) + "\n")
    print(
        f"ssma vo-poses: {figures['poses']} poses, {figures['anchors']} anchors ({figures['resets']} resets); "
        f"against the truth RMSE {figures['position_rmse_m']} m, largest {figures['position_max_m']} m over "
        f"{figures['path_m']} m -> {args.out}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vo-poses", description=__doc__.strip().splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
