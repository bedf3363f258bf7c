#!/usr/bin/env python3
"""Visual odometry memory over a long drive: vo_run's resident memory (RSS) along --minutes of
10 Hz frames, against issue 18's bound (a 30-minute drive grows RSS by at most 10 %).

The frames: a drive's KITTI-layout folder (``ssma vo-export``; --frames DIR, or --from-bag BAG
exported into --work, or by default a simulator drive of --drive-s s recorded and exported
there) played over and over: a folder of symbolic links to its images, with times.txt,
wheel_speed.txt and imu.txt continued loop after loop, so that the odometry sees one drive of
--minutes (each loop's start is a jump, like a vehicle reset). vo_run runs pinned to CPU 0;
its VmRSS is read from /proc every --every s. Printed: RSS after the first minute of the drive
(the map and the window built: the reference), at the end, the largest, and the growth over
the reference, with vo_run's frames per second.

Usage: scripts/bench_vo_memory.py [--minutes 30] [--frames DIR | --from-bag BAG] [--work DIR]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from bench_vo import CAMERA_HEIGHT, REPO, VO_RUN, record_drive  # noqa: E402

TARGET_GROWTH_PCT = 10.0
CONFIG = REPO / "config" / "vo.yaml"


def _rows(path: pathlib.Path) -> list[list[str]]:
    return [line.split() for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


def looped_folder(src: pathlib.Path, out: pathlib.Path, frames: int) -> int:
    """``frames`` frames in ``out``: ``src``'s images linked in a loop, their stamps (and the
    wheel speeds and gyro rates beside them) shifted by the drive's length at each loop."""
    images = sorted((src / "image_0").glob("*.png"))
    times = [float(r[0]) for r in _rows(src / "times.txt")]
    if not images or len(images) != len(times):
        raise RuntimeError(f"{src}: {len(images)} images in image_0/ for {len(times)} lines of times.txt")
    period = (times[-1] - times[0]) / max(len(times) - 1, 1)
    span = times[-1] - times[0] + period
    shutil.rmtree(out, ignore_errors=True)
    (out / "image_0").mkdir(parents=True)
    for name in ("calib.txt", "camera.yaml"):
        shutil.copy(src / name, out / name)
    loops = -(-frames // len(images))
    side = {name: _rows(src / name) for name in ("wheel_speed.txt", "imu.txt")}
    with open(out / "times.txt", "w") as t_out:
        for i in range(frames):
            loop, k = divmod(i, len(images))
            os.symlink(images[k].resolve(), out / "image_0" / f"{i:06d}.png")
            t_out.write(f"{times[k] + loop * span:.9f}\n")
    for name, rows in side.items():
        if rows:
            with open(out / name, "w") as f:
                for loop in range(loops):
                    for r in rows:
                        f.write(" ".join([f"{float(r[0]) + loop * span:.9f}", *r[1:]]) + "\n")
    return len(images)


def rss_mb(pid: int) -> float | None:
    try:
        for line in pathlib.Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def measure(folder: pathlib.Path, vo_run: pathlib.Path, every: float) -> tuple[list[tuple[float, float]], float, dict]:
    """(samples (wall s, RSS MB), wall s, vo_run's stats) of vo_run over ``folder`` on CPU 0."""
    import json

    with tempfile.TemporaryDirectory(prefix="bench_vo_memory_") as tmp:
        stats = pathlib.Path(tmp) / "stats.json"
        command = ["taskset", "-c", "0", str(vo_run), "--images", str(folder), "--camera-height", str(CAMERA_HEIGHT)]
        command += ["--config", str(CONFIG), "--out", str(pathlib.Path(tmp) / "traj.txt"), "--stats", str(stats)]
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        t0 = time.monotonic()
        proc = subprocess.Popen([*command, "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
        samples = []
        while proc.poll() is None:
            mb = rss_mb(proc.pid)
            if mb is not None:
                samples.append((time.monotonic() - t0, mb))
            time.sleep(every)
        wall = time.monotonic() - t0
        err = proc.stderr.read().decode(errors="replace")
        if proc.returncode != 0:
            raise RuntimeError(f"vo_run failed ({proc.returncode}): {err.strip()[-500:]}")
        return samples, wall, json.loads(stats.read_text())


def source_frames(args: argparse.Namespace) -> tuple[pathlib.Path, str]:
    from ssma_eval.vo_export import export_bag

    if args.frames is not None:
        return args.frames, f"the folder {args.frames}"
    folder = args.work / "drive"
    if args.from_bag is not None:
        export_bag(args.from_bag, folder)
        return folder, f"exported from {args.from_bag}"
    if (folder / "times.txt").is_file() and (folder / "source.txt").is_file():
        return folder, (folder / "source.txt").read_text().strip()
    with tempfile.TemporaryDirectory(prefix="bench_vo_memory_drive_") as tmp:
        bag = record_drive(pathlib.Path(tmp), args.seed, args.drive_s, 320, 240)
        export_bag(bag, folder)
    source = f"a {args.drive_s:g} s simulator drive (world seed {args.seed}, 320x240)"
    (folder / "source.txt").write_text(source + "\n")
    return folder, source


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=30.0, help="minutes of 10 Hz frames (default 30)")
    parser.add_argument("--frames", type=pathlib.Path, metavar="DIR", help="a KITTI-layout folder to loop")
    parser.add_argument("--from-bag", type=pathlib.Path, metavar="BAG", help="export the frames from this bag")
    parser.add_argument("--drive-s", type=float, default=300.0, help="s of the simulator drive otherwise (300)")
    parser.add_argument("--seed", type=int, default=2, help="its world seed (default 2)")
    parser.add_argument("--every", type=float, default=0.5, help="s between RSS samples (default 0.5)")
    parser.add_argument("--work", type=pathlib.Path, default=REPO / "build" / "bench_vo_memory", help="%(default)s")
    parser.add_argument("--vo-run", type=pathlib.Path, default=VO_RUN, help="the vo_run binary")
    args = parser.parse_args(argv)
    if not args.vo_run.is_file():
        print(f"bench_vo_memory: {args.vo_run} is not built; run 'make setup' first", file=sys.stderr)
        return 2
    if not args.minutes > 0:
        print("bench_vo_memory: --minutes must be > 0", file=sys.stderr)
        return 2
    try:
        src, source = source_frames(args)
        frames = int(round(args.minutes * 60 * 10))
        drive = looped_folder(src, args.work / "looped", frames)
        print(f"bench_vo_memory: {frames} frames ({args.minutes:g} min at 10 Hz): {source}, {drive} frames looped")
        samples, wall, stats = measure(args.work / "looped", args.vo_run, args.every)
    except (RuntimeError, OSError) as error:
        print(f"bench_vo_memory: {error}", file=sys.stderr)
        return 1
    if len(samples) < 3:
        print("bench_vo_memory: vo_run ended before RSS could be sampled", file=sys.stderr)
        return 1
    # The drive's first minute, by the share of the wall time (vo_run's rate is steady).
    first = [mb for t, mb in samples if t <= wall / args.minutes] or [samples[0][1]]
    ref, end, peak = first[-1], samples[-1][1], max(mb for _, mb in samples)
    growth = 100.0 * (end - ref) / ref
    ok = growth <= TARGET_GROWTH_PCT
    print(
        f"  RSS after the first minute {ref:.1f} MB, at the end {end:.1f} MB, largest {peak:.1f} MB: "
        f"{growth:+.1f} % (target <= {TARGET_GROWTH_PCT:g} %: {'met' if ok else 'NOT MET'})"
    )
    print(
        f"  vo_run: {stats['frames']} frames in {wall:.0f} s ({stats['frames'] / wall:.0f} fps, CPU 0), "
        f"{stats['ms_mean']:.2f} ms a frame, tracking losses {stats['tracking_losses']}, "
        f"initialisations {stats['initialisations']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
