"""The soak test's verdict: memory growth after settling, restarts, topic rates, saves."""

from ssma_eval.soak import MAP_NODE, NODES, TOPICS, SoakConfig, evaluate, table


def _samples(growth: dict[str, float], restart: str | None = None, tree_mb=lambda t: 0.0) -> list[dict]:
    """RSS of each node growing by ``growth`` after 10 minutes; map_node's RSS also holds its
    octree of ``tree_mb(t)`` MB (as its /diagnostics say)."""
    out = []
    for k, t in enumerate(range(60, 7260, 60)):
        nodes = {}
        for name in NODES:
            base = 100_000 if t < 600 else 200_000  # the first 10 minutes do not count
            rss = base * (1 + growth.get(name, 0.0) * max(0, t - 600) / 6600)
            if name == MAP_NODE:
                rss += tree_mb(t) * 1e6 / 1024
            pid = 1000 + NODES.index(name) + (1 if restart == name and k > 50 else 0)
            nodes[name] = (pid, int(rss))
        out.append({"t": float(t), "nodes": nodes, "map": {"tree_mb": tree_mb(t), "explored_m2": 10.0 * t}})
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

    leak = evaluate(_samples({"/map": 0.12}), rates, saves, cfg)
    assert not leak["ok"] and not leak["nodes"]["/map"]["ok"]
    # A map that grows from 20 to 200 MB while the vehicle explores is data, not a leak...
    exploring = evaluate(_samples({}, tree_mb=lambda t: 20.0 + t / 40), rates, saves, cfg)
    assert exploring["ok"] and abs(exploring["nodes"]["/map"]["growth"]) < 0.001, exploring["nodes"]["/map"]
    assert exploring["nodes"]["/map"]["rss_mb_end"] > 1.5 * exploring["nodes"]["/map"]["rss_mb_settled"]
    assert "the octree 35.0 -> 200.0 MB" in table(exploring, 7200.0, 3600.0)
    # ...but memory that grows beside it is; and without the map's diagnostics there is no verdict.
    both = evaluate(_samples({"/map": 0.12}, tree_mb=lambda t: 20.0 + t / 40), rates, saves, cfg)
    assert not both["nodes"]["/map"]["ok"] and abs(both["nodes"]["/map"]["growth"] - 0.12) < 0.002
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
