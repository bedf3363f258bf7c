"""Build a labeled proprioceptive dataset from simulator bags (the Go/No-Go labeler's windows).

Each input is a bag or a scenario run folder (its collect.bag). Windows, labels,
normalisation statistics and metadata (bags, world seeds, config hash) go to --out
(dataset.json + one .npz per bag); a corrupt or truncated bag is reported and skipped.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import yaml

from ssma_learning.config import ConfigError, default_config_path, from_mapping, load_yaml
from ssma_learning.datasets import build_sim_dataset
from ssma_learning.features import SimFeatureConfig
from ssma_learning.labeling import LabelerConfig
from ssma_learning.ros.bag_source import bag_source


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "inputs",
        nargs="+",
        type=pathlib.Path,
        metavar="BAG_OR_RUN",
        help="bags, or scenario run folders holding collect.bag",
    )
    parser.add_argument("--out", type=pathlib.Path, required=True, metavar="DIR", help="dataset folder")
    parser.add_argument(
        "--config",
        type=pathlib.Path,
        metavar="YAML",
        help="learning config (default: the repository's config/learning.yaml)",
    )
    parser.add_argument(
        "--vehicle-config",
        type=pathlib.Path,
        metavar="YAML",
        help="vehicle parameters, for the wheel radius (default: config/vehicle.yaml)",
    )


def _wheel_radius(path: pathlib.Path | None) -> float:
    if path is None:
        default = default_config_path()
        path = default.with_name("vehicle.yaml") if default else None
    if path is None or not path.is_file():
        return 0.0
    return float(yaml.safe_load(path.read_text()).get("wheel_radius", 0.0))


def run(args: argparse.Namespace) -> int:
    try:
        config = load_yaml(args.config or default_config_path())
        labeler = from_mapping(LabelerConfig, config.get("labeler"), "labeler")
        features = from_mapping(SimFeatureConfig, config.get("sim_features"), "sim_features")
    except ConfigError as err:
        print(f"ssma dataset: error: {err}", file=sys.stderr)
        return 2
    bags = [p / "collect.bag" if p.is_dir() else p for p in args.inputs]
    try:
        meta = build_sim_dataset(
            (bag_source(b) for b in bags),
            args.out,
            labeler,
            features,
            wheel_radius=_wheel_radius(args.vehicle_config),
            log=lambda m: print(m, file=sys.stderr),
        )
    except ValueError as err:
        print(f"ssma dataset: error: {err}", file=sys.stderr)
        return 1
    built = len(meta.get("sources", []))
    print(f"ssma dataset: {built} of {len(bags)} bags built into {args.out}")
    return 0 if built else 1
