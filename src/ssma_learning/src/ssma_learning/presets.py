"""The two training presets: a model, its trainer settings and its augmentation.

``paper`` follows section II.D: an LSTM of 50 units, dropout between layers, MAE loss
on the class probabilities, Adam (lr 1e-3, Keras' default), 50 epochs, batch 72, no
augmentation.

``default`` is ours (lstm.ConvGRU), chosen to generalise from few runs:

- cross-entropy with label smoothing 0.1: MAE on probabilities has vanishing gradients
  on confidently wrong items and learns slowly; smoothing keeps logits calibrated;
- "sqrt" class weighting: the classes are imbalanced (BorealTC: 2.6x between SNOW and
  ASPHALT; the simulator's Go windows far outnumber No-Go, and its target is the mean
  recall), and inverse-sqrt weights lift the rare classes' recall; on BorealTC kfold5
  the cost in accuracy is within the spread of the folds (94.4 against 94.7 % unweighted
  at 20 epochs);
- AdamW (weight decay 1e-2), a one-cycle schedule (warm-up, cosine decay), gradient
  clipping at 1, batch 64;
- augmentation: random crops of the training partitions (a new offset every epoch:
  the 0.1 s-stride windows without their 17x overlap), per-channel gain +-5 % and white
  noise of 0.05 sigma: the IMU's mounting, the load and the motor's temperature change
  gains between runs.
"""

from __future__ import annotations

import dataclasses

from ssma_learning.lstm import ConvGRUConfig, PaperLSTMConfig
from ssma_learning.train import TrainerConfig
from ssma_learning.windowsets import AugmentConfig


@dataclasses.dataclass(frozen=True)
class Preset:
    name: str
    model_kind: str  #: key of lstm.MODELS
    model: object  #: that kind's config dataclass
    trainer: TrainerConfig
    augmentation: AugmentConfig | None
    crops_per_partition: int  #: training windows drawn from each partition per epoch


def preset(name: str, epochs: int | None = None, seed: int | None = None, threads: int | None = None) -> Preset:
    """The named preset, with epochs, seed and threads overridden where given."""
    if name == "paper":
        result = Preset(
            name="paper",
            model_kind="paper_lstm",
            model=PaperLSTMConfig(hidden=50, dropout=0.2),
            trainer=TrainerConfig(epochs=50, batch_size=72, learning_rate=1e-3, loss="mae"),
            augmentation=None,
            crops_per_partition=8,
        )
    elif name == "default":
        result = Preset(
            name="default",
            model_kind="conv_gru",
            model=ConvGRUConfig(),
            trainer=TrainerConfig(
                epochs=50,
                batch_size=64,
                learning_rate=3e-3,
                weight_decay=1e-2,
                loss="cross_entropy",
                label_smoothing=0.1,
                class_weighting="sqrt",
                schedule="onecycle",
                grad_clip=1.0,
            ),
            augmentation=AugmentConfig(noise_std=0.05, scale_std=0.05),
            crops_per_partition=8,
        )
    else:
        raise ValueError(f"unknown preset {name!r}: use 'default' or 'paper'")
    overrides = {k: v for k, v in (("epochs", epochs), ("seed", seed), ("threads", threads)) if v is not None}
    return dataclasses.replace(result, trainer=dataclasses.replace(result.trainer, **overrides))


PRESET_NAMES = ("default", "paper")
