"""The numba kernels of lookahead rollouts: the team rolled forward on a belief that is given back bit for bit.

Why one kernel: every candidate of a decision is a rollout of the whole team for ``depth`` steps, thousands of
θ moves per decision; in numba, on the belief's own arrays, with every zeroed cell (and every Fenwick entry it
changes) logged and written back after the candidate, it costs far less than copying beliefs. Within a step
boats act in index order, like the sequential team: at the current step the boats after this one still move,
then every active boat each step. What the candidates are is ``candidates``; who runs them, ``brain``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..actions import HEADING_DC, HEADING_DR
from ..features import fen_prefix, ring_features
from ..policy import action_geometry, choose, policy_probs


@njit(cache=True)
def _zero_logged(values, fen, r, c, v, fl_i, fl_j, fl_old, nf):
    """Zero cell (r, c) (value v > 0) and log every Fenwick entry it changes; returns the new log length.

    Why logged: adding -v back leaves rounding residue in the tree, and teammates that replay a decision
    instead of rolling it out must see bit-identical beliefs. Undo = write the old entries back, newest first.
    """
    values[r, c] = 0.0
    hh = fen.shape[0] - 1
    ww = fen.shape[1] - 1
    i = r + 1
    while i <= hh:
        j = c + 1
        while j <= ww:
            fl_i[nf] = i
            fl_j[nf] = j
            fl_old[nf] = fen[i, j]
            nf += 1
            fen[i, j] += v
            j += j & (-j)
        i += i & (-i)
    return nf


@njit(cache=True)
def _window_mean(prior_sat, nav_sat, fen, r, c, radius):
    """Mean current belief over the navigable cells of the (2 radius + 1)^2 window around (r, c)."""
    hh = nav_sat.shape[0] - 1
    ww = nav_sat.shape[1] - 1
    r0 = max(r - radius, 0)
    r1 = min(r + radius + 1, hh)
    c0 = max(c - radius, 0)
    c1 = min(c + radius + 1, ww)
    n = nav_sat[r1, c1] - nav_sat[r0, c1] - nav_sat[r1, c0] + nav_sat[r0, c0]
    if n <= 0:
        return 0.0
    mass = prior_sat[r1, c1] - prior_sat[r0, c1] - prior_sat[r1, c0] + prior_sat[r0, c0]
    mass -= fen_prefix(fen, r1, c1) - fen_prefix(fen, r0, c1) - fen_prefix(fen, r1, c0) + fen_prefix(fen, r0, c0)
    return max(mass, 0.0) / n


@njit(cache=True)
def _policy_move(
    prior_sat, nav_sat, fen, values, nav, levels, groups, scale, theta, perm, action_set, shared,
    r, c, h, u, greedy, feats, scratch,
):
    """One θ move from (r, c, h): (action, new row, new col, new heading); action -1 when none is valid."""
    ring_features(prior_sat, nav_sat, fen, values, nav, r, c, levels, groups, scale, feats)
    policy_probs(feats, nav, r, c, h, action_set, shared, theta, perm, scratch)
    a = choose(scratch, u, greedy)
    if a < 0:
        return -1, r, c, h
    d, _, _ = action_geometry(action_set, shared, h, a)
    return a, r + HEADING_DR[d], c + HEADING_DC[d], d


@njit(cache=True)
def adjacent_move(action_set, r, c, h, tr, tc, nav):
    """The heading that steps (r, c) -> (tr, tc) under the action set, or -1 (not one move, or not navigable)."""
    hh = nav.shape[0]
    ww = nav.shape[1]
    if tr < 0 or tr >= hh or tc < 0 or tc >= ww or not nav[tr, tc]:
        return -1
    dr = tr - r
    dc = tc - c
    for d in range(8):
        if HEADING_DR[d] == dr and HEADING_DC[d] == dc:
            if action_set == 0:
                return d if d % 2 == 0 else -1
            diff = (d - h) % 8
            return d if diff == 0 or diff == 1 or diff == 7 else -1
    return -1


ROW_THETA = -1  # continuation codes of a candidate (cand_row): θ's argmax ...
ROW_VALUE = -2  # ... or the best neighbour by belief; >= 0: θ sampled with that row of uniforms


@njit(cache=True)
def _own_move(
    prior_sat, nav_sat, fen, values, nav, levels, groups, scale, theta, perm, action_set, shared,
    plan, plan_n, prefix, action, row, u, k, r, c, h, feats, scratch,
):
    """Boat ``me``'s move at rollout step k: its plan while k < prefix, ``action`` at k == prefix, then the
    continuation ``row`` says: θ sampled with ``u`` (row >= 0), θ's argmax (ROW_THETA) or the best neighbour
    by belief (ROW_VALUE; θ's argmax when no neighbour holds anything).

    Returns (moved, row, col, heading); an invalid plan cell or action falls back to θ's argmax, except for the
    very first move (k == 0), which then fails (the candidate is invalid).
    """
    hh = nav.shape[0]
    ww = nav.shape[1]
    if k < prefix and k < plan_n:
        tr = plan[k, 0]
        tc = plan[k, 1]
        d = adjacent_move(action_set, r, c, h, tr, tc, nav)
        if d >= 0:
            return True, tr, tc, d
        if k == 0:
            return False, r, c, h
    elif k == prefix and action >= 0:
        d, _, _ = action_geometry(action_set, shared, h, action)
        tr = r + HEADING_DR[d]
        tc = c + HEADING_DC[d]
        if 0 <= tr < hh and 0 <= tc < ww and nav[tr, tc]:
            return True, tr, tc, d
        if k == 0:
            return False, r, c, h
    elif row == ROW_VALUE:
        na = 4 if action_set == 0 else 3
        best = 0.0
        bd = -1
        for b in range(na):
            d, _, _ = action_geometry(action_set, shared, h, b)
            tr = r + HEADING_DR[d]
            tc = c + HEADING_DC[d]
            if 0 <= tr < hh and 0 <= tc < ww and nav[tr, tc] and values[tr, tc] > best:
                best = values[tr, tc]
                bd = d
        if bd >= 0:
            return True, r + HEADING_DR[bd], c + HEADING_DC[bd], bd
    a, tr, tc, d = _policy_move(
        prior_sat, nav_sat, fen, values, nav, levels, groups, scale, theta, perm, action_set, shared,
        r, c, h, u, row < 0, feats, scratch,
    )
    return a >= 0, tr, tc, d


@njit(cache=True)
def evaluate_candidates(
    prior_sat: np.ndarray,
    nav_sat: np.ndarray,
    fen: np.ndarray,
    values: np.ndarray,
    nav: np.ndarray,
    levels: int,
    groups: int,
    scale: float,
    theta: np.ndarray,
    perm: np.ndarray,
    action_set: int,
    shared: bool,
    cells: np.ndarray,
    heads: np.ndarray,
    active: np.ndarray,
    plans: np.ndarray,
    plan_len: np.ndarray,
    me: int,
    depth: int,
    cand_plans: np.ndarray,
    cand_plan_len: np.ndarray,
    cand_prefix: np.ndarray,
    cand_action: np.ndarray,
    cand_row: np.ndarray,
    uniforms: np.ndarray,
    gamma: float,
    feats: np.ndarray,
    log_r: np.ndarray,
    log_c: np.ndarray,
    log_v: np.ndarray,
    fl_i: np.ndarray,
    fl_j: np.ndarray,
    fl_old: np.ndarray,
    tail: float,
    radius: int,
    traj: np.ndarray,
    out: np.ndarray,
) -> None:
    """Team reward of each candidate continuation of boat ``me``; its own cells into ``traj[c, 0:depth+1]``.

    Candidate c: ``me`` follows its plan (``cand_plans[c, :cand_plan_len[c]]``: the incumbent, or a path to a
    target) for ``cand_prefix[c]`` steps, takes action
    ``cand_action[c]`` (-1: none) at that step, then the continuation ``cand_row[c]`` (see :func:`_own_move`).
    Teammates follow their plans (``plans[j, :plan_len[j]]``, the next cells from their current step) then θ's
    argmax (``active[j]`` 1), or hold where their plan ends (2: a far teammate); 0: not rolled out. Step k = 0 is the rest of the current step (own move,
    then the active boats after ``me``), k >= 1 full steps in index order, weighted ``gamma**k``. ``out[c]`` =
    -inf when the first move is invalid. The belief (values, fen) is restored bit for bit after every
    candidate (undo logs: ``log_*`` the cells, ``fl_*`` the Fenwick entries).
    """
    k_boats = cells.shape[0]
    pos_r = np.empty(k_boats, dtype=np.int64)
    pos_c = np.empty(k_boats, dtype=np.int64)
    hd = np.empty(k_boats, dtype=np.int64)
    na = 4 if action_set == 0 else 3
    scratch = np.empty(na)
    for ci in range(cand_prefix.shape[0]):
        own_plan = cand_plans[ci]
        own_n = cand_plan_len[ci]
        for j in range(k_boats):
            pos_r[j] = cells[j, 0]
            pos_c[j] = cells[j, 1]
            hd[j] = heads[j]
        n = 0
        nf = 0
        ret = 0.0
        w = 1.0
        ok = True
        row = cand_row[ci]
        for k in range(depth + 1):
            if k > 0:
                w *= gamma
            for j in range(k_boats):
                if not active[j] or (k == 0 and j < me):
                    continue
                pr = pos_r[j]
                pc = pos_c[j]
                ph = hd[j]
                if j == me:
                    u = uniforms[row, k] if row >= 0 else 0.0
                    moved, pr, pc, ph = _own_move(
                        prior_sat, nav_sat, fen, values, nav, levels, groups, scale, theta, perm, action_set,
                        shared, own_plan, own_n, cand_prefix[ci], cand_action[ci], row, u, k, pr, pc, ph,
                        feats, scratch,
                    )
                    traj[ci, k, 0] = pr
                    traj[ci, k, 1] = pc
                    if k == 0 and not moved:
                        ok = False
                        break
                else:
                    moved = False
                    idx = k - 1 if j < me else k
                    if idx < plan_len[j]:
                        tr = plans[j, idx, 0]
                        tc = plans[j, idx, 1]
                        dj = adjacent_move(action_set, pr, pc, ph, tr, tc, nav)
                        if dj >= 0:
                            pr, pc, ph, moved = tr, tc, dj, True
                    if not moved and active[j] == 1:  # 2: a far teammate holds once its plan ends
                        a, pr, pc, ph = _policy_move(
                            prior_sat, nav_sat, fen, values, nav, levels, groups, scale, theta, perm, action_set,
                            shared, pr, pc, ph, 0.0, True, feats, scratch,
                        )
                        moved = a >= 0
                if not moved:
                    continue
                pos_r[j] = pr
                pos_c[j] = pc
                hd[j] = ph
                v = values[pr, pc]
                if v > 0.0:
                    ret += w * v
                    nf = _zero_logged(values, fen, pr, pc, v, fl_i, fl_j, fl_old, nf)
                    log_r[n] = pr
                    log_c[n] = pc
                    log_v[n] = v
                    n += 1
            if not ok:
                break
        if ok and tail > 0.0:  # what is left around where the boat ends: the value beyond the rollout
            ret += w * gamma * tail * _window_mean(prior_sat, nav_sat, fen, pos_r[me], pos_c[me], radius)
        out[ci] = ret if ok else -np.inf
        for q in range(n - 1, -1, -1):
            values[log_r[q], log_c[q]] = log_v[q]
        for q in range(nf - 1, -1, -1):
            fen[fl_i[q], fl_j[q]] = fl_old[q]
