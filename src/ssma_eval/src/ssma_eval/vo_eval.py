"""Visual odometry against ground truth: APE after SE(3) and Sim(3) alignment, RPE per distance.

``ssma vo-eval --est EST.txt --gt GT.txt`` reads two TUM trajectories (``t x y z qx qy qz qw``),
pairs their poses by stamp (within 0.01 s) and reports, with evo (evo_ape -a / -as, evo_rpe):

- ``ape_se3_m``: RMSE of the position error once the estimate is aligned on the ground truth
  by a rotation and translation (Umeyama); ``ape_sim3_m`` with the scale fitted too
  (``sim3_scale``: the factor that brings the estimate to metres);
- ``path_m``: the ground truth's path length over the paired poses; ``ape_*_pct``: APE over it;
- ``rpe_10m_pct``: the RMSE of the relative position error over every pair of poses ``--delta``
  m of ground-truth path apart, over ``--delta``, in percent (None when the path is shorter).
  Segments are measured on the ground truth, so that an estimate's wrong scale shows as error
  rather than as longer or shorter segments; the estimate is the SE(3)-aligned, unscaled one.

Give --est and --gt once per drive to pool drives (each aligned on its own; APE and RPE the RMSE
over all their errors, path_m the sum). ``gt_jumps`` counts the vehicle resets (ground-truth steps
faster than 10 m/s, ``gt_jump_m`` long); --split-resets makes each stretch between them a drive.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import os
import pathlib
import sys

import numpy as np

from ssma_eval.bag_summary import SummaryConfig
from ssma_eval.vo_export import jump_indices, write_text_atomic


class EvalError(RuntimeError):
    """A trajectory that cannot be read or evaluated; the message names the file."""


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    delta_m: float = 10.0  #: RPE segment length (m of ground-truth path)
    max_diff_s: float = 0.01  #: poses further apart in time than this are not paired
    #: a segment is kept when its length is within this fraction of delta_m (evo's default)
    rel_delta_tol: float = 0.1
    #: m/s: a ground-truth step faster than this is a vehicle reset (counted in gt_jumps)
    teleport_speed: float = SummaryConfig.teleport_speed
    #: split_resets: poses left out after each reset (the vehicle settles, the estimate restarts)
    settle_poses: int = 5
    #: split_resets: stretches between resets with fewer poses, or less path, are left out
    min_poses: int = 30
    min_path_m: float = 5.0


@dataclasses.dataclass
class _Drive:
    """One drive's figures and the error samples that totals pool."""

    result: dict
    se3_err: np.ndarray
    sim3_err: np.ndarray
    rpe_err: np.ndarray | None
    xy: dict  #: name -> (n, 2) positions for the plot
    jumps: np.ndarray  #: indices of the poses after a ground-truth jump (not drawn as path)


def read_tum(path: os.PathLike | str, name: str | None = None):
    """The evo PoseTrajectory3D of a TUM file, its lines checked first: EvalError names the file
    and line of a malformed one (not 8 numbers, non-finite, zero quaternion, stamp not increasing)."""
    from evo.core.trajectory import PoseTrajectory3D

    from ssma_learning.pose_file import PoseFileError
    from ssma_learning.pose_file import read_tum as read_tum_arrays

    path = pathlib.Path(path)
    try:
        t, xyz, quat = read_tum_arrays(path, what="trajectory file", min_poses=1)
    except PoseFileError as err:
        raise EvalError(str(err)) from err
    traj = PoseTrajectory3D(positions_xyz=xyz, orientations_quat_wxyz=quat[:, [3, 0, 1, 2]], timestamps=t)
    traj.name = name or path.stem
    return traj


def _span(traj) -> str:
    return f"{traj.timestamps[0]:.3f} to {traj.timestamps[-1]:.3f} s, {traj.num_poses} poses"


def _rmse(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(errors))))


def _pct(metres: float | None, path_m: float) -> float | None:
    return None if metres is None or not path_m > 0 else 100.0 * metres / path_m


def _rounded(d: dict) -> dict:
    return {k: round(v, 6) if isinstance(v, float) else v for k, v in d.items()}


def _evaluate_drive(est_path, gt_path, label: str | None, config: EvalConfig) -> _Drive:
    from evo.core import sync

    gt = read_tum(gt_path, "ground truth")
    est = read_tum(est_path, label)
    label = est.name
    try:
        gt_s, est_s = sync.associate_trajectories(gt, est, max_diff=config.max_diff_s)
    except sync.SyncException:
        raise EvalError(
            f"no pose of {est_path} ({_span(est)}) is within {config.max_diff_s} s of one of {gt_path} ({_span(gt)})"
        ) from None
    if gt_s.num_poses < 3:
        raise EvalError(f"only {gt_s.num_poses} poses of {est_path} pair with {gt_path}: too few to align")
    return _drive_figures(gt_s, est_s, label, est_path, gt_path, est.num_poses, config)


def _stretches(est_path, gt_path, label: str | None, config: EvalConfig) -> list[_Drive]:
    """The drive cut at the ground truth's resets into stretches, each evaluated as a drive of
    its own (the vehicle teleported: a new sequence for any odometry)."""
    from evo.core import sync

    gt = read_tum(gt_path, "ground truth")
    est = read_tum(est_path, label)
    try:
        gt_s, est_s = sync.associate_trajectories(gt, est, max_diff=config.max_diff_s)
    except sync.SyncException:
        raise EvalError(f"no pose of {est_path} is within {config.max_diff_s} s of one of {gt_path}") from None
    jumps = jump_indices(gt_s.timestamps, gt_s.positions_xyz, config.teleport_speed)
    bounds = [0, *map(int, jumps), gt_s.num_poses]
    drives = []
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        a = a + (config.settle_poses if k > 0 else 0)
        if b - a < config.min_poses:
            continue
        g, e = copy.deepcopy(gt_s), copy.deepcopy(est_s)
        g.reduce_to_ids(np.arange(a, b))
        e.reduce_to_ids(np.arange(a, b))
        if g.path_length < config.min_path_m:
            continue
        drives.append(_drive_figures(g, e, f"{est.name} {a}-{b}", est_path, gt_path, b - a, config))
    if not drives:
        raise EvalError(f"{est_path}: no stretch between resets of {gt_path} is long enough to evaluate")
    return drives


def _drive_figures(gt_s, est_s, label, est_path, gt_path, est_poses: int, config: EvalConfig) -> _Drive:
    from evo.core import filters, geometry, metrics

    est_se3, est_sim3 = copy.deepcopy(est_s), copy.deepcopy(est_s)
    try:
        est_se3.align(gt_s)
        _, _, scale = est_sim3.align(gt_s, correct_scale=True)
    except geometry.GeometryException as err:
        raise EvalError(f"cannot align {est_path} on {gt_path}: {err}") from None
    errors = {}
    for name, aligned in (("se3", est_se3), ("sim3", est_sim3)):
        ape = metrics.APE(metrics.PoseRelation.translation_part)
        ape.process_data((gt_s, aligned))
        errors[name] = np.asarray(ape.error, float)
    rpe = metrics.RPE(
        metrics.PoseRelation.translation_part,
        delta=config.delta_m,
        delta_unit=metrics.Unit.meters,
        rel_delta_tol=config.rel_delta_tol,
        all_pairs=True,
        pairs_from_reference=True,
    )
    try:
        rpe.process_data((gt_s, est_se3))
        rpe_err = np.asarray(rpe.error, float)
    except filters.FilterException:  # no pair of poses delta_m of path apart
        rpe_err = None
    path_m = float(gt_s.path_length)
    jumps = jump_indices(gt_s.timestamps, gt_s.positions_xyz, config.teleport_speed)
    jump_m = float(np.sum(np.linalg.norm(gt_s.positions_xyz[jumps] - gt_s.positions_xyz[jumps - 1], axis=1)))
    ape_se3, ape_sim3 = _rmse(errors["se3"]), _rmse(errors["sim3"])
    rpe_pct = None if rpe_err is None else 100.0 * _rmse(rpe_err) / config.delta_m
    result = {
        "label": label,
        "est": str(est_path),
        "gt": str(gt_path),
        "poses": int(gt_s.num_poses),
        "est_poses": int(est_poses),
        "duration_s": float(gt_s.timestamps[-1] - gt_s.timestamps[0]),
        "path_m": path_m,
        "ape_se3_m": ape_se3,
        "ape_se3_pct": _pct(ape_se3, path_m),
        "ape_sim3_m": ape_sim3,
        "ape_sim3_pct": _pct(ape_sim3, path_m),
        "sim3_scale": float(scale),
        "rpe_delta_m": float(config.delta_m),
        "rpe_segments": 0 if rpe_err is None else int(len(rpe_err)),
        "rpe_10m_pct": rpe_pct,
        "gt_jumps": int(len(jumps)),
        "gt_jump_m": jump_m,
    }
    xy = {
        "gt": gt_s.positions_xyz[:, :2],
        "se3": est_se3.positions_xyz[:, :2],
        "sim3": est_sim3.positions_xyz[:, :2],
    }
    return _Drive(_rounded(result), errors["se3"], errors["sim3"], rpe_err, xy, jumps)


def evaluate(
    est_path: os.PathLike | str,
    gt_path: os.PathLike | str,
    delta_m: float = 10.0,
    plot: os.PathLike | str | None = None,
    label: str | None = None,
    max_diff_s: float = 0.01,
    split_resets: bool = False,
) -> dict:
    """The figures of the module's docstring for one drive (``label``: its name in the plot and
    the dict; default the estimate's file name). ``plot``: also a PNG of the xy paths there.
    ``split_resets``: the drive cut at the ground truth's resets into stretches, each aligned
    on its own, pooled as evaluate_many pools drives (its dict)."""
    config = EvalConfig(delta_m=delta_m, max_diff_s=max_diff_s)
    if split_resets:
        return _pooled(_stretches(est_path, gt_path, label, config), delta_m, plot)
    drive = _evaluate_drive(est_path, gt_path, label, config)
    if plot is not None:
        plot_paths(pathlib.Path(plot), [drive])
    return drive.result


def evaluate_many(
    pairs,
    delta_m: float = 10.0,
    plot: os.PathLike | str | None = None,
    max_diff_s: float = 0.01,
    split_resets: bool = False,
) -> dict:
    """``{"drives": [evaluate's dict per drive], "total": {...}}`` of ``(est, gt)`` or
    ``(est, gt, label)`` pairs. Each drive is aligned on its own; the total APE and RPE are the
    RMSE over all drives' errors, path_m, poses and duration_s the sums. ``split_resets``: each
    drive's stretches between resets are drives."""
    config = EvalConfig(delta_m=delta_m, max_diff_s=max_diff_s)
    drives = []
    for pair in pairs:
        est, gt, *rest = pair
        label = rest[0] if rest else None
        if split_resets:
            drives.extend(_stretches(est, gt, label, config))
        else:
            drives.append(_evaluate_drive(est, gt, label, config))
    return _pooled(drives, delta_m, plot)


def _pooled(drives: list[_Drive], delta_m: float, plot) -> dict:
    if not drives:
        raise EvalError("no drives to evaluate")
    path_m = sum(d.result["path_m"] for d in drives)
    se3 = _rmse(np.concatenate([d.se3_err for d in drives]))
    sim3 = _rmse(np.concatenate([d.sim3_err for d in drives]))
    segments = [d.rpe_err for d in drives if d.rpe_err is not None]
    rpe = 100.0 * _rmse(np.concatenate(segments)) / delta_m if segments else None
    total = {
        "drives": len(drives),
        "poses": sum(d.result["poses"] for d in drives),
        "est_poses": sum(d.result["est_poses"] for d in drives),
        "duration_s": sum(d.result["duration_s"] for d in drives),
        "path_m": path_m,
        "ape_se3_m": se3,
        "ape_se3_pct": _pct(se3, path_m),
        "ape_sim3_m": sim3,
        "ape_sim3_pct": _pct(sim3, path_m),
        "rpe_delta_m": float(delta_m),
        "rpe_segments": int(sum(len(s) for s in segments)),
        "rpe_10m_pct": rpe,
        "gt_jumps": sum(d.result["gt_jumps"] for d in drives),
        "gt_jump_m": sum(d.result["gt_jump_m"] for d in drives),
    }
    if plot is not None:
        plot_paths(pathlib.Path(plot), drives)
    return {"drives": [d.result for d in drives], "total": _rounded(total)}


def _figures(r: dict, which: str) -> str:
    pct = r[f"ape_{which}_pct"]
    return f"APE {r[f'ape_{which}_m']:.2f} m" + ("" if pct is None else f" ({pct:.2f} %)")


def plot_paths(path: pathlib.Path, drives: list[_Drive]) -> None:
    """A PNG of each drive's xy paths (ground truth, SE(3)- and Sim(3)-aligned estimate), one panel
    a drive in rows of 4, written whole or not at all."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cols = min(len(drives), 4)  # rows of at most 4 panels: a report page stays readable
    rows = -(-len(drives) // cols)
    fig = Figure(figsize=(5 * cols, 5 * rows), layout="constrained")
    FigureCanvasAgg(fig)
    for k, drive in enumerate(drives):
        ax = fig.add_subplot(rows, cols, k + 1)
        r = drive.result
        xy = {name: np.insert(v, drive.jumps, np.nan, axis=0) for name, v in drive.xy.items()}
        resets = f", {r['gt_jumps']} resets not drawn" if r["gt_jumps"] else ""
        ax.plot(*xy["gt"].T, "k-", lw=2, label=f"ground truth ({r['path_m']:.1f} m{resets})")
        ax.plot(*xy["se3"].T, "-", color="tab:red", lw=1.2, label=f"estimate, SE(3)-aligned: {_figures(r, 'se3')}")
        ax.plot(
            *xy["sim3"].T,
            "--",
            color="tab:blue",
            lw=1.2,
            label=f"estimate, Sim(3)-aligned (scale {r['sim3_scale']:.3f}): {_figures(r, 'sim3')}",
        )
        ax.plot(*drive.xy["gt"][0], "ko", ms=6, label="start")
        rpe = "n/a (path too short)" if r["rpe_10m_pct"] is None else f"{r['rpe_10m_pct']:.2f} %"
        ax.set_title(f"{r['label']}: RPE per {r['rpe_delta_m']:g} m {rpe}")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, dpi=110, format="png")
    os.replace(tmp, path)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--est", type=pathlib.Path, action="append", required=True, metavar="EST.txt", help="estimated TUM trajectory"
    )
    parser.add_argument(
        "--gt", type=pathlib.Path, action="append", required=True, metavar="GT.txt", help="ground-truth TUM trajectory"
    )
    parser.add_argument("--delta", type=float, default=EvalConfig.delta_m, metavar="M", help="RPE segment length (m)")
    parser.add_argument("--plot", type=pathlib.Path, metavar="OUT.png", help="also a plot of the xy paths")
    parser.add_argument("--json", type=pathlib.Path, metavar="OUT.json", help="also write the figures here")
    parser.add_argument("--label", action="append", metavar="NAME", help="name of the drive (default: EST's name)")
    parser.add_argument("--split-resets", action="store_true", help="each stretch between vehicle resets a drive")


def run(args: argparse.Namespace) -> int:
    labels = args.label or []
    if len(args.est) != len(args.gt) or len(labels) not in (0, len(args.est)):
        print("ssma vo-eval: give --gt (and --label, if any) once per --est", file=sys.stderr)
        return 2
    if not args.delta > 0:
        print(f"ssma vo-eval: --delta must be > 0, not {args.delta}", file=sys.stderr)
        return 2
    try:
        if len(args.est) == 1:
            label = labels[0] if labels else None
            result = evaluate(args.est[0], args.gt[0], args.delta, args.plot, label, split_resets=args.split_resets)
        else:
            drives = enumerate(zip(args.est, args.gt, strict=True))
            pairs = [(e, g, *([labels[k]] if labels else [])) for k, (e, g) in drives]
            result = evaluate_many(pairs, args.delta, args.plot, split_resets=args.split_resets)
    except EvalError as error:
        print(f"ssma vo-eval: {error}", file=sys.stderr)
        return 1
    total = result.get("total", result)
    if total["gt_jumps"] and not args.split_resets:
        print(
            f"ssma vo-eval: warning: the ground truth jumps {total['gt_jumps']} times (vehicle resets, "
            f"{total['gt_jump_m']:.1f} m of path_m): no estimate follows a reset, so the errors across "
            "them are not drift",
            file=sys.stderr,
        )
    text = json.dumps(result, indent=2)
    print(text)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.json, text + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vo-eval", description=__doc__.strip().splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
