"""Build bird's-eye-view datasets (BEV images, full and weak masks) from scenario runs.

Each RUN is a folder written by `ssma scenario` (collect.bag + ground_truth/). The
weak annotation of each world is drawn once from its ground truth (see
ssma_learning.bev_labels) and saved beside the samples as weak_map.png. Where the
world's ground truth has the terrain's heights (terrain_height.png) the masks take the
class where each cell's camera ray meets the terrain under the vehicle's 6-DoF pose;
worlds without them get the planar masks (flat ground under the planar pose), and the
dataset's .json says which ("masks").
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import cv2
from tqdm import tqdm

from ssma_learning.bev import BevConfig, BevProjector
from ssma_learning.bev_dataset import build_bev_samples, save_bev_samples
from ssma_learning.bev_labels import GroundTruthMap, TerrainHeights, WeakLabelConfig, weak_class_map
from ssma_learning.ros.bag_source import (
    BagReadError,
    iter_camera_frames,
    read_camera_geometry,
    read_pose_track,
    run_seed,
)
from ssma_learning.vehicle import VEHICLE


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="+", type=pathlib.Path, metavar="RUN", help="scenario run folders")
    parser.add_argument("--out", type=pathlib.Path, required=True, help="folder of the <run>.npz files")
    parser.add_argument("--spacing", type=float, default=1.0, help="m driven between kept frames (default 1)")
    parser.add_argument("--resolution", type=float, default=BevConfig.resolution, help="m per BEV pixel")
    parser.add_argument("--length", type=float, default=BevConfig.length, help="m covered ahead")
    parser.add_argument("--width", type=float, default=BevConfig.width, help="m covered across")
    parser.add_argument(
        "--ground-z",
        type=float,
        default=VEHICLE.ground_z,
        help="flat ground's z in base_link (m; base_link is at axle height: config/vehicle.yaml)",
    )
    parser.add_argument(
        "--planar-masks",
        action="store_true",
        help="masks under the planar pose on flat ground even where the world's heights are known",
    )


def build_run(
    run: pathlib.Path, out: pathlib.Path, config: BevConfig, spacing: float, ground_z: float, planar: bool = False
) -> int:
    bag = run / "collect.bag"
    gt = GroundTruthMap.load(run / "ground_truth")
    terrain = None if planar else TerrainHeights.load(run / "ground_truth")
    if terrain is None and not planar:
        print(f"{run}: the ground truth has no terrain heights (an older world): planar masks", file=sys.stderr)
    seed = run_seed(bag)
    weak = weak_class_map(gt, WeakLabelConfig(seed=seed or 0))
    K, size, T = read_camera_geometry(bag)
    projector = BevProjector(K, T, size, config, ground_z=ground_z)
    frames = tqdm(iter_camera_frames(bag), desc=run.name, unit="frame", file=sys.stderr)
    track = read_pose_track(bag)
    stats = {}
    samples = build_bev_samples(frames, track, projector, gt, weak, min_spacing=spacing, stats=stats, terrain=terrain)
    n_gaps, gap_s = track.gaps()
    if n_gaps:
        print(
            f"{run}: {n_gaps} gap{'s' if n_gaps > 1 else ''} of the odometry longer than {track.max_gap:g} s "
            f"({gap_s:.1f} s in all): "
            f"{stats['frames_without_pose']} camera frames without a pose, not used",
            file=sys.stderr,
        )
    save_bev_samples(
        samples,
        out / f"{run.name}.npz",
        {
            "run": str(run),
            "world_seed": seed,
            "bev": config.__dict__,
            "spacing_m": spacing,
            "masks": "planar" if terrain is None else "terrain ray cast",
            "odometry_gaps": {"count": n_gaps, "total_s": round(gap_s, 2), "max_gap_s": track.max_gap},
            "frames_without_pose": stats["frames_without_pose"],
        },
    )
    cv2.imwrite(str(out / f"{run.name}.weak_map.png"), weak.classes[::-1])
    return len(samples.stamps)


def run(args: argparse.Namespace) -> int:
    config = BevConfig(length=args.length, width=args.width, resolution=args.resolution)
    total, failed = 0, 0
    for r in args.runs:
        try:
            n = build_run(r, args.out, config, args.spacing, args.ground_z, args.planar_masks)
        except (BagReadError, ValueError, OSError) as err:
            print(f"ssma bev-dataset: skipping {r}: {err}", file=sys.stderr)
            failed += 1
            continue
        print(f"{r}: {n} BEV samples")
        total += n
    print(f"ssma bev-dataset: {total} samples from {len(args.runs) - failed} runs in {args.out}")
    return 0 if failed < len(args.runs) else 1
