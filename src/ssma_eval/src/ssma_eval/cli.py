"""The ``ssma`` command line (``scripts/ssma`` runs ``python -m ssma_eval.cli``).

A subcommand is a module with ``add_arguments(parser)`` and ``run(args) -> int``; adding
one is one line in COMMANDS.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import sys


@dataclasses.dataclass(frozen=True)
class Command:
    name: str
    module: str  #: defines add_arguments(parser) and run(args) -> exit status
    help: str


COMMANDS = (
    Command("scenario", "ssma_eval.pipeline", "the whole paper headless: collect, train, evaluate, report"),
    Command(
        "collect",
        "ssma_eval.scenario",
        "one headless collection run (sim and driver in lockstep, its bag) into results/",
    ),
    Command("summary", "ssma_eval.bag_summary", "summarize the simulated run in a bag"),
    Command("bag-hash", "ssma_eval.bag_hash", "per-topic content hashes of a bag (same seed, same hashes)"),
    Command("dataset", "ssma_learning.offline.dataset_command", "labeled proprioceptive windows from sim bags"),
    Command("train-lstm", "ssma_learning.commands", "train the proprioceptive LSTM (sim or BorealTC logs)"),
    Command("train-cnn", "ssma_learning.offline.cnn_command", "train the BEV segmentation CNN on bev-dataset runs"),
    Command("bev-dataset", "ssma_learning.offline.bev_command", "bird's-eye-view images and masks from runs"),
    Command("map-eval", "ssma_eval.map_eval", "Table 3: CNN, LSTM and combined maps of a run against its ground truth"),
    Command("train-ssl", "ssma_learning.offline.ssl_command", "self-supervised BEV head from LSTM labels of a drive"),
    Command("soak", "ssma_eval.soak", "hours of the online stack: memory, rates, restarts, loadable saves"),
    Command("vo", "ssma_eval.vo_command", "monocular visual odometry over a KITTI or TUM folder: a TUM trajectory"),
    Command("vo-export", "ssma_eval.vo_export", "a bag's camera frames in the KITTI layout, with ground truth"),
    Command("vo-eval", "ssma_eval.vo_eval", "APE (SE(3), Sim(3)) and RPE per 10 m of a TUM trajectory (evo)"),
    Command("vo-poses", "ssma_eval.vo_poses", "a VO trajectory as base_link poses for train-ssl/map-eval --poses"),
    Command("navigate", "ssma_eval.navigate", "one arm of the navigation experiment: goals reached, No-Go per km"),
    Command("navigate-summary", "ssma_eval.navigate_summary", "the navigation arms pooled: navigation.json, .png"),
    Command("score-lstm", "ssma_learning.offline.lstm_score_command", "LSTM estimates of drives against ground truth"),
)


def build_parser(selected: str | None = None) -> argparse.ArgumentParser:
    """The parser; only the ``selected`` subcommand's module is imported (some import torch,
    which costs seconds and hundreds of MB), the others show their one-line help."""
    parser = argparse.ArgumentParser(prog="ssma", description="SSMA: self-supervised mobility assessment.")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        sub = commands.add_parser(command.name, help=command.help, description=command.help)
        if command.name == selected:
            module = importlib.import_module(command.module)
            sub.description = (module.__doc__ or command.help).strip().splitlines()[0]
            module.add_arguments(sub)
            sub.set_defaults(run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    selected = next((a for a in argv if not a.startswith("-")), None)
    args = build_parser(selected).parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
