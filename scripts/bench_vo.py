#!/usr/bin/env python3
"""Visual odometry speed on one core: vo_run over a 320x240 and a 1241x376 KITTI-layout
folder of simulator frames, pinned to CPU 0. Prints ms per frame (mean, 95th percentile,
FrameResult::ms) and frames per second (wall, image decoding included) of each, against the
targets (10 ms at 320x240, 25 ms at 1241x376).

The frames: a drive of the simulator rendered at each size (sim_node's sensors/camera/width
and height), exported to the KITTI layout; kept in --work and reused by later runs. With
--from-bag BAG the 320x240 folder is exported from that bag instead of a new drive. When
sim_node is not built, the 1241x376 frames are the 320x240 ones upscaled, and the output
says so.

Usage: scripts/bench_vo.py [--frames N] [--work DIR] [--from-bag BAG] [--vo-run PATH]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

REPO = pathlib.Path(__file__).resolve().parents[1]
VO_RUN = REPO / "devel" / "lib" / "ssma_vo" / "vo_run"
SIM_NODE = REPO / "devel" / "lib" / "ssma_sim" / "sim_node"
CAMERA_RATE = 10.0  #: Hz of the simulator's camera
CAMERA_HEIGHT = 0.95  #: m: the TRACER X camera, 0.78 m above base_link at the 0.17 m axle


@dataclasses.dataclass(frozen=True)
class BenchCase:
    width: int
    height: int
    target_ms: float


CASES = (BenchCase(320, 240, 10.0), BenchCase(1241, 376, 25.0))


@dataclasses.dataclass
class BenchConfig:
    frames: int = 300  #: frames per case
    seed: int = 2  #: the simulator world of the drives (seed 2 drives off at once)
    settle_s: float = 2.0  #: s at the start of a drive left out (the vehicle starting off)
    work: pathlib.Path = REPO / "build" / "bench_vo"
    from_bag: pathlib.Path | None = None
    vo_run: pathlib.Path = VO_RUN


def record_drive(out: pathlib.Path, seed: int, duration: float, width: int, height: int) -> pathlib.Path:
    """A drive of ``duration`` s of sim time with the camera at ``width`` x ``height``,
    recorded by sim_node to out/collect.bag on a ROS master of its own."""
    from ssma_eval.launch_runner import LaunchRunner
    from ssma_eval.run_env import free_port, ros_environment

    out.mkdir(parents=True, exist_ok=True)
    launch = out / "bench_collect.launch"
    launch.write_text(
        "<launch>\n"
        f'  <include file="{REPO / "launch" / "collect.launch"}">\n'
        f'    <arg name="seed" value="{seed}"/>\n'
        f'    <arg name="duration" value="{duration}"/>\n'
        f'    <arg name="out_dir" value="{out}"/>\n'
        "  </include>\n"
        f'  <param name="sim/sensors/camera/width" value="{width}"/>\n'
        f'  <param name="sim/sensors/camera/height" value="{height}"/>\n'
        "</launch>\n"
    )
    port = free_port()
    runner = LaunchRunner(
        ["roslaunch", "-p", str(port), str(launch)],
        ros_environment(port, out),
        out / "roslaunch.log",
        timeout=120 + 20 * duration,
        grace=20,
    )
    runner.start()
    result = runner.wait()
    bag = out / "collect.bag"
    if result.timed_out or not bag.is_file():
        raise RuntimeError(f"the {width}x{height} drive failed (see {out / 'roslaunch.log'})")
    return bag


def upscale(src: pathlib.Path, out: pathlib.Path, width: int, height: int) -> None:
    """``src``'s frames resized to ``width`` x ``height``, the intrinsics scaled with them."""
    import cv2
    import numpy as np
    import yaml

    from ssma_eval.vo_export import calib_text, write_text_atomic

    camera = yaml.safe_load((src / "camera.yaml").read_text())
    sx, sy = width / camera["width"], height / camera["height"]
    for folder in ("image_0", "image_2"):
        if (src / folder).is_dir():
            (out / folder).mkdir(parents=True, exist_ok=True)
            for png in sorted((src / folder).glob("*.png")):
                img = cv2.resize(cv2.imread(str(png), cv2.IMREAD_UNCHANGED), (width, height))
                cv2.imwrite(str(out / folder / png.name), img)
    # Pixel centres: x' + 0.5 = s (x + 0.5).
    camera.update(fx=camera["fx"] * sx, fy=camera["fy"] * sy, width=width, height=height)
    camera.update(cx=(camera["cx"] + 0.5) * sx - 0.5, cy=(camera["cy"] + 0.5) * sy - 0.5)
    K = np.array([[camera["fx"], 0, camera["cx"]], [0, camera["fy"], camera["cy"]], [0, 0, 1]])
    write_text_atomic(out / "calib.txt", calib_text(K))
    write_text_atomic(out / "camera.yaml", yaml.safe_dump(camera, sort_keys=False, default_flow_style=None))
    shutil.copy(src / "times.txt", out / "times.txt")


def frames_folder(case: BenchCase, cfg: BenchConfig, small: pathlib.Path | None) -> tuple[pathlib.Path, str]:
    """The folder of a case's frames (made on first use) and how its frames were made."""
    folder = cfg.work / f"{case.width}x{case.height}"
    source_file = folder / "source.txt"
    times = folder / "times.txt"
    if times.is_file() and source_file.is_file() and len(times.read_text().split()) == cfg.frames:
        return folder, source_file.read_text().strip()
    shutil.rmtree(folder, ignore_errors=True)
    from ssma_eval.vo_export import export_bag

    duration = cfg.frames / CAMERA_RATE
    if case.width == 320 and cfg.from_bag is not None:
        export_bag(cfg.from_bag, folder, start=cfg.settle_s, duration=duration)
        source = f"exported from {cfg.from_bag}"
    elif SIM_NODE.is_file():
        with tempfile.TemporaryDirectory(prefix="bench_vo_drive_") as tmp:
            bag = record_drive(pathlib.Path(tmp), cfg.seed, cfg.settle_s + duration, case.width, case.height)
            export_bag(bag, folder, start=cfg.settle_s, duration=duration)
        source = f"rendered by the simulator at {case.width}x{case.height} (world seed {cfg.seed})"
    elif small is not None:
        upscale(small, folder, case.width, case.height)
        source = f"UPSCALED from the 320x240 frames (sim_node not built: no {case.width}x{case.height} render)"
    else:
        raise RuntimeError(f"no frames for {case.width}x{case.height}: sim_node is not built; pass --from-bag BAG")
    source_file.write_text(source + "\n")
    return folder, source


def run_case(folder: pathlib.Path, cfg: BenchConfig) -> dict:
    """vo_run over ``folder`` on CPU 0; its --stats figures."""
    with tempfile.TemporaryDirectory(prefix="bench_vo_") as tmp:
        stats = pathlib.Path(tmp) / "stats.json"
        command = ["taskset", "-c", "0", str(cfg.vo_run), "--images", str(folder), "--camera-height"]
        command += [str(CAMERA_HEIGHT), "--out", str(pathlib.Path(tmp) / "traj.txt"), "--stats", str(stats), "--quiet"]
        proc = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        if proc.returncode != 0:
            raise RuntimeError(f"vo_run failed ({proc.returncode}): {proc.stderr.strip()}")
        return json.loads(stats.read_text())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    defaults = BenchConfig()
    parser.add_argument("--frames", type=int, default=defaults.frames, help="frames per size (default %(default)s)")
    parser.add_argument("--work", type=pathlib.Path, default=defaults.work, help="frame folders, kept (%(default)s)")
    parser.add_argument("--from-bag", type=pathlib.Path, help="export the 320x240 frames from this bag")
    parser.add_argument("--vo-run", type=pathlib.Path, default=defaults.vo_run, help="the vo_run binary")
    args = parser.parse_args(argv)
    cfg = BenchConfig(frames=args.frames, work=args.work, from_bag=args.from_bag, vo_run=args.vo_run)
    if not cfg.vo_run.is_file():
        print(f"bench_vo: {cfg.vo_run} is not built; run 'make setup' first", file=sys.stderr)
        return 2
    print(f"bench_vo: vo_run pinned to CPU 0, {cfg.frames} frames a size, camera height {CAMERA_HEIGHT} m")
    small = None
    for case in CASES:
        try:
            folder, source = frames_folder(case, cfg, small)
            s = run_case(folder, cfg)
        except (RuntimeError, OSError) as error:
            print(f"bench_vo: {case.width}x{case.height}: {error}", file=sys.stderr)
            return 1
        small = small or folder
        ok = s["ms_mean"] <= case.target_ms
        print(
            f"  {case.width}x{case.height}: {s['ms_mean']:.2f} ms a frame mean, {s['ms_p95']:.2f} ms p95, "
            f"{s['fps']:.1f} fps over {s['frames']} frames (target <= {case.target_ms:g} ms: "
            f"{'met' if ok else 'NOT MET'}); tracking {s['status']['tracking']}, "
            f"tracking losses {s['tracking_losses']}"
        )
        print(f"    frames {source}: {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
