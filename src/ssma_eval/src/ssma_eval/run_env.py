"""Where and how a run runs: its ``<YYYYmmdd-HHMMSS>-seed<N>`` folder, ``results/latest``,
a free loopback port and the environment of its own ROS master, and the commit it was made
from. Used by ``ssma collect`` (:mod:`ssma_eval.scenario`, which re-exports these names),
the pipeline, the soak and the map replay.
"""

from __future__ import annotations

import datetime
import os
import pathlib
import socket
import subprocess


def make_run_dir(results: pathlib.Path, seed: int, now: datetime.datetime) -> pathlib.Path:
    """A new ``<YYYYmmdd-HHMMSS>-seed<N>`` folder in ``results`` (suffixed if taken)."""
    results.mkdir(parents=True, exist_ok=True)
    base = f"{now:%Y%m%d-%H%M%S}-seed{seed}"
    for n in range(1, 1000):
        run_dir = results / (base if n == 1 else f"{base}-{n}")
        try:
            run_dir.mkdir()
        except FileExistsError:
            continue
        return run_dir
    raise RuntimeError(f"too many runs named {base} in {results}")


def point_latest(results: pathlib.Path, run_dir: pathlib.Path) -> pathlib.Path:
    """Point ``results/latest`` at ``run_dir`` with a relative link, replaced atomically."""
    latest = results / "latest"
    tmp = results / f".latest-{os.getpid()}"
    tmp.unlink(missing_ok=True)
    tmp.symlink_to(os.path.relpath(run_dir, results))
    os.replace(tmp, latest)
    return latest


def free_port() -> int:
    """A TCP port free on the loopback interface now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def ros_environment(port: int, run_dir: pathlib.Path) -> dict[str, str]:
    """The environment of a run: its own master on loopback, its logs in the run."""
    env = dict(os.environ)
    env.update(
        ROS_MASTER_URI=f"http://127.0.0.1:{port}",
        ROS_IP="127.0.0.1",
        ROS_HOSTNAME="127.0.0.1",
        ROS_LOG_DIR=str(run_dir / "logs"),
    )
    return env


def git_state(root: pathlib.Path) -> dict:
    """The commit the run was made from, and whether tracked files differed from it."""

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(
                ["git", "-C", str(root), *args],
                capture_output=True,
                text=True,
                timeout=20,
                check=True,
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip()

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no") if commit else None
    return {"git_commit": commit, "git_dirty": None if status is None else bool(status)}
