"""The training side of ssl_node: the worker thread that trains the head, its checkpoint and
the services that save, load, pause and resume it.

``HeadTraining`` owns the ``SelfSupervisedTrainer``: labeled frames queue for the worker
(``queue_frames``, at most ``train_queue``; the oldest is dropped and counted in
``dropped_behind`` when training falls behind or is paused), which trains on each within
``train_budget`` of one core (its own CPU time) and then publishes a copy of the head as
``model``, the segmenter of the camera images. The trainer is used under ``lock`` only.

The worker thread runs at nice +``TRAIN_NICE`` (Linux niceness is per thread): on a machine
whose cores the simulator and the other nodes fill, segmenting every camera frame comes
before training, which only takes longer (measured: docs/experiments.md, "Soak").
"""

from __future__ import annotations

import collections
import copy
import os
import pathlib
import threading
import time

import rospy
import torch
from std_srvs.srv import Trigger, TriggerResponse

from ssma_learning.seg_train import SegCheckpointError, load_segmenter


#: Niceness added to the training thread (camera frames first when the cores are busy).
TRAIN_NICE = 10


class HeadTraining:
    """The online trainer of ssl_node's head over the frozen extractor.

    ``config`` is the node's BEV grid (a checkpoint to load must have it), ``meta`` what
    every save records besides the stamp and the buffer's size, ``stats`` the node's
    counters (``dropped_behind`` is counted there)."""

    def __init__(
        self,
        trainer,
        config,
        checkpoint_path: pathlib.Path,
        meta: dict,
        max_queue: int,
        budget: float,
        stats: collections.Counter,
    ):
        self.trainer, self.config, self.checkpoint_path, self.meta = trainer, config, checkpoint_path, meta
        self.max_queue, self.budget, self.stats = max_queue, budget, stats
        self.model = self._predictor()
        self.lock = threading.Lock()  # the trainer's: worker thread, services, autosave
        self.cv = threading.Condition()  # the queue's and `paused`'s
        self.queue: collections.deque = collections.deque()
        self.paused = False
        self.loss, self.update_ms, self.cpu_s, self.autosaves = None, 0.0, 0.0, 0
        self.resumed_from, self.resumed_steps = "", None

    # ---- the worker --------------------------------------------------------------------------

    def queue_frames(self, frames) -> None:
        with self.cv:
            for frame in frames:
                self.queue.append(frame)
                if len(self.queue) > self.max_queue:
                    self.queue.popleft()
                    self.stats["dropped_behind"] += 1
            self.cv.notify()

    def start(self) -> None:
        threading.Thread(target=self._train_loop, name="ssl_train", daemon=True).start()

    def _train_loop(self) -> None:
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), os.getpriority(os.PRIO_PROCESS, 0) + TRAIN_NICE)
        except (AttributeError, OSError) as error:  # not Linux, or not allowed: train at the node's priority
            rospy.logwarn(f"ssl_node: training thread keeps the node's priority ({error})")
        while not rospy.is_shutdown():
            with self.cv:
                if not self.queue or self.paused:
                    self.cv.wait(0.5)
                    continue
                frame = self.queue.popleft()
            with self.lock:
                if self.paused:  # paused while this frame was taken: it waits with the others
                    with self.cv:
                        self.queue.appendleft(frame)
                    continue
                cpu, wall = time.thread_time(), time.perf_counter()
                if self.trainer.add(frame.payload[0], frame.mask):
                    self.loss = self.trainer.step()
                    self.model = self._predictor()
                cpu = time.thread_time() - cpu
                self.cpu_s += cpu
                self.update_ms = 0.8 * self.update_ms + 0.2 * (time.perf_counter() - wall) * 1e3
            time.sleep(cpu * (1.0 / self.budget - 1.0))  # wall time: the budget is CPU

    def _predictor(self):
        """A copy of the trainer's model for the camera thread: training never changes it mid-image."""
        model = copy.deepcopy(self.trainer.output_model).eval()
        for p in model.parameters():
            p.requires_grad_(False)
            p.grad = None
        return model

    # ---- the checkpoint ----------------------------------------------------------------------

    def save(self) -> str:
        with self.lock:
            meta = {**self.meta, "stamp": rospy.get_time(), "buffer": len(self.trainer.buffer)}
            path = self.trainer.save(self.checkpoint_path, self.config, meta)
            return f"saved {path}: {self.trainer.frames_seen} labeled frames, {self.trainer.steps} steps"

    def load(self) -> str:
        steps = self._load().get("steps", "?")
        return f"loaded {self.checkpoint_path} ({steps} steps when saved)"

    def _load(self) -> dict:
        """The head of ~checkpoint_path into the trainer; the file's meta."""
        loaded = load_segmenter(self.checkpoint_path)  # SegCheckpointError names the path
        if loaded.bev != self.config:
            raise SegCheckpointError(f"{self.checkpoint_path}: grid {loaded.bev} is not the node's {self.config}")
        new, current = loaded.model.state_dict(), self.trainer.model.state_dict()
        if new.keys() != current.keys() or any(new[k].shape != current[k].shape for k in current):
            raise SegCheckpointError(f"{self.checkpoint_path}: another segmenter architecture than ~extractor's")
        # The replay buffer holds the features of ~extractor: a head over other features cannot use it.
        if any(not torch.equal(new[k], current[k]) for k in current if k.startswith("features.")):
            raise SegCheckpointError(f"{self.checkpoint_path}: another feature extractor than ~extractor's")
        with self.lock:
            self.trainer.model.load_state_dict(new)
            c = self.trainer.config
            # Adam's moments belong to the head that was replaced.
            self.trainer.opt = torch.optim.Adam(self.trainer.head_params, lr=c.lr, weight_decay=c.weight_decay)
            self.trainer.reset_average()
            self.model = self._predictor()
        return loaded.meta

    def resume(self) -> None:
        """Loads ~checkpoint_path at start (a respawned node). SegCheckpointError when it does not fit."""
        try:
            meta = self._load()
        except SegCheckpointError as err:
            raise SegCheckpointError(f"cannot resume (~resume): {err}") from None
        self.resumed_from, self.resumed_steps = str(self.checkpoint_path), meta.get("steps")
        rospy.loginfo(
            f"ssl_node: resumed from {self.checkpoint_path} ({self.resumed_steps} steps, saved at "
            f"{meta.get('stamp', '?')} s of ROS time)"
        )

    def autosave(self, _event=None) -> None:
        try:
            self.save()
            self.autosaves += 1
        except OSError as err:
            rospy.logwarn_throttle(60.0, f"ssl_node: autosave to {self.checkpoint_path} failed: {err}")

    # ---- services ----------------------------------------------------------------------------

    def advertise(self) -> list:
        """The std_srvs/Trigger services ~save, ~load, ~pause and ~resume."""
        return [
            rospy.Service("~save", Trigger, self._on_save),
            rospy.Service("~load", Trigger, self._on_load),
            rospy.Service("~pause", Trigger, self._on_pause),
            rospy.Service("~resume", Trigger, self._on_resume),
        ]

    def _on_save(self, _req) -> TriggerResponse:
        try:
            return TriggerResponse(True, self.save())
        except OSError as err:
            return TriggerResponse(False, f"cannot write {self.checkpoint_path}: {err}")

    def _on_load(self, _req) -> TriggerResponse:
        try:
            return TriggerResponse(True, self.load())
        except SegCheckpointError as err:
            return TriggerResponse(False, str(err))

    def _on_pause(self, _req) -> TriggerResponse:
        self.paused = True
        with self.lock:  # the update in progress ends before the answer
            steps = self.trainer.steps
        return TriggerResponse(True, f"paused after {steps} steps")

    def _on_resume(self, _req) -> TriggerResponse:
        with self.cv:
            self.paused = False
            self.cv.notify()
        return TriggerResponse(True, f"training resumed at {self.trainer.steps} steps")
