"""Train and evaluate the proprioceptive mobility classifier (LSTM presets) on real logs or simulator datasets.

    ssma train-lstm --csv-dataset DIR --protocol kfold5|by-run --preset default|paper --out DIR
    ssma train-lstm --dataset NPZ_DIR [--protocol by-run] --preset default|paper --out DIR
    ssma train-lstm --dataset NPZ_DIR --test-dataset NPZ_DIR --out DIR

--csv-dataset reads logs in the BorealTC layout (class folders of imu_XX.csv +
pro_XX.csv; the folder is the label); --dataset reads a simulator dataset built by
ssma_learning.datasets (held-out worlds by-run, or every world of --dataset trained on and
the worlds of --test-dataset tested: the scenario's split). Under --out: metrics.json (accuracy and
per-class recall in percent), loss.png, confusion.png and confusion.md over all folds,
and per fold the same plus checkpoint.pt.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys

import numpy as np

from ssma_learning.config import ConfigError, default_config_path, from_mapping, load_yaml
from ssma_learning.csv_logs import CsvConfig, read_csv_dataset
from ssma_learning.datasets import load_sim_dataset
from ssma_learning.presets import PRESET_NAMES, preset
from ssma_learning.protocols import (
    PROTOCOLS,
    ProtocolConfig,
    by_run_splits,
    group_splits,
    kfold_splits,
    partition_runs,
    partition_sets,
    run_folds,
    window_sets,
)

NAME = "train-lstm"
HELP = "train the proprioceptive LSTM on BorealTC-layout logs or a simulator dataset"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--csv-dataset", type=pathlib.Path, metavar="DIR", help="logs in the BorealTC layout (class folders)"
    )
    source.add_argument(
        "--dataset", type=pathlib.Path, metavar="NPZ_DIR", help="a simulator dataset (dataset.json + *.npz)"
    )
    parser.add_argument(
        "--test-dataset",
        type=pathlib.Path,
        metavar="NPZ_DIR",
        help="with --dataset: train on all of --dataset, test on this one (other worlds); one fold",
    )
    parser.add_argument(
        "--protocol",
        choices=PROTOCOLS,
        help="kfold5: stratified 5-fold over 5 s partitions (the BorealTC paper's; default for "
        "--csv-dataset); by-run: whole runs (worlds for --dataset) held out",
    )
    parser.add_argument(
        "--preset", choices=PRESET_NAMES, default="default", help="model and training (default: default)"
    )
    parser.add_argument("--out", type=pathlib.Path, required=True, metavar="DIR", help="where results go")
    parser.add_argument("--epochs", type=int, metavar="N", help="training epochs (default: the preset's, 50)")
    parser.add_argument(
        "--seed", type=int, default=0, metavar="N", help="seed of splits, weights and batches (default 0)"
    )
    parser.add_argument("--threads", type=int, default=2, metavar="N", help="torch CPU threads (default 2)")
    parser.add_argument("--max-folds", type=int, metavar="N", help="run only the first N folds (quick checks)")
    parser.add_argument(
        "--config",
        type=pathlib.Path,
        metavar="YAML",
        help="learning config (default: the repository's config/learning.yaml)",
    )


def register(subparsers) -> argparse.ArgumentParser:
    """Adds ``train-lstm`` to an argparse subparsers object; returns its parser."""
    parser = subparsers.add_parser(NAME, help=HELP, description=__doc__.strip().splitlines()[0])
    add_arguments(parser)
    parser.set_defaults(run=run)
    return parser


def run(args: argparse.Namespace) -> int:
    try:
        summary = _train(args)
    except (ConfigError, FileNotFoundError, ValueError) as err:
        print(f"ssma {NAME}: error: {err}", file=sys.stderr)
        return 2
    recall = ", ".join(f"{name} {value:.2f}" for name, value in summary["recall"].items())
    spread = f"folds {summary['fold_accuracy_mean']:.2f} +- {summary['fold_accuracy_std']:.2f}"
    print(f"accuracy {summary['accuracy']:.2f} % ({spread})")
    print(f"recall % {recall}; mean {summary['mean_recall']:.2f}")
    print(f"wall {summary['wall_seconds']:.0f} s; results in {args.out}")
    return 0


def _train(args: argparse.Namespace) -> dict:
    if args.test_dataset is not None and args.dataset is None:
        raise ValueError("--test-dataset goes with --dataset (a simulator dataset)")
    if args.epochs is not None and args.epochs < 1:
        raise ValueError("--epochs must be >= 1")
    config_path = args.config or default_config_path()
    config = load_yaml(config_path)
    protocol_cfg = from_mapping(ProtocolConfig, config.get("protocol"), "protocol")
    chosen = preset(args.preset, epochs=args.epochs, seed=args.seed, threads=args.threads)
    extra = {
        "config_file": str(config_path) if config_path else None,
        "protocol_config": dataclasses.asdict(protocol_cfg),
    }

    if args.csv_dataset is not None:
        protocol = args.protocol or "kfold5"
        csv_cfg = from_mapping(CsvConfig, config.get("csv"), "csv")
        data = read_csv_dataset(args.csv_dataset, csv_cfg)
        rate = data.rate
        window = round(protocol_cfg.window * rate)
        parts = partition_runs(data, round(protocol_cfg.partition * rate))
        split = kfold_splits if protocol == "kfold5" else by_run_splits
        splits = split(parts, protocol_cfg.folds, args.seed)
        make_sets = partition_sets(parts, chosen, window, max(1, round(protocol_cfg.stride * rate)))
        extra |= {
            "dataset": str(args.csv_dataset),
            "protocol": protocol,
            "rate": rate,
            "runs": len(data.runs),
            "partitions": int(parts.labels.size),
            "skipped": [f"{p}: {why}" for p, why in data.skipped],
            "csv": dataclasses.asdict(csv_cfg),
        }
        feature_names, class_names = data.feature_names, data.class_names
    else:
        protocol = args.protocol or "by-run"
        if protocol != "by-run":
            raise ValueError("a simulator dataset has no partitions: use --protocol by-run (held-out worlds)")
        data = load_sim_dataset(args.dataset)
        window = data.features.shape[1]
        if args.test_dataset is not None:
            test = load_sim_dataset(args.test_dataset)
            if (test.feature_names, test.class_names, test.features.shape[1]) != (
                data.feature_names,
                data.class_names,
                window,
            ):
                raise ValueError(
                    f"--test-dataset {args.test_dataset} has other features, classes or window length "
                    f"than --dataset {args.dataset}"
                )
            shared = sorted({str(g) for g in data.groups} & {str(g) for g in test.groups})
            if shared:
                raise ValueError(f"--dataset and --test-dataset share worlds {shared}: nothing would be held out")
            n_train = data.labels.size
            features = np.concatenate([data.features, test.features])
            labels = np.concatenate([data.labels, test.labels])
            splits = [(np.arange(n_train), np.arange(n_train, labels.size))]
            make_sets = window_sets(features, labels, chosen)
            protocol = "held-out worlds"
            extra["test_dataset"] = str(args.test_dataset)
            extra["test_groups"] = sorted({str(g) for g in test.groups})
        else:
            splits = group_splits(data.groups, protocol_cfg.folds, args.seed)
            make_sets = window_sets(data.features, data.labels, chosen)
        extra |= {
            "rate": float(data.meta.get("rate", 100.0)),
            "context": float(data.meta.get("context", 0.0)),
            "dataset": str(args.dataset),
            "protocol": protocol,
            "config_hash": data.meta.get("config_hash"),
            "groups": sorted({str(g) for g in data.groups}),
        }
        feature_names, class_names = data.feature_names, data.class_names

    args.out.mkdir(parents=True, exist_ok=True)
    title = f"{args.preset} {protocol}"
    extra["feature_names"] = list(feature_names)
    extra["preset_config"] = json.loads(json.dumps(dataclasses.asdict(chosen), default=str))
    return run_folds(
        splits, make_sets, chosen, feature_names, class_names, window, args.out, title, extra, args.max_folds
    )


def main(argv: list[str] | None = None) -> int:
    """Runs the subcommand alone (``python -m ssma_learning.commands ...``)."""
    parser = argparse.ArgumentParser(prog=f"ssma {NAME}", description=__doc__.strip().splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
