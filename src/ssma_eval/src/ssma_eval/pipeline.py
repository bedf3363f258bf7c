"""The whole paper, headless, in one command: ``ssma scenario`` (``make scenario``).

Worlds (each a procedurally generated world of its own seed, one collection run each):

- ``train-<seed>``: the supervised models learn from these: the LSTM from the Go/No-Go
  labeler's labels, the supervised CNN from the ground-truth (full) masks;
- ``proprio-<seed>``: camera-less drives (no rendering: cheap), more labeled windows for
  the LSTM (the No-Go classes are rare: a world gives a few dozen medium windows);
- ``ssl-<seed>``: the self-supervised drive: the online head learns from the LSTM's
  labels projected onto the BEV frames, nothing else (rviz snapshots are taken here);
- ``eval-<seed>``: never trained on by any model: every validation figure (Table 1's
  held-out windows together with the ssl world's, Table 2, Table 3) is scored here.

Stages, each a ``ssma`` subcommand with its log in ``logs/<stage>.log``; a stage whose
inputs are missing is skipped with the reason, and the report says what is missing:

1. ``collect``   the worlds' runs, ``jobs`` at a time (worlds/<name>/)
2. ``lstm``      ``ssma dataset`` (train worlds; held-out worlds) and ``ssma train-lstm
                 --test-dataset``: Table 1 (confusion.md), Fig. 13 (loss.png)
3. ``bev``       ``ssma bev-dataset`` of every world: BEV images, full and weak masks
4. ``cnn``       ``ssma train-cnn --labels full`` on the train worlds, validated on the
                 eval worlds' full and weak masks: Table 2's supervised-CNN columns, Fig. 19
5. ``ssl``       ``ssma train-ssl`` on the ssl world over the CNN's frozen feature
                 extractor: Table 2's combined columns, the learning-speed plot
6. ``lstm-score`` ``ssma score-lstm`` on the eval worlds: Table 2's supervised-LSTM columns
7. ``map``       ``ssma map-eval`` on the first eval world: Table 3, maps against the ground truth
8. ``report``    report.md and summary.json
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import datetime
import hashlib
import json
import os
import pathlib
import shutil
import subprocess
import sys
import time

from ssma_eval.paths import repo_root
from ssma_eval.scenario import ScenarioConfig, collect_run, git_state, make_run_dir, point_latest

CLASSES = ("low", "medium", "high")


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
    snapshots: bool = True  #: rviz snapshots of the ssl world's drive
    threads: int = 2  #: torch threads of the training stages
    lstm_epochs: int = 15  #: the held-out loss stops falling after ~5 epochs (30 measured)
    cnn_epochs: int = 8
    #: m driven between training BEV frames; 0.25 against 0.5 on the same drives: 80.6 against
    #: 76.0 % mean recall of the supervised CNN on the full masks (scenario run 4's data)
    train_spacing: float = 0.25
    eval_spacing: float = 0.25  #: m driven between validation BEV frames
    seed: int = 0  #: seed of the learning stages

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
        ssl, val = self.worlds("ssl"), self.bev_files("eval")
        extractor, lstm = self.run_dir / "cnn" / "checkpoint.pt", self.lstm_checkpoint()
        missing = [str(p.relative_to(self.run_dir)) for p in (extractor, lstm) if not p.is_file()]
        if not ssl or not val or missing:
            return self.skip("ssl", f"needs the ssl world, eval BEVs, {', '.join(missing) or 'checkpoints'}")
        return self.command(
            "ssl",
            [
                "train-ssl",
                str(ssl[0]),
                "--lstm",
                str(lstm),
                "--extractor",
                str(extractor),
                "--val",
                *map(str, val),
                "--seed",
                str(self.config.seed),
                "--threads",
                str(self.config.threads),
                "--out",
                str(self.run_dir / "ssl"),
            ],
        )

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
        evals = self.worlds("eval")
        ckpts = {
            "lstm": self.lstm_checkpoint(),
            "cnn": self.run_dir / "cnn" / "checkpoint.pt",
            "combined-cnn": self.run_dir / "ssl" / "checkpoint.pt",
        }
        missing = [k for k, p in ckpts.items() if not p.is_file()]
        if not evals or missing:
            return self.skip("map", f"needs an eval world and the checkpoints ({', '.join(missing) or 'ok'})")
        argv = ["map-eval", str(evals[0])]
        for flag, path in ckpts.items():
            argv += [f"--{flag}", str(path)]
        argv += ["--threads", str(self.config.threads), "--delete-bag", "--out", str(self.run_dir / "map")]
        return self.command("map", argv)


# -- results -------------------------------------------------------------------------
def collection_summary(worlds: dict) -> dict:
    """summary.json's ``collection``: messages the simulators published that are not in
    their bags (``lost_messages``, 0 when nothing was lost; None when a world could not be
    checked), and whether every world's drive repeats exactly (lockstep held throughout)."""
    per = {name: (w.get("collection") or {}) for name, w in worlds.items()}
    lost = [c.get("lost_messages") for c in per.values()]
    return {
        "lost_messages": None if not per or any(n is None for n in lost) else int(sum(lost)),
        "reproducible": bool(per) and all(c.get("reproducible") is True for c in per.values()),
        "worlds": {
            name: {k: c.get(k) for k in ("lost_messages", "reproducible", "bag_sha256")} for name, c in per.items()
        },
    }


def _sha256_of_files(paths: list[pathlib.Path], root: pathlib.Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(paths):
        digest.update(f"{path.relative_to(root)}\n".encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def fingerprint(root: pathlib.Path, config: PipelineConfig, worlds: dict, git: dict) -> dict:
    """What a run's figures are a function of: the code (commit, and a hash of what tracked
    files differed from it by), the shipped configuration (every file under config/), the scenario's
    settings, and the content of every world's bag. Two runs with the same fingerprint must
    give the same figures; ``sha256`` is one hash of it all."""
    config_files = [p for p in (root / "config").rglob("*") if p.is_file()]
    diff = None
    if git.get("git_dirty"):
        try:  # what the tracked files differ from the commit by
            out = subprocess.run(
                ["git", "-C", str(root), "diff", "HEAD", "--binary"], capture_output=True, timeout=60, check=True
            ).stdout
            diff = hashlib.sha256(out).hexdigest()
        except (OSError, subprocess.SubprocessError):
            diff = "unknown"
    record = {
        "git_commit": git.get("git_commit"),
        "git_dirty": git.get("git_dirty"),
        "git_diff_sha256": diff,
        "config_sha256": _sha256_of_files(config_files, root),
        "settings_sha256": hashlib.sha256(
            json.dumps(dataclasses.asdict(config), sort_keys=True).encode()
        ).hexdigest(),
        "bags_sha256": {name: (w.get("collection") or {}).get("bag_sha256") for name, w in worlds.items()},
    }
    record["sha256"] = hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()
    return record


def _read_json(path: pathlib.Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def recall_row(block: dict | None) -> dict | None:
    """{low, medium, high, mean} in percent from any of our metrics layouts: the
    segmentation's ({"classes": {c: {"recall"}}, "mean_recall"}), the LSTM's
    ({"recall": {c: ..}, "mean_recall"}) or already flat ({c: .., "mean"})."""
    if not isinstance(block, dict):
        return None
    if "classes" in block:
        row = {c: block["classes"].get(c, {}).get("recall") for c in CLASSES}
        row["mean"] = block.get("mean_recall")
    elif "recall" in block and isinstance(block["recall"], dict):
        row = {c: block["recall"].get(c) for c in CLASSES}
        row["mean"] = block.get("mean_recall", block["recall"].get("mean"))
    elif all(c in block for c in CLASSES):
        row = {c: block[c] for c in CLASSES}
        row["mean"] = block.get("mean")
    else:
        return None
    if row["mean"] is None:
        values = [v for c, v in row.items() if c != "mean" and v is not None]
        row["mean"] = sum(values) / len(values) if values else None
    return {k: None if v is None else round(float(v), 2) for k, v in row.items()}


def collect_results(run_dir: pathlib.Path) -> dict:
    """The figures of every stage that produced them, in summary.json's layout."""
    out: dict = {}
    lstm = _read_json(run_dir / "lstm" / "model" / "metrics.json")
    if lstm:
        out["lstm"] = {"accuracy": round(float(lstm["accuracy"]), 2), "recall": recall_row(lstm)}
    cnn = _read_json(run_dir / "cnn" / "metrics.json") or {}
    ssl = _read_json(run_dir / "ssl" / "metrics.json") or {}
    score = _read_json(run_dir / "lstm_score" / "metrics.json") or {}
    table2 = {}
    for masks in ("weak", "full"):
        table2[masks] = {
            "cnn": recall_row(cnn.get(masks)),
            "lstm": recall_row(score.get(masks)),
            "combined": recall_row(ssl.get(masks)),
        }
    if any(v for row in table2.values() for v in row.values()):
        out["table2"] = table2
    if ssl:
        minutes = ssl.get("minutes_to_90pct")
        if isinstance(minutes, dict):  # per mask set: the weak masks' (the paper's headline)
            out["ssl"] = {"minutes_to_90pct": minutes.get("weak"), "minutes_to_90pct_by_masks": minutes}
        else:
            out["ssl"] = {"minutes_to_90pct": minutes}
    table3 = _read_json(run_dir / "map" / "table3.json")
    if table3:
        out["table3"] = {k: table3.get(k) for k in ("cnn", "lstm", "combined")}
    return out


PAPER_TABLE2 = {
    "weak": {
        "cnn": (78.17, 89.72, 80.12, 82.67),
        "lstm": (83.43, 81.45, 92.33, 85.74),
        "combined": (95.84, 96.56, 94.42, 94.61),
    },
    "full": {
        "cnn": (91.44, 89.23, 85.12, 88.60),
        "lstm": (91.43, 87.45, 81.33, 86.74),
        "combined": (87.45, 89.30, 90.11, 88.95),
    },
}


def _cell(v) -> str:
    return "—" if v is None else f"{v:.2f}"


def table2_markdown(table2: dict) -> str:
    head = (
        "| Mobility | weak: Supervised CNN | weak: Supervised LSTM | weak: Combined SSL "
        "| full: Supervised CNN | full: Supervised LSTM | full: Combined SSL |\n"
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |\n"
    )
    lines = []
    for i, key in enumerate((*CLASSES, "mean")):
        cells = []
        for masks in ("weak", "full"):
            for model in ("cnn", "lstm", "combined"):
                ours = (table2.get(masks, {}).get(model) or {}).get(key)
                cells.append(f"{_cell(ours)} ({PAPER_TABLE2[masks][model][i]:.2f})")
        name = "**MEAN**" if key == "mean" else key.capitalize()
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


def _snapshot_order(path: pathlib.Path) -> tuple:
    """snapshot_20s.png before snapshot_150s.png: by the number in the name."""
    digits = "".join(c if c.isdigit() else " " for c in path.stem).split()
    return (int(digits[-1]) if digits else 0, path.name)


#: ssl_config.retrain of train-ssl's metrics -> what Table 2's combined column is
RETRAINED = {
    "classifier": "a fresh classifier (the supervised CNN's last, 1x1 layer, re-initialised) over the "
    "rest of the supervised CNN, frozen (trained on the train worlds' ground truth, never on the "
    "evaluation worlds)",
    "fuse": "a fresh fusion layer and classifier over the supervised CNN's feature blocks and 1x1 reductions, frozen",
    "head": "a fresh head (1x1 reductions, fusion layer, classifier) over the supervised CNN's "
    "MobileNetV2 feature blocks, frozen",
}


def _retrained(run_dir: pathlib.Path) -> str:
    ssl = _read_json(run_dir / "ssl" / "metrics.json") or {}
    retrain = (ssl.get("ssl_config") or {}).get("retrain", "head")  # runs before the option: the head
    return RETRAINED.get(retrain, f"the head's {retrain!r} part")


def _label_cells(run_dir: pathlib.Path) -> str:
    """Where the self-supervised labels went in each frame (train-ssl's projection_config)."""
    ssl = _read_json(run_dir / "ssl" / "metrics.json") or {}
    if (ssl.get("projection_config") or {}).get("camera_rays", False):  # runs before the option: planar
        return "on the cells whose camera rays meet the footprint under the 6-DoF poses"
    return "at the footprint's planar place in each frame"


def _pose_gaps(run_dir: pathlib.Path, kind: str) -> str:
    """What the BEV datasets of ``kind`` ("train", "eval") lost to gaps of the recorded odometry."""
    gaps = seconds = frames = 0
    max_gap = 0.5  # PoseTrack's default, for datasets that do not say
    for meta in sorted((run_dir / "bev").glob(f"{kind}-*.json")):
        info = _read_json(meta) or {}
        odometry = info.get("odometry_gaps") or {}
        gaps += odometry.get("count", 0)
        seconds += odometry.get("total_s", 0.0)
        max_gap = odometry.get("max_gap_s", max_gap)
        frames += info.get("frames_without_pose", 0)
    if not gaps:
        return f"no gap of the recorded odometry longer than {max_gap:g} s"
    return (
        f"{gaps} gap{'s' if gaps > 1 else ''} of the recorded odometry longer than {max_gap:g} s "
        f"({seconds:.1f} s in all); {frames} camera frames had no pose (in them, or outside the odometry's span) "
        "and are not used"
    )


def _mask_cells(run_dir: pathlib.Path) -> str:
    """Where the evaluation BEVs' masks take each cell's class (bev-dataset's "masks")."""
    kinds = {(_read_json(m) or {}).get("masks", "planar") for m in (run_dir / "bev").glob("eval-*.json")}
    if kinds == {"terrain ray cast"}:
        return (
            "the class where the cell's camera ray meets the terrain, under the vehicle's 6-DoF "
            "ground-truth pose and the world's heights"
        )
    if kinds == {"planar"}:
        return "the class under the cell's flat point, with the vehicle's planar pose (flat ground)"
    return "cast onto the terrain's heights where the world has them, else under the flat point"


def _rel(run_dir: pathlib.Path, path: pathlib.Path) -> str:
    return os.path.relpath(path, run_dir)


def write_report(run_dir: pathlib.Path, summary: dict) -> pathlib.Path:
    """report.md: the paper's tables and figures regenerated from this run's files."""
    r = []
    cfg = summary["config"]
    r.append("# SSMA scenario report\n")
    r.append(
        f"Run `{run_dir.name}`, commit `{summary.get('git_commit') or 'unknown'}`"
        f"{' (modified)' if summary.get('git_dirty') else ''}, {summary['wall_time_s']:.0f} s wall. "
        f"Worlds of {cfg['duration']:g} s of sim time each: train {list(cfg['train_seeds'])}, "
        f"camera-less LSTM training {list(cfg.get('proprio_seeds', []))}, "
        f"self-supervised drive {cfg['ssl_seed']} ({cfg.get('ssl_duration', cfg['duration']):g} s), "
        f"evaluation {list(cfg['eval_seeds'])} "
        "(no model trains on an evaluation world). Paper values in parentheses.\n"
    )
    fp = summary.get("fingerprint") or {}
    col = summary.get("collection") or {}
    if fp:
        lost = col.get("lost_messages")
        r.append(
            f"Fingerprint of the inputs `{(fp.get('sha256') or '')[:16]}` (code `{(fp.get('git_commit') or 'unknown')[:12]}`"
            f"{', modified' if fp.get('git_dirty') else ''}, config `{fp.get('config_sha256', '')[:12]}`, "
            f"settings `{fp.get('settings_sha256', '')[:12]}`, bags: "
            + ", ".join(f"{n} `{(h or 'none')[:12]}`" for n, h in (fp.get("bags_sha256") or {}).items())
            + "). "
            + ("Nothing was lost: every message the simulators published is in their bags. " if lost == 0 else "")
            + (f"**{lost} messages the simulators published are missing from their bags.** " if lost else "")
            + (
                "Every drive stayed in lockstep with its driver: the same fingerprint gives the same figures.\n"
                if col.get("reproducible")
                else "**Some drive ran without its driver for a while: this run does not repeat exactly.**\n"
            )
        )
    r.append("## Stages\n")
    r.append("| stage | status | wall s | note |\n| --- | --- | ---: | --- |")
    for name, st in summary["stages"].items():
        note = st.get("reason") or (f"see {st['log']}" if st.get("log") else "")
        r.append(f"| {name} | {st['status']} | {st['wall_s']:.0f} | {note} |")
    r.append("")
    worlds = summary.get("worlds") or {}
    if worlds:
        r.append("## Drives\n")
        r.append("| world | seed | distance m | traction No-Go | torque No-Go | real-time factor |")
        r.append("| --- | ---: | ---: | ---: | ---: | ---: |")
        for name, w in worlds.items():
            sim = w.get("sim") or {}
            nogo = sim.get("nogo_events") or {}
            r.append(
                f"| {name} | {w.get('seed')} | {sim.get('distance_m', float('nan')):.0f} | {nogo.get('traction', '—')} "
                f"| {nogo.get('torque', '—')} | {sim.get('real_time_factor', float('nan')):.1f} |"
            )
        r.append("")
    r.append("## Table 1: proprioceptive LSTM on held-out worlds\n")
    table1 = run_dir / "lstm" / "model" / "confusion.md"
    if table1.is_file():
        r.append(
            "Windows of the self-supervised and evaluation worlds, labeled by the Go/No-Go labeler "
            "(eq. 1-5), classified by the LSTM trained on the train and camera-less worlds; rows the "
            "labeler's class, "
            "values percent of the row. Paper: mean recall 86.74 %.\n"
        )
        r.append(table1.read_text().strip() + "\n")
        r.append(f"![Fig. 13: LSTM loss]({_rel(run_dir, run_dir / 'lstm' / 'model' / 'loss.png')})\n")
    else:
        r.append("Not produced (see the lstm stage).\n")
    r.append("## Table 2: per-class recall (%) on the evaluation worlds\n")
    if "table2" in summary:
        r.append(table2_markdown(summary["table2"]))
        r.append(
            "What is scored against what:\n\n"
            "- *Supervised CNN*: the segmentation CNN trained on the train worlds' ground-truth "
            "masks, on the evaluation worlds' BEV images, against their full masks (every visible "
            "cell's ground-truth class) and their weak masks (coarse hand-drawn-like annotation, "
            "unlabeled gaps not scored); pixels counted. A cell of either mask takes "
            f"{_mask_cells(run_dir)}.\n"
            "- *Supervised LSTM*: the LSTM's online estimates along the evaluation drives, each "
            "against the ground-truth class (full) or the weak annotation (weak) under the vehicle's "
            "footprint at the estimate's time (see `ssma score-lstm --help`).\n"
            f"- *Combined self-supervised*: {_retrained(run_dir)} trained online during the "
            "self-supervised drive from LSTM labels projected with their delay, "
            f"{_label_cells(run_dir)} (the moving average of its weights at the end of the drive), "
            "on the same evaluation BEVs and masks as the supervised CNN.\n"
            "- Both CNNs predict each BEV as the mean of its softmax and its mirror image's, mirrored "
            "back (as visual_node does).\n"
            f"- The evaluation BEVs are one frame per {cfg.get('eval_spacing', 0.25)} m driven; the "
            f"evaluation drives had {_pose_gaps(run_dir, 'eval')} (the train drives: "
            f"{_pose_gaps(run_dir, 'train')}).\n"
        )
    else:
        r.append("Not produced (see the cnn, ssl and lstm-score stages).\n")
    curve = run_dir / "ssl" / "learning_speed.png"
    if curve.is_file():
        minutes = (summary.get("ssl") or {}).get("minutes_to_90pct")
        ssl_metrics = _read_json(run_dir / "ssl" / "metrics.json") or {}
        scored = ssl_metrics.get("curve_frames", ssl_metrics.get("val_frames"))
        r.append("## Learning speed of the online head\n")
        r.append(
            f"Minutes of driving to reach 90 % of the final recall: {minutes} (target <= 5). Each point "
            f"of the curve scores the head of that minute on {scored} evenly spaced frames of the "
            f"{ssl_metrics.get('val_frames')} validation frames; 90 % of its last point is the mark.\n\n"
            f"![learning speed]({_rel(run_dir, curve)})\n"
        )
    overlays = sorted((run_dir / "ssl").glob("overlay_*.png")) or sorted((run_dir / "cnn").glob("overlay_*.png"))
    if overlays:
        r.append("## Fig. 19: BEV images with the estimated mobility (red low, yellow medium, green high)\n")
        r.append(" ".join(f"![overlay]({_rel(run_dir, p)})" for p in overlays[:6]) + "\n")
    r.append("## Table 3: maps against the ground truth\n")
    table3 = run_dir / "map" / "table3.md"
    if table3.is_file():
        r.append(table3.read_text().strip() + "\n")
        image = run_dir / "map" / "map_vs_gt.png"
        if image.is_file():
            r.append(f"![maps against the ground truth]({_rel(run_dir, image)})\n")
    else:
        r.append("Not produced (see the map stage).\n")
    snaps = sorted(run_dir.glob("worlds/ssl-*/snapshots/*.png"), key=_snapshot_order)
    if snaps:
        r.append("## rviz snapshots of the self-supervised drive\n")
        r.append(" ".join(f"![rviz]({_rel(run_dir, p)})" for p in snaps) + "\n")
    path = run_dir / "report.md"
    tmp = path.with_name(".report.md.tmp")
    tmp.write_text("\n".join(r) + "\n")
    os.replace(tmp, path)
    return path


def run_pipeline(config: PipelineConfig, results: pathlib.Path | None = None) -> int:
    root = repo_root()
    results = (results or root / "results").resolve()
    run_dir = make_run_dir(results, config.ssl_seed, datetime.datetime.now())
    point_latest(results, run_dir)
    print(f"ssma scenario: -> {run_dir} ({results / 'latest'})", flush=True)
    started = time.monotonic()
    stages = Stages(config, run_dir)
    worlds = {}
    try:
        worlds = stages.collect()
        stages.lstm()
        stages.bev()
        stages.cnn()
        stages.ssl()
        stages.lstm_score()
        stages.map()
    except KeyboardInterrupt:
        print("\nssma scenario: interrupted", file=sys.stderr)
        stages.status["interrupted"] = {"status": "failed", "wall_s": 0.0, "reason": "interrupted"}
    ssl_world = worlds.get(f"ssl-{config.ssl_seed}") or {}
    git = git_state(root)
    summary = {
        "sim": ssl_world.get("sim"),
        "seed": config.ssl_seed,
        "duration_s": config.duration,
        **git,
        "config": dataclasses.asdict(config),
        "fingerprint": fingerprint(root, config, worlds, git),
        "collection": collection_summary(worlds),
        "worlds": worlds,
        **collect_results(run_dir),
        "stages": stages.status,
        "wall_time_s": round(time.monotonic() - started, 1),
    }
    snaps = sorted(run_dir.glob("worlds/ssl-*/snapshots/*.png"), key=_snapshot_order)
    summary["snapshots"] = [_rel(run_dir, p) for p in snaps]
    tmp = run_dir / ".summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    os.replace(tmp, run_dir / "summary.json")
    report = write_report(run_dir, summary)
    failed = [n for n, s in stages.status.items() if s["status"] != "ok"]
    print(f"ssma scenario: report {report}")
    print(f"ssma scenario: {len(stages.status) - len(failed)} stages ok, {len(failed)} not ({', '.join(failed)})")
    print(f"ssma scenario: {summary['wall_time_s']:.0f} s wall; results in {run_dir}")
    if "interrupted" in stages.status:
        return 130
    return 0 if not failed else 1


def _seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from err
    if not seeds:
        raise argparse.ArgumentTypeError("at least one seed")
    return seeds


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = PipelineConfig()
    parser.add_argument("--quick", action="store_true", help="smoke run: 3 worlds of 60 s, 1-2 epochs (minutes)")
    parser.add_argument("--duration", type=float, metavar="S", help=f"sim seconds per world (default {d.duration:g})")
    parser.add_argument(
        "--ssl-duration",
        type=float,
        metavar="S",
        help=f"sim seconds of the self-supervised drive (default {d.ssl_duration:g})",
    )
    parser.add_argument("--train-seeds", type=_seeds, metavar="A,B,..", help=f"default {d.train_seeds}")
    parser.add_argument(
        "--proprio-seeds", type=_seeds, metavar="A,B,..", help=f"camera-less LSTM worlds (default {d.proprio_seeds})"
    )
    parser.add_argument("--ssl-seed", type=int, metavar="N", help=f"the self-supervised world (default {d.ssl_seed})")
    parser.add_argument("--eval-seeds", type=_seeds, metavar="A,B,..", help=f"default {d.eval_seeds}")
    parser.add_argument("--jobs", type=int, metavar="N", help=f"collection runs at a time (default {d.jobs})")
    parser.add_argument("--threads", type=int, metavar="N", help=f"torch threads (default {d.threads})")
    parser.add_argument("--no-snapshots", action="store_true", help="no rviz snapshots")
    parser.add_argument(
        "--out", type=pathlib.Path, metavar="DIR", help="folder of the runs and of 'latest' (default results/)"
    )


def config_from_args(args: argparse.Namespace) -> PipelineConfig:
    config = QUICK if args.quick else PipelineConfig()
    changes = {
        "duration": args.duration,
        "ssl_duration": args.ssl_duration,
        "train_seeds": args.train_seeds,
        "proprio_seeds": args.proprio_seeds,
        "ssl_seed": args.ssl_seed,
        "eval_seeds": args.eval_seeds,
        "jobs": args.jobs,
        "threads": args.threads,
    }
    config = dataclasses.replace(config, **{k: v for k, v in changes.items() if v is not None})
    if args.no_snapshots:
        config = dataclasses.replace(config, snapshots=False)
    if config.duration <= 0 or config.ssl_duration <= 0 or config.jobs < 1 or config.threads < 1:
        raise ValueError("--duration and --ssl-duration must be > 0, --jobs and --threads >= 1")
    seeds = [s for _, s in config.worlds()]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"a world seed is used twice ({seeds}): evaluation worlds must be unseen")
    return config


def run(args: argparse.Namespace) -> int:
    try:
        config = config_from_args(args)
    except ValueError as err:
        print(f"ssma scenario: {err}", file=sys.stderr)
        return 2
    if shutil.which("roslaunch") is None:
        print("ssma scenario: roslaunch not found: run `make scenario` or source scripts/env.sh", file=sys.stderr)
        return 2
    try:
        return run_pipeline(config, args.out)
    except RuntimeError as err:
        print(f"ssma scenario: {err}", file=sys.stderr)
        return 2
