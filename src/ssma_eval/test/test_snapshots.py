"""Tests of the off-screen snapshot core with the real Xvfb and import, a stand-in rviz."""

import os
import pathlib
import shutil
import sys
import time

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_eval.snapshots import (
    OffscreenRviz,
    SnapshotConfig,
    SnapshotConfigError,
    SnapshotError,
    is_blank,
    snapshot_name,
)

needs_x = pytest.mark.skipif(
    not (shutil.which("Xvfb") and shutil.which("import") and shutil.which("setpriv")),
    reason="needs Xvfb, ImageMagick's import and setpriv",
)


def fake_rviz(tmp_path, body):
    """A PATH whose rviz is a shell script: ``body`` runs with the rviz arguments."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    rviz = bin_dir / "rviz"
    rviz.write_text(f'#!/bin/sh\necho "$DISPLAY $*" > {tmp_path}/rviz.args\n{body}\n')
    rviz.chmod(0o755)
    return dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}")


def config(tmp_path, **overrides):
    rviz_config = tmp_path / "scenario.rviz"
    rviz_config.write_text("Panels: []\n")
    values = dict(out_dir=str(tmp_path / "out"), rviz_config=str(rviz_config), screen="320x200x24", warmup=0.0)
    values.update(overrides)
    return SnapshotConfig(**values)


@needs_x
def test_capture_and_stop(tmp_path):
    cv2 = pytest.importorskip("cv2")
    session = OffscreenRviz(config(tmp_path), fake_rviz(tmp_path, "exec sleep 30"))
    try:
        session.start()
        assert session.display.startswith(":") and session.display[1:].isdigit()
        assert session.problem() is None and session.warmed_up()
        path = session.capture(snapshot_name(20.0))
        assert path == tmp_path / "out" / "snapshot_20s.png"
        image = cv2.imread(str(path))
        assert image.shape == (200, 320, 3)
        assert sorted(p.name for p in path.parent.glob("*.png")) == ["snapshot_20s.png"]
        assert not list(path.parent.glob(".*tmp"))
        args = (tmp_path / "rviz.args").read_text().split()
        assert args[0] == session.display
        assert args[1:4] == ["-d", str(tmp_path / "scenario.rviz"), "__name:=snapshot_rviz"]
        xvfb, rviz = session._xvfb, session._rviz
    finally:
        session.stop()
    assert xvfb.poll() is not None and rviz.poll() is not None
    assert "is not running" in session.problem()


@needs_x
def test_rviz_that_dies_is_reported(tmp_path):
    session = OffscreenRviz(config(tmp_path), fake_rviz(tmp_path, "exit 3"))
    try:
        session.start()
        session._rviz.wait(5.0)
        assert session.problem().startswith("rviz exited with code 3")
        with pytest.raises(SnapshotError, match="rviz exited"):
            session.capture("snapshot_1s.png")
    finally:
        session.stop()


def test_missing_xvfb_is_reported(tmp_path):
    if not shutil.which("setpriv"):
        pytest.skip("needs setpriv")
    bin_dir = tmp_path / "empty"
    bin_dir.mkdir()
    setpriv = shutil.which("setpriv")
    env = dict(os.environ, PATH=str(bin_dir))
    (bin_dir / "setpriv").symlink_to(setpriv)
    session = OffscreenRviz(config(tmp_path, start_timeout=5.0), env)
    with pytest.raises(SnapshotError, match="Xvfb failed"):
        session.start()
    session.stop()


def test_missing_rviz_config_is_reported(tmp_path):
    session = OffscreenRviz(config(tmp_path, rviz_config=str(tmp_path / "none.rviz")))
    with pytest.raises(SnapshotError, match="no rviz config"):
        session.start()


@needs_x
def test_warmup_gates_the_first_snapshot(tmp_path):
    session = OffscreenRviz(config(tmp_path, warmup=1.5), fake_rviz(tmp_path, "exec sleep 30"))
    assert not session.warmed_up()  # not even started
    try:
        session.start()
        assert session.problem() is None and not session.warmed_up()  # running, not for 1.5 s yet
        time.sleep(1.6)
        assert session.warmed_up()
    finally:
        session.stop()


def test_is_blank(tmp_path):
    cv2 = pytest.importorskip("cv2")
    np = pytest.importorskip("numpy")
    flat = np.full((20, 30, 3), 48, np.uint8)
    cv2.imwrite(str(tmp_path / "flat.png"), flat)
    flat[5, 7] = (0, 0, 255)
    cv2.imwrite(str(tmp_path / "dot.png"), flat)
    assert is_blank(tmp_path / "flat.png")
    assert not is_blank(tmp_path / "dot.png")
    with pytest.raises(SnapshotError, match="cannot read"):
        is_blank(tmp_path / "none.png")


def test_config_from_params():
    cfg = SnapshotConfig.from_params(
        {"times": [150, 20.0, 290.5], "out_dir": "/tmp/s", "rviz_config": "/r.rviz", "warmup": 2}
    )
    assert cfg.times == (20.0, 150.0, 290.5)
    assert cfg.warmup == 2.0 and cfg.screen == "1280x800x24"
    assert snapshot_name(cfg.times[2]) == "snapshot_290.5s.png"


@pytest.mark.parametrize(
    ("params", "key"),
    [
        ({"times": "20 150", "out_dir": "/o", "rviz_config": "/r"}, "times"),
        ({"times": [20, True], "out_dir": "/o", "rviz_config": "/r"}, "times"),
        ({"times": [-1.0], "out_dir": "/o", "rviz_config": "/r"}, "times"),
        ({"rviz_config": "/r"}, "out_dir"),
        ({"out_dir": "/o"}, "rviz_config"),
        ({"out_dir": "/o", "rviz_config": "/r", "screen": "big"}, "screen"),
        ({"out_dir": "/o", "rviz_config": "/r", "warmup": "long"}, "warmup"),
        ({"out_dir": "/o", "rviz_config": "/r", "time": [1.0]}, "time"),
    ],
)
def test_config_names_the_bad_key(params, key):
    with pytest.raises(SnapshotConfigError) as error:
        SnapshotConfig.from_params(params)
    assert error.value.key == key
