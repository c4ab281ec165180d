"""Training batches: random mixture-of-Gaussian fields and starts, rollouts through the kernel, the gradient.

Each iteration draws ``fields_per_batch`` random training fields (random map size, number of hotspots, widths,
weights, optional islands) and one random start cell and heading per field, and runs ``rollouts_per_field``
rollouts from each (:func:`run_batch`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..fields import mixture_of_gaussians
from ..policy import Policy
from .config import TrainConfig
from .kernels import gpomdp_gradient, rollout_batch


def random_training_fields(
    cfg: TrainConfig, rng: np.random.Generator, n: int, shape: tuple[int, int] | None = None,
    island_prob: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` fields of one random shape (or ``shape``) and their navigable masks (islands optional)."""
    if shape is None:
        shape = (int(rng.integers(cfg.min_size, cfg.max_size + 1)), int(rng.integers(cfg.min_size, cfg.max_size + 1)))
    p_island = cfg.island_prob if island_prob is None else island_prob
    fields = np.empty((n, *shape))
    navs = np.ones((n, *shape), dtype=np.bool_)
    for f in range(n):
        k = int(rng.integers(cfg.min_components, cfg.max_components + 1))
        fields[f] = mixture_of_gaussians(shape, rng, n_components=k, width_range=tuple(cfg.width_range),
                                        log_widths=cfg.width_dist == "log")
        if p_island > 0 and rng.random() < p_island:
            land = mixture_of_gaussians(shape, rng, n_components=int(rng.integers(1, 4)),
                                        width_range=(0.03, 0.08)) > 0.5
            if land.mean() < 0.4:
                navs[f] = ~land
                fields[f][land] = 0.0
    return fields, navs


def random_starts(navs: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A uniform random navigable start cell and a random heading per field."""
    starts = np.empty((navs.shape[0], 2), dtype=np.int64)
    for f in range(navs.shape[0]):
        cells = np.flatnonzero(navs[f])
        idx = int(cells[rng.integers(cells.size)])
        starts[f] = divmod(idx, navs.shape[2])
    return starts, rng.integers(0, 8, navs.shape[0]).astype(np.int64)


@dataclass
class Batch:
    """Recorded rollouts of one batch (numpy arrays from :func:`run_batch`)."""

    feats: np.ndarray
    probs: np.ndarray
    actions: np.ndarray
    heads: np.ndarray
    rewards: np.ndarray
    group: np.ndarray

    @property
    def returns(self) -> np.ndarray:
        return self.rewards.sum(axis=1)


def run_batch(
    policy: Policy, fields: np.ndarray, navs: np.ndarray, starts: np.ndarray, headings: np.ndarray,
    per_field: int, uniforms: np.ndarray, disc: np.ndarray, greedy: bool = False,
) -> Batch:
    """``per_field`` rollouts from each field's start; rollout i uses field ``i // per_field``."""
    n_fields = fields.shape[0]
    m = n_fields * per_field
    horizon = uniforms.shape[1]
    group = np.repeat(np.arange(n_fields, dtype=np.int64), per_field)
    k = policy.layout.n_features()
    b = Batch(
        feats=np.empty((m, horizon, k)),
        probs=np.empty((m, horizon, policy.n_actions)),
        actions=np.empty((m, horizon), dtype=np.int64),
        heads=np.empty((m, horizon), dtype=np.int64),
        rewards=np.empty((m, horizon + 1)),
        group=group,
    )
    rollout_batch(
        np.ascontiguousarray(fields, dtype=np.float64), np.ascontiguousarray(navs, dtype=np.bool_), group,
        np.ascontiguousarray(starts[group]), np.ascontiguousarray(headings[group]), policy._theta2d,
        policy.perm, policy.action_set_code, policy.shared, policy.layout.levels, policy.layout.groups,
        uniforms, disc, greedy, b.feats, b.probs, b.actions, b.heads, b.rewards,
    )
    return b


def batch_gradient(policy: Policy, batch: Batch) -> np.ndarray:
    """Flat G(PO)MDP gradient (same layout as ``policy.theta``)."""
    n_rows = 1 if policy.shared else policy.n_actions
    g = gpomdp_gradient(
        batch.feats, batch.probs, batch.actions, batch.heads, batch.rewards, batch.group,
        int(batch.group.max()) + 1, policy.action_set_code, policy.shared, policy.perm, n_rows,
    )
    return g.reshape(-1)

