"""Train the BEV segmentation CNN (MobileNetV2) on BEV datasets and validate it on held-out runs.

    ssma train-cnn --train NPZ... --val NPZ... --labels full|weak --out DIR

The NPZ files are written by `ssma bev-dataset` (one per run). Training uses the full or
the weak masks of the --train runs; validation always reports both the full (dense) and
the weak masks of the --val runs, as the paper's table does. Under --out: metrics.json
(recall and IoU per class in percent, and means, for "full" and "weak"), loss.png,
confusion.md, overlay_XX.png (Fig. 19) and checkpoint.pt (for visual_node).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

from ssma_learning.bev import BevConfig
from ssma_learning.bev_dataset import load_bev_samples


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--train", type=pathlib.Path, nargs="+", required=True, metavar="NPZ", help="training runs")
    parser.add_argument(
        "--val",
        type=pathlib.Path,
        nargs="+",
        required=True,
        metavar="NPZ",
        help="validation runs (other worlds than --train)",
    )
    parser.add_argument("--labels", choices=("full", "weak"), default="weak", help="training masks (default weak)")
    parser.add_argument("--out", type=pathlib.Path, required=True, metavar="DIR", help="where results go")
    parser.add_argument("--epochs", type=int, default=20, metavar="N", help="training epochs (default 20)")
    parser.add_argument("--batch-size", type=int, default=8, metavar="N")
    parser.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3)")
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="seed of weights, batches, augmentation")
    parser.add_argument(
        "--ema-decay",
        type=float,
        metavar="D",
        help="per-step decay of the moving average of the weights that is kept, in [0, 1); "
        "0: the last weights (default: SegTrainConfig's)",
    )
    parser.add_argument("--width-mult", type=float, default=0.5, metavar="W", help="MobileNetV2 width (default 0.5)")
    parser.add_argument("--freeze-blocks", type=int, default=0, metavar="N", help="first feature blocks kept fixed")
    parser.add_argument(
        "--imagenet-weights",
        type=pathlib.Path,
        metavar="PATH",
        help="local torchvision mobilenet_v2 state_dict (same width) to start from",
    )
    parser.add_argument("--threads", type=int, default=2, metavar="N", help="torch CPU threads (default 2)")
    parser.add_argument("--overlays", type=int, default=6, metavar="N", help="Fig. 19 overlays written (default 6)")


def _load(paths: list[pathlib.Path]):
    sets = [load_bev_samples(p) for p in paths]
    shapes = {s.images.shape[1:3] for s in sets if len(s.images)}
    if len(shapes) > 1:
        raise ValueError(f"BEV sizes differ between files: {sorted(shapes)}")
    cat = {k: np.concatenate([getattr(s, k) for s in sets]) for k in ("images", "valid", "full", "weak")}
    return cat


def _bev_config(path: pathlib.Path) -> BevConfig:
    """The grid the dataset was built on (its .json beside the .npz), else the defaults."""
    try:
        return BevConfig(**json.loads(path.with_suffix(".json").read_text())["bev"])
    except (OSError, KeyError, TypeError, ValueError):
        return BevConfig()


def run(args: argparse.Namespace) -> int:
    import torch

    from ssma_learning.seg_train import (
        SegTrainConfig,
        evaluate_masks,
        overlay,
        predict,
        save_segmenter,
        train_segmenter,
        write_outputs,
    )
    from ssma_learning.segmentation import MobileNetSegmenter, SegmentationConfig, WeightsError

    torch.set_num_threads(max(1, args.threads))
    try:
        ema = {} if args.ema_decay is None else {"ema_decay": args.ema_decay}
        cfg = SegTrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed, **ema)
        train, val = _load(args.train), _load(args.val)
        seg_cfg = SegmentationConfig(
            width_mult=args.width_mult,
            freeze_blocks=args.freeze_blocks,
            imagenet_weights=str(args.imagenet_weights) if args.imagenet_weights else None,
        )
        torch.manual_seed(args.seed)
        model = MobileNetSegmenter(seg_cfg)
    except (OSError, ValueError, KeyError, WeightsError) as err:
        print(f"ssma train-cnn: {err}", file=sys.stderr)
        return 2
    if not len(train["images"]) or not len(val["images"]):
        print("ssma train-cnn: no samples in --train or --val", file=sys.stderr)
        return 2
    val_sets = {"full": (val["images"], val["full"]), "weak": (val["images"], val["weak"])}
    print(
        f"ssma train-cnn: {len(train['images'])} training BEVs ({args.labels} masks), "
        f"{len(val['images'])} validation BEVs",
        file=sys.stderr,
    )
    history = train_segmenter(model, train["images"], train[args.labels], cfg, val_sets)
    weights = torch.tensor(history["class_weights"])
    scored = evaluate_masks(model, val["images"], {name: m for name, (_, m) in val_sets.items()}, weights)
    cms = {name: cm for name, (_, cm) in scored.items()}
    pick = np.linspace(0, len(val["images"]) - 1, min(args.overlays, len(val["images"]))).astype(int)
    preds = predict(model, val["images"][pick])
    overlays = [overlay(val["images"][i], p, val["valid"][i]) for i, p in zip(pick, preds, strict=True)]
    meta = {
        "train": [str(p) for p in args.train],
        "val": [str(p) for p in args.val],
        "labels": args.labels,
        "epochs": args.epochs,
        "seed": args.seed,
        "ema_decay": cfg.ema_decay,
        "width_mult": args.width_mult,
        "freeze_blocks": args.freeze_blocks,
        "imagenet_weights": seg_cfg.imagenet_weights,
    }
    metrics = write_outputs(args.out, history, cms, overlays, meta)
    save_segmenter(args.out / "checkpoint.pt", model, _bev_config(args.train[0]), meta=meta)
    for name in ("full", "weak"):
        m = metrics[name]
        per = ", ".join(f"{k} {v['recall']}" for k, v in m["classes"].items())
        print(f"validation ({name} masks): mean recall {m['mean_recall']} %, mean IoU {m['mean_iou']} % ({per})")
    print(f"ssma train-cnn: results in {args.out}")
    return 0
