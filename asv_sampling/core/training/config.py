"""What defines a training run: :class:`TrainConfig` (validated options), its error type and the discount.

Discounting: hyperbolic ``1/(1+κt)`` (default for training, as the paper) or exponential ``γ^t`` (the evaluation
metric); both are the functions of core/metrics.py, so training and evaluation weigh path index t alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..features import FeatureLayout
from ..metrics import DEFAULT_KAPPA, exponential_discount, hyperbolic_discount
from ..policy import Policy

DISCOUNTS = ("hyperbolic", "exponential")
OPTIMIZERS = ("adam", "sgd")
INITS = ("zero", "greedy")
WIDTH_DISTS = ("uniform", "log")


class TrainingError(ValueError):
    """Bad training configuration or checkpoint; the message names the option or file."""


@dataclass
class TrainConfig:
    """Everything that defines a training run (stored in the θ metadata and in checkpoints)."""

    iterations: int = 400
    seed: int = 0
    layout_kind: str = "multires"
    levels: int = 5
    contrast: bool = True
    action_set: str = "four"
    parametrization: str = "rotation_shared"
    horizon: int = 400
    fields_per_batch: int = 4
    rollouts_per_field: int = 8
    discount: str = "hyperbolic"
    kappa: float = DEFAULT_KAPPA
    gamma: float = 0.99
    optimizer: str = "adam"
    lr: float = 0.05
    lr_final: float = 1.0  # learning rate at the last iteration, as a fraction of lr (linear decay)
    min_size: int = 32
    max_size: int = 96
    min_components: int = 2
    max_components: int = 8
    width_range: tuple[float, float] = (0.04, 0.18)
    width_dist: str = "uniform"  # or "log": log-uniform widths in width_range
    island_prob: float = 0.25
    init: str = "greedy"
    init_scale: float = 20.0
    eval_every: int = 20
    val_fields: int = 16
    val_size: int = 64
    val_rollouts: int = 2

    def layout(self) -> FeatureLayout:
        return FeatureLayout(self.layout_kind, self.levels, self.contrast)

    def validate(self) -> None:
        def need(ok: bool, name: str, value: object, what: str) -> None:
            if not ok:
                raise TrainingError(f"option {name} = {value!r}: {what}")

        need(self.iterations >= 0, "iterations", self.iterations, "must be >= 0")
        need(self.horizon >= 1, "horizon", self.horizon, "must be >= 1")
        need(self.fields_per_batch >= 1, "fields_per_batch", self.fields_per_batch, "must be >= 1")
        need(self.rollouts_per_field >= 2, "rollouts_per_field", self.rollouts_per_field,
             "must be >= 2 (the baseline is their average)")
        need(self.discount in DISCOUNTS, "discount", self.discount, f"expected one of {DISCOUNTS}")
        need(self.kappa >= 0 and math.isfinite(self.kappa), "kappa", self.kappa, "must be finite and >= 0")
        need(0 < self.gamma <= 1, "gamma", self.gamma, "must be in (0, 1]")
        need(self.optimizer in OPTIMIZERS, "optimizer", self.optimizer, f"expected one of {OPTIMIZERS}")
        need(self.lr > 0 and math.isfinite(self.lr), "lr", self.lr, "must be a positive number")
        need(0 < self.lr_final <= 1, "lr_final", self.lr_final, "must be a fraction in (0, 1]")
        need(3 <= self.min_size <= self.max_size, "min_size/max_size", (self.min_size, self.max_size),
             "need 3 <= min_size <= max_size")
        need(1 <= self.min_components <= self.max_components, "min_components/max_components",
             (self.min_components, self.max_components), "need 1 <= min <= max")
        wr = tuple(self.width_range)
        need(len(wr) == 2 and all(math.isfinite(x) for x in wr) and 0 < wr[0] <= wr[1], "width_range",
             self.width_range, "need two finite numbers 0 < lo <= hi")
        need(self.width_dist in WIDTH_DISTS, "width_dist", self.width_dist, f"expected one of {WIDTH_DISTS}")
        need(0 <= self.island_prob <= 1, "island_prob", self.island_prob, "must be in [0, 1]")
        need(self.init in INITS, "init", self.init, f"expected one of {INITS}")
        need(math.isfinite(self.init_scale), "init_scale", self.init_scale, "must be finite")
        need(self.eval_every >= 1, "eval_every", self.eval_every, "must be >= 1")
        need(self.val_fields >= 1 and self.val_size >= 3, "val_fields/val_size",
             (self.val_fields, self.val_size), "need >= 1 field of >= 3 cells")
        try:
            Policy(self.layout(), self.action_set, self.parametrization)
        except ValueError as exc:
            raise TrainingError(f"option layout/action_set/parametrization: {exc}") from None

    def field_distribution(self) -> dict:
        return {
            "generator": "asv_sampling.core.fields.mixture_of_gaussians",
            "map_size": [self.min_size, self.max_size],
            "n_components": [self.min_components, self.max_components],
            "width_range": list(self.width_range),
            "width_dist": self.width_dist,
            "weight_range": [0.3, 1.0],
            "island_prob": self.island_prob,
            "start": "uniform random navigable cell and heading",
        }



def discount_weights(kind: str, horizon: int, gamma: float = 0.99, kappa: float = DEFAULT_KAPPA) -> np.ndarray:
    """Weight of the score collected at path index t = 0..horizon."""
    if kind == "exponential":
        return exponential_discount(horizon + 1, gamma)
    if kind == "hyperbolic":
        return hyperbolic_discount(horizon + 1, kappa)
    raise TrainingError(f"option discount = {kind!r}: expected one of {DISCOUNTS}")
