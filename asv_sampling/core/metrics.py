"""Reward accounting on the TRUE field, shared by every method (online brains and offline planners alike).

Conventions (docs/ARCHITECTURE.md, issue 3):
- A path lists the cells a boat occupies at t = 0..H (start included).
- The cell at path index t pays ``discount[t] * true_score`` (``discount[t] = gamma**t`` by default) if no boat
  entered it at an earlier index; boats entering the same cell at the same index: the lower boat index is
  first. Every later entry, by anyone, pays 0.
- ``overlap`` = fraction of the distinct visited cells that were entered by two or more boats.
- ``repeat_visits`` = path entries that paid nothing because the cell had already been entered (by any boat,
  itself included, or at the same index by a lower-index boat). Staying in place (the same cell at t and t+1:
  a stuck or failed boat) is not an entry and is not counted.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .grid import Grid

DEFAULT_KAPPA = 0.02  # hyperbolic discount rate κ: the training default (train_policy --kappa)


class MetricsError(ValueError):
    """Paths that cannot be evaluated (shape, bounds, non-navigable cells, jumps); names boat, index, cell."""


def exponential_discount(n: int, gamma: float = 0.99) -> np.ndarray:
    """``gamma**t`` for t = 0..n-1: the paper's discount (0 <= gamma <= 1)."""
    if not 0.0 <= float(gamma) <= 1.0:
        raise MetricsError(f"gamma must be in [0, 1], got {gamma!r}")
    return float(gamma) ** np.arange(int(n), dtype=np.float64)


def hyperbolic_discount(n: int, kappa: float = DEFAULT_KAPPA) -> np.ndarray:
    """``1 / (1 + κ t)`` for t = 0..n-1: heavier-tailed than the exponential; the paper trains with it (κ >= 0)."""
    if not float(kappa) >= 0.0:
        raise MetricsError(f"hyperbolic discount rate kappa must be >= 0, got {kappa!r}")
    return 1.0 / (1.0 + float(kappa) * np.arange(int(n), dtype=np.float64))


def _check_paths(grid: Grid, paths: Sequence[np.ndarray], check_moves: bool) -> list[np.ndarray]:
    if len(paths) == 0:
        raise MetricsError("evaluate_paths: no paths given")
    out = []
    h, w = grid.shape
    for b, p in enumerate(paths):
        arr = np.asarray(p)
        if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) == 0:
            raise MetricsError(f"evaluate_paths: path of boat {b} must be a non-empty (n, 2) array, got shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.integer):
            if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
                raise MetricsError(f"evaluate_paths: path of boat {b} must hold integer cells, got dtype {arr.dtype}")
        arr = arr.astype(np.int64)
        outside = (arr[:, 0] < 0) | (arr[:, 0] >= h) | (arr[:, 1] < 0) | (arr[:, 1] >= w)
        if outside.any():
            t = int(np.argmax(outside))
            raise MetricsError(
                f"evaluate_paths: boat {b} index {t} cell {tuple(arr[t].tolist())} is outside the {h}x{w} grid"
            )
        blocked = ~grid.navigable[arr[:, 0], arr[:, 1]]
        if blocked.any():
            t = int(np.argmax(blocked))
            raise MetricsError(f"evaluate_paths: boat {b} index {t} cell {tuple(arr[t].tolist())} is not navigable")
        if check_moves and len(arr) > 1:
            jump = np.abs(np.diff(arr, axis=0)).max(axis=1) > 1
            if jump.any():
                t = int(np.argmax(jump)) + 1
                raise MetricsError(
                    f"evaluate_paths: boat {b} jumps from {tuple(arr[t - 1].tolist())} to {tuple(arr[t].tolist())} at index {t}"
                )
        out.append(arr)
    return out


def evaluate_paths(
    grid: Grid,
    paths: Sequence[np.ndarray],
    gamma: float = 0.99,
    *,
    discount: np.ndarray | None = None,
    check_moves: bool = True,
) -> dict:
    """First-visit team reward of K paths on ``grid.scores`` (the true field); conventions in the module doc.

    ``discount`` (per-index weights, e.g. :func:`hyperbolic_discount`) overrides ``gamma``. Paths may have
    different lengths. ``check_moves`` rejects jumps longer than one cell (8-neighbourhood; stays allowed).
    Returns discounted_reward, total_reward, per_boat_discounted, per_boat_total, overlap, repeat_visits,
    reward_curve (cumulative discounted team reward at each index), n_distinct_cells, and
    per_sample_discounted: per boat, what each path index collected (discounted; 0 where the cell was taken).
    """
    arrs = _check_paths(grid, paths, check_moves)
    k = len(arrs)
    n_t = max(len(a) for a in arrs)
    if discount is None:
        weights = exponential_discount(n_t, gamma)
    else:
        weights = np.asarray(discount, dtype=np.float64)
        if weights.ndim != 1 or len(weights) < n_t:
            raise MetricsError(f"evaluate_paths: discount needs at least {n_t} weights, got shape {weights.shape}")
    w = grid.shape[1]
    t_all = np.concatenate([np.arange(len(a)) for a in arrs])
    b_all = np.concatenate([np.full(len(a), i) for i, a in enumerate(arrs)])
    idx_all = np.concatenate([a[:, 0] * w + a[:, 1] for a in arrs])
    # entries: an index where the boat is on a different cell than at the previous index (t = 0 always)
    entry = np.concatenate([np.r_[True, np.any(a[1:] != a[:-1], axis=1)] for a in arrs])
    order = np.lexsort((b_all, t_all))  # time-major, then boat index: the tie rule
    t_o, b_o, idx_o, entry_o = t_all[order], b_all[order], idx_all[order], entry[order]
    _, first = np.unique(idx_o, return_index=True)
    pays = np.zeros(len(idx_o), dtype=bool)
    pays[first] = True
    flat_scores = grid.scores.ravel()
    gain = np.where(pays, flat_scores[idx_o], 0.0)
    disc_gain = gain * weights[t_o]
    per_boat_total = np.bincount(b_o, weights=gain, minlength=k)
    per_boat_disc = np.bincount(b_o, weights=disc_gain, minlength=k)
    curve = np.cumsum(np.bincount(t_o, weights=disc_gain, minlength=n_t))
    per_sample = np.empty_like(disc_gain)
    per_sample[order] = disc_gain  # back to boat-major path order
    per_sample_disc = np.split(per_sample, np.cumsum([len(a) for a in arrs])[:-1])
    # overlap: distinct cells with two or more distinct boats
    pairs = np.unique(np.stack([idx_all, b_all], axis=1), axis=0)
    cells, boats_per_cell = np.unique(pairs[:, 0], return_counts=True)
    overlap = float(np.mean(boats_per_cell >= 2)) if len(cells) else 0.0
    repeat_visits = int(np.sum(entry_o & ~pays))
    return {
        "discounted_reward": float(per_boat_disc.sum()),
        "total_reward": float(per_boat_total.sum()),
        "per_boat_discounted": [float(v) for v in per_boat_disc],
        "per_boat_total": [float(v) for v in per_boat_total],
        "overlap": overlap,
        "repeat_visits": repeat_visits,
        "reward_curve": curve,
        "n_distinct_cells": int(len(cells)),
        "per_sample_discounted": per_sample_disc,
    }
