"""Sequence classifiers of proprioceptive windows (B, T, F) -> class logits (B, C).

- ``PaperLSTM`` (preset ``paper``, section II.D): one LSTM layer of 50 units over the
  window, dropout between it and the output layer, a dense output. The paper's "1
  neuron output to classify 3 labels" is read as one output per class (softmax): a
  single regressed class index would impose an order and a distance between classes.
- ``ConvGRU`` (preset ``default``): a strided 1-D convolution front end learns
  band-pass filters of the vibration (where terrains differ: texture, stiffness) and
  shortens the sequence 16x; a bidirectional GRU then models the slower dynamics (wheel
  current, speed) over the shortened sequence (11 steps for 1.7 s at 100 Hz), and
  mean + max pooling over time gives a window summary that does not depend on where
  in the window an event falls. 16x fewer recurrent steps is what makes it faster
  than the paper's LSTM while larger.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn


@dataclasses.dataclass(frozen=True)
class PaperLSTMConfig:
    hidden: int = 50  #: units of the LSTM layer
    dropout: float = 0.2  #: between the LSTM and the output layer


class PaperLSTM(nn.Module):
    def __init__(self, n_features: int, n_classes: int, config: PaperLSTMConfig) -> None:
        super().__init__()
        self.lstm = nn.LSTM(n_features, config.hidden, batch_first=True)
        self.dropout = nn.Dropout(config.dropout)
        self.out = nn.Linear(config.hidden, n_classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        _, (h, _) = self.lstm(x)
        return self.out(self.dropout(h[-1]))


@dataclasses.dataclass(frozen=True)
class ConvGRUConfig:
    channels: tuple[int, ...] = (48, 64, 64)  #: output channels of each convolution
    kernels: tuple[int, ...] = (7, 5, 5)  #: kernel size of each convolution (odd)
    strides: tuple[int, ...] = (2, 2, 4)  #: stride of each convolution (16x shorter sequence)
    hidden: int = 48  #: GRU units per direction
    bidirectional: bool = True
    dropout: float = 0.2  #: before the output layer

    def __post_init__(self) -> None:
        if not len(self.channels) == len(self.kernels) == len(self.strides):
            raise ValueError("channels, kernels and strides must have the same length")


class ConvGRU(nn.Module):
    def __init__(self, n_features: int, n_classes: int, config: ConvGRUConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in = n_features
        for c_out, k, s in zip(config.channels, config.kernels, config.strides, strict=True):
            layers += [
                nn.Conv1d(c_in, c_out, k, stride=s, padding=k // 2, bias=False),
                nn.BatchNorm1d(c_out),
                nn.GELU(),
            ]
            c_in = c_out
        self.conv = nn.Sequential(*layers)
        self.gru = nn.GRU(c_in, config.hidden, batch_first=True, bidirectional=config.bidirectional)
        width = config.hidden * (2 if config.bidirectional else 1)
        self.dropout = nn.Dropout(config.dropout)
        self.out = nn.Linear(2 * width, n_classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = self.conv(x.transpose(1, 2)).transpose(1, 2)
        seq, _ = self.gru(z)
        pooled = torch.cat([seq.mean(dim=1), seq.amax(dim=1)], dim=1)
        return self.out(self.dropout(pooled))


#: Model kind -> (config class, module class); a checkpoint names its kind.
MODELS: dict[str, tuple[type, type[nn.Module]]] = {
    "paper_lstm": (PaperLSTMConfig, PaperLSTM),
    "conv_gru": (ConvGRUConfig, ConvGRU),
}


def model_config_from_dict(kind: str, values: dict) -> object:
    """The config dataclass of model ``kind`` from ``dataclasses.asdict`` output."""
    if kind not in MODELS:
        raise ValueError(f"unknown model kind {kind!r}; known: {sorted(MODELS)}")
    config_cls = MODELS[kind][0]
    fields = {f.name for f in dataclasses.fields(config_cls)}
    unknown = set(values) - fields
    if unknown:
        raise ValueError(f"unknown {kind} config keys {sorted(unknown)}")
    return config_cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


def build_model(kind: str, config: object, n_features: int, n_classes: int) -> nn.Module:
    """A fresh model of ``kind``; seed torch before calling for reproducible weights."""
    config_cls, model_cls = MODELS[kind]
    if not isinstance(config, config_cls):
        raise TypeError(f"{kind} needs a {config_cls.__name__}, got {type(config).__name__}")
    return model_cls(n_features, n_classes, config)
