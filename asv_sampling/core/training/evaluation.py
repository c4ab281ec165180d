"""How good a θ is: the fixed validation set of training, and one episode through the deployed code path."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..features import Belief
from ..policy import Policy, RandomWalkPolicy
from .batches import random_starts, random_training_fields, run_batch
from .config import TrainConfig, discount_weights

VALIDATION_SEED = 20240611  # fixed: validation curves of different runs are comparable


@dataclass
class ValidationSet:
    fields: np.ndarray
    navs: np.ndarray
    starts: np.ndarray
    headings: np.ndarray
    uniforms: np.ndarray
    disc: np.ndarray
    per_field: int

    @staticmethod
    def make(cfg: TrainConfig) -> ValidationSet:
        rng = np.random.default_rng(VALIDATION_SEED)
        fields, navs = random_training_fields(cfg, rng, cfg.val_fields, (cfg.val_size, cfg.val_size), 0.0)
        starts, heads = random_starts(navs, rng)
        uniforms = rng.random((cfg.val_fields * cfg.val_rollouts, cfg.horizon))
        return ValidationSet(fields, navs, starts, heads, uniforms,
                             discount_weights("exponential", cfg.horizon, 0.99), cfg.val_rollouts)

    def evaluate(self, policy: Policy, greedy: bool = False) -> float:
        """Mean γ=0.99 discounted return over the validation rollouts."""
        b = run_batch(policy, self.fields, self.navs, self.starts, self.headings, self.per_field,
                      self.uniforms, self.disc, greedy)
        return float(b.returns.mean())



def episode_return(
    policy: Policy | RandomWalkPolicy,
    belief_factory: Callable[[], Belief],
    start: Sequence[int],
    heading: int,
    horizon: int,
    gamma: float,
    rng: np.random.Generator,
    greedy: bool = False,
) -> float:
    """Discounted return of one boat through ``act``/``step``/``zero`` (the deployed code path)."""
    belief = belief_factory()
    cell = (int(start[0]), int(start[1]))
    total = belief.zero(cell)
    w = 1.0
    for _ in range(horizon):
        w *= gamma
        a = policy.act(belief, cell, heading, rng, greedy)
        if a is None:
            continue
        cell, heading = policy.step(cell, heading, a)
        total += w * belief.zero(cell)
    return float(total)
