"""The BEV segmenter: shapes, freezing, ImageNet weights from a local file, the weighted loss,
learning two textures, metrics, and the checkpoint."""

import dataclasses
import math

import numpy as np
import pytest
import torch
import torchvision

from ssma_learning.bev import BevConfig
from ssma_learning.bev_labels import IGNORE
from ssma_learning.seg_train import (
    SegCheckpointError,
    SegTrainConfig,
    class_weights,
    confusion,
    evaluate,
    evaluate_masks,
    load_segmenter,
    metrics_of,
    predict,
    save_segmenter,
    segmentation_loss,
    train_segmenter,
)
from ssma_learning.segmentation import (
    FEATURE_BLOCKS,
    MobileNetSegmenter,
    SegmentationConfig,
    WeightsError,
    images_to_tensor,
)


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """One torch thread, as the node runs; restored so that other suites keep theirs."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def two_textures(n, size=64, seed=0):
    """Left of a random vertical border: smooth brown (class 0); right: noisy green (class 2).
    A band of invalid (zero, IGNORE) cells at the top, as the far corners of a BEV."""
    rng = np.random.default_rng(seed)
    images = np.zeros((n, size, size, 3), np.uint8)
    masks = np.full((n, size, size), IGNORE, np.uint8)
    for i in range(n):
        border = rng.integers(size // 4, 3 * size // 4)
        brown = np.array([120, 90, 60]) + rng.normal(0, 4, (size, border, 3))
        green = np.array([60, 140, 50]) + rng.normal(0, 30, (size, size - border, 3))
        images[i] = np.clip(np.concatenate([brown, green], axis=1), 0, 255)
        masks[i, :, :border], masks[i, :, border:] = 0, 2
        images[i, :6], masks[i, :6] = 0, IGNORE
    return images, masks


def test_output_has_the_input_size_and_three_classes():
    model = MobileNetSegmenter().eval()
    with torch.no_grad():
        out = model(torch.rand(2, 3, 128, 96))
    assert out.shape == (2, 3, 128, 96)
    p = model.predict_proba(np.zeros((40, 56, 3), np.uint8))
    assert p.shape == (40, 56, 3)
    np.testing.assert_allclose(p.sum(-1), 1.0, atol=1e-5)


def test_mirror_average_is_the_mean_of_both_views_and_mirror_symmetric():
    torch.manual_seed(1)
    model = MobileNetSegmenter().eval()
    x = torch.rand(2, 3, 64, 48)
    with torch.no_grad():
        plain = model.probabilities(x, mirror=False)
        both = model.probabilities(x, mirror=True)
        torch.testing.assert_close(plain, model(x).softmax(1))
        torch.testing.assert_close(both, 0.5 * (plain + model(x.flip(-1)).softmax(1).flip(-1)))
        # Averaged, a mirrored image gets exactly the mirrored prediction; one view alone does not.
        torch.testing.assert_close(model.probabilities(x.flip(-1), mirror=True), both.flip(-1))
        assert not torch.allclose(model.probabilities(x.flip(-1), mirror=False), plain.flip(-1), atol=1e-4)
    img = (x[0].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
    np.testing.assert_allclose(model.predict_proba(img, mirror=False).sum(-1), 1.0, atol=1e-5)
    np.testing.assert_allclose(model.predict_proba(img[:, ::-1]), model.predict_proba(img)[:, ::-1], atol=1e-5)


@pytest.mark.parametrize("n", [0, 3, FEATURE_BLOCKS])
def test_freeze_leaves_exactly_the_first_blocks_without_grad(n):
    model = MobileNetSegmenter(SegmentationConfig(freeze_blocks=n)).train()
    frozen = [i for i, b in enumerate(model.features) if not any(p.requires_grad for p in b.parameters())]
    assert frozen == list(range(n))
    assert all(p.requires_grad for m in (model.fuse, model.classifier) for p in m.parameters())
    bn_modes = [m.training for b in model.features[:n] for m in b.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    assert not any(bn_modes)
    # A training step must not move the frozen BN statistics.
    before = [
        m.running_mean.clone() for b in model.features[:n] for m in b.modules() if isinstance(m, torch.nn.BatchNorm2d)
    ]
    model(torch.rand(2, 3, 64, 64))
    after = [m.running_mean for b in model.features[:n] for m in b.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    assert all(torch.equal(a, b) for a, b in zip(before, after, strict=True))


def test_imagenet_weights_load_from_a_local_file(tmp_path):
    torch.manual_seed(5)
    reference = torchvision.models.mobilenet_v2(weights=None, width_mult=0.5)
    path = tmp_path / "mobilenet_v2.pth"
    torch.save(reference.state_dict(), path)
    model = MobileNetSegmenter(SegmentationConfig(imagenet_weights=str(path)))
    for i in range(FEATURE_BLOCKS):
        ours, theirs = model.features[i].state_dict(), reference.features[i].state_dict()
        assert ours.keys() == theirs.keys()
        for k in ours:
            assert torch.equal(ours[k], theirs[k]), (i, k)
    torch.save(torchvision.models.mobilenet_v2(weights=None, width_mult=1.0).state_dict(), tmp_path / "w1.pth")
    with pytest.raises(WeightsError, match="does not match"):
        MobileNetSegmenter(SegmentationConfig(imagenet_weights=str(tmp_path / "w1.pth")))
    (tmp_path / "bad.pth").write_bytes(b"not a state dict")
    with pytest.raises(WeightsError, match="bad.pth"):
        MobileNetSegmenter(SegmentationConfig(imagenet_weights=str(tmp_path / "bad.pth")))
    with pytest.raises(WeightsError, match="missing.pth"):
        MobileNetSegmenter(SegmentationConfig(imagenet_weights=str(tmp_path / "missing.pth")))


def test_weighted_loss_ignores_unlabeled_pixels():
    # Three pixels: class 0 with logits (2, 0, 0), class 1 with (0, 1, 0), and an IGNORE pixel
    # whose huge wrong logits must not count.
    logits = torch.tensor([[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-50.0, -50.0, 50.0]]).T.reshape(1, 3, 1, 3)
    target = torch.tensor([[[0, 1, IGNORE]]])
    w = torch.tensor([1.0, 2.0, 0.5])
    nll0 = -math.log(math.exp(2) / (math.exp(2) + 2))
    nll1 = -math.log(math.e / (math.e + 2))
    expected = (1.0 * nll0 + 2.0 * nll1) / 3.0
    assert float(segmentation_loss(logits, target, w)) == pytest.approx(expected, abs=1e-6)
    assert expected == pytest.approx(0.4475, abs=1e-4)  # (log(1 + 2 e^-2) + 2 log(1 + 2/e)) / 3


def test_class_weights_are_inverse_frequencies():
    masks = np.array([0] * 60 + [1] * 30 + [2] * 10 + [IGNORE] * 50, np.uint8)
    w = class_weights(masks).numpy()
    # 1/0.6, 1/0.3, 1/0.1 normalised to mean 1: (1/6, 1/3, 1) / (1.5/3)
    np.testing.assert_allclose(w, [1 / 3, 2 / 3, 2.0], rtol=1e-6)
    np.testing.assert_allclose(class_weights(np.array([0, 0, 2], np.uint8)).numpy(), [2 / 3, 0, 4 / 3], rtol=1e-6)


def test_metrics_of_a_known_confusion():
    pred = np.array([0, 0, 1, 1, 2, 2, 0], np.uint8)
    truth = np.array([0, 0, 1, 0, 2, IGNORE, 2], np.uint8)
    cm = confusion(pred, truth)
    np.testing.assert_array_equal(cm, [[2, 1, 0], [0, 1, 0], [1, 0, 1]])
    m = metrics_of(cm)
    assert m["classes"]["low"]["recall"] == pytest.approx(66.67)
    assert m["classes"]["low"]["iou"] == pytest.approx(50.0)
    assert m["classes"]["medium"]["iou"] == pytest.approx(50.0)
    assert m["mean_recall"] == pytest.approx((200 / 3 + 100 + 50) / 3, abs=0.01)
    assert m["pixels"] == 6


def test_two_textures_are_learned():
    images, masks = two_textures(24)
    model = MobileNetSegmenter(SegmentationConfig(dropout=0.0))
    train_segmenter(model, images, masks, SegTrainConfig(epochs=25, batch_size=8, lr=3e-3, progress=False))
    val_images, val_masks = two_textures(8, seed=1)
    m = metrics_of(confusion(predict(model, val_images), val_masks))
    assert m["classes"]["low"]["recall"] > 90.0, m
    assert m["classes"]["high"]["recall"] > 90.0, m
    assert m["classes"]["medium"]["pixels"] == 0


def test_training_is_deterministic():
    images, masks = two_textures(8)
    outs = []
    for _ in range(2):
        torch.manual_seed(123)  # the trainer must not depend on the caller's RNG state
        model = MobileNetSegmenter(SegmentationConfig())
        torch.manual_seed(999)
        h = train_segmenter(model, images, masks, SegTrainConfig(epochs=1, batch_size=4, progress=False, seed=3))
        outs.append((h["train_loss"], model.classifier.weight.detach().clone()))
    assert outs[0][0] == outs[1][0]
    assert torch.equal(outs[0][1], outs[1][1])


def test_weight_average_is_the_warm_ema_of_the_steps_weights():
    """With ema_decay the model left trained is the moving average of the weights after each
    step (parameters and BatchNorm statistics), with warm_ema's warm-up; the steps themselves
    are those of plain training (one batch per epoch here, so epochs=k stops after step k)."""
    images, masks = two_textures(4)

    def trained(epochs, ema_decay=0.0):
        torch.manual_seed(123)
        model = MobileNetSegmenter(SegmentationConfig())
        cfg = SegTrainConfig(epochs=epochs, batch_size=4, progress=False, seed=3, ema_decay=ema_decay)
        train_segmenter(model, images, masks, cfg)
        return {k: v.clone() for k, v in model.state_dict().items() if v.is_floating_point()}

    steps = [trained(k) for k in (1, 2, 3)]
    decay = 0.3
    expected = dict(steps[0])  # the first update copies
    for n, w in ((1, steps[1]), (2, steps[2])):
        d = min(decay, n / (n + 3))
        expected = {k: d * expected[k] + (1 - d) * w[k] for k in w}
    got = trained(3, ema_decay=decay)
    assert set(got) == set(expected)
    for k in got:
        assert torch.allclose(got[k], expected[k], atol=1e-6), k
    assert not torch.allclose(got["classifier.weight"], steps[2]["classifier.weight"], atol=1e-6)
    with pytest.raises(ValueError, match="ema_decay"):
        SegTrainConfig(ema_decay=1.0)


def test_checkpoint_round_trip_and_corrupt_file(tmp_path):
    torch.manual_seed(0)
    model = MobileNetSegmenter(SegmentationConfig(width_mult=0.5, head_channels=24, freeze_blocks=2)).eval()
    bev = BevConfig(resolution=0.1)
    path = save_segmenter(tmp_path / "seg.pt", model, bev, meta={"epochs": 0})
    loaded = load_segmenter(path)
    assert loaded.bev == bev and loaded.class_names == ("low", "medium", "high")
    assert loaded.model.config == dataclasses.replace(model.config, imagenet_weights=None)
    x = images_to_tensor(two_textures(2)[0])
    with torch.no_grad():
        assert torch.equal(model(x), loaded.model(x))
    (tmp_path / "corrupt.pt").write_bytes(path.read_bytes()[:1000])
    with pytest.raises(SegCheckpointError, match="corrupt.pt"):
        load_segmenter(tmp_path / "corrupt.pt")
    with pytest.raises(SegCheckpointError, match="nowhere.pt"):
        load_segmenter(tmp_path / "nowhere.pt")
    torch.save({"format": "something else"}, tmp_path / "foreign.pt")
    with pytest.raises(SegCheckpointError, match="not an"):
        load_segmenter(tmp_path / "foreign.pt")


def test_train_cnn_command_writes_every_output(tmp_path):
    import argparse
    import json

    from ssma_learning.bev_dataset import BevSamples, save_bev_samples
    from ssma_learning.offline import cnn_command

    for name, seed in (("train", 0), ("val", 1)):
        images, masks = two_textures(6, size=32, seed=seed)
        weak = masks.copy()
        weak[:, :, 12:20] = IGNORE  # the weak annotation leaves the border region out
        samples = BevSamples(images, masks != IGNORE, masks, weak, np.arange(6.0), np.zeros((6, 3)))
        save_bev_samples(samples, tmp_path / f"{name}.npz", {"bev": dataclasses.asdict(BevConfig(resolution=0.32))})
    parser = argparse.ArgumentParser()
    cnn_command.add_arguments(parser)
    out = tmp_path / "out"
    args = parser.parse_args(
        ["--train", str(tmp_path / "train.npz"), "--val", str(tmp_path / "val.npz"), "--labels", "weak"]
        + ["--out", str(out), "--epochs", "1", "--threads", "1", "--overlays", "2"]
    )
    assert cnn_command.run(args) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    # The weak validation masks hold 8 fewer labeled columns of 32 than the full ones.
    assert metrics["weak"]["pixels"] == metrics["full"]["pixels"] * 24 // 32
    assert metrics["full"]["classes"]["medium"]["recall"] is None
    assert len(metrics["history"]["val_loss"]["full"]) == 1
    assert {p.name for p in out.iterdir()} >= {"checkpoint.pt", "loss.png", "confusion.md", "overlay_00.png"}
    assert load_segmenter(out / "checkpoint.pt").bev == BevConfig(resolution=0.32)


def test_train_cnn_command_refuses_a_bad_ema_decay_by_name(tmp_path, capsys):
    import argparse

    from ssma_learning.offline import cnn_command

    parser = argparse.ArgumentParser()
    cnn_command.add_arguments(parser)
    args = parser.parse_args(
        ["--train", str(tmp_path / "t.npz"), "--val", str(tmp_path / "v.npz"), "--out", str(tmp_path / "out")]
        + ["--ema-decay", "1.5"]
    )
    assert cnn_command.run(args) == 2
    assert "ema_decay" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_several_mask_sets_are_scored_as_one_at_a_time():
    images, masks = two_textures(6, seed=3)
    other = masks.copy()
    other[:, :, :20] = IGNORE  # a weak-like set: part unlabeled
    torch.manual_seed(0)
    model = MobileNetSegmenter(SegmentationConfig(width_mult=0.35)).eval()
    weights = torch.ones(3)
    both = evaluate_masks(model, images, {"full": masks, "weak": other}, weights, batch_size=4)
    with torch.no_grad():  # the same scores computed directly, batch by batch
        logits = [model(images_to_tensor(images[i : i + 4])) for i in (0, 4)]
    for name, m in (("full", masks), ("weak", other)):
        batches = list(zip(logits, (0, 4), strict=True))
        losses = [float(segmentation_loss(lg, torch.from_numpy(m[i : i + 4]), weights)) for lg, i in batches]
        cm = sum(confusion(lg.argmax(1).numpy(), m[i : i + 4]) for lg, i in batches)
        assert both[name][0] == pytest.approx(np.mean(losses), rel=1e-6)
        assert np.array_equal(both[name][1], cm)
        assert evaluate(model, images, m, weights, batch_size=4)[0] == pytest.approx(both[name][0], rel=1e-6)
    assert both["weak"][1].sum() < both["full"][1].sum()


def test_the_loss_curve_uses_a_subset_but_every_set():
    images, masks = two_textures(10, seed=4)
    torch.manual_seed(0)
    model = MobileNetSegmenter(SegmentationConfig(width_mult=0.35))
    cfg = SegTrainConfig(epochs=1, batch_size=5, progress=False, val_curve_images=3)
    history = train_segmenter(model, images, masks, cfg, {"full": (images, masks), "weak": (images, masks)})
    assert set(history["val_loss"]) == {"full", "weak"} and len(history["val_loss"]["full"]) == 1
    assert history["val_loss"]["full"] == history["val_loss"]["weak"]  # same images and masks
