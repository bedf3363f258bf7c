"""The verdict of the soak test (:mod:`ssma_eval.soak`): the nodes and topics it watches, its
thresholds (``SoakConfig``), and from the samples each node's RSS growth (map_node's beyond
what its explored area explains, ``map_line``), restarts, the topics' rates and the saves judged (``evaluate``), the table printed
(``table``) and the CPU shares between two samples (``cpu_shares``). Re-exported by
:mod:`ssma_eval.soak`.
"""

from __future__ import annotations

import dataclasses

#: Nodes watched, by their ROS names in launch/soak.launch.
NODES = ("/sim", "/driver", "/proprio", "/ssl", "/map")
#: The node whose RSS is judged net of the map it holds, and its /diagnostics keys.
MAP_NODE = "/map"
MAP_KEYS = {"tree memory MB": "tree_mb", "explored area m2": "explored_m2"}
#: Topic -> nominal rate in Hz of sim time (config/sensors.yaml, proprio_node's ~rate, one
#: prediction per camera frame from ssl_node).
TOPICS = {
    "/imu/data": 100.0,
    "/vehicle/state": 50.0,
    "/ground_truth/odom": 50.0,
    "/camera/image_raw": 10.0,
    "/mobility/proprio": 10.0,
    "/mobility/visual_probs": 10.0,
}


@dataclasses.dataclass(frozen=True)
class SoakConfig:
    hours: float = 2.0  #: of sim time
    real_time_factor: float = 1.0  #: of the simulator; the learning nodes must keep up with it (at 2x on 2 cores they do not)
    seed: int = 7
    sample: float = 60.0  #: s of sim time between samples
    window: float = 300.0  #: s of sim time a rate is measured over
    settle: float = 600.0  #: s of sim time after which RSS growth is measured
    save_every: float = 600.0  #: s of sim time between map saves and load checks
    max_growth: float = 0.10
    rate_tolerance: float = 0.05

    def __post_init__(self) -> None:
        for name in ("hours", "real_time_factor", "sample", "window", "save_every"):
            if not getattr(self, name) > 0:
                raise ValueError(f"--{name.replace('_', '-')} must be > 0")
        if self.hours * 3600.0 <= self.settle + self.window:
            raise ValueError(f"--hours must leave more than --settle + --window ({self.settle + self.window:g} s) of sim time")


def _rss(sample: dict | None, name: str) -> float | None:
    """RSS in kB of a node at a sample (None where unknown)."""
    entry = (sample or {}).get("nodes", {}).get(name)
    return float(entry[1]) if entry and entry[1] else None


def _growth(settled: dict | None, last: dict | None, name: str) -> float | None:
    """RSS growth from ``settled`` to ``last``."""
    r1, r2 = _rss(settled, name), _rss(last, name)
    return None if not r1 or r2 is None else (r2 - r1) / r1


def map_line(samples: list[dict], t0: float, t1: float) -> tuple[float, float] | None:
    """(a kB, b kB per m²) of the least-squares line RSS = a + b * explored m² of map_node over
    the samples from t0 to t1 s; None with fewer than 3 of them or less than 1 m² of spread."""
    points = [
        (s["map"]["explored_m2"], _rss(s, MAP_NODE))
        for s in samples
        if t0 <= s["t"] <= t1 and s.get("map", {}).get("explored_m2") is not None and _rss(s, MAP_NODE)
    ]
    if len(points) < 3:
        return None
    mx = sum(x for x, _ in points) / len(points)
    my = sum(y for _, y in points) / len(points)
    sxx = sum((x - mx) ** 2 for x, _ in points)
    if sxx < len(points):  # a spread (standard deviation) under 1 m²
        return None
    b = sum((x - mx) * (y - my) for x, y in points) / sxx
    return my - b * mx, b


def _map_growth(samples: list[dict], config: SoakConfig, last: dict | None) -> tuple[float | None, tuple | None]:
    """map_node's RSS at the end over what its map explains: the line of RSS against explored
    area over the samples from --settle to half the run, at the end's area. Memory that grows
    with time, not with the map, shows as RSS above the line."""
    if last is None or last.get("map", {}).get("explored_m2") is None or _rss(last, MAP_NODE) is None:
        return None, None
    line = map_line(samples, config.settle, last["t"] / 2)
    if line is None:  # no new area to explain anything: judged as the other nodes
        settled = next((s for s in samples if s["t"] >= config.settle), None)
        return _growth(settled, last, MAP_NODE), None
    expected = line[0] + line[1] * last["map"]["explored_m2"]
    return (_rss(last, MAP_NODE) - expected) / expected, line


def cpu_shares(samples: list[dict]) -> str:
    """Each node's CPU share (% of one core per s of wall time) between the last two samples."""
    if len(samples) < 2:
        return "-"
    (a, b), parts = samples[-2:], []
    dt = b.get("wall") and a.get("wall") and b["wall"] - a["wall"]
    for name, c1 in b.get("cpu_s", {}).items():
        c0 = a.get("cpu_s", {}).get(name)
        if dt and c0 is not None and c1 is not None and c1 >= c0:
            parts.append(f"{name} {100 * (c1 - c0) / dt:.0f} %")
    return ", ".join(parts) or "-"


def evaluate(samples: list[dict], rates: dict[str, float], saves: list[dict], config: SoakConfig) -> dict:
    """The verdict from the samples (time, {node: (pid, rss_kb)}, map: {tree_mb, explored_m2}),
    the final rates and saves."""
    nodes = {}
    settled = next((s for s in samples if s["t"] >= config.settle), None)
    last = samples[-1] if samples else None
    map_growth, line = _map_growth(samples, config, last)
    for name in NODES:
        pids = {s["nodes"][name][0] for s in samples if s["nodes"].get(name)}
        start = settled["nodes"].get(name) if settled else None
        end = last["nodes"].get(name) if last else None
        growth = map_growth if name == MAP_NODE else _growth(settled, last, name)
        nodes[name] = {
            "rss_mb_settled": None if not start or not start[1] else round(start[1] / 1024, 1),
            "rss_mb_end": None if not end or not end[1] else round(end[1] / 1024, 1),
            "growth": None if growth is None else round(growth, 4),
            "restarts": max(0, len(pids) - 1),
            "ok": growth is not None and growth < config.max_growth and len(pids) == 1,
        }
        if name == MAP_NODE:
            for key in MAP_KEYS.values():
                nodes[name][f"{key}_settled"] = (settled or {}).get("map", {}).get(key)
                nodes[name][f"{key}_end"] = (last or {}).get("map", {}).get(key)
            nodes[name]["line_mb"] = None if line is None else round(line[0] / 1024, 1)
            nodes[name]["line_kb_per_m2"] = None if line is None else round(line[1], 2)
    topics = {}
    for topic, nominal in TOPICS.items():
        rate = rates.get(topic)
        topics[topic] = {
            "nominal_hz": nominal,
            "hz": None if rate is None else round(rate, 2),
            "ok": rate is not None and abs(rate - nominal) <= config.rate_tolerance * nominal,
        }
    ok_saves = sum(1 for s in saves if s["ok"])
    return {
        "nodes": nodes,
        "topics": topics,
        "saves": {"done": len(saves), "loadable": ok_saves, "ok": len(saves) > 0 and ok_saves == len(saves)},
        "ok": all(n["ok"] for n in nodes.values()) and all(t["ok"] for t in topics.values()) and ok_saves == len(saves) > 0,
    }


def table(verdict: dict, sim_s: float, wall_s: float) -> str:
    lines = [
        f"soak: {sim_s / 3600:.2f} h of sim time in {wall_s / 3600:.2f} h of wall time",
        "| node | RSS MB at settle | RSS MB at end | growth | restarts | ok |",
        "| --- | ---: | ---: | ---: | ---: | --- |",
    ]
    for name, n in verdict["nodes"].items():
        growth = "—" if n["growth"] is None else f"{100 * n['growth']:+.1f} %"
        lines.append(f"| {name} | {n['rss_mb_settled']} | {n['rss_mb_end']} | {growth} | {n['restarts']} | {'yes' if n['ok'] else 'NO'} |")
    m = verdict["nodes"].get(MAP_NODE, {})
    if m.get("tree_mb_end") is not None:
        lines += [
            "",
            f"{MAP_NODE}'s growth is its RSS at the end above what its map explains: the line "
            f"{m.get('line_mb')} MB + {m.get('line_kb_per_m2')} kB per m2 explored, fitted from the settle "
            f"sample to half the run; explored area {m.get('explored_m2_settled')} -> {m.get('explored_m2_end')} m2, "
            f"the octree {m.get('tree_mb_settled')} -> {m['tree_mb_end']} MB",
        ]
    lines += ["", "| topic | nominal Hz | Hz over the last window | ok |", "| --- | ---: | ---: | --- |"]
    for topic, t in verdict["topics"].items():
        lines.append(f"| {topic} | {t['nominal_hz']:g} | {t['hz']} | {'yes' if t['ok'] else 'NO'} |")
    s = verdict["saves"]
    lines += ["", f"saves: {s['loadable']} of {s['done']} map saves and checkpoint checks loadable"]
    lines.append(f"soak: {'PASSED' if verdict['ok'] else 'FAILED'}")
    return "\n".join(lines)
