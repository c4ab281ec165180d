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
- Boats that are not in lock-step (separate computers, a boat that held or started late): by
  :func:`evaluate_paths_by_time`, the cell pays to the entry that came first in mission time, still discounted
  by that boat's own index ``t``; entries within a clock tolerance of the first one fall back to the index rule
  above. ``total_reward``, ``overlap`` and ``repeat_visits`` are the same under both rules; only who is paid, and
  so the discounted figures, differ.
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


def _weights(n_t: int, gamma: float, discount: np.ndarray | None, who: str) -> np.ndarray:
    if discount is None:
        return exponential_discount(n_t, gamma)
    weights = np.asarray(discount, dtype=np.float64)
    if weights.ndim != 1 or len(weights) < n_t:
        raise MetricsError(f"{who}: discount needs at least {n_t} weights, got shape {weights.shape}")
    return weights


def _entries(arrs: list[np.ndarray], w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every path point, boat-major: (index t, boat, flat cell, is an entry). An entry: t = 0, or the boat is on a
    different cell than at t - 1 (staying in place is not an entry)."""
    t_all = np.concatenate([np.arange(len(a)) for a in arrs])
    b_all = np.concatenate([np.full(len(a), i) for i, a in enumerate(arrs)])
    idx_all = np.concatenate([a[:, 0] * w + a[:, 1] for a in arrs])
    entry = np.concatenate([np.r_[True, np.any(a[1:] != a[:-1], axis=1)] for a in arrs])
    return t_all, b_all, idx_all, entry


def _first_per_cell(idx_o: np.ndarray, among: np.ndarray | None = None) -> np.ndarray:
    """In (t, boat) order: True at the first point of each cell (``among``: only those points may be first)."""
    pays = np.zeros(len(idx_o), dtype=bool)
    pos = np.arange(len(idx_o)) if among is None else np.flatnonzero(among)
    _, first = np.unique(idx_o[pos], return_index=True)
    pays[pos[first]] = True
    return pays


def _tally(
    grid: Grid, arrs: list[np.ndarray], weights: np.ndarray, pts: tuple[np.ndarray, ...], order: np.ndarray,
    pays: np.ndarray,
) -> dict:
    """The reward figures once it is decided which point pays (``pays``, in ``order``: time-major, then boat)."""
    t_all, b_all, idx_all, entry = pts
    k, n_t = len(arrs), max(len(a) for a in arrs)
    t_o, b_o, idx_o, entry_o = t_all[order], b_all[order], idx_all[order], entry[order]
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
    weights = _weights(max(len(a) for a in arrs), gamma, discount, "evaluate_paths")
    pts = _entries(arrs, grid.shape[1])
    t_all, b_all, idx_all, _ = pts
    order = np.lexsort((b_all, t_all))  # time-major, then boat index: the tie rule
    return _tally(grid, arrs, weights, pts, order, _first_per_cell(idx_all[order]))


def evaluate_paths_by_time(
    grid: Grid,
    paths: Sequence[np.ndarray],
    times: Sequence[Sequence[float]],
    gamma: float = 0.99,
    *,
    tolerance: float = 0.0,
    discount: np.ndarray | None = None,
    check_moves: bool = True,
) -> dict:
    """First-visit team reward with each cell credited to the boat that entered it first in *mission time*.

    Why: boats on separate computers are not in lock-step, so the sample index says little about who was really
    there first (a boat that held for a minute samples a cell at a low index long after a teammate did).
    ``times[b][t]``: when boat ``b`` took path index ``t``, on one clock for all boats (seconds since a common
    start), non-decreasing along each path. A cell pays ``discount[t] x score`` (``t``: the credited boat's own
    index, as :func:`evaluate_paths`) to its earliest entry; entries within ``tolerance`` seconds of that earliest
    one are a near-tie (clock offsets cannot order them) and go by :func:`evaluate_paths`' rule among them: the
    lowest index, then the lowest boat index. Same keys as :func:`evaluate_paths` (``reward_curve``: by the
    credited index), plus ``near_ties``: cells whose near-tie held entries of two or more boats.

    With every boat in lock-step (times increasing with the index alike) or ``tolerance`` = inf it equals
    :func:`evaluate_paths`; otherwise its discounted reward is never above it (a decreasing discount: the index
    rule pays each cell at the lowest index of any entry).
    """
    arrs = _check_paths(grid, paths, check_moves)
    tol = float(tolerance)
    if not tol >= 0.0:
        raise MetricsError(f"evaluate_paths_by_time: tolerance must be >= 0 seconds, got {tolerance!r}")
    if len(times) != len(arrs):
        raise MetricsError(f"evaluate_paths_by_time: {len(times)} time lists for {len(arrs)} paths")
    taus = []
    for b, (a, ts) in enumerate(zip(arrs, times, strict=True)):
        tau = np.asarray(ts, dtype=np.float64).reshape(-1)
        if len(tau) != len(a):
            raise MetricsError(f"evaluate_paths_by_time: boat {b} has {len(tau)} times for {len(a)} path indices")
        bad = ~np.isfinite(tau)
        if bad.any():
            raise MetricsError(f"evaluate_paths_by_time: boat {b} index {int(np.argmax(bad))} time is not finite")
        back = np.diff(tau) < 0
        if back.any():
            t = int(np.argmax(back)) + 1
            raise MetricsError(
                f"evaluate_paths_by_time: boat {b} time goes back at index {t} ({tau[t - 1]:g} s -> {tau[t]:g} s)"
            )
        taus.append(tau)
    weights = _weights(max(len(a) for a in arrs), gamma, discount, "evaluate_paths_by_time")
    pts = _entries(arrs, grid.shape[1])
    t_all, b_all, idx_all, entry = pts
    tau_all = np.concatenate(taus)
    cells, cell_of = np.unique(idx_all, return_inverse=True)
    earliest = np.full(len(cells), np.inf)
    np.minimum.at(earliest, cell_of[entry], tau_all[entry])
    near = entry & (tau_all <= earliest[cell_of] + tol)  # the earliest entry and its near-ties
    order = np.lexsort((b_all, t_all))  # among the near-ties: the index rule
    out = _tally(grid, arrs, weights, pts, order, _first_per_cell(idx_all[order], near[order]))
    boats_near = np.unique(np.stack([cell_of[near], b_all[near]], axis=1), axis=0)[:, 0]
    out["near_ties"] = int(np.sum(np.unique(boats_near, return_counts=True)[1] >= 2))
    return out
