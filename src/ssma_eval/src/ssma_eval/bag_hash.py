"""Per-topic content hashes of a rosbag: what two runs of the same seed must share.

``ssma bag-hash BAG`` prints, per topic, the message count and a SHA-256 over the topic's
type, checksum and every message's serialized bytes in the bag's order (header stamps
included: they are in the bytes; the bag's receive times are not), and one hash of them
all. Two bags of the same world, seed and code collected alone and under load must give
the same hashes; ``--compare OTHER`` says which topics differ. With ``--stats``, the
simulator's ``sim_stats.json`` (its own count of what it published per topic) is checked
against the bag: every message it published must be in it.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import pathlib
import sys


#: Topics whose content is measured on the wall clock (the simulator's /diagnostics: its
#: real-time factor, render time, lockstep waits): in the bag, but not compared.
WALL_CLOCK_TOPICS = ("/diagnostics",)


class BagHashError(RuntimeError):
    """A bag that cannot be read; the message names it."""


@dataclasses.dataclass(frozen=True)
class TopicHash:
    topic: str
    type: str
    count: int
    sha256: str


def hash_bag(
    path: pathlib.Path | str, topics: list[str] | None = None, exclude: tuple[str, ...] = WALL_CLOCK_TOPICS
) -> dict[str, TopicHash]:
    """{topic: TopicHash} of the bag at ``path`` (all topics, or ``topics``), less ``exclude``."""
    import rosbag  # here, so that --help works without ROS

    path = pathlib.Path(path)
    _check_layout(path)
    digests: dict[str, hashlib._Hash] = {}
    counts: dict[str, int] = {}
    types: dict[str, str] = {}
    try:
        with rosbag.Bag(str(path), "r") as bag:
            for topic, raw, _ in bag.read_messages(topics=topics, raw=True):
                if topic in exclude:
                    continue
                datatype, data, md5sum = raw[0], raw[1], raw[2]
                digest = digests.get(topic)
                if digest is None:
                    digest = digests[topic] = hashlib.sha256(f"{datatype} {md5sum}\n".encode())
                    types[topic] = datatype
                    counts[topic] = 0
                # The length first: two messages cannot run into one.
                digest.update(len(data).to_bytes(8, "little"))
                digest.update(data)
                counts[topic] += 1
    except rosbag.ROSBagUnindexedException:
        raise BagHashError(f"cannot read bag {path}: it is not indexed; run 'rosbag reindex {path}'") from None
    except Exception as error:  # a corrupt bag fails in many ways; all read the same
        raise BagHashError(f"cannot read bag {path}: {error}") from error
    return {t: TopicHash(t, types[t], counts[t], digests[t].hexdigest()) for t in sorted(digests)}


def combined_hash(hashes: dict[str, TopicHash]) -> str:
    """One SHA-256 of every topic's name, count and hash."""
    digest = hashlib.sha256()
    for t in sorted(hashes):
        h = hashes[t]
        digest.update(f"{h.topic} {h.type} {h.count} {h.sha256}\n".encode())
    return digest.hexdigest()


def _check_layout(path: pathlib.Path) -> None:
    """Refuses a missing, truncated or damaged bag before rosbag trusts the sizes it claims."""
    from ssma_learning.bag_layout import layout_problem

    if not path.is_file():
        raise BagHashError(f"no bag at {path}")
    problem = layout_problem(path)
    if problem is not None:
        raise BagHashError(f"cannot read bag {path}: {problem}")


def bag_counts(path: pathlib.Path | str) -> dict[str, int]:
    """{topic: messages} of a bag, from its index (fast)."""
    import rosbag

    _check_layout(pathlib.Path(path))

    try:
        with rosbag.Bag(str(path), "r") as bag:
            return {t: info.message_count for t, info in bag.get_type_and_topic_info().topics.items()}
    except Exception as error:  # a corrupt bag fails in many ways; all read the same
        raise BagHashError(f"cannot read bag {path}: {error}") from error


def lost_messages(published: dict[str, int], counts: dict[str, int]) -> dict[str, int]:
    """Per topic, how many of the messages the simulator counted are not in the bag (only
    topics that lost some)."""
    lost = {}
    for topic, n in published.items():
        missing = int(n) - counts.get(topic, 0)
        if missing > 0:
            lost[topic] = missing
    return lost


def differences(a: dict[str, TopicHash], b: dict[str, TopicHash]) -> list[str]:
    """One line per topic whose messages differ between two bags."""
    out = []
    for topic in sorted(set(a) | set(b)):
        ha, hb = a.get(topic), b.get(topic)
        if ha is None or hb is None:
            out.append(f"{topic}: only in {'the first' if hb is None else 'the second'} bag")
        elif ha.count != hb.count:
            out.append(f"{topic}: {ha.count} vs {hb.count} messages")
        elif ha.sha256 != hb.sha256:
            out.append(f"{topic}: same count ({ha.count}), different content")
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=pathlib.Path, metavar="BAG", help="the rosbag")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics")
    parser.add_argument(
        "--all",
        action="store_true",
        help=f"hash the wall-clock topics too ({', '.join(WALL_CLOCK_TOPICS)}: they differ from run to run)",
    )
    parser.add_argument("--compare", type=pathlib.Path, metavar="OTHER", help="a second bag: list the topics that differ (exit 1 if any)")
    parser.add_argument(
        "--stats",
        type=pathlib.Path,
        metavar="SIM_STATS",
        help="the simulator's sim_stats.json: check that every message it published is in the bag (exit 1 if not)",
    )
    parser.add_argument("--json", type=pathlib.Path, metavar="OUT", help="also write the hashes here")


def run(args: argparse.Namespace) -> int:
    try:
        exclude = () if args.all else WALL_CLOCK_TOPICS
        hashes = hash_bag(args.bag, args.topics, exclude)
        other = hash_bag(args.compare, args.topics, exclude) if args.compare is not None else None
    except BagHashError as error:
        print(f"ssma bag-hash: {error}", file=sys.stderr)
        return 1
    width = max((len(t) for t in hashes), default=5)
    for h in hashes.values():
        print(f"{h.topic:<{width}}  {h.count:>8}  {h.sha256}")
    total = combined_hash(hashes)
    print(f"{'all':<{width}}  {sum(h.count for h in hashes.values()):>8}  {total}")
    code = 0
    result = {"bag": str(args.bag), "sha256": total, "topics": {t: dataclasses.asdict(h) for t, h in hashes.items()}}
    if args.stats is not None:
        try:
            stats = json.loads(args.stats.read_text())
            published = stats["published"]
        except (OSError, ValueError, KeyError, TypeError) as error:
            print(f"ssma bag-hash: {args.stats}: no per-topic 'published' counts ({error!r})", file=sys.stderr)
            return 1
        try:
            lost = lost_messages(published, bag_counts(args.bag))
        except BagHashError as error:
            print(f"ssma bag-hash: {error}", file=sys.stderr)
            return 1
        result["lost_messages"] = lost
        if lost:
            code = 1
            print(f"lost: {sum(lost.values())} messages the simulator published are not in the bag: {lost}")
        else:
            print(f"lost: none (every one of the {sum(int(n) for n in published.values())} messages the simulator counted is in the bag)")
    if other is not None:
        diff = differences(hashes, other)
        result["compare"] = {"bag": str(args.compare), "sha256": combined_hash(other), "differences": diff}
        if diff:
            code = 1
            print(f"differs from {args.compare}:")
            for line in diff:
                print(f"  {line}")
        else:
            print(f"identical to {args.compare}: every topic's messages are the same")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return code
