"""What a finished collection run holds (:mod:`ssma_eval.scenario`): the bag's summary, and
the bag against what the simulator published (lost messages, content hash, whether the run
repeats exactly)."""

from __future__ import annotations

import pathlib
import threading

from ssma_eval.bag_hash import BagHashError, bag_counts, combined_hash, hash_bag, lost_messages
from ssma_eval.bag_summary import SummaryError, recover_active_bag, summarize_bag

#: rosbag builds message classes from the bag's definitions with genpy, whose generated
#: code shares module state: two threads reading bags at once can break it ("name
#: '_get_struct_4f' is not defined", seen with parallel collection runs).
_BAG_READ_LOCK = threading.Lock()


def summarize_run(root: pathlib.Path, run_dir: pathlib.Path) -> tuple[dict | None, str | None]:
    """The bag summary of a finished run, or None and why not (one bag at a time per process)."""
    with _BAG_READ_LOCK:
        return _summarize_run(root, run_dir)


def _summarize_run(root: pathlib.Path, run_dir: pathlib.Path) -> tuple[dict | None, str | None]:
    bag = run_dir / "collect.bag"
    active = run_dir / "collect.bag.active"
    stats = run_dir / "sim_stats.json"
    try:
        if not bag.exists() and active.exists():
            recover_active_bag(active)
        summary = summarize_bag(bag, root / "config" / "vehicle.yaml", stats if stats.is_file() else None)
    except SummaryError as error:
        return None, str(error)
    return summary["sim"], None


def collection_record(run_dir: pathlib.Path, sim_stats: dict | None) -> dict:
    """What the bag holds against what the simulator published: ``lost_messages`` (per
    topic in ``lost_by_topic``), the bag's content hash (``ssma bag-hash``) and whether the
    run repeats exactly (the simulator stayed in lockstep with its driver throughout)."""
    bag = run_dir / "collect.bag"
    published = (sim_stats or {}).get("published")
    record = {"lost_messages": None, "lost_by_topic": None, "bag_sha256": None, "reproducible": None}
    if sim_stats is not None:
        record["reproducible"] = bool((sim_stats.get("lockstep") or {}).get("reproducible", False))
    if not bag.is_file():
        return record
    with _BAG_READ_LOCK:
        try:
            record["bag_sha256"] = combined_hash(hash_bag(bag))
            if isinstance(published, dict):
                lost = lost_messages(published, bag_counts(bag))
                record["lost_by_topic"] = lost
                record["lost_messages"] = sum(lost.values())
        except BagHashError as error:
            record["error"] = str(error)
    return record
