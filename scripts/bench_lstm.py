#!/usr/bin/env python3
"""Speed of the proprioceptive classifiers on this machine's CPU.

Prints: inference ms per window (batch 1, one torch thread; median and 90th percentile
over --calls calls) for both presets; the wall time of training the default preset on
--windows synthetic windows for --epochs epochs on --threads threads (the issue's
budget: 5,000 windows x 50 epochs <= 2 minutes on 2 cores); and the peak RSS.

    scripts/bench_lstm.py [--window 170] [--features 9] [--windows 5000] [--epochs 50]
"""

from __future__ import annotations

import argparse
import pathlib
import resource
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src" / "ssma_learning" / "src"))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from ssma_learning.lstm import build_model  # noqa: E402
from ssma_learning.presets import preset  # noqa: E402
from ssma_learning.train import Trainer  # noqa: E402
from ssma_learning.windowsets import ArrayWindows  # noqa: E402


def inference_ms(name: str, window: int, features: int, classes: int, calls: int) -> tuple[float, float]:
    """(median, 90th percentile) ms of one window through a fresh model of preset ``name``."""
    chosen = preset(name)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = build_model(chosen.model_kind, chosen.model, features, classes).eval()
    x = torch.randn(1, window, features)
    times = []
    with torch.no_grad():
        for _ in range(50):
            model(x)
        for _ in range(calls):
            start = time.perf_counter()
            model(x).softmax(dim=1)
            times.append(time.perf_counter() - start)
    ms = 1e3 * np.asarray(times)
    return float(np.median(ms)), float(np.percentile(ms, 90))


def training_seconds(window: int, features: int, classes: int, windows: int, epochs: int, threads: int) -> float:
    """Wall seconds of Trainer.fit of the default preset (its augmentation included)."""
    chosen = preset("default", epochs=epochs, threads=threads)
    rng = np.random.default_rng(0)
    x = rng.standard_normal((windows, window, features)).astype(np.float32)
    y = rng.integers(0, classes, windows)
    torch.manual_seed(0)
    model = build_model(chosen.model_kind, chosen.model, features, classes)
    history = Trainer(chosen.trainer).fit(model, ArrayWindows(x, y, chosen.augmentation), desc="bench")
    return history.seconds


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument("--window", type=int, default=170, help="samples per window (1.7 s at 100 Hz)")
    parser.add_argument("--features", type=int, default=9, help="features per sample (the paper's 9)")
    parser.add_argument("--classes", type=int, default=3)
    parser.add_argument("--windows", type=int, default=5000)
    parser.add_argument("--epochs", type=int, default=50)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--calls", type=int, default=1000)
    args = parser.parse_args()

    shape = f"{args.window} x {args.features}"
    for name in ("default", "paper"):
        median, p90 = inference_ms(name, args.window, args.features, args.classes, args.calls)
        print(f"inference {name:7s} ({shape}, batch 1, 1 thread): median {median:.3f} ms, p90 {p90:.3f} ms")
    seconds = training_seconds(args.window, args.features, args.classes, args.windows, args.epochs, args.threads)
    per_epoch = seconds / args.epochs
    print(
        f"training default ({args.windows} windows of {shape} x {args.epochs} epochs, {args.threads} threads): "
        f"{seconds:.1f} s ({per_epoch:.2f} s/epoch)"
    )
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
