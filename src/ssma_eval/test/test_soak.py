"""The soak test's verdict: memory growth after settling, restarts, topic rates, saves."""

from ssma_eval.soak import MAP_NODE, NODES, TOPICS, SoakConfig, cpu_shares, cpu_seconds, evaluate, table


def _samples(growth: dict[str, float], restart: str | None = None, area=lambda t: 1000.0) -> list[dict]:
    """RSS of each node growing by ``growth`` after 10 minutes; map_node's RSS also holds its
    map, 20 kB per m² of ``area(t)`` m² explored (as its /diagnostics say; its octree 5 kB)."""
    out = []
    for k, t in enumerate(range(60, 7260, 60)):
        nodes = {}
        for name in NODES:
            base = 100_000 if t < 600 and name != MAP_NODE else 200_000  # the first 10 minutes do not count
            rss = base * (1 + growth.get(name, 0.0) * max(0, t - 600) / 6600)
            if name == MAP_NODE:
                rss += 20.0 * area(t)
            pid = 1000 + NODES.index(name) + (1 if restart == name and k > 50 else 0)
            nodes[name] = (pid, int(rss))
        out.append({"t": float(t), "nodes": nodes, "map": {"tree_mb": area(t) / 200, "explored_m2": area(t)}, "cpu_s": {n: t / 10 for n in NODES}})
    return out


def test_a_steady_stack_passes_and_each_fault_fails_it():
    cfg = SoakConfig()
    rates = dict(TOPICS)
    saves = [{"ok": True}] * 12
    good = evaluate(_samples({"/ssl": 0.05}), rates, saves, cfg)
    assert good["ok"], good
    assert abs(good["nodes"]["/ssl"]["growth"] - 0.05) < 0.002
    assert good["nodes"]["/sim"]["rss_mb_settled"] == round(200_000 / 1024, 1)
    assert "PASSED" in table(good, 7200.0, 3600.0)

    leak = evaluate(_samples({"/map": 0.12}), rates, saves, cfg)  # no new area: judged as the others
    assert not leak["ok"] and not leak["nodes"]["/map"]["ok"]
    # A map that grows with the area explored (here 10 m² a s) is data, not a leak...
    exploring = evaluate(_samples({}, area=lambda t: 10.0 * t), rates, saves, cfg)
    assert exploring["ok"] and abs(exploring["nodes"]["/map"]["growth"]) < 0.02, exploring["nodes"]["/map"]
    assert exploring["nodes"]["/map"]["rss_mb_end"] > 3 * exploring["nodes"]["/map"]["rss_mb_settled"]
    assert "explored area 6000.0 -> 72000.0 m2" in table(exploring, 7200.0, 3600.0)
    assert exploring["nodes"]["/map"]["line_kb_per_m2"] == 20.0
    # ...but memory that grows with time once the vehicle drives over known ground is; and
    # without the map's diagnostics there is no verdict.
    revisiting = evaluate(_samples({}, area=lambda t: 2.0 * min(t, 3600)), rates, saves, cfg)
    assert revisiting["ok"]
    leaking = evaluate(_samples({"/map": 0.5}, area=lambda t: 2.0 * min(t, 3600)), rates, saves, cfg)
    assert not leaking["nodes"]["/map"]["ok"] and leaking["nodes"]["/map"]["growth"] > 0.1
    blind = _samples({})
    for s in blind:
        s["map"] = {}
    assert not evaluate(blind, rates, saves, cfg)["nodes"]["/map"]["ok"]
    restarted = evaluate(_samples({}, restart="/driver"), rates, saves, cfg)
    assert restarted["nodes"]["/driver"]["restarts"] == 1 and not restarted["ok"]
    slow = evaluate(_samples({}), dict(rates, **{"/mobility/visual_probs": 9.4}), saves, cfg)
    assert not slow["topics"]["/mobility/visual_probs"]["ok"] and slow["topics"]["/imu/data"]["ok"]
    within = evaluate(_samples({}), dict(rates, **{"/mobility/visual_probs": 9.6}), saves, cfg)
    assert within["ok"]
    broken_save = evaluate(_samples({}), rates, saves[:-1] + [{"ok": False}], cfg)
    assert not broken_save["ok"] and broken_save["saves"] == {"done": 12, "loadable": 11, "ok": False}
    assert "FAILED" in table(broken_save, 7200.0, 3600.0)


def test_cpu_shares_are_per_core_between_the_last_two_samples():
    a = {"wall": 100.0, "cpu_s": {"/sim": 10.0, "/map": 5.0, "/driver": None}}
    b = {"wall": 160.0, "cpu_s": {"/sim": 40.0, "/map": 8.0, "/driver": 1.0}}
    assert cpu_shares([a, b]) == "/sim 50 %, /map 5 %"
    assert cpu_shares([b]) == "-"


def test_cpu_seconds_of_this_process_and_of_none():
    import os
    import time

    t0 = time.process_time()
    while time.process_time() - t0 < 0.05:
        pass
    assert cpu_seconds(os.getpid()) >= 0.05
    assert cpu_seconds(2**22 + 12345) is None


def test_a_saved_run_is_judged_again(tmp_path, capsys):
    import dataclasses
    import json

    from ssma_eval.soak import evaluate_file

    cfg = SoakConfig()
    verdict = evaluate(_samples({}), dict(TOPICS), [{"ok": True}] * 12, cfg)
    report = {"config": dataclasses.asdict(cfg), "sim_s": 7200.0, "verdict": verdict, "samples": _samples({}), "saves": [{"ok": True}] * 12}
    path = tmp_path / "soak.json"
    path.write_text(json.dumps(report))
    assert evaluate_file(path) == 0 and "PASSED" in capsys.readouterr().out
    report["samples"] = _samples({"/ssl": 0.2})
    path.write_text(json.dumps(report))
    assert evaluate_file(path) == 1 and "| /ssl |" in capsys.readouterr().out
    path.write_text("{}")
    assert evaluate_file(path) == 2 and "not a soak.json" in capsys.readouterr().err
