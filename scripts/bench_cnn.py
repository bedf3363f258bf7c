#!/usr/bin/env python3
"""Speed of the visual pipeline per camera frame on ONE torch thread: BEV warp (cv2.remap)
plus MobileNetV2 segmentation (eval, no_grad, batch 1), as visual_node runs it
(``MobileNetSegmenter.probabilities``: the mean of the BEV's and its mirror's softmax, two
forward passes; ``--no-mirror``: one, as ``~mirror_average: false``).

Prints JSON: median and 90th percentile ms of warp, inference and their sum at the default
BEV (BevConfig: 128x128 cells at 0.05 m) and at the paper's 500x500 input. The camera is
the simulator's (320x240, 60 degrees horizontal field of view, config/sensors.yaml),
pitched down 20 degrees. Target: warp + inference <= 20 ms at the default size.

    scripts/bench_cnn.py [--calls 50] [--width-mult 0.5] [--no-mirror]
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src" / "ssma_learning" / "src"))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from ssma_learning.bev import BevConfig, BevProjector  # noqa: E402
from ssma_learning.segmentation import MobileNetSegmenter, SegmentationConfig, images_to_tensor  # noqa: E402
from ssma_learning.vehicle import VEHICLE  # noqa: E402


def camera(width: int = 320, height: int = 240, hfov_deg: float = 60.0, pitch_deg: float = 20.0):
    f = width / 2 / math.tan(math.radians(hfov_deg) / 2)
    K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]])
    p = math.radians(pitch_deg)
    pitch = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    T = np.eye(4)
    T[:3, :3] = pitch @ np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]])  # optical z forward, pitched down
    T[:3, 3] = (0.60, 0.0, 0.78)
    return K, T, (width, height)


def bench(model: MobileNetSegmenter, config: BevConfig, calls: int, mirror: bool) -> dict:
    K, T, size = camera()
    projector = BevProjector(K, T, size, config, ground_z=VEHICLE.ground_z)
    image = np.random.default_rng(0).integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)
    warp, infer = [], []
    with torch.no_grad():
        for i in range(calls + 5):  # the first calls warm the allocator up
            t0 = time.perf_counter()
            bev, _ = projector.project(image)
            t1 = time.perf_counter()
            model.probabilities(images_to_tensor(bev[None]), mirror).numpy()
            t2 = time.perf_counter()
            if i >= 5:
                warp.append((t1 - t0) * 1e3)
                infer.append((t2 - t1) * 1e3)
    total = np.add(warp, infer)

    def stats(v):
        return {"median_ms": round(float(np.median(v)), 2), "p90_ms": round(float(np.percentile(v, 90)), 2)}

    return {
        "bev": f"{config.rows}x{config.cols}",
        "resolution_m": config.resolution,
        "warp": stats(warp),
        "inference": stats(infer),
        "total": stats(total),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument("--calls", type=int, default=50)
    parser.add_argument("--width-mult", type=float, default=0.5)
    parser.add_argument("--no-mirror", action="store_true", help="one forward pass (~mirror_average: false)")
    args = parser.parse_args()
    mirror = not args.no_mirror
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = MobileNetSegmenter(SegmentationConfig(width_mult=args.width_mult)).eval()
    default = BevConfig()
    paper = BevConfig(resolution=default.length / 500)  # same 6.4 m square, 500x500 cells
    results = {
        "threads": torch.get_num_threads(),
        "width_mult": args.width_mult,
        "mirror_average": mirror,
        "default": bench(model, default, args.calls, mirror),
        "paper_500": bench(model, paper, max(5, args.calls // 5), mirror),
    }
    results["default_meets_20ms"] = results["default"]["total"]["median_ms"] <= 20.0
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
