"""The ground-truth class under the vehicle's footprint (config/vehicle.yaml: TRACER X, 1.30 m x 0.77 m).

Shared by ``ssma score-lstm`` (the truth an estimate is scored against) and ``ssma train-ssl
--labels ground-truth`` (the oracle label replacing the LSTM's).
"""

from __future__ import annotations

import numpy as np


def footprint_class(gt, pose, length: float, width: float) -> int | None:
    """Majority class (0..2) of the labeled ground-truth cells under the footprint at ``pose``."""
    from ssma_learning.label_projection import footprint_points

    x, y = footprint_points(pose, length, width)
    classes = gt.lookup(x, y)
    counts = np.bincount(classes[classes < 3], minlength=3)
    return int(np.argmax(counts)) if counts.sum() else None
