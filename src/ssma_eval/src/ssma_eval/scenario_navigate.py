"""The scenario's ``navigate`` stage (issue 19): the planner drives itself between seeded start-goal
pairs of the evaluation worlds, in three arms, and the arms are compared.

For each evaluation world and arm, into ``navigate/<arm>-<seed>/``: ``ssma navigate`` (the same
pairs for every arm: ssma_eval.navigate_pairs on the world's ground truth; navigate.json, the
sim's bag, the logs); then ``ssma navigate-summary`` pools them (``navigate/navigation.json``,
``navigate/navigation.png``). The aware arm starts from the stage's checkpoints: the LSTM, the
supervised CNN's frozen feature extractor and the self-supervised head of the ssl world (nothing
of the evaluation world is known in advance: its map is cleared at the first goal, then keeps what
the vehicle saw on the world's earlier goals: ``ssma navigate --map-memory``).

Here: those steps (:func:`navigate_steps`), the pooled figures with the issue's targets
(:func:`navigation_summary`, summary.json's ``navigation``) and the plot (:func:`plot_navigation`).
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

from ssma_eval.navigate import ARMS, arm_figures

#: the arms, in the order they run and are shown: the camera-less ones first (minutes), the
#: aware arm (real time) last
ARM_ORDER = ("unaware", "oracle", "aware")


@dataclasses.dataclass(frozen=True)
class NavigateStageConfig:
    pairs: int = 10  #: start-goal pairs per evaluation world (two worlds: the issue's 20)
    arms: tuple[str, ...] = ARM_ORDER
    #: s of sim time of the rviz snapshot of the aware arm's first world (its costmap being built)
    snapshot_time: float = 30.0


#: The issue's targets, each a comparison of the aware arm with another arm (see :func:`verdicts`).
TARGETS = {
    "nogo_reduction_pct": 80.0,  #: at least this much fewer No-Go events per km than the unaware arm
    "goals_reached_pct": 95.0,  #: at least this share of goals (and no fewer than the unaware arm)
    "time_ratio": 1.3,  #: at most this times the unaware arm's time to goal
    "oracle_margin_pct": 25.0,  #: No-Go per km at most this much above the oracle's
}


def navigate_steps(
    seeds: list[int], out: pathlib.Path, checkpoints: dict[str, pathlib.Path], config: NavigateStageConfig
) -> list[list[str]]:
    """The ``ssma`` subcommands of the stage; ``checkpoints``: lstm, extractor, head (aware arm)."""
    steps = []
    for i, seed in enumerate(seeds):
        for arm in config.arms:
            argv = ["navigate", "--seed", str(seed), "--arm", arm, "--pairs", str(config.pairs)]
            argv += ["--out", str(out / f"{arm}-{seed}"), "--quiet"]
            if arm == "aware":
                argv += [f"--{k}={checkpoints[k]}" for k in ("lstm", "extractor", "head")]
                if i == 0 and config.snapshot_time > 0:
                    argv += ["--snapshot-time", f"{config.snapshot_time:g}"]
            steps.append(argv)
    steps.append(["navigate-summary", str(out)])
    return steps


def read_runs(folder: pathlib.Path) -> list[dict]:
    """The navigate.json records under ``folder`` (one a world and arm), in arm then seed order."""
    runs = []
    for path in sorted(folder.glob("*/navigate.json")):
        record = json.loads(path.read_text())
        record["folder"] = path.parent.name
        runs.append(record)
    order = {a: i for i, a in enumerate(ARM_ORDER)}
    return sorted(runs, key=lambda r: (order.get(r.get("arm"), len(order)), r.get("world_seed", 0)))


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else round(a / b, 3)


def verdicts(arms: dict[str, dict]) -> dict[str, dict]:
    """Each target: the measured value, the bound and whether it is met (None: not measurable,
    e.g. the time ratio when the unaware arm reached no goal the aware arm reached)."""
    aware, unaware, oracle = (arms.get(a) or {} for a in ("aware", "unaware", "oracle"))
    out = {}
    a_rate, u_rate, o_rate = (x.get("nogo_per_km") for x in (aware, unaware, oracle))
    reduction = None if a_rate is None or not u_rate else round(100.0 * (1.0 - a_rate / u_rate), 1)
    out["nogo_reduction_pct"] = {
        "value": reduction,
        "bound": f">= {TARGETS['nogo_reduction_pct']:g}",
        "met": None if reduction is None else reduction >= TARGETS["nogo_reduction_pct"],
    }
    a_pct, u_pct = aware.get("goals_reached_pct"), unaware.get("goals_reached_pct")
    out["goals_reached_pct"] = {
        "value": a_pct,
        "bound": f">= {TARGETS['goals_reached_pct']:g} and >= the unaware arm's ({u_pct})",
        "met": None if a_pct is None else a_pct >= TARGETS["goals_reached_pct"] and a_pct >= (u_pct or 0.0),
    }
    ratio = aware.get("time_ratio_to_unaware")
    out["time_ratio"] = {
        "value": ratio,
        "bound": f"<= {TARGETS['time_ratio']:g} (goals both arms reached)",
        "met": None if ratio is None else ratio <= TARGETS["time_ratio"],
    }
    if a_rate is None or o_rate is None:
        met = None
    else:
        met = a_rate <= o_rate * (1.0 + TARGETS["oracle_margin_pct"] / 100.0) + 1e-9
    out["oracle_margin"] = {
        "value": _ratio(a_rate, o_rate),
        "bound": f"aware No-Go/km <= {1 + TARGETS['oracle_margin_pct'] / 100:g} x the oracle's ({o_rate})",
        "met": met,
    }
    return out


def _paired_time_ratio(runs: list[dict], arm: str, other: str) -> float | None:
    """Mean time of ``arm`` over mean time of ``other`` on the goals (world, pair) both reached."""
    times: dict[str, dict] = {arm: {}, other: {}}
    for r in runs:
        if r.get("arm") in times:
            for g in r.get("goals") or []:
                if g.get("result") == "reached" and "time_s" in g:
                    times[r["arm"]][(r.get("world_seed"), g["pair"])] = g["time_s"]
    both = sorted(set(times[arm]) & set(times[other]))
    if not both:
        return None
    return round(sum(times[arm][k] for k in both) / sum(times[other][k] for k in both), 3)


def navigation_summary(folder: pathlib.Path) -> dict | None:
    """summary.json's ``navigation``: per arm the pooled figures of its worlds (goals_reached_pct,
    nogo_per_km by cause, time_s, path_m, ...), per world its own, the targets; None without runs."""
    runs = read_runs(folder)
    if not runs:
        return None
    arms: dict[str, dict] = {}
    for arm in ARM_ORDER:
        mine = [r for r in runs if r.get("arm") == arm]
        if not mine:
            continue
        goals = [g for r in mine for g in (r.get("goals") or []) if "nogo" in g]
        figures = arm_figures(goals)
        figures["costs"] = ARMS[arm]
        if arm == "aware":  # records from before --map-memory cleared the map at every goal
            figures["map_memory"] = sorted({r.get("map_memory") or "goal" for r in mine})
        figures["worlds"] = {
            str(r.get("world_seed")): {**(r.get("figures") or {}), "wall_s": r.get("wall_s"), "error": r.get("error")}
            for r in mine
        }
        figures["wall_s"] = round(sum(r.get("wall_s") or 0.0 for r in mine), 1)
        figures["errors"] = [f"{r['folder']}: {r['error']}" for r in mine if r.get("error")]
        arms[arm] = figures
    if "aware" in arms:
        arms["aware"]["time_ratio_to_unaware"] = _paired_time_ratio(runs, "aware", "unaware")
    first = runs[0]
    return {
        **arms,
        "targets": verdicts(arms),
        "obstacles": sorted({r.get("obstacles") for r in runs}),
        "pairs_per_world": max(len(r.get("goals") or []) for r in runs),
        "world_seeds": sorted({r.get("world_seed") for r in runs}),
        "steep_mounds": first.get("steep_mounds"),
        "goal_timeout_s": first.get("goal_timeout_s"),
    }


#: arm -> (colour, label) in the plot
ARM_STYLE = {"unaware": ("#1f77b4", "unaware"), "oracle": ("#2ca02c", "oracle"), "aware": ("#d62728", "aware")}


def plot_navigation(folder: pathlib.Path, summary: dict, path: pathlib.Path) -> pathlib.Path | None:
    """navigation.png: per world the ground-truth classes with every arm's drives (start o, goal x),
    and the arms' No-Go events per km by cause and goals reached."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ssma_learning.bev_labels import OBSTACLE, GroundTruthMap

    runs = read_runs(folder)
    seeds = summary.get("world_seeds") or []
    if not runs or not seeds:
        return None
    fig, axes = plt.subplots(1, len(seeds) + 1, figsize=(6.2 * (len(seeds) + 1), 6.0))
    palette = np.ones((256, 3))  # unlabeled: white
    palette[:3] = [[0.85, 0.35, 0.3], [0.95, 0.85, 0.4], [0.55, 0.8, 0.5]]
    palette[OBSTACLE] = [0.25, 0.25, 0.25]
    for ax, seed in zip(axes[:-1], seeds, strict=False):
        mine = [r for r in runs if r.get("world_seed") == seed]
        gt = None
        for r in mine:
            gt_dir = folder / r["folder"] / "ground_truth"
            if (gt_dir / "terrain.yaml").is_file():
                gt = GroundTruthMap.load(gt_dir)
                break
        if gt is not None:
            h, w = gt.classes.shape
            x0, y0 = gt.origin_x - gt.resolution / 2, gt.origin_y - gt.resolution / 2  # cells centred on the lattice
            extent = (x0, x0 + w * gt.resolution, y0, y0 + h * gt.resolution)
            ax.imshow(palette[gt.classes], origin="lower", extent=extent, alpha=0.55, interpolation="nearest")
        points = [
            [g[k], g[k.replace("x", "y")]] for r in mine for g in r.get("goals") or [] for k in ("start_x", "goal_x")
        ]
        points += [p for r in mine for g in r.get("goals") or [] for p in g.get("track") or []]
        if points:  # the drives' neighbourhood, not the whole world
            lo, hi = np.min(points, axis=0) - 8.0, np.max(points, axis=0) + 8.0
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
        for r in mine:
            colour, label = ARM_STYLE.get(r.get("arm"), ("k", r.get("arm")))
            for g in r.get("goals") or []:
                track = np.asarray(g.get("track") or [], float)
                if len(track):
                    style = "-" if g.get("result") == "reached" else ":"
                    ax.plot(track[:, 0], track[:, 1], style, color=colour, lw=1.2, label=label)
                    label = None  # one legend entry an arm
                ax.plot(g["start_x"], g["start_y"], "o", color="k", ms=3)
                ax.plot(g["goal_x"], g["goal_y"], "x", color="k", ms=5)
        ax.set_title(
            f"world {seed}: drives (solid reached, dotted not)\nred low, yellow medium, green high, grey obstacle"
        )
        ax.set_xlabel("x m")
        ax.set_ylabel("y m")
        ax.set_aspect("equal")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=8)
    ax = axes[-1]
    arms = [a for a in ARM_ORDER if a in summary]
    x = np.arange(len(arms))
    traction = [summary[a]["nogo_per_km_by_cause"]["traction"] or 0.0 for a in arms]
    torque = [summary[a]["nogo_per_km_by_cause"]["torque"] or 0.0 for a in arms]
    ax.bar(x, traction, 0.6, label="traction", color="#8c564b")
    ax.bar(x, torque, 0.6, bottom=traction, label="torque", color="#9467bd")
    for i, a in enumerate(arms):
        f = summary[a]
        ax.text(i, traction[i] + torque[i], f"{f['goals_reached']}/{f['goals']} goals", ha="center", va="bottom")
    ax.set_ylim(0, 1.15 * max([t + q for t, q in zip(traction, torque, strict=True)] + [1.0]))
    ax.set_xticks(x, arms)
    ax.set_ylabel("No-Go events per km")
    ax.set_title("No-Go events per km by cause (goals reached above)")
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name("." + path.name + ".tmp.png")
    fig.savefig(tmp, dpi=80)
    plt.close(fig)
    tmp.replace(path)
    return path
