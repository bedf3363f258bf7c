"""Helpers of the ssl_node rostest (ssl_node_test.py): waits in wall time, processes that end
with the test, the mean recall over the classes scored, the class the node publishes, and the
nice values of a process's threads (from /proc).
"""

from __future__ import annotations

import ctypes
import pathlib
import signal
import subprocess
import time

import numpy as np
import rospy

MIN_SHARE = 0.05  #: classes with less of the ground-truth pixels are not scored (too few to mean much)
PR_SET_PDEATHSIG = 1
_LIBC = ctypes.CDLL("libc.so.6", use_errno=True)


def wall_wait(pred, timeout, step=0.1):
    """Waits for ``pred()`` in wall time (sim time stops with the simulator)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and not rospy.is_shutdown():
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


def start(cmd, **kwargs):
    """Popen of ``cmd`` that ends (SIGTERM) with this test process, even when rostest kills it."""
    return subprocess.Popen(cmd, preexec_fn=lambda: _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGTERM), **kwargs)


def mean_recall(cm, classes):
    """Mean recall (%) over those of ``classes`` holding at least MIN_SHARE of the ground-truth
    pixels; those classes and their recalls."""
    rows = cm.sum(1)
    major = [k for k in classes if rows[k] >= MIN_SHARE * rows.sum()]
    recalls = [100.0 * cm[k, k] / rows[k] for k in major]
    return (float(np.mean(recalls)) if recalls else 0.0), major, recalls


def predict(model, bev):
    """The class the node publishes: argmax of the mean of the BEV's and its mirror's softmax."""
    return model.predict_proba(bev, mirror=True).argmax(-1).astype(np.uint8)


def nice_of(stat: pathlib.Path) -> int:
    """The nice value in a /proc stat file: field 19, the 17th after the ')' that ends the comm field."""
    return int(stat.read_text().rsplit(")", 1)[1].split()[16])


def thread_nices(pid: int) -> tuple[int, list[int]]:
    """The nice value of process ``pid`` (its main thread's) and those of all its threads."""
    nices = []
    for stat in sorted(pathlib.Path(f"/proc/{pid}/task").glob("*/stat")):
        try:
            nices.append(nice_of(stat))
        except (OSError, IndexError, ValueError):  # a thread that ended meanwhile
            pass
    return nice_of(pathlib.Path(f"/proc/{pid}/stat")), nices
