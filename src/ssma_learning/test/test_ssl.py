"""The online self-supervised trainer: partial masks, a bounded buffer, a frozen extractor, a head
that learns, and a checkpoint that load_segmenter reads."""

import dataclasses

import numpy as np
import pytest
import torch
from test_segmentation import two_textures

from ssma_learning.bev import BevConfig
from ssma_learning.bev_labels import IGNORE
from ssma_learning.seg_train import class_weights, confusion, load_segmenter, metrics_of, weights_from_counts
from ssma_learning.segmentation import FEATURE_BLOCKS, MobileNetSegmenter, SegmentationConfig, images_to_tensor
from ssma_learning.ssl import SelfSupervisedTrainer, SslConfig, head_logits


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def extractor(seed=3, dropout=0.1):
    torch.manual_seed(seed)
    return MobileNetSegmenter(SegmentationConfig(dropout=dropout)).eval()


def strips(masks, keep=4):
    """Partial masks: only ``keep`` columns either side of the border are labeled, as a narrow track."""
    out = np.full_like(masks, IGNORE)
    for i, m in enumerate(masks):
        border = int(np.argmax(m[-1] == 2))
        out[i, :, border - keep : border + keep] = m[:, border - keep : border + keep]
    return out


def test_head_logits_on_cached_features_match_the_full_forward():
    ext = extractor()
    trainer = SelfSupervisedTrainer(ext, SslConfig(half_features=False))
    images, _ = two_textures(3)
    with torch.no_grad():
        full = trainer.model.eval()(images_to_tensor(images))
        cached = head_logits(trainer.model, trainer.encode(images))
    torch.testing.assert_close(cached, full, atol=1e-5, rtol=1e-5)
    half = SelfSupervisedTrainer(ext, SslConfig(half_features=True))
    assert (half.predict(images) == full.argmax(1).numpy()).mean() > 0.99


def test_loss_and_weights_count_labeled_pixels_only():
    cfg = SslConfig(batch_size=1, steps_per_frame=1, flip=False, retrain="head")
    trainer = SelfSupervisedTrainer(extractor(dropout=0.0), cfg)
    images, masks = two_textures(1)
    mask = strips(masks)
    assert not trainer.add(images[0], np.full_like(mask[0], IGNORE))  # nothing labeled: not buffered
    assert trainer.add(images[0], mask[0])
    np.testing.assert_array_equal(trainer.counts, [(mask == k).sum() for k in range(3)])
    torch.testing.assert_close(trainer.class_weights(), class_weights(mask))
    # The step's loss is the weighted CE over the labeled pixels alone, computed by hand.
    feats = trainer.buffer[0].feats
    trainer.model.train()
    with torch.no_grad():
        logp = head_logits(trainer.model, feats).log_softmax(1)[0]
    target = torch.from_numpy(mask[0]).long()
    labeled = target != IGNORE
    w = trainer.class_weights()[target[labeled]]
    nll = -logp.permute(1, 2, 0)[labeled].gather(1, target[labeled][:, None])[:, 0]
    expected = float((w * nll).sum() / w.sum())
    assert trainer.step() == pytest.approx(expected, rel=1e-5)
    assert trainer.step() is None  # nothing new, nothing owed


def test_weights_from_counts_equal_seg_train_class_weights():
    masks = np.array([0] * 60 + [1] * 30 + [2] * 10 + [IGNORE] * 50, np.uint8)
    counts = [(masks == k).sum() for k in range(3)]
    torch.testing.assert_close(weights_from_counts(counts), class_weights(masks))
    torch.testing.assert_close(weights_from_counts([4, 0, 2]), class_weights(np.array([0] * 4 + [2] * 2, np.uint8)))


def test_buffer_is_bounded_and_its_counts_follow():
    trainer = SelfSupervisedTrainer(extractor(), SslConfig(buffer_size=3))
    images, masks = two_textures(5, seed=1)
    for img, m in zip(images, masks, strict=True):
        trainer.add(img, m)
    assert len(trainer.buffer) == 3 and trainer.frames_seen == 5
    np.testing.assert_array_equal(trainer.counts, [(masks[2:] == k).sum() for k in range(3)])


def test_training_moves_the_head_and_never_the_extractor():
    ext = extractor()
    trainer = SelfSupervisedTrainer(ext, SslConfig(steps_per_frame=3))
    features_before = {k: v.clone() for k, v in trainer.model.features.state_dict().items()}
    head_before = {k: v.clone() for k, v in trainer.model.state_dict().items() if not k.startswith("features.")}
    # The extractor is copied, not shared, and equals the source's.
    assert all(torch.equal(features_before[k], v) for k, v in ext.features.state_dict().items())
    images, masks = two_textures(4, seed=2)
    for img, m in zip(images, masks, strict=True):
        trainer.add(img, m)
        trainer.step()
    after = trainer.model.state_dict()
    for k, v in features_before.items():  # weights and BatchNorm statistics alike
        assert torch.equal(after[f"features.{k}"], v), k
    assert not all(torch.equal(after[k], v) for k, v in head_before.items())
    assert all(not p.requires_grad for p in trainer.model.features.parameters())


@pytest.mark.parametrize("retrain", ["fuse", "classifier"])
def test_retrain_keeps_the_rest_of_the_extractors_head_frozen(retrain):
    """With ``retrain`` only that part of the head is fresh and trained; the modules before it
    are the extractor's (weights and BatchNorm statistics) and stay so, in the moving average too."""
    ext = extractor()
    torch.manual_seed(7)
    ext.fuse[1].running_mean.normal_()  # the extractor's head differs from a fresh one
    kept = {"fuse": ("reduce_high", "reduce_low"), "classifier": ("reduce_high", "reduce_low", "fuse")}[retrain]
    trainer = SelfSupervisedTrainer(ext, SslConfig(steps_per_frame=3, retrain=retrain))
    trained = [n for n in ("reduce_high", "reduce_low", "fuse", "classifier") if n not in kept]
    # The fresh classifier starts at zero (every class equally likely), not at the extractor's.
    assert not trainer.model.classifier.weight.any() and not trainer.model.classifier.bias.any()
    whole = SelfSupervisedTrainer(ext, SslConfig(retrain="head"))
    assert whole.model.classifier.weight.any()  # the whole head keeps its random start
    before = {n: {k: v.clone() for k, v in getattr(trainer.model, n).state_dict().items()} for n in trained}
    images, masks = two_textures(4, seed=2)
    for img, m in zip(images, masks, strict=True):
        trainer.add(img, m)
        trainer.step()
    for model in (trainer.model, trainer.output_model):
        for name in kept:
            for k, v in getattr(ext, name).state_dict().items():
                assert torch.equal(getattr(model, name).state_dict()[k], v), (name, k)
    assert {id(p) for p in trainer.head_params} == {
        id(p) for n in trained for p in getattr(trainer.model, n).parameters()
    }
    for n in trained:
        assert not all(torch.equal(getattr(trainer.model, n).state_dict()[k], v) for k, v in before[n].items()), n
    with pytest.raises(ValueError, match="retrain"):
        SslConfig(retrain="features")


def test_head_learns_two_textures_from_partial_masks():
    torch.manual_seed(0)
    # The trained head itself (no moving average): this random extractor's features vary by
    # ~1e-7, so BatchNorm statistics converge from their initial 1.0 only within the last
    # steps, and an average over the recent ones still holds them (real features vary by ~1).
    # The whole head: the random extractor's head layers hold nothing a classifier could use.
    cfg = SslConfig(steps_per_frame=4, lr=3e-3, ema_decay=0.0, retrain="head")
    trainer = SelfSupervisedTrainer(extractor(), cfg)
    images, masks = two_textures(40, seed=4)
    for img, m in zip(images, strips(masks), strict=True):
        trainer.add(img, m)
        trainer.step()
    test_images, test_masks = two_textures(10, seed=9)
    before = metrics_of(confusion(SelfSupervisedTrainer(extractor()).predict(test_images), test_masks))
    after = metrics_of(confusion(trainer.predict(test_images), test_masks))
    # Labels only near the border, yet the whole of each side is classified: IGNORE did not mean "class".
    assert after["classes"]["low"]["recall"] > 90 and after["classes"]["high"]["recall"] > 90
    assert after["mean_recall"] > before["mean_recall"] + 20


def test_ema_head_is_the_step_by_step_average_and_is_what_predicts_and_saves(tmp_path):
    decay = 0.55
    # The whole head: a classifier started at zero has, after 5 steps, logits so close that the
    # float16 cache and the full forward pass may break their ties differently.
    cfg = SslConfig(steps_per_frame=1, ema_decay=decay, flip=False, retrain="head")
    trainer = SelfSupervisedTrainer(extractor(dropout=0.0), cfg)
    images, masks = two_textures(5, seed=6)
    head = [k for k, _ in trainer.model.named_parameters() if not k.startswith("features.")]
    expected = None
    for n, (img, m) in enumerate(zip(images, masks, strict=True)):
        trainer.add(img, m)
        trainer.step()
        now = {k: v.detach().clone() for k, v in trainer.model.named_parameters()}
        # The first step copies the head; the n-th later one moves the average by 1 - d,
        # d = min(decay, n / (n + 3)): 0.25, 0.4, 0.5, then the decay.
        d = min(decay, n / (n + 3))
        expected = now if expected is None else {k: d * expected[k] + (1 - d) * now[k] for k in now}
    avg = dict(trainer.output_model.named_parameters())
    for k in head:
        torch.testing.assert_close(avg[k], expected[k], atol=1e-6, rtol=1e-5)
    assert not all(torch.equal(avg[k], trainer.model.state_dict()[k]) for k in head)
    # The extractor (weights and BatchNorm statistics) is the same in both.
    for k, v in trainer.model.features.state_dict().items():
        assert torch.equal(trainer.output_model.features.state_dict()[k], v)
    # Predictions (the mean of both mirror views, as MobileNetSegmenter.probabilities) and the
    # checkpoint come from the average.
    with torch.no_grad():
        x = images_to_tensor(images)
        ours = trainer.output_model.eval().probabilities(x, mirror=True).argmax(1).numpy()
        theirs = trainer.output_model.probabilities(x, mirror=False).argmax(1).numpy()
    np.testing.assert_array_equal(trainer.predict(images), ours)
    np.testing.assert_array_equal(trainer.predict(images, mirror=False), theirs)
    np.testing.assert_array_equal(trainer.predict(images[:, :, ::-1]), ours[:, :, ::-1])
    loaded = load_segmenter(trainer.save(tmp_path / "ema.pt", BevConfig(length=5.12, width=5.12)))
    for k in head:
        assert torch.equal(dict(loaded.model.named_parameters())[k], avg[k])
    with pytest.raises(ValueError, match="ema_decay"):
        SslConfig(ema_decay=1.0)


def test_checkpoint_round_trip_through_load_segmenter(tmp_path):
    trainer = SelfSupervisedTrainer(extractor(), SslConfig(half_features=False))
    images, masks = two_textures(3, seed=5)
    for img, m in zip(images, masks, strict=True):
        trainer.add(img, m)
        trainer.step()
    bev = BevConfig(length=5.12, width=5.12)
    path = trainer.save(tmp_path / "ssl" / "checkpoint.pt", bev, meta={"run": "test"})
    assert not list(path.parent.glob(".*tmp*"))  # written atomically: no temporary left
    loaded = load_segmenter(path)
    assert loaded.bev == bev and loaded.meta["self_supervised"] and loaded.meta["run"] == "test"
    assert loaded.model.config == dataclasses.replace(trainer.model.config)
    assert loaded.model.config.freeze_blocks == FEATURE_BLOCKS
    with torch.no_grad():
        theirs = loaded.model(images_to_tensor(images))
        ours = trainer.output_model.eval()(images_to_tensor(images))  # the averaged head is saved
    torch.testing.assert_close(theirs, ours)


def test_minutes_to_90pct_counts_only_a_trained_head():
    from ssma_learning.offline.ssl_report import minutes_to_share

    curve = [
        {"minutes": 0.0, "frames": 0, "weak_mean": 60.0},  # the random head: not learning
        {"minutes": 1.0, "frames": 5, "weak_mean": 40.0},
        {"minutes": 2.0, "frames": 9, "weak_mean": 75.0},
        {"minutes": 3.0, "frames": 14, "weak_mean": 80.0},
    ]
    assert minutes_to_share(curve, "weak_mean") == 2.0  # 75 >= 0.9 * 80
    assert minutes_to_share(curve[:1], "weak_mean") is None
    assert minutes_to_share([], "weak_mean") is None
