"""Lookahead planning: spend a boat's decision time on θ rollouts from each valid move.

Why: a decision of the linear policy costs microseconds and a boat decides about once a second, so there is time
to *try* each move: from the state after the move, roll the whole team forward with θ for ``depth`` steps on the
boat's belief and score the move by the discounted team reward collected (mean over ``rollouts`` rollouts). The
move with the best score wins; ties go to the lowest action index. Rolling out the teammates too (from their
believed positions: the coordination model's, ``core.coordination``) is what keeps a team from chasing one
hotspot: a move towards the cells a teammate is about to take scores only what is left after it.

Rollouts run in one numba kernel on the belief's own arrays: every zeroed cell goes into an undo log and is given
back after the rollout (much cheaper than copying beliefs). Within a step boats act in index order, like the
sequential team: at the current step the boats after this one still move, then every active boat each step.

Determinism: the rollout uniforms of one decision are one fixed-size block drawn from the boat's own generator
(``default_rng([seed, index])``), so a seed fixes every decision and a teammate that models this boat (knowing
its seed and decision count) reproduces it. Anytime: with ``budget_ms`` the kernel runs round by round (one
rollout per move per round) and stops when the wall-clock budget is spent (always after at least one round);
the block drawn is the same, so the generator stays in step, but a cut decision may differ from the one a
teammate predicts (the coordination model corrects that from broadcasts). Simulations and tests use the fixed
count (``budget_ms=None``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numba import njit

from .actions import HEADING_DC, HEADING_DR
from .features import fen_prefix, ring_features
from .grid import Cell, Grid
from .online import PolicyBrain
from .policy import Policy, action_geometry, choose, policy_probs


class LookaheadError(ValueError):
    """An invalid lookahead setting; the message names the field and value."""


@dataclass(frozen=True)
class LookaheadConfig:
    """Rollout settings of a lookahead boat.

    ``depth``: team steps rolled out after the move. Candidates of one decision: the boat's incumbent plan, one
    greedy θ rollout per move, ``branches`` variations of the incumbent (follow it to a random step, take a
    random action there, then θ's argmax), shortest paths to the ``targets`` best places within reach (belief
    mass around a cell, discounted by its distance; :func:`target_paths`) followed by θ's argmax, and
    ``rollouts`` sampled θ rollouts per move; with ``value_rollouts`` also one rollout per move that steps to
    the best neighbour by belief (θ where no neighbour holds anything): a second base heuristic, which wins
    on smooth fields where θ (trained on hotspots) is too cautious. ``terminal`` values what a rollout leaves around its end: the
    mean belief in a window round the boat's last cell, times ``terminal`` times the discounted number of steps
    left after the rollout (0 turns it off). Why: without it a rollout shorter than the mission prefers a
    small prize that leaves the boat far from everything else. ``gamma`` discounts the rollout reward per step
    (the metric's discount). ``budget_ms`` caps the wall-clock time of one decision (None: always the full
    count, as simulations and tests need).
    """

    depth: int = 60
    rollouts: int = 2
    branches: int = 8
    targets: int = 8
    value_rollouts: bool = True
    terminal: float = 0.1
    gamma: float = 0.99
    budget_ms: float | None = None

    def __post_init__(self) -> None:
        if int(self.depth) != self.depth or self.depth < 0:
            raise LookaheadError(f"lookahead depth must be an integer >= 0, got {self.depth!r}")
        if int(self.rollouts) != self.rollouts or self.rollouts < 0:
            raise LookaheadError(f"lookahead rollouts must be an integer >= 0, got {self.rollouts!r}")
        if int(self.branches) != self.branches or self.branches < 0:
            raise LookaheadError(f"lookahead branches must be an integer >= 0, got {self.branches!r}")
        if not 0.0 <= float(self.terminal) <= 10.0:
            raise LookaheadError(f"lookahead terminal must be in [0, 10], got {self.terminal!r}")
        if int(self.targets) != self.targets or self.targets < 0:
            raise LookaheadError(f"lookahead targets must be an integer >= 0, got {self.targets!r}")
        if not 0.0 < float(self.gamma) <= 1.0:
            raise LookaheadError(f"lookahead gamma must be in (0, 1], got {self.gamma!r}")
        if self.budget_ms is not None and not float(self.budget_ms) > 0:
            raise LookaheadError(f"lookahead budget_ms must be > 0 (or None), got {self.budget_ms!r}")

    def draws(self, n_actions: int) -> int:
        """Uniforms drawn per decision: a fixed block, whatever the budget cuts."""
        return n_actions * self.rollouts * (self.depth + 1) + 2 * self.branches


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
def _adjacent_move(action_set, r, c, h, tr, tc, nav):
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
        d = _adjacent_move(action_set, r, c, h, tr, tc, nav)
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
    ``cand_action[c]`` (-1: none) at that step, then the continuation ``cand_row[c]`` (see :func:`_own_move`). Teammates follow their plans (``plans[j, :plan_len[j]]``, the
    next cells from their current step) then θ's argmax. Step k = 0 is the rest of the current step (own move,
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
                        dj = _adjacent_move(action_set, pr, pc, ph, tr, tc, nav)
                        if dj >= 0:
                            pr, pc, ph, moved = tr, tc, dj, True
                    if not moved:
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


@njit(cache=True)
def target_paths(
    prior_sat: np.ndarray,
    fen: np.ndarray,
    nav: np.ndarray,
    r0: int,
    c0: int,
    eight: bool,
    radius: int,
    stride: int,
    reach: int,
    gamma: float,
    dist: np.ndarray,
    queue: np.ndarray,
    paths: np.ndarray,
    lens: np.ndarray,
) -> int:
    """Shortest water paths to the ``len(lens)`` best *targets* within ``reach`` moves; returns how many.

    A target is a lattice cell (every ``stride``-th row and column) scored by the current belief mass in the
    (2 radius + 1)^2 window around it, discounted by ``gamma**distance``; targets closer than 2 radius + 1
    (Chebyshev) to a better one are skipped, so they lie in different places. Paths (own cells after the
    start, the target last) come from a breadth-first search over navigable cells (8-connected with
    ``eight``), written into ``paths[q, :lens[q]]``.
    """
    hh = nav.shape[0]
    ww = nav.shape[1]
    dist[:, :] = -1
    dist[r0, c0] = 0
    head = 0
    tail = 0
    queue[tail, 0] = r0
    queue[tail, 1] = c0
    tail += 1
    nd = 8 if eight else 4
    while head < tail:
        r = queue[head, 0]
        c = queue[head, 1]
        head += 1
        d = dist[r, c]
        if d >= reach:
            continue
        for q in range(nd):
            h = q if eight else 2 * q
            rr = r + HEADING_DR[h]
            cc = c + HEADING_DC[h]
            if 0 <= rr < hh and 0 <= cc < ww and nav[rr, cc] and dist[rr, cc] < 0:
                dist[rr, cc] = d + 1
                queue[tail, 0] = rr
                queue[tail, 1] = cc
                tail += 1
    n_lat_r = (hh + stride - 1) // stride
    n_lat_c = (ww + stride - 1) // stride
    score = np.full(n_lat_r * n_lat_c, -1.0)
    for i in range(n_lat_r):
        r = i * stride + stride // 2
        if r >= hh:
            r = hh - 1
        r_lo = max(r - radius, 0)
        r_hi = min(r + radius + 1, hh)
        for j in range(n_lat_c):
            c = j * stride + stride // 2
            if c >= ww:
                c = ww - 1
            d = dist[r, c]
            if d < 1:
                continue
            c_lo = max(c - radius, 0)
            c_hi = min(c + radius + 1, ww)
            mass = (prior_sat[r_hi, c_hi] - prior_sat[r_lo, c_hi] - prior_sat[r_hi, c_lo] + prior_sat[r_lo, c_lo])
            mass -= (fen_prefix(fen, r_hi, c_hi) - fen_prefix(fen, r_lo, c_hi) - fen_prefix(fen, r_hi, c_lo)
                     + fen_prefix(fen, r_lo, c_lo))
            if mass > 1e-12:
                score[i * n_lat_c + j] = mass * gamma ** d
    n = 0
    width = paths.shape[1]
    for _q in range(lens.shape[0]):
        best = int(np.argmax(score))
        if score[best] <= 0.0:
            break
        bi = best // n_lat_c
        bj = best % n_lat_c
        tr = min(bi * stride + stride // 2, hh - 1)
        tc = min(bj * stride + stride // 2, ww - 1)
        sup = (2 * radius + 1 + stride - 1) // stride
        for i in range(max(bi - sup, 0), min(bi + sup + 1, n_lat_r)):
            for j in range(max(bj - sup, 0), min(bj + sup + 1, n_lat_c)):
                score[i * n_lat_c + j] = -1.0
        d = dist[tr, tc]
        length = min(d, width)
        r = tr
        c = tc
        k = d
        while k > 0:  # walk back down the distance field; keep the first ``width`` cells of the path
            if k <= width:
                paths[n, k - 1, 0] = r
                paths[n, k - 1, 1] = c
            for h8 in range(nd):
                h = h8 if eight else 2 * h8
                rr = r - HEADING_DR[h]
                cc = c - HEADING_DC[h]
                if 0 <= rr < hh and 0 <= cc < ww and dist[rr, cc] == k - 1:
                    r = rr
                    c = cc
                    break
            k -= 1
        lens[n] = length
        n += 1
    return n


class TeamView(Protocol):
    """What a lookahead boat knows of its team right now (the coordination model's belief of it)."""

    def team_state(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """(cells (K, 2), headings (K,), active (K,) bool, plans (K, L, 2), plan lengths (K,), path index of
        ``index``'s last cell). Plans hold each teammate's next cells from its current step on."""
        ...


class LookaheadBrain(PolicyBrain):
    """A policy boat that picks its move by θ rollouts (module docstring); the same belief rules as PolicyBrain.

    The best candidate's first move is taken and its continuation becomes the incumbent plan — a "fortified"
    rollout: the plan can only be replaced by a better-scoring one, never silently dropped, and the branches
    search around it. ``team`` gives the teammates' believed positions and plans (None: the boat plans
    alone); ``horizon`` clips rollouts at the end of the mission.
    """

    def __init__(
        self,
        *seat: Any,
        config: LookaheadConfig | None = None,
        team: TeamView | None = None,
        horizon: int | None = None,
    ) -> None:
        """``seat``: PolicyBrain's (grid, index, start, rng, policy, belief, heading); θ sampling never enters."""
        super().__init__(*seat)
        grid, policy = self.grid, self.policy
        assert isinstance(policy, Policy), "a lookahead boat rolls θ out: it needs a Policy"
        self.config = cfg = config if config is not None else LookaheadConfig()
        self.team = team
        self.horizon = horizon
        self.samples = 0  # own samples (path index + 1) when planning alone
        self.plan: list[Cell] = []  # incumbent: the next cells from the current one on
        self.last_scores: np.ndarray | None = None  # per candidate, for inspection
        # decisions the wall-clock budget cut short: each may differ from what teammates predict of this boat,
        # so a mission that differs from the core's shows here why (status, /diagnostics, report)
        self.decisions_cut = 0
        na = policy.n_actions
        # candidate table: incumbent | θ argmax per move | best-neighbour per move | branches | targets | sampled
        nv = na if cfg.value_rollouts else 0
        self._o_branch = 1 + na + nv
        self._o_target = self._o_branch + cfg.branches
        self._o_sample = self._o_target + cfg.targets
        self._n_cand = self._o_sample + na * cfg.rollouts
        self._feats = np.empty(policy.layout.n_features())
        self._traj = np.empty((self._n_cand, cfg.depth + 1, 2), dtype=np.int64)
        self._out = np.empty(self._n_cand)
        self._logs: tuple[np.ndarray, ...] = (np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0))
        self._plans = np.zeros((self._n_cand, cfg.depth + 1, 2), dtype=np.int64)  # own plan per candidate
        self._plan_len = np.zeros(self._n_cand, dtype=np.int64)
        self._dist = np.empty(grid.shape, dtype=np.int64)  # target search scratch
        self._queue = np.empty((grid.shape[0] * grid.shape[1], 2), dtype=np.int64)
        side = max(grid.shape)
        self._stride = max(1, round(side / 64))
        self._radius = max(3, self._stride)
        self._window = max(4, side // 8)  # terminal value window: an eighth of the map side each way
        # the fixed part of the table (branches and targets are filled per decision)
        self._prefix = np.zeros(self._n_cand, dtype=np.int64)
        self._action = np.full(self._n_cand, -1, dtype=np.int64)
        self._row = np.full(self._n_cand, ROW_THETA, dtype=np.int64)
        self._action[1:1 + na] = np.arange(na)
        self._action[1 + na: 1 + na + nv] = np.arange(nv)
        self._row[1 + na: 1 + na + nv] = ROW_VALUE
        base = self._o_sample
        for r in range(cfg.rollouts):
            for a in range(na):
                self._action[base + r * na + a] = a
                self._row[base + r * na + a] = r * na + a

    def draws_per_decision(self) -> int:
        return self.config.draws(self.policy.n_actions)

    def sample(self, cell: Cell, heading: int) -> float:
        self.samples += 1
        if self.plan and self.plan[0] == cell:
            self.plan = self.plan[1:]
        elif self.samples > 1:
            self.plan = []  # moved somewhere the plan did not say: plan afresh
        return super().sample(cell, heading)

    def rebase(self, grid: Grid, cleared: np.ndarray) -> None:
        super().rebase(grid, cleared)
        self.plan = []

    def _team(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        if self.team is not None:
            return self.team.team_state(self.index)
        cells = np.array([self.cell], dtype=np.int64)
        heads = np.array([self.heading], dtype=np.int64)
        return (cells, heads, np.ones(1, np.bool_), np.zeros((1, 0, 2), np.int64), np.zeros(1, np.int64),
                self.samples - 1)

    def propose(self) -> tuple[Cell, int] | None:
        cfg, pol, b = self.config, self.policy, self.belief
        cells, heads, active, plans, plan_len, step = self._team()
        me = self.index if self.team is not None else 0
        na = pol.n_actions
        uni = self.rng.random((na * cfg.rollouts, cfg.depth + 1))
        pick = self.rng.random((cfg.branches, 2))
        depth = cfg.depth
        if self.horizon is not None:
            depth = max(0, min(depth, int(self.horizon) - (step + 1)))
        cells[me] = self.cell
        heads[me] = pol._heading(self.heading)
        own = np.array(self.plan[: depth + 1], dtype=np.int64).reshape(-1, 2)
        lens = plan_len.copy()
        lens[me] = 0
        no = len(own)
        ob, nb = self._o_branch, self._o_target
        self._plan_len[:] = 0
        self._plans[0, :no] = own
        self._plans[ob: nb, :no] = own
        self._plan_len[0] = self._prefix[0] = no
        self._plan_len[ob: nb] = no
        for q in range(cfg.branches):  # a branch needs an incumbent of 2+ cells; otherwise it repeats a move
            self._prefix[ob + q] = 1 + int(pick[q, 0] * (no - 1)) if no > 1 else 0
            self._action[ob + q] = int(pick[q, 1] * na)
        half = (cfg.targets + 1) // 2
        for lo, hi, radius in ((nb, nb + half, self._radius), (nb + half, nb + cfg.targets, self._window)):
            if hi > lo:  # hotspots (small windows) and rich regions (large ones)
                found = target_paths(
                    b._prior_sat, b._fen, b._nav, self.cell[0], self.cell[1], pol.action_set_code == 1, radius,
                    self._stride, max(depth, 1), float(cfg.gamma), self._dist, self._queue,
                    self._plans[lo:hi, : depth + 1], self._plan_len[lo:hi],
                )
                self._plan_len[lo + found: hi] = 0
        self._prefix[nb: nb + cfg.targets] = self._plan_len[nb: nb + cfg.targets]
        n = self._n_cand
        g = float(cfg.gamma)  # discounted number of mission steps after the rollout's end
        if self.horizon is None:
            steps_left = 1.0 / (1.0 - g) if g < 1.0 else 0.0
        else:
            left = max(0, int(self.horizon) - (step + 1) - depth)
            steps_left = (1.0 - g**left) / (1.0 - g) if g < 1.0 else float(left)
        tail = float(cfg.terminal) * steps_left
        t0 = time.perf_counter()
        done = 0
        while done < n:  # chunks: incumbent and one rollout per move first, then branches, targets, sampled
            nxt = n if cfg.budget_ms is None else min(n, done + (self._o_branch if done == 0 else na))
            evaluate_candidates(
                b._prior_sat, b._nav_sat, b._fen, b._values, b._nav, pol.layout.levels, pol.layout.groups, b.scale,
                pol._theta2d, pol.perm, pol.action_set_code, pol.shared, cells, heads, active, plans, lens, me,
                depth, self._plans[done:nxt], self._plan_len[done:nxt], self._prefix[done:nxt], self._action[done:nxt], self._row[done:nxt], uni,
                float(cfg.gamma), self._feats, *self._undo_log((depth + 1) * len(cells) + 1, b._fen.shape),
                tail, self._window, self._traj[done:nxt], self._out[done:nxt],
            )
            done = nxt
            if cfg.budget_ms is not None and 1000.0 * (time.perf_counter() - t0) >= cfg.budget_ms:
                break
        if done < n:
            self.decisions_cut += 1
        scores = self._out[:done]
        self.last_scores = scores.copy()
        if not np.isfinite(scores).any():
            self.plan = []
            return None
        best = int(np.argmax(scores))  # first maximum: the incumbent, then the lowest action, wins ties
        self.plan = [(int(r), int(c)) for r, c in self._traj[best, : depth + 1]]  # sample() pops the first
        first = self.plan[0]
        d = int(_adjacent_move(pol.action_set_code, self.cell[0], self.cell[1], int(heads[me]), first[0], first[1],
                               b._nav))
        return first, d

    def _undo_log(self, cap: int, fen_shape: tuple[int, ...]) -> tuple[np.ndarray, ...]:
        """Undo logs of one rollout: the cells it zeroes (at most one per boat and step) and the Fenwick
        entries they change (at most log2(H+1) * log2(W+1) each)."""
        if len(self._logs[2]) < cap:
            per = int(fen_shape[0]).bit_length() * int(fen_shape[1]).bit_length()
            self._logs = (np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap),
                          np.empty(cap * per, np.int64), np.empty(cap * per, np.int64), np.empty(cap * per))
        return self._logs
