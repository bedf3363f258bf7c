"""Monocular visual odometry over a folder of frames (KITTI or TUM layout), no ROS: a TUM trajectory.

Runs the workspace's ``vo_run`` (the same C++ core as ``vo_node``) with these options; it
prints progress, frames per second and a summary, and writes the camera's trajectory
(``odom -> camera_optical_frame``) atomically.
"""

from __future__ import annotations

import argparse
import os

from ssma_eval.paths import repo_root


def vo_run_binary() -> str:
    return str(repo_root() / "devel" / "lib" / "ssma_vo" / "vo_run")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    layouts = "KITTI layout (image_0/ or image_2/, times.txt, calib.txt) or TUM layout (rgb.txt, rgb/)"
    parser.add_argument("--images", required=True, help=layouts)
    parser.add_argument(
        "--intrinsics", help="calib.txt, intrinsics YAML or a camera_info YAML (default DIR/calib.txt, DIR/camera.yaml)"
    )
    parser.add_argument("--camera-height", type=float, required=True, help="m of the camera above the ground")
    parser.add_argument("--camera-pitch", type=float, help="downward pitch of the camera, deg (default 0)")
    parser.add_argument(
        "--scale", choices=("ground", "wheel", "both", "none"), help="where metric scale comes from (default ground)"
    )
    parser.add_argument("--out", required=True, help="the TUM trajectory to write")
    parser.add_argument("--config", help="the odometry's parameters (config/vo.yaml); the flags override it")
    parser.add_argument("--stats", help="the run's figures as JSON")
    parser.add_argument("--frame-log", help="a line a frame: index stamp status tracked inliers keyframe issue")
    parser.add_argument("--max-frames", type=int, help="the first N frames only")
    parser.add_argument("--quiet", action="store_true", help="no progress and no summary")


def command_line(args: argparse.Namespace) -> list[str]:
    cmd = [vo_run_binary(), "--images", args.images, "--camera-height", str(args.camera_height), "--out", args.out]
    optional = {
        "--intrinsics": args.intrinsics,
        "--camera-pitch": args.camera_pitch,
        "--scale": args.scale,
        "--config": args.config,
        "--stats": args.stats,
        "--frame-log": args.frame_log,
        "--max-frames": args.max_frames,
    }
    for flag, value in optional.items():
        if value is not None:
            cmd += [flag, str(value)]
    if args.quiet:
        cmd.append("--quiet")
    return cmd


def run(args: argparse.Namespace) -> int:
    cmd = command_line(args)
    if not os.access(cmd[0], os.X_OK):
        print(f"ssma vo: {cmd[0]} is not built; run 'make setup' first")
        return 2
    os.execv(cmd[0], cmd)
    return 1  # not reached
