"""Off-screen rviz snapshots: an Xvfb display of our own, rviz on it, ``import`` to PNG.

ROS-free: it runs programs and files, the node (nodes/snapshot_node.py) decides when.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib
import select
import subprocess
import time


class SnapshotError(RuntimeError):
    """Xvfb, rviz or import failed; the message says which and why."""


class SnapshotConfigError(ValueError):
    def __init__(self, key: str, reason: str):
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason


@dataclasses.dataclass(frozen=True)
class SnapshotConfig:
    """Parameters of the snapshot node. Defaults here; launch and params override."""

    times: tuple[float, ...] = ()  #: s of sim time at which to take a snapshot
    out_dir: str = ""  #: folder of the PNGs (made if missing)
    rviz_config: str = ""  #: the .rviz file to show
    screen: str = "1280x800x24"  #: Xvfb screen: width x height x depth
    warmup: float = 5.0  #: s of wall time rviz gets to draw before the first snapshot
    start_timeout: float = 20.0  #: s (wall) for Xvfb to open its display
    capture_timeout: float = 30.0  #: s (wall) for one screen grab

    def __post_init__(self) -> None:
        if not self.out_dir:
            raise SnapshotConfigError("out_dir", "required")
        if not self.rviz_config:
            raise SnapshotConfigError("rviz_config", "required")
        if any(t < 0 for t in self.times):
            raise SnapshotConfigError("times", "must be >= 0 s")
        if len(self.screen.split("x")) != 3 or not all(p.isdigit() for p in self.screen.split("x")):
            raise SnapshotConfigError("screen", f"expected WxHxD, got {self.screen!r}")
        for key in ("warmup", "start_timeout", "capture_timeout"):
            if not getattr(self, key) >= 0:
                raise SnapshotConfigError(key, "must be >= 0")

    @classmethod
    def from_params(cls, params: dict) -> SnapshotConfig:
        """From a rosparam dict; SnapshotConfigError names a bad or unknown key."""
        names = {f.name for f in dataclasses.fields(cls)}
        values = {}
        for key, value in params.items():
            if key not in names:
                raise SnapshotConfigError(key, "unknown parameter")
            if key == "times":
                if not isinstance(value, (list, tuple)) or not all(_is_number(v) for v in value):
                    raise SnapshotConfigError(key, f"expected a list of seconds, got {value!r}")
                value = tuple(sorted(float(v) for v in value))
            elif key in ("out_dir", "rviz_config", "screen"):
                if not isinstance(value, str):
                    raise SnapshotConfigError(key, f"expected a string, got {value!r}")
            elif not _is_number(value):
                raise SnapshotConfigError(key, f"expected a number, got {value!r}")
            else:
                value = float(value)
            values[key] = value
        return cls(**values)


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def snapshot_name(t: float) -> str:
    """File name of the snapshot asked for at sim time ``t``: snapshot_20s.png."""
    return f"snapshot_{t:g}s.png"


# setpriv (util-linux) gives the child a SIGTERM when the node dies, even by SIGKILL,
# without a preexec_fn, which is unsafe in a process with threads (rospy's).
_DIE_WITH_PARENT = ["setpriv", "--pdeathsig", "TERM", "--"]


class OffscreenRviz:
    """Xvfb on a free display and rviz on it, both owned (and ended) by this object."""

    def __init__(self, config: SnapshotConfig, env: dict[str, str] | None = None):
        self._config = config
        self._env = dict(os.environ if env is None else env)
        self._out_dir = pathlib.Path(config.out_dir)
        self._xvfb: subprocess.Popen | None = None
        self._rviz: subprocess.Popen | None = None
        self._display: str | None = None
        self._rviz_started = 0.0

    @property
    def display(self) -> str | None:
        return self._display

    def start(self) -> None:
        """Starts Xvfb, waits for its display, then starts rviz on it."""
        if not pathlib.Path(self._config.rviz_config).is_file():
            raise SnapshotError(f"no rviz config at {self._config.rviz_config}")
        self._out_dir.mkdir(parents=True, exist_ok=True)
        read_fd, write_fd = os.pipe()
        try:
            # -displayfd: Xvfb picks a free display itself and writes its number to the
            # pipe once it accepts clients, so two runs never race for one number.
            self._xvfb = self._spawn(
                [
                    "Xvfb",
                    "-displayfd",
                    str(write_fd),
                    "-screen",
                    "0",
                    self._config.screen,
                    "-nolisten",
                    "tcp",
                ],
                "xvfb.log",
                pass_fds=(write_fd,),
            )
            os.close(write_fd)
            write_fd = -1
            number = self._read_display(read_fd)
        finally:
            os.close(read_fd)
            if write_fd >= 0:
                os.close(write_fd)
        self._display = f":{number}"
        env = dict(self._env, DISPLAY=self._display, QT_QPA_PLATFORM="xcb")
        self._rviz = self._spawn(
            ["rviz", "-d", self._config.rviz_config, "__name:=snapshot_rviz"],
            "rviz.log",
            env=env,
        )
        self._rviz_started = time.monotonic()

    def _spawn(self, command, log_name, env=None, pass_fds=()) -> subprocess.Popen:
        try:
            with open(self._out_dir / log_name, "wb") as log:
                return subprocess.Popen(
                    _DIE_WITH_PARENT + command,
                    env=self._env if env is None else env,
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    pass_fds=pass_fds,
                    start_new_session=True,
                )
        except OSError as error:
            raise SnapshotError(f"cannot start {command[0]}: {error}") from error

    def _read_display(self, fd: int) -> int:
        deadline = time.monotonic() + self._config.start_timeout
        text = b""
        while not text.endswith(b"\n"):
            left = deadline - time.monotonic()
            if left <= 0:
                raise SnapshotError(f"Xvfb opened no display in {self._config.start_timeout:g} s")
            ready, _, _ = select.select([fd], [], [], min(left, 0.5))
            if ready:
                chunk = os.read(fd, 64)
                if not chunk:
                    break
                text += chunk
            elif self._xvfb.poll() is not None:
                break
        if not text.strip().isdigit():
            try:
                code = self._xvfb.wait(2.0)
            except subprocess.TimeoutExpired:
                code = None
            raise SnapshotError(f"Xvfb failed (exit code {code}); see {self._out_dir / 'xvfb.log'}")
        return int(text)

    def problem(self) -> str | None:
        """Why the session cannot take snapshots now, or None when it can."""
        for name, proc, log in (
            ("Xvfb", self._xvfb, "xvfb.log"),
            ("rviz", self._rviz, "rviz.log"),
        ):
            if proc is None:
                return f"{name} is not running"
            code = proc.poll()
            if code is not None:
                return f"{name} exited with code {code}; see {self._out_dir / log}"
        return None

    def warmed_up(self) -> bool:
        """rviz has had ``warmup`` s to come up and draw."""
        return self._rviz is not None and (time.monotonic() - self._rviz_started >= self._config.warmup)

    def capture(self, name: str) -> pathlib.Path:
        """Grabs the screen into ``out_dir/name`` (a PNG), atomically."""
        problem = self.problem()
        if problem is not None:
            raise SnapshotError(problem)
        final = self._out_dir / name
        tmp = self._out_dir / f".{name}.tmp"
        command = ["import", "-window", "root", "-display", self._display, f"png:{tmp}"]
        try:
            result = subprocess.run(
                command,
                capture_output=True,
                text=True,
                timeout=self._config.capture_timeout,
                env=self._env,
                check=False,
            )
        except (OSError, subprocess.TimeoutExpired) as error:
            tmp.unlink(missing_ok=True)
            raise SnapshotError(f"import failed: {error}") from error
        if result.returncode != 0 or not tmp.is_file():
            tmp.unlink(missing_ok=True)
            raise SnapshotError(f"import failed ({result.returncode}): {result.stderr.strip()}")
        os.replace(tmp, final)
        return final

    def stop(self) -> None:
        """Ends rviz, then Xvfb (rviz dies noisily when its display goes first)."""
        for proc in (self._rviz, self._xvfb):
            if proc is None or proc.poll() is not None:
                continue
            proc.terminate()
            try:
                proc.wait(3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self._rviz = self._xvfb = None


def is_blank(path: os.PathLike | str) -> bool:
    """The image has a single colour: rviz drew nothing (or nothing yet)."""
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise SnapshotError(f"cannot read {path}")
    return bool((image == image[0, 0]).all())
