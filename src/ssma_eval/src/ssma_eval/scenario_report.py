"""The scenario's report.md: write_report, Table 2 in Markdown (table2_markdown), and the
words for the figures of :mod:`ssma_eval.scenario_results` (pose_gap_words, mask_words,
label_words, retrained_words), and the vo stage's section (vo_section, vo_verdicts)."""

from __future__ import annotations

import os
import pathlib

from ssma_eval.scenario_results import (
    CLASSES,
    PAPER_TABLE2,
    PoseGaps,
    label_kind,
    mask_kind,
    pose_gaps,
    read_json,
    retrain_kind,
    snapshot_order,
)
from ssma_eval.scenario_vo import TARGETS, targets_met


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


#: ssl_config.retrain of train-ssl's metrics -> what Table 2's combined column is
RETRAINED = {
    "classifier": "a fresh classifier (the supervised CNN's last, 1x1 layer, re-initialised) over the "
    "rest of the supervised CNN, frozen (trained on the train worlds' ground truth, never on the "
    "evaluation worlds)",
    "fuse": "a fresh fusion layer and classifier over the supervised CNN's feature blocks and 1x1 reductions, frozen",
    "head": "a fresh head (1x1 reductions, fusion layer, classifier) over the supervised CNN's "
    "MobileNetV2 feature blocks, frozen",
}


def retrained_words(retrain: str) -> str:
    """What Table 2's combined column is, from :func:`~ssma_eval.scenario_results.retrain_kind`."""
    return RETRAINED.get(retrain, f"the head's {retrain!r} part")


def label_words(kind: str) -> str:
    """Where the self-supervised labels went, from :func:`~ssma_eval.scenario_results.label_kind`."""
    if kind == "camera rays":
        return "on the cells whose camera rays meet the footprint under the 6-DoF poses"
    return "at the footprint's planar place in each frame"


def pose_gap_words(g: PoseGaps) -> str:
    """The odometry's gaps, from :func:`~ssma_eval.scenario_results.pose_gaps`."""
    if not g.gaps:
        return f"no gap of the recorded odometry longer than {g.max_gap:g} s"
    return (
        f"{g.gaps} gap{'s' if g.gaps > 1 else ''} of the recorded odometry longer than {g.max_gap:g} s "
        f"({g.seconds:.1f} s in all); {g.frames} camera frames had no pose (in them, or outside the odometry's span) "
        "and are not used"
    )


def mask_words(kind: str) -> str:
    """Where a mask takes each cell's class, from :func:`~ssma_eval.scenario_results.mask_kind`."""
    if kind == "terrain ray cast":
        return (
            "the class where the cell's camera ray meets the terrain, under the vehicle's 6-DoF "
            "ground-truth pose and the world's heights"
        )
    if kind == "planar":
        return "the class under the cell's flat point, with the vehicle's planar pose (flat ground)"
    return "cast onto the terrain's heights where the world has them, else under the flat point"


def relpath(run_dir: pathlib.Path, path: pathlib.Path) -> str:
    return os.path.relpath(path, run_dir)


#: how config/rviz/scenario.rviz colours the ground truth during the drives
COLLECTION_PALETTE = "rviz's costmap palette (low red, medium purple, high blue, obstacles magenta)"


def map_snapshot_section(run_dir: pathlib.Path) -> list[str]:
    """The rviz snapshot of the map stage (``ssma map-eval --snapshots``), with its caption."""
    shot = run_dir / "map" / "snapshots" / "map_snapshot.png"
    if not shot.is_file():
        return []
    info = read_json(shot.parent / "snapshots.json") or {}
    table3 = read_json(run_dir / "map" / "table3.json") or {}
    world = pathlib.Path(table3.get("run") or "").name
    area = info.get("area_m")
    caption = (
        f"rviz at the end of the map stage's replay of `{world or 'the evaluation world'}`: left, the "
        "combined map (proprioception + the self-supervised CNN) as its map_node draws it "
        "(`mobility/markers`, 0.1 m cubes, whose edges rviz shades: at this zoom they look darker "
        "than the flat ground truth); right, the ground truth of the same area; red low, "
        "yellow medium, green high mobility, dark grey the ground truth's obstacles, grey unexplored"
        + (f"; area x {area[0]:g} to {area[2]:g} m, y {area[1]:g} to {area[3]:g} m" if area else "")
        + "."
    )
    if info.get("error") or not info.get("complete", True) or info.get("blank"):
        caption += f" **The snapshot may be incomplete: {info.get('error') or 'rviz had not settled'}.**"
    return [
        "## rviz: the learned map beside the ground truth\n",
        f"![rviz: learned map (combined) beside the ground truth]({relpath(run_dir, shot)})\n",
        f"*{caption}*\n",
    ]


def _vo_cells(row: dict) -> str:
    def num(key: str, fmt: str) -> str:
        return "—" if row.get(key) is None else format(row[key], fmt)

    return (
        f"{num('path_m', '.0f')} | {num('ape_se3_m', '.2f')} | {num('ape_se3_pct', '.2f')} | "
        f"{num('ape_sim3_m', '.2f')} | {num('ape_sim3_pct', '.2f')} | {num('rpe_10m_pct', '.2f')} | "
        f"{row.get('lost_frames', '—')} of {row.get('frames', '—')} | {num('lost_frames_pct', '.2f')} | "
        f"{num('ms_per_frame', '.2f')} |"
    )


#: TARGETS' keys, as the report names them
VO_TARGET_NAMES = {
    "ape_se3_pct": "APE SE(3)",
    "ape_sim3_pct": "APE Sim(3)",
    "lost_frames_pct": "frames lost",
    "ms_per_frame": "ms a frame",
}


def vo_verdicts(vo: dict) -> str:
    """Each target met, or missed by which of the pooled figures ("all") and the drives."""
    rows = [("all", targets_met(vo))] + [(d["world"], targets_met(d)) for d in vo.get("drives") or []]
    words = []
    for key, name in VO_TARGET_NAMES.items():
        missed = [world for world, met in rows if met[key] is False]
        if missed:
            words.append(f"{name} **missed** ({', '.join(missed)})")
        else:
            words.append(f"{name} {'not measured' if all(met[key] is None for _, met in rows) else 'met'}")
    return ", ".join(words)


def vo_section(run_dir: pathlib.Path, vo: dict | None) -> list[str]:
    """The vo stage's table (per drive and pooled, against the issue's targets) and plot."""
    r = ["## Visual odometry on the evaluation drives\n"]
    if not vo:
        return r + ["Not produced (see the vo stage).\n"]
    size = vo.get("image_size")
    r.append(
        "Monocular visual odometry (`vo_run`, vo_node's core) on the evaluation drives' camera frames"
        + (f" ({size[0]}x{size[1]})" if size else "")
        + ", metric scale from the ground plane under the camera's height (config/sensors.yaml's mount "
        "and the wheel radius), against the camera's ground truth. The simulator teleports the vehicle "
        "when it gives up on a drive, and no odometry follows a teleport: each stretch between resets "
        f"({vo.get('stretches')} long enough to evaluate) is aligned on its own and their errors pooled. APE: "
        "RMSE of the position error after SE(3) alignment (the metric result) and after Sim(3) (the scale "
        "fitted), in percent of the path of the stretches pooled (so it falls as stretches and drives are "
        "pooled: the targets are judged on every drive as well); RPE: per 10 m of path; lost: frames "
        "initialising, lost or rejected; ms: vo_run's mean per frame, one core.\n"
    )
    r.append(
        "| drive | path m | APE SE(3) m | SE(3) % | APE Sim(3) m | Sim(3) % | RPE per 10 m % | lost frames "
        "| lost % | ms a frame |"
    )
    r.append("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for row in vo.get("drives") or []:
        r.append(f"| {row['world']} | " + _vo_cells(row))
    r.append("| **all** | " + _vo_cells(vo))
    r.append(
        f"| target | | | <= {TARGETS['ape_se3_pct']:g} | | <= {TARGETS['ape_sim3_pct']:g} | | "
        f"| <= {TARGETS['lost_frames_pct']:g} | <= {TARGETS['ms_per_frame']:g} |\n"
    )
    r.append(f"Targets: {vo_verdicts(vo)}.\n")
    r.append(
        "The poses of every other stage (BEV projection, label projection, mapping) are still the "
        "simulator's ground truth: no stage uses the visual odometry yet.\n"
    )
    plot = run_dir / "vo" / "vo.png"
    if plot.is_file():
        r.append(f"![visual odometry against the ground truth]({relpath(run_dir, plot)})\n")
    return r


#: issue 18's targets of the learning on VO poses: Table 2's combined mean recall within this many
#: points of the ground-truth poses' (each mask set), Table 3's combined mean error at most this
VO_LEARNING_TARGETS = {"table2_points": 1.0, "table3_combined": 0.05}


def vo_learning_verdicts(summary: dict) -> dict[str, bool | None]:
    """Whether the learning on VO poses meets VO_LEARNING_TARGETS (None where a figure is missing)."""
    t2, t2_vo = summary.get("table2") or {}, summary.get("table2_vo") or {}
    gaps = []
    for masks in ("weak", "full"):
        gt = ((t2.get(masks) or {}).get("combined") or {}).get("mean")
        vo = ((t2_vo.get(masks) or {}).get("combined") or {}).get("mean")
        gaps.append(None if gt is None or vo is None else abs(vo - gt))
    combined = ((summary.get("table3_vo") or {}).get("combined") or {}).get("mean")
    return {
        "table2_points": None if None in gaps else max(gaps) <= VO_LEARNING_TARGETS["table2_points"],
        "table3_combined": None if combined is None else combined <= VO_LEARNING_TARGETS["table3_combined"],
    }


def vo_learning_section(run_dir: pathlib.Path, summary: dict) -> list[str]:
    """Table 2's combined column and Table 3 on ground-truth poses beside VO poses (vo-learning)."""
    r = ["## The learning on visual odometry's poses\n"]
    if "table2_vo" not in summary and "table3_vo" not in summary:
        return r + ["Not produced (see the vo-learning stage).\n"]
    r.append(
        "The self-supervised head (train-ssl) and the three maps of Table 3 (map-eval) again, every pose "
        "from the monocular visual odometry (`ssma vo-poses`: vo_run's camera poses as base_link's) but "
        "the ground truth's at the start of a drive and after each vehicle reset (a stuck vehicle is "
        "teleported: as if carried to a known place); between those the odometry's drift stays in. "
        "The supervised CNN and the LSTM's scores use no pose: their Table 2 columns are the same.\n"
    )
    rows = []
    t2, t2_vo = summary.get("table2") or {}, summary.get("table2_vo") or {}
    for masks in ("weak", "full"):
        gt = (t2.get(masks) or {}).get("combined") or {}
        vo = (t2_vo.get(masks) or {}).get("combined") or {}
        cells = [f"{_cell(gt.get(k))} / {_cell(vo.get(k))}" for k in (*CLASSES, "mean")]
        rows.append(f"| Table 2 combined, {masks} masks (recall %) | " + " | ".join(cells) + " |")
    t3, t3_vo = summary.get("table3") or {}, summary.get("table3_vo") or {}
    for name in ("cnn", "lstm", "combined"):
        gt, vo = t3.get(name) or {}, t3_vo.get(name) or {}
        cells = [f"{_num(gt.get(k), '{:.3f}')} / {_num(vo.get(k), '{:.3f}')}" for k in (*CLASSES, "mean")]
        rows.append(f"| Table 3 {name} map (error) | " + " | ".join(cells) + " |")
    r.append("| ground truth / VO poses | " + " | ".join((*CLASSES, "mean")) + " |")
    r.append("| --- | " + " | ".join(["---:"] * (len(CLASSES) + 1)) + " |")
    r.extend(rows)
    r.append("")
    verdicts = vo_learning_verdicts(summary)
    words = {True: "met", False: "not met", None: "not measured"}
    diffs = []
    for masks in ("weak", "full"):
        gt = ((t2.get(masks) or {}).get("combined") or {}).get("mean")
        vo = ((t2_vo.get(masks) or {}).get("combined") or {}).get("mean")
        if gt is not None and vo is not None:
            diffs.append(f"{masks} {vo - gt:+.2f}")
    r.append(
        f"Targets: Table 2 combined mean within {VO_LEARNING_TARGETS['table2_points']:g} point of the "
        f"ground-truth poses' (both mask sets; VO minus ground truth: {', '.join(diffs) or 'none'}): "
        f"{words[verdicts['table2_points']]}; Table 3 combined mean "
        f"error <= {VO_LEARNING_TARGETS['table3_combined']:g}: {words[verdicts['table3_combined']]}.\n"
    )
    poses = summary.get("vo_poses") or {}
    if poses:
        r.append("| VO poses of | path m | anchors (resets) | position RMSE m | largest m |")
        r.append("| --- | ---: | ---: | ---: | ---: |")
        for world, f in poses.items():
            r.append(
                f"| {world} | {_num(f.get('path_m'))} | {f.get('anchors')} ({f.get('resets')}) | "
                f"{_num(f.get('position_rmse_m'), '{:.2f}')} | {_num(f.get('position_max_m'), '{:.2f}')} |"
            )
        r.append("")
    image = run_dir / "map_vo" / "map_vs_gt.png"
    if image.is_file():
        r.append(f"![maps on VO poses against the ground truth]({relpath(run_dir, image)})\n")
    return r


def _num(v, fmt: str = "{:.1f}") -> str:
    return "—" if v is None else fmt.format(v)


def navigate_section(run_dir: pathlib.Path, nav: dict | None) -> list[str]:
    """The navigate stage's table (per arm, pooled over the evaluation worlds), the targets, the
    plot and the rviz snapshot of the aware arm."""
    r = ["## Navigation: the planner drives itself (issue 19)\n"]
    if not nav:
        return r + ["Not produced (see the navigate stage).\n"]
    seeds = nav.get("world_seeds") or []
    memory = (nav.get("aware") or {}).get("map_memory") or ["goal"]
    kept = {
        ("goal",): "cleared at every goal",
        ("world",): "cleared at a world's first goal, then kept over its goals",
    }.get(tuple(memory), "map memory " + ", ".join(memory))
    r.append(
        f"{nav.get('pairs_per_world')} seeded start-goal pairs on each evaluation world {seeds} (with "
        f"{nav.get('steep_mounds')} mounds the motor cannot climb), each 40-60 m apart with the straight line "
        "over low-mobility ground, driven by the same planner (Hybrid A* + a timed elastic band in 9 tilt "
        "passes) with three costmaps: *unaware* none (obstacles only: the paper's navigation), *oracle* the "
        "ground-truth classes, *aware* the online combined model's map (camera + proprioception, built while "
        f"driving, {kept}). Obstacles: "
        f"{', '.join(nav.get('obstacles') or [])}. A stuck vehicle frees itself as the collection driver "
        "does; a goal is aborted when the recovery gives up, after 10 s without a plan, or after "
        f"{_num(nav.get('goal_timeout_s'), '{:.0f}')} s. No-Go events (the labeler's rule on the sim's bag) per km "
        "driven over every goal; time and path: means over the goals reached.\n"
    )
    r.append(
        "| arm | goals reached | % | No-Go per km | traction /km | torque /km | time to goal s | path m | wall s |"
    )
    r.append("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for arm in ("unaware", "oracle", "aware"):
        f = nav.get(arm)
        if not f:
            continue
        cause = f.get("nogo_per_km_by_cause") or {}
        r.append(
            f"| {arm} | {f['goals_reached']}/{f['goals']} | {_num(f['goals_reached_pct'])} "
            f"| {_num(f['nogo_per_km'], '{:.2f}')} "
            f"| {_num(cause.get('traction'), '{:.2f}')} | {_num(cause.get('torque'), '{:.2f}')} | {_num(f['time_s'])} "
            f"| {_num(f['path_m'])} | {_num(f.get('wall_s'), '{:.0f}')} |"
        )
    r.append("")
    names = {
        "nogo_reduction_pct": "No-Go per km fewer than the unaware arm's, %",
        "goals_reached_pct": "goals reached, %",
        "time_ratio": "time to goal / the unaware arm's",
        "oracle_margin": "No-Go per km / the oracle's",
    }
    verdict = {True: "met", False: "**not met**", None: "not measurable"}
    r.append("Targets of the aware arm:\n")
    for key, t in (nav.get("targets") or {}).items():
        r.append(f"- {names.get(key, key)}: {t.get('value')} ({t.get('bound')}): {verdict[t.get('met')]}")
    errors = [e for arm in ("unaware", "oracle", "aware") for e in (nav.get(arm) or {}).get("errors", [])]
    if errors:
        r.append("\nRuns that stopped early: " + "; ".join(errors))
    r.append("")
    plot = run_dir / "navigate" / "navigation.png"
    if plot.is_file():
        r.append(f"![the arms' drives and No-Go per km]({relpath(run_dir, plot)})\n")
    snaps = sorted(run_dir.glob("navigate/aware-*/snapshots/*.png"))
    if snaps:
        r.append(
            "rviz during the aware arm's first goal (config/rviz/navigate.rviz): the learned costmap over the "
            "ground-truth classes, the global plan, the nine tilt passes (green 0 deg to red 40 deg) and the "
            "chosen band.\n"
        )
        r.append(" ".join(f"![rviz navigate]({relpath(run_dir, p)})" for p in snaps[:2]) + "\n")
    return r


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
        r.append(f"![Fig. 13: LSTM loss]({relpath(run_dir, run_dir / 'lstm' / 'model' / 'loss.png')})\n")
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
            f"{mask_words(mask_kind(run_dir))}.\n"
            "- *Supervised LSTM*: the LSTM's online estimates along the evaluation drives, each "
            "against the ground-truth class (full) or the weak annotation (weak) under the vehicle's "
            "footprint at the estimate's time (see `ssma score-lstm --help`).\n"
            f"- *Combined self-supervised*: {retrained_words(retrain_kind(run_dir))} trained online during the "
            "self-supervised drive from LSTM labels projected with their delay, "
            f"{label_words(label_kind(run_dir))} (the moving average of its weights at the end of the drive), "
            "on the same evaluation BEVs and masks as the supervised CNN.\n"
            "- Both CNNs predict each BEV as the mean of its softmax and its mirror image's, mirrored "
            "back (as visual_node does).\n"
            f"- The evaluation BEVs are one frame per {cfg.get('eval_spacing', 0.25)} m driven; the "
            f"evaluation drives had {pose_gap_words(pose_gaps(run_dir, 'eval'))} (the train drives: "
            f"{pose_gap_words(pose_gaps(run_dir, 'train'))}).\n"
        )
    else:
        r.append("Not produced (see the cnn, ssl and lstm-score stages).\n")
    curve = run_dir / "ssl" / "learning_speed.png"
    if curve.is_file():
        minutes = (summary.get("ssl") or {}).get("minutes_to_90pct")
        ssl_metrics = read_json(run_dir / "ssl" / "metrics.json") or {}
        scored = ssl_metrics.get("curve_frames", ssl_metrics.get("val_frames"))
        r.append("## Learning speed of the online head\n")
        r.append(
            f"Minutes of driving to reach 90 % of the final recall: {minutes} (target <= 5). Each point "
            f"of the curve scores the head of that minute on {scored} evenly spaced frames of the "
            f"{ssl_metrics.get('val_frames')} validation frames; 90 % of its last point is the mark.\n\n"
            f"![learning speed]({relpath(run_dir, curve)})\n"
        )
    overlays = sorted((run_dir / "ssl").glob("overlay_*.png")) or sorted((run_dir / "cnn").glob("overlay_*.png"))
    if overlays:
        r.append("## Fig. 19: BEV images with the estimated mobility (red low, yellow medium, green high)\n")
        r.append(" ".join(f"![overlay]({relpath(run_dir, p)})" for p in overlays[:6]) + "\n")
    r.append("## Table 3: maps against the ground truth\n")
    table3 = run_dir / "map" / "table3.md"
    if table3.is_file():
        r.append(table3.read_text().strip() + "\n")
        image = run_dir / "map" / "map_vs_gt.png"
        if image.is_file():
            r.append(f"![maps against the ground truth]({relpath(run_dir, image)})\n")
    else:
        r.append("Not produced (see the map stage).\n")
    r.extend(map_snapshot_section(run_dir))
    r.extend(vo_section(run_dir, summary.get("vo")))
    r.extend(vo_learning_section(run_dir, summary))
    r.extend(navigate_section(run_dir, summary.get("navigation")))
    snaps = sorted(run_dir.glob("worlds/ssl-*/snapshots/*.png"), key=snapshot_order)
    if snaps:
        r.append("## rviz snapshots of the self-supervised drive\n")
        r.append(
            "rviz during the drive (the camera, the vehicle, its trail and goal): the map is not "
            "learned yet then (the map stage builds it), so these show the ground truth only, in "
            f"{COLLECTION_PALETTE}.\n"
        )
        r.append(" ".join(f"![rviz]({relpath(run_dir, p)})" for p in snaps) + "\n")
    path = run_dir / "report.md"
    tmp = path.with_name(".report.md.tmp")
    tmp.write_text("\n".join(r) + "\n")
    os.replace(tmp, path)
    return path
