"""The scenario's settings and stages: PipelineConfig (its worlds and their collection runs),
QUICK (``--quick``), and Stages, which runs each stage as ``ssma`` subcommands and keeps their
status for summary.json. What the stages are and produce: :mod:`ssma_eval.pipeline`."""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os
import pathlib
import subprocess
import sys
import time

from ssma_eval.paths import repo_root
from ssma_eval.scenario import ScenarioConfig, collect_run
from ssma_eval.scenario_navigate import NavigateStageConfig, navigate_steps
from ssma_eval.scenario_vo import (
    VoStageConfig,
    camera_height,
    delete_frames,
    odometry_steps,
    poses_step,
    vo_steps,
)
from ssma_eval.vo_command import vo_run_binary
from ssma_learning.config import ConfigError


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """The default scenario; ``--quick`` is QUICK. Seeds are world (and driver) seeds."""

    train_seeds: tuple[int, ...] = (11, 12, 13, 14)
    proprio_seeds: tuple[int, ...] = (41, 42, 43, 44, 45, 46)
    ssl_seed: int = 21
    eval_seeds: tuple[int, ...] = (31, 32)
    duration: float = 300.0  #: s of sim time per world
    #: s of sim time of the self-supervised drive (the head learns only the looks it drives
    #: over: in 300 s runs 5 and 7 crossed little or no snow, low recall 50 and 82 %)
    ssl_duration: float = 600.0
    #: real-time factor of the camera-less drives; 0: as fast as they run (the sim waits for
    #: its driver and writes its own bag, so nothing is lost or driven differently)
    proprio_real_time_factor: float = 0.0
    jobs: int = 2  #: collection runs at a time
    #: rviz snapshots of the ssl world's drive and of the combined map beside the ground truth (map)
    snapshots: bool = True
    threads: int = 2  #: torch threads of the training stages
    lstm_epochs: int = 15  #: the held-out loss stops falling after ~5 epochs (30 measured)
    cnn_epochs: int = 8
    #: m driven between training BEV frames; 0.25 against 0.5 on the same drives: 80.6 against
    #: 76.0 % mean recall of the supervised CNN on the full masks (scenario run 4's data)
    train_spacing: float = 0.25
    eval_spacing: float = 0.25  #: m driven between validation BEV frames
    seed: int = 0  #: seed of the learning stages
    #: the poses the self-supervised head and Table 3's maps learn on: "gt" (the simulator's), "vo"
    #: (visual odometry's, anchored at the start and each reset: the vo-learning stage), "both"
    poses: str = "both"
    #: the navigation experiment's start-goal pairs per evaluation world (0: no navigate stage)
    navigate_pairs: int = NavigateStageConfig.pairs

    def scenario(self, name: str, seed: int) -> ScenarioConfig:
        """The collection run of the world ``name`` (a role from :meth:`worlds`)."""
        ssl = name.startswith("ssl-")
        camera = not name.startswith("proprio-")
        return ScenarioConfig(
            seed=seed,
            duration=self.ssl_duration if ssl else self.duration,
            snapshots=self.snapshots and ssl,
            camera=camera,
            real_time_factor=0.0 if camera else self.proprio_real_time_factor,
        )

    def worlds(self) -> list[tuple[str, int]]:
        return (
            [(f"train-{s}", s) for s in self.train_seeds]
            + [(f"proprio-{s}", s) for s in self.proprio_seeds]
            + [(f"ssl-{self.ssl_seed}", self.ssl_seed)]
            + [(f"eval-{s}", s) for s in self.eval_seeds]
        )


VO_STAGE = VoStageConfig()  #: the vo and vo-learning stages' settings

QUICK = PipelineConfig(
    train_seeds=(11,),
    proprio_seeds=(),
    eval_seeds=(31,),
    duration=60.0,
    ssl_duration=60.0,
    lstm_epochs=2,
    cnn_epochs=1,
    train_spacing=1.0,
    eval_spacing=1.0,
    navigate_pairs=1,
)


class Stages:
    """Runs the stages of one scenario and keeps their status for the summary."""

    def __init__(self, config: PipelineConfig, run_dir: pathlib.Path):
        self.config = config
        self.run_dir = run_dir
        self.logs = run_dir / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.status: dict[str, dict] = {}
        self.root = repo_root()

    def world_dir(self, name: str) -> pathlib.Path:
        return self.run_dir / "worlds" / name

    def worlds(self, kind: str) -> list[pathlib.Path]:
        """Collected run folders of one kind (train, ssl, eval) whose bag exists."""
        return [
            self.world_dir(n)
            for n, _ in self.config.worlds()
            if n.startswith(kind + "-") and (self.world_dir(n) / "collect.bag").is_file()
        ]

    def _record(self, name: str, status: str, started: float, **extra) -> bool:
        self.status[name] = {"status": status, "wall_s": round(time.monotonic() - started, 1), **extra}
        detail = extra.get("reason") or extra.get("log") or ""
        print(f"ssma scenario: [{name}] {status} in {self.status[name]['wall_s']:.0f} s {detail}".rstrip(), flush=True)
        return status == "ok"

    def skip(self, name: str, reason: str) -> bool:
        self.status[name] = {"status": "skipped", "wall_s": 0.0, "reason": reason}
        print(f"ssma scenario: [{name}] skipped: {reason}", flush=True)
        return False

    def command(self, name: str, *steps: list[str]) -> bool:
        """Runs ``ssma`` subcommands one after the other, output into logs/<name>.log."""
        started = time.monotonic()
        log = self.logs / f"{name}.log"
        print(f"ssma scenario: [{name}] running (log {log.relative_to(self.run_dir)})", flush=True)
        with open(log, "w") as out:
            for argv in steps:
                full = [sys.executable, "-m", "ssma_eval.cli", *argv]
                out.write("$ ssma " + " ".join(argv) + "\n")
                out.flush()
                code = subprocess.call(full, stdout=out, stderr=subprocess.STDOUT, cwd=self.root)
                if code != 0:
                    tail = log.read_text(errors="replace").strip().splitlines()[-3:]
                    return self._record(name, "failed", started, log=str(log), exit=code, tail=tail)
        return self._record(name, "ok", started)

    # -- 1. collection ---------------------------------------------------------------
    def collect(self) -> dict:
        cfg = self.config
        started = time.monotonic()
        worlds = cfg.worlds()
        print(f"ssma scenario: [collect] {len(worlds)} worlds x {cfg.duration:g} s, {cfg.jobs} at a time", flush=True)

        def one(name: str, seed: int) -> tuple[str, int, dict]:
            run_dir = self.world_dir(name)
            run_dir.mkdir(parents=True, exist_ok=True)
            code, summary = collect_run(cfg.scenario(name, seed), run_dir, show_progress=False, quiet=True)
            sim = summary.get("sim") or {}
            print(
                f"ssma scenario: [collect] {name}: exit {code}, {sim.get('distance_m', 0):.0f} m driven, "
                f"{summary['run']['wall_time_s']:.0f} s wall",
                flush=True,
            )
            return name, code, summary

        results = {}
        # Camera worlds render on a core each: ``jobs`` at a time, the ssl world (rviz
        # snapshots, throttled: the longest) first. Camera-less worlds are throttled and
        # light: they run beside them, half as many at a time (with ``jobs`` of them the
        # machine was so loaded that rosbag lost a fifth of their IMU messages).
        camera = sorted(
            (w for w in worlds if not w[0].startswith("proprio-")), key=lambda w: not w[0].startswith("ssl-")
        )
        light = [w for w in worlds if w[0].startswith("proprio-")]
        with (
            concurrent.futures.ThreadPoolExecutor(max_workers=max(1, cfg.jobs)) as heavy_pool,
            concurrent.futures.ThreadPoolExecutor(max_workers=max(1, cfg.jobs // 2)) as light_pool,
        ):
            futures = [heavy_pool.submit(one, *w) for w in camera] + [light_pool.submit(one, *w) for w in light]
            for future in futures:
                name, code, summary = future.result()
                results[name] = {
                    "exit": code,
                    "sim": summary.get("sim"),
                    "seed": summary.get("seed"),
                    "collection": summary.get("collection"),
                }
        results = {name: results[name] for name, _ in worlds if name in results}
        failed = [n for n, r in results.items() if r["exit"] != 0]
        status = "ok" if not failed else "failed"
        self._record("collect", status, started, **({"failed_worlds": failed} if failed else {}))
        return results

    # -- 2. LSTM ---------------------------------------------------------------------
    def lstm(self) -> bool:
        train = self.worlds("train") + self.worlds("proprio")
        held = self.worlds("ssl") + self.worlds("eval")
        if not train or not held:
            return self.skip("lstm", "needs collected train and held-out worlds")
        d = self.run_dir / "lstm"
        cfg = self.config
        return self.command(
            "lstm",
            ["dataset", *map(str, train), "--out", str(d / "dataset_train")],
            ["dataset", *map(str, held), "--out", str(d / "dataset_heldout")],
            [
                "train-lstm",
                "--dataset",
                str(d / "dataset_train"),
                "--test-dataset",
                str(d / "dataset_heldout"),
                "--epochs",
                str(cfg.lstm_epochs),
                "--seed",
                str(cfg.seed),
                "--threads",
                str(cfg.threads),
                "--out",
                str(d / "model"),
            ],
        )

    def lstm_checkpoint(self) -> pathlib.Path:
        return self.run_dir / "lstm" / "model" / "fold_0" / "checkpoint.pt"

    # -- 3. BEV datasets -------------------------------------------------------------
    def bev(self) -> bool:
        # The ssl world needs none: train-ssl makes its BEVs from the bag as it drives.
        train, evals = self.worlds("train"), self.worlds("eval")
        if not train or not evals:
            return self.skip("bev", "needs collected train and eval worlds")
        out = str(self.run_dir / "bev")
        return self.command(
            "bev",
            ["bev-dataset", *map(str, train), "--out", out, "--spacing", str(self.config.train_spacing)],
            ["bev-dataset", *map(str, evals), "--out", out, "--spacing", str(self.config.eval_spacing)],
        )

    def bev_files(self, kind: str) -> list[pathlib.Path]:
        return [p for w in self.worlds(kind) if (p := self.run_dir / "bev" / f"{w.name}.npz").is_file()]

    # -- 4. supervised CNN -----------------------------------------------------------
    def cnn(self) -> bool:
        train, val = self.bev_files("train"), self.bev_files("eval")
        if not train or not val:
            return self.skip("cnn", "needs BEV datasets of train and eval worlds")
        cfg = self.config
        return self.command(
            "cnn",
            [
                "train-cnn",
                "--train",
                *map(str, train),
                "--val",
                *map(str, val),
                "--labels",
                "full",
                "--epochs",
                str(cfg.cnn_epochs),
                "--seed",
                str(cfg.seed),
                "--threads",
                str(cfg.threads),
                "--out",
                str(self.run_dir / "cnn"),
            ],
        )

    # -- 5. self-supervised ----------------------------------------------------------
    def ssl(self) -> bool:
        if self.config.poses == "vo":
            return self.skip("ssl", "--poses vo: the self-supervised head learns on VO poses (vo-learning)")
        ssl, val = self.worlds("ssl"), self.bev_files("eval")
        extractor, lstm = self.run_dir / "cnn" / "checkpoint.pt", self.lstm_checkpoint()
        missing = [str(p.relative_to(self.run_dir)) for p in (extractor, lstm) if not p.is_file()]
        if not ssl or not val or missing:
            return self.skip("ssl", f"needs the ssl world, eval BEVs, {', '.join(missing) or 'checkpoints'}")
        return self.command("ssl", self._train_ssl(ssl[0], val, self.run_dir / "ssl"))

    def _train_ssl(self, world: pathlib.Path, val: list, out: pathlib.Path, poses=None) -> list[str]:
        argv = ["train-ssl", str(world), "--lstm", str(self.lstm_checkpoint())]
        argv += ["--extractor", str(self.run_dir / "cnn" / "checkpoint.pt"), "--val", *map(str, val)]
        argv += ["--seed", str(self.config.seed), "--threads", str(self.config.threads), "--out", str(out)]
        return argv + (["--poses", str(poses)] if poses is not None else [])

    # -- 6. LSTM on the eval drives --------------------------------------------------
    def lstm_score(self) -> bool:
        evals, lstm = self.worlds("eval"), self.lstm_checkpoint()
        if not evals or not lstm.is_file():
            return self.skip("lstm-score", "needs eval worlds and the LSTM checkpoint")
        return self.command(
            "lstm-score",
            ["score-lstm", *map(str, evals), "--lstm", str(lstm), "--out", str(self.run_dir / "lstm_score")],
        )

    # -- 7. Table 3 ------------------------------------------------------------------
    def map(self) -> bool:
        if self.config.poses == "vo":
            return self.skip("map", "--poses vo: the maps are built on VO poses (vo-learning)")
        evals = self.worlds("eval")
        ckpts = self._map_checkpoints(self.run_dir / "ssl" / "checkpoint.pt")
        missing = [k for k, p in ckpts.items() if not p.is_file()]
        if not evals or missing:
            return self.skip("map", f"needs an eval world and the checkpoints ({', '.join(missing) or 'ok'})")
        argv = self._map_eval(evals[0], ckpts, self.run_dir / "map")
        if self.config.snapshots:
            argv.append("--snapshots")  # rviz: the combined map beside the ground truth
        return self.command("map", argv)

    def _map_checkpoints(self, combined: pathlib.Path) -> dict[str, pathlib.Path]:
        return {"lstm": self.lstm_checkpoint(), "cnn": self.run_dir / "cnn" / "checkpoint.pt", "combined-cnn": combined}

    def _map_eval(self, world: pathlib.Path, ckpts: dict, out: pathlib.Path, poses=None) -> list[str]:
        argv = ["map-eval", str(world)]
        for flag, path in ckpts.items():
            argv += [f"--{flag}", str(path)]
        argv += ["--threads", str(self.config.threads), "--delete-bag", "--out", str(out)]
        return argv + (["--poses", str(poses)] if poses is not None else [])

    # -- 8. visual odometry ----------------------------------------------------------
    def vo(self, config: VoStageConfig = VO_STAGE) -> bool:
        """Needs only the eval worlds' bags: the VO is scored (vo-learning then uses its poses)."""
        evals = self.worlds("eval")
        if not evals:
            return self.skip("vo", "needs collected eval worlds")
        if not os.access(vo_run_binary(), os.X_OK):
            return self.skip("vo", f"{vo_run_binary()} is not built (make setup)")
        try:
            height = camera_height(self.root)
        except ConfigError as err:
            return self._record("vo", "failed", time.monotonic(), reason=str(err))
        out = self.run_dir / "vo"
        try:
            return self.command("vo", *vo_steps(evals, out, height, config, self.root / "config" / "vo.yaml"))
        finally:
            if not config.keep_frames:
                delete_frames(out)

    # -- 9. the learning on visual odometry's poses -----------------------------------
    def vo_learning(self, config: VoStageConfig = VO_STAGE) -> bool:
        """Table 2's combined column and Table 3 again with every pose from the visual odometry
        but the ground truth's at the start and after each vehicle reset (issue 18's ``--poses
        vo``): the ssl world's odometry (vo-export, vo, vo-poses into poses_vo/<world>/),
        ``train-ssl --poses`` into ssl_vo/, and ``map-eval --poses`` of the first eval world, from
        the vo stage's odometry, with the ssl_vo head into map_vo/."""
        if self.config.poses == "gt":
            return self.skip("vo-learning", "--poses gt")
        ssl, evals, val = self.worlds("ssl"), self.worlds("eval"), self.bev_files("eval")
        vo_eval = self.run_dir / "vo" / evals[0].name if evals else None
        needs = {
            "the ssl world": bool(ssl),
            "eval BEVs": bool(val),
            "the CNN and LSTM checkpoints": (self.run_dir / "cnn" / "checkpoint.pt").is_file()
            and self.lstm_checkpoint().is_file(),
            "the vo stage's odometry of the first eval world": vo_eval is not None
            and (vo_eval / "trajectory.txt").is_file(),
        }
        missing = [k for k, ok in needs.items() if not ok]
        if missing:
            return self.skip("vo-learning", f"needs {', '.join(missing)}")
        try:
            height = camera_height(self.root)
        except ConfigError as err:
            return self._record("vo-learning", "failed", time.monotonic(), reason=str(err))
        out = self.run_dir / "poses_vo"
        d_ssl, d_eval = out / ssl[0].name, out / evals[0].name
        d_eval.mkdir(parents=True, exist_ok=True)
        steps = [
            *odometry_steps(ssl[0], d_ssl, height, config, self.root / "config" / "vo.yaml"),
            poses_step(d_ssl, d_ssl),
            poses_step(vo_eval, d_eval),
            self._train_ssl(ssl[0], val, self.run_dir / "ssl_vo", d_ssl / "poses.txt"),
            self._map_eval(
                evals[0],
                self._map_checkpoints(self.run_dir / "ssl_vo" / "checkpoint.pt"),
                self.run_dir / "map_vo",
                d_eval / "poses.txt",
            ),
        ]
        try:
            return self.command("vo-learning", *steps)
        finally:
            if not config.keep_frames:
                delete_frames(out)

    # -- 10. navigation --------------------------------------------------------------
    def navigate(self) -> bool:
        """The planner's three arms on the evaluation worlds (with their steep mounds); the aware
        arm starts from this run's LSTM, CNN extractor and self-supervised head."""
        cfg = self.config
        if cfg.navigate_pairs < 1:
            return self.skip("navigate", "navigate_pairs is 0")
        checkpoints = {
            "lstm": self.lstm_checkpoint(),
            "extractor": self.run_dir / "cnn" / "checkpoint.pt",
            "head": self.run_dir / ("ssl_vo" if cfg.poses == "vo" else "ssl") / "checkpoint.pt",
        }
        missing = [k for k, p in checkpoints.items() if not p.is_file()]
        if missing:
            return self.skip("navigate", f"the aware arm needs the checkpoints ({', '.join(missing)})")
        config = dataclasses.replace(NavigateStageConfig(), pairs=cfg.navigate_pairs)
        steps = navigate_steps(list(cfg.eval_seeds), self.run_dir / "navigate", checkpoints, config)
        return self.command("navigate", *steps)
