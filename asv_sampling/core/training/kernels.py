"""The numba kernels of training: batched single-boat rollouts and the G(PO)MDP gradient (paper Eq. 5).

Both run parallel over the batch (``prange``); rollouts draw their actions from pre-drawn uniforms, so a seed
fixes the whole run whatever the thread count. Features and action probabilities are the same ``@njit``
functions the deployed policy uses (core/features.py, core/policy.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..actions import HEADING_DC, HEADING_DR
from ..features import fen_add, ring_features
from ..policy import action_geometry, choose, policy_probs


@njit(cache=True, parallel=True)
def rollout_batch(
    fields: np.ndarray,
    navs: np.ndarray,
    field_of: np.ndarray,
    starts: np.ndarray,
    headings: np.ndarray,
    theta: np.ndarray,
    perm: np.ndarray,
    action_set: int,
    shared: bool,
    levels: int,
    groups: int,
    uniforms: np.ndarray,
    disc: np.ndarray,
    greedy: bool,
    feats: np.ndarray,
    probs: np.ndarray,
    actions: np.ndarray,
    heads: np.ndarray,
    rewards: np.ndarray,
) -> None:
    """Run m single-boat episodes; record φ'_s, π, a, heading per step and the discounted reward per index.

    ``rewards[i, t]`` is the discounted score collected at path index t (t = 0 is the start cell). A boat with
    no valid move stays, and then stays forever (its state no longer changes): the rest is recorded as a = -1.
    """
    m = starts.shape[0]
    horizon = uniforms.shape[1]
    hh = fields.shape[1]
    ww = fields.shape[2]
    k = feats.shape[2]
    for i in prange(m):
        f = field_of[i]
        values = fields[f].copy()
        nav = navs[f]
        sat = np.zeros((hh + 1, ww + 1))
        nsat = np.zeros((hh + 1, ww + 1), dtype=np.int64)
        peak = 0.0
        for r in range(hh):
            rs = 0.0
            ns = 0
            for c in range(ww):
                if not nav[r, c]:
                    values[r, c] = 0.0
                v = values[r, c]
                if v > peak:
                    peak = v
                rs += v
                ns += 1 if nav[r, c] else 0
                sat[r + 1, c + 1] = sat[r, c + 1] + rs
                nsat[r + 1, c + 1] = nsat[r, c + 1] + ns
        scale = 1.0 / peak if peak > 0.0 else 1.0
        fen = np.zeros((hh + 1, ww + 1))
        r = starts[i, 0]
        c = starts[i, 1]
        h = headings[i]
        v = values[r, c]
        rewards[i, 0] = disc[0] * v
        if v > 0.0:
            values[r, c] = 0.0
            fen_add(fen, r, c, v)
        stuck = False
        for t in range(horizon):
            heads[i, t] = h
            if stuck:
                actions[i, t] = -1
                rewards[i, t + 1] = 0.0
                for b in range(probs.shape[2]):
                    probs[i, t, b] = 0.0
                for q in range(k):
                    feats[i, t, q] = 0.0
                continue
            ft = feats[i, t]
            pt = probs[i, t]
            ring_features(sat, nsat, fen, values, nav, r, c, levels, groups, scale, ft)
            policy_probs(ft, nav, r, c, h, action_set, shared, theta, perm, pt)
            a = choose(pt, uniforms[i, t], greedy)
            actions[i, t] = a
            if a < 0:
                stuck = True
                rewards[i, t + 1] = 0.0
                continue
            d, _, _ = action_geometry(action_set, shared, h, a)
            r += HEADING_DR[d]
            c += HEADING_DC[d]
            h = d
            v = values[r, c]
            rewards[i, t + 1] = disc[t + 1] * v
            if v > 0.0:
                values[r, c] = 0.0
                fen_add(fen, r, c, v)


@njit(cache=True, parallel=True)
def gpomdp_gradient(
    feats: np.ndarray,
    probs: np.ndarray,
    actions: np.ndarray,
    heads: np.ndarray,
    rewards: np.ndarray,
    group: np.ndarray,
    n_groups: int,
    action_set: int,
    shared: bool,
    perm: np.ndarray,
    n_rows: int,
) -> np.ndarray:
    """Eq. 5 with the per-start average return-to-go as baseline; returns the (n_rows, k) gradient."""
    m, horizon, k = feats.shape
    na = probs.shape[2]
    togo = np.zeros((m, horizon))
    for i in range(m):
        acc = 0.0
        for t in range(horizon - 1, -1, -1):
            acc += rewards[i, t + 1]
            togo[i, t] = acc
    base = np.zeros((n_groups, horizon))
    cnt = np.zeros(n_groups)
    for i in range(m):
        cnt[group[i]] += 1.0
        for t in range(horizon):
            base[group[i], t] += togo[i, t]
    for g in range(n_groups):
        if cnt[g] > 0:
            for t in range(horizon):
                base[g, t] /= cnt[g]
    part = np.zeros((m, n_rows, k))
    for i in prange(m):
        g = group[i]
        for t in range(horizon):
            a = actions[i, t]
            if a < 0:
                continue
            adv = togo[i, t] - base[g, t]
            if adv == 0.0:
                continue
            h = heads[i, t]
            for b in range(na):
                pb = probs[i, t, b]
                coef = (1.0 if b == a else 0.0) - pb
                if coef == 0.0:
                    continue
                coef *= adv
                _, rot, row = action_geometry(action_set, shared, h, b)
                for q in range(k):
                    part[i, row, q] += coef * feats[i, t, perm[rot, q]]
    grad = np.zeros((n_rows, k))
    for i in range(m):
        for row in range(n_rows):
            for q in range(k):
                grad[row, q] += part[i, row, q]
    for row in range(n_rows):
        for q in range(k):
            grad[row, q] /= m
    return grad

