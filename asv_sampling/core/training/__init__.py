"""Offline training of θ with the G(PO)MDP / PGT policy gradient (paper Eq. 5) on mixture-of-Gaussian fields.

- ``config``: :class:`TrainConfig` (every option of a run, validated) and the discount weights;
- ``kernels``: the numba rollout and gradient kernels;
- ``batches``: random training fields and starts, one batch of rollouts, its gradient;
- ``evaluation``: the fixed validation set, and one episode through the deployed ``act``/``step`` path;
- ``optimizer``: Adam / SGD ascent and the greedy warm start;
- ``checkpoints``: save and resume (a resumed run reproduces the uninterrupted one exactly);
- ``loop``: :func:`train`, the curve CSV.

A seed fixes the whole run, whatever the thread count. The training-curve figure is drawn outside core/, by
``experiments.plots.training_curve``.
"""

from __future__ import annotations

from .batches import Batch, batch_gradient, random_starts, random_training_fields, run_batch
from .config import DISCOUNTS, OPTIMIZERS, TrainConfig, TrainingError, discount_weights
from .evaluation import VALIDATION_SEED, ValidationSet, episode_return
from .loop import CURVE_FIELDS, TrainResult, train, write_curve_csv
from .optimizer import OptimizerState, greedy_init

__all__ = [
    "CURVE_FIELDS", "DISCOUNTS", "OPTIMIZERS", "VALIDATION_SEED", "Batch", "OptimizerState", "TrainConfig",
    "TrainResult", "TrainingError", "ValidationSet", "batch_gradient", "discount_weights", "episode_return",
    "greedy_init", "random_starts", "random_training_fields", "run_batch", "train", "write_curve_csv",
]
