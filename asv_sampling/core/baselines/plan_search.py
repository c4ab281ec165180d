"""Offline improvement of a team's plan: large-neighbourhood search over K walks, certified by the evaluator.

Why: the upper bounds (``baselines.lagrangian``) are only as informative as the best *feasible* team found next
to them; the online teams (``lookahead`` & co.) decide step by step under a model and sit 2-4 % below the optimum
on small instances, and the MILP (``baselines.optimum``) cannot run at 64² x 400. This module takes one or more
teams' paths and improves them offline, so that ``optimum in [searched reward, bound]`` is an honest bracket.

Method (large-neighbourhood search with a seeded random choice of neighbourhoods; why: a window of one walk can be
re-planned *exactly* for its marginal value by a small dynamic programme, while the whole team problem is the
9-million-variable MILP). Each step picks a boat i and a window of its walk and re-plans the window with the
rest of the team fixed:

- every cell c gets ``e(c)``, the earliest index at which the rest of the team (the other boats, and boat i
  outside the window) enters it; entering c at index t inside the window then adds ``v(c) (gamma**t -
  gamma**e(c))`` when t < e(c) and nothing otherwise: the exact *marginal* team gain of that single entry;
- a longest-path dynamic programme over the time-expanded grid (moves of the action set, or a wait, which enters
  nothing; only the cells a walk of that length between those ends can touch) finds the window's best walk for
  these gains, O(window x cells x moves). Three shapes of window: both ends fixed (8..30 steps: the rest of the walk is
  untouched), an open end at the horizon (re-route the tail, 10..60 steps), and a *splice* that reaches the
  window's end cell in fewer or more steps than before (6..40 steps, +-50 %), shifting the rest of the walk earlier
  (the freed steps at the end become an open tail, planned too) or later (its end is cut);
- a compound *exchange* for what no single boat's window can do (two boats trading hotspots: each one's walk is
  already the best answer to the other's): boat i re-plans a window barred from the cells it enters there now,
  every other boat re-plans the same indices against that, then boat i again, unbarred; the three together are
  kept if the team pays more. On the 6x6 instances of ``bench_bound.py --parts exact`` lookahead is such an
  equilibrium (0.957 of the optimum) and the single-boat windows could not move it; with the exchange the search
  reached 0.998 and 1.000 of the optimum;
- the programme may count a cell twice inside the window (a walk cannot remember where it has been). Two
  remedies: its state carries the direction of the last move, so a walk never steps straight back (shuttling
  between two cells would otherwise pay at every step), and a few repair rounds re-solve it charging every
  re-entry of a cell the last walk entered twice what its first entry paid (a Lagrangian repair of the window);
- every candidate team is scored exactly (the first-visit rule of ``metrics.evaluate_paths``: time-major, then
  boat index; a wait is not an entry). The inner loop uses a compiled copy of that rule for speed (microseconds a
  team); the result's reward is ``evaluate_paths`` of the final team, and :func:`search_team` raises if the two
  ever differ (and the tests compare them).

Acceptance: a hill climb (the default: ``temperature=0``): a team is kept only if it pays more. After a
hill-climbing scout of every seed team (``SCOUT_SHARE`` of the budget, equal shares) the leader gets the rest.
Optionally annealed: a worse team is accepted with probability exp(change / T) and the programme's cell values are
jittered by a share ``NOISE x T`` so that it proposes other fills, T falling linearly from ``temperature`` (relative
to the seed's reward) to 0; the best team seen is returned. Chosen on held-out MoG fields 2 and 3 (not the
benchmark's 5-7; 40 000 windows from lookahead, an earlier version of the windows without the exchange): the hill
climb gained +2.9 % and +2.5 %, annealing from 3e-5 the same, from 3e-4 +2.8 / +2.2 %, from 1e-3 and 3e-3 less
(+2.2 %, +0.7 % on field 2: the team drifts away and does not come back in time).

Deterministic for a given ``seed`` and ``iterations``; ``time_limit`` (s) is an extra cap that makes the result
depend on the machine's speed.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..grid import Grid
from ..metrics import evaluate_paths
from . import BaselineError, check_gamma
from .lagrangian import MOVES, TimeGraph

NEVER = np.iinfo(np.int64).max // 4  # "no entry" index
DEFAULT_ITERATIONS = 20_000
FIXED_WINDOW = (8, 30)  # steps of a window with both ends fixed
OPEN_WINDOW = (10, 60)  # steps of a re-routed tail
SPLICE_WINDOW = (6, 40)  # steps of a spliced segment
REPAIR_ROUNDS = 4  # re-solves of a window, charging re-entries of the cells the last walk entered twice
LONG_REPAIR_ROUNDS = 10  # the same for windows above 40 steps (they loop more)
REPAIR_STEP = 1.0  # the charge on a re-entry, x what the walk's first entry of that cell paid
NOISE = 100.0  # annealing: cell-value jitter (a share of v) per unit of relative temperature
SCOUT_SHARE = 0.25  # of the iterations: a hill climb of every seed team before the best one is annealed
SHAPE_WEIGHTS = (0.5, 0.1, 0.3, 0.1)  # fixed, open tail, splice, exchange
FORBID = 1e3  # the exchange's bar on a cell: a price of FORBID x its value


@dataclass
class SearchedTeam:
    """The best team found: ``paths`` ((H + 1, 2) cells per boat), ``reward`` (``evaluate_paths``' discounted
    reward of it), the seed teams' rewards and what the search did."""

    paths: list[np.ndarray]
    reward: float
    seed_rewards: list[float]
    best_seed: int  # index of the seed team the result grew from
    iterations: int
    accepted: int
    wall_s: float
    cpu_s: float
    history: list[tuple[int, float]] = field(default_factory=list)  # (iteration, reward) at each improvement


# --- compiled kernels --------------------------------------------------------------------------------------------
@njit(cache=True)
def _team_reward(paths: np.ndarray, v: np.ndarray, w: np.ndarray, first: np.ndarray) -> float:
    """The first-visit discounted reward of ``paths`` (K, H + 1) compact ids: evaluate_paths' rule."""
    k, n = paths.shape
    first[:] = NEVER
    total = 0.0
    for t in range(n):
        for b in range(k):
            c = paths[b, t]
            if t > 0 and paths[b, t - 1] == c:
                continue  # a wait enters nothing
            if first[c] == NEVER:
                first[c] = t
                total += w[t] * v[c]
    return total


@njit(cache=True)
def _rest_entries(paths: np.ndarray, boat: int, t1: int, t2: int, e: np.ndarray) -> None:
    """e[c] = earliest index the team enters c, leaving out boat ``boat``'s indices t1 < t < t2."""
    k, n = paths.shape
    e[:] = NEVER
    for b in range(k):
        for t in range(n):
            if b == boat and t1 < t < t2:
                continue
            c = paths[b, t]
            if t > 0 and paths[b, t - 1] == c:
                continue
            if t < e[c]:
                e[c] = t


@njit(cache=True)
def _window_dp(ids: np.ndarray, loc: np.ndarray, nbr: np.ndarray, deg: np.ndarray, ndir: np.ndarray,
               opposite: np.ndarray, v: np.ndarray, w: np.ndarray, e: np.ndarray, price: np.ndarray,
               late: np.ndarray, src: int, t1: int, steps: int, waits: bool, val: np.ndarray,
               back: np.ndarray) -> None:
    """Forward longest paths from ``src`` (compact id) at index t1 over the cells ``ids`` (``loc``: compact id ->
    position in ids, -1 outside), the state being (cell, direction of the last move; D = none yet): a walk never
    steps straight back (waits keep the direction), so it cannot pay twice by shuttling between two cells.
    val[s, j, d] = the best gain of s steps ending at ids[j] having last moved in d; back[s, j, d] = the previous
    state as position * (D + 1) + direction. Entering c at step s (index t = t1 + s) pays v (w[t] - w[e]) when
    t < e[c], less ``price[c]`` and ``late[s, c]`` (the repair's charge on entering c again after an earlier entry)."""
    n = len(ids)
    nd = val.shape[2]
    none = nd - 1
    val[0, :n, :] = -np.inf
    val[0, loc[src], none] = 0.0
    # per cell of the previous step: its best and second-best direction states (a move may use any but one)
    b1 = np.empty(n)
    b2 = np.empty(n)
    d1 = np.empty(n, dtype=np.int64)
    d2 = np.empty(n, dtype=np.int64)
    for s in range(1, steps + 1):
        t = t1 + s
        wt = w[t]
        for j in range(n):
            x1, x2, y1, y2 = -np.inf, -np.inf, -1, -1
            for d in range(nd):
                x = val[s - 1, j, d]
                if x > x1:
                    x2, y2 = x1, y1
                    x1, y1 = x, d
                elif x > x2:
                    x2, y2 = x, d
            b1[j], b2[j], d1[j], d2[j] = x1, x2, y1, y2
        for j in range(n):
            c = ids[j]
            for d in range(nd):
                val[s, j, d] = -np.inf
                back[s, j, d] = -1
            if waits or deg[c] == 0:
                for d in range(nd):
                    x = val[s - 1, j, d]
                    if x > -np.inf:
                        val[s, j, d] = x
                        back[s, j, d] = j * nd + d
            ec = e[c]
            g = -price[c] - late[s, c]
            if t < ec:
                g += v[c] * (wt - (w[ec] if ec < len(w) else 0.0))
            for kk in range(deg[c]):
                p = loc[nbr[c, kk]]
                if p < 0:
                    continue
                k = opposite[ndir[c, kk]]  # the direction of the move p -> c
                # p's state entered from c (direction opposite[k]) would step straight back: the next best
                x, dp = (b1[p], d1[p]) if d1[p] != opposite[k] else (b2[p], d2[p])
                if x > -np.inf and x + g > val[s, j, k]:
                    val[s, j, k] = x + g
                    back[s, j, k] = p * nd + dp


@njit(cache=True)
def _backtrack(ids: np.ndarray, back: np.ndarray, end: int, steps: int, out: np.ndarray) -> None:
    """out[0..steps] = the walk (compact ids) ending at state ``end`` (position * (D + 1) + direction)."""
    nd = back.shape[2]
    state = end
    for s in range(steps, -1, -1):
        out[s] = ids[state // nd]
        if s > 0:
            state = back[s, state // nd, state % nd]


# --- the search --------------------------------------------------------------------------------------------------
def _directions(graph: TimeGraph) -> tuple[np.ndarray, np.ndarray]:
    """Per neighbour slot the direction index of the move c -> nbr[c, k] (``TimeGraph.direction``), and each
    direction's opposite."""
    dirs = [tuple(x) for x in MOVES["four" if graph.nbr.shape[1] == 4 else "eight"]]
    opposite = np.array([dirs.index((-dr, -dc)) for dr, dc in dirs], dtype=np.int64)
    return graph.direction, opposite


class _Search:
    """One hill climb from one seed team (compact ids), with preallocated tables."""

    def __init__(self, graph: TimeGraph, v: np.ndarray, w: np.ndarray, paths: np.ndarray, waits: bool,
                 rng: np.random.Generator):
        self.g, self.v, self.w, self.waits, self.rng = graph, v, w, waits, rng
        self.paths = paths.copy()
        self.k, n = paths.shape
        self.h = n - 1
        m = len(v)
        self.first = np.empty(m, dtype=np.int64)
        self.e = np.empty(m, dtype=np.int64)
        self.zero = np.zeros(m)
        self.loc = np.full(m, -1, dtype=np.int64)
        span = min(self.h, max(FIXED_WINDOW[1], OPEN_WINDOW[1], SPLICE_WINDOW[1] * 3 // 2)) + 1
        self.ndir, self.opposite = _directions(graph)
        nd = len(self.opposite) + 1
        self.val = np.empty((span + 1, m, nd))
        self.late = np.zeros((span + 1, m))
        self.back = np.empty((span + 1, m, nd), dtype=np.int64)
        self.walk = np.empty(span + 1, dtype=np.int64)
        self.reward = _team_reward(self.paths, v, w, self.first)
        self.best_reward, self.best_paths = self.reward, self.paths.copy()
        self.temperature = 0.0
        self.noise = 0.0

    def _solve(self, paths: np.ndarray, boat: int, t1: int, steps: int, t2: int, end: int | None,
               forbid: np.ndarray | None = None) -> list[np.ndarray]:
        """Candidate walks for boat's indices t1..t1 + steps (ending at ``end``, or anywhere when None), the rest
        judged without boat's indices in (t1, t2); each repair round charges re-entries of the cells the last walk
        entered twice, and ``forbid`` bars cells (the exchange)."""
        _rest_entries(paths, boat, t1, t2, self.e)
        src = int(paths[boat, t1])
        if end is not None and np.abs(self.g.cells[src] - self.g.cells[end]).sum() > steps:
            return []  # too far for the splice's length
        ids = self._box(src, src if end is None else end, steps, end is None)
        n = len(ids)
        self.loc[ids] = np.arange(n)
        price = self.zero.copy()
        if self.noise > 0.0:  # annealing: jitter the cell values so the programme proposes other fills
            price[ids] = self.noise * self.v[ids] * self.w[t1] * self.rng.uniform(-1.0, 1.0, n)
        if forbid is not None:
            price[forbid] += FORBID * self.v[forbid]
        charged: list[np.ndarray] = []
        out: list[np.ndarray] = []
        for _ in range(REPAIR_ROUNDS if steps <= 40 else LONG_REPAIR_ROUNDS):
            _window_dp(ids, self.loc, self.g.nbr, self.g.deg, self.ndir, self.opposite, self.v, self.w, self.e,
                       price, self.late, src, t1, steps, self.waits, self.val, self.back)
            nd = self.val.shape[2]
            row = self.val[steps, :n].ravel() if end is None else self.val[steps, int(self.loc[end])]
            last = int(np.argmax(row))
            if not np.isfinite(row[last]):
                break
            _backtrack(ids, self.back, last if end is None else int(self.loc[end]) * nd + last, steps, self.walk)
            walk = self.walk[: steps + 1].copy()
            out.append(walk)
            moved = np.flatnonzero(np.r_[False, walk[1:] != walk[:-1]])
            cells, first, counts = np.unique(walk[moved], return_index=True, return_counts=True)
            twice = counts > 1
            if not twice.any():
                break
            # re-entering a cell after the walk's first entry is charged what that first entry paid (at most)
            for c, s1 in zip(cells[twice], moved[first[twice]], strict=True):
                self.late[s1 + 1: steps + 1, c] += REPAIR_STEP * self.v[c] * self.w[t1 + s1]
            charged.append(cells[twice])
        for cells in charged:
            self.late[:, cells] = 0.0
        self.loc[ids] = -1
        return out

    def _window(self, paths: np.ndarray, boat: int, t1: int, t2: int, forbid: np.ndarray | None = None) -> None:
        """Re-plan boat's indices t1..t2 in ``paths`` in place (fixed ends, or an open end at the horizon): the
        exactly best-scoring candidate of the programme, kept even if worse (a step of a compound move)."""
        end = None if t2 == self.h else int(paths[boat, t2])
        best, best_r = None, -np.inf
        for walk in self._solve(paths, boat, t1, t2 - t1, t2 if end is not None else self.h + 1, end, forbid):
            cand = paths[boat].copy()
            cand[t1: t2 + 1] = walk
            trial = paths.copy()
            trial[boat] = cand
            r = _team_reward(trial, self.v, self.w, self.first)
            if r > best_r:
                best, best_r = cand, r
        if best is not None:
            paths[boat] = best

    def _exchange(self, boat: int, t1: int, steps: int) -> bool:
        """A compound move one boat's window cannot make (two boats trading hotspots): ``boat`` re-plans its window
        barred from the cells it enters there now, every other boat then re-plans the same indices, then ``boat``
        again, unbarred; kept if the team pays more (a window that reaches the horizon has an open end)."""
        t2 = t1 + steps if t1 + steps < self.h or self.rng.random() < 0.5 else self.h
        trial = self.paths.copy()
        seg = trial[boat, t1: t2 + 1]
        taken = np.unique(seg[1:][seg[1:] != seg[:-1]])
        self._window(trial, boat, t1, t2, forbid=taken)
        for b in range(self.k):
            if b != boat:
                self._window(trial, b, t1, t2)
        self._window(trial, boat, t1, t2)
        return self._accept_best_team(trial)

    def _accept_best_team(self, trial: np.ndarray) -> bool:
        r = _team_reward(trial, self.v, self.w, self.first)
        if r > self.best_reward + 1e-12 * max(1.0, abs(self.best_reward)):
            self.paths, self.reward = trial, r
            self.best_reward, self.best_paths = r, trial.copy()
            return True
        return False

    def _box(self, src: int, end: int, steps: int, open_end: bool) -> np.ndarray:
        """Compact ids of the cells a window can touch: within ``steps`` moves of src, and for a fixed end, on a
        walk of ``steps`` moves from src to end (|src - x| + |x - end| <= steps bounds x to a rectangle)."""
        (ra, ca), (rb, cb) = self.g.cells[src], self.g.cells[end]
        slack = steps if open_end else (steps - abs(ra - rb) - abs(ca - cb)) // 2
        h, w = self.g.index.shape
        r0, r1 = max(min(ra, rb) - slack, 0), min(max(ra, rb) + slack, h - 1)
        c0, c1 = max(min(ca, cb) - slack, 0), min(max(ca, cb) + slack, w - 1)
        block = self.g.index[r0: r1 + 1, c0: c1 + 1].ravel()
        return np.ascontiguousarray(block[block >= 0])

    def _score(self, boat: int, path: np.ndarray) -> float:
        cand = self.paths.copy()
        cand[boat] = path
        return _team_reward(cand, self.v, self.w, self.first)

    def _accept_best(self, boat: int, candidates: list[np.ndarray]) -> bool:
        """Move to the best candidate walk for ``boat`` (exact scores) if it pays more than the current team, or,
        annealing, with probability exp(change / temperature); the best team seen is kept apart."""
        best, best_r = None, -np.inf
        for path in candidates:
            r = self._score(boat, path)
            if r > best_r:
                best, best_r = path, r
        if best is None:
            return False
        eps = 1e-12 * max(1.0, abs(self.reward))
        if best_r <= self.reward + eps:
            if self.temperature <= 0.0 or best_r >= self.reward - eps:
                return False
            if self.rng.random() >= np.exp((best_r - self.reward) / self.temperature):
                return False
        self.paths[boat] = best
        self.reward = best_r
        if best_r > self.best_reward + eps:
            self.best_reward, self.best_paths = best_r, self.paths.copy()
            return True
        return False

    def step(self) -> bool:
        """One neighbourhood (a seeded random boat, shape and window): True if the team improved."""
        rng, h = self.rng, self.h
        if h < 1:
            return False
        boat = int(rng.integers(self.k))
        shape = int(rng.choice(len(SHAPE_WEIGHTS), p=SHAPE_WEIGHTS))
        old = self.paths[boat]
        cands: list[np.ndarray] = []
        if shape == 0:  # both ends fixed: the rest of the walk is untouched
            steps = int(rng.integers(min(FIXED_WINDOW[0], h), min(FIXED_WINDOW[1], h) + 1))
            t1 = int(rng.integers(0, h - steps + 1))
            for walk in self._solve(self.paths, boat, t1, steps, t1 + steps, int(old[t1 + steps])):
                new = old.copy()
                new[t1: t1 + steps + 1] = walk
                cands.append(new)
        elif shape == 1:  # an open tail: re-route the end of the walk
            steps = int(rng.integers(min(OPEN_WINDOW[0], h), min(OPEN_WINDOW[1], h) + 1))
            for walk in self._solve(self.paths, boat, h - steps, steps, h + 1, None):
                new = old.copy()
                new[h - steps:] = walk
                cands.append(new)
        elif shape == 3:  # exchange: boat leaves the cells it takes in a window, the others re-plan, boat again
            steps = int(rng.integers(min(FIXED_WINDOW[0], h), min(FIXED_WINDOW[1], h) + 1))
            return self._exchange(boat, int(rng.integers(0, h - steps + 1)), steps)
        else:  # splice: reach old[t2] in d steps instead of t2 - t1; the rest of the walk shifts
            seg = int(rng.integers(min(SPLICE_WINDOW[0], h), min(SPLICE_WINDOW[1], h) + 1))
            t1 = int(rng.integers(0, h - seg + 1))
            t2 = t1 + seg
            d = int(rng.integers(max(1, seg - seg // 2), seg + seg // 2 + 1))
            if d == seg or t1 + d > h:
                return False
            for walk in self._solve(self.paths, boat, t1, d, t2, int(old[t2])):
                new = np.concatenate([old[:t1], walk, old[t2 + 1:]])[: h + 1]
                free = h + 1 - len(new)
                if free == 0:
                    cands.append(new)
                    continue
                # shortened: the freed steps at the end become an open tail, planned against the shifted team
                new = np.concatenate([new, np.full(free, new[-1])])
                trial = self.paths.copy()
                trial[boat] = new
                tails = self._solve(trial, boat, h - free, free, h + 1, None)
                cands.append(new)
                for tail in tails:
                    alt = new.copy()
                    alt[h - free:] = tail
                    cands.append(alt)
        return self._accept_best(boat, cands)


def _check_paths(grid: Grid, graph: TimeGraph, team: Sequence[np.ndarray], which: str, moves: str,
                 waits: bool) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """A seed team as (K, H + 1) compact ids and its starts; BaselineError naming the team, boat and index otherwise."""
    try:
        arrs = [np.asarray(p) for p in team]
    except (TypeError, ValueError):
        raise BaselineError(f"search_team: {which} must be a list of (H + 1, 2) paths") from None
    if not arrs:
        raise BaselineError(f"search_team: {which} has no paths")
    n = None
    out = []
    h, w = grid.shape
    for b, a in enumerate(arrs):
        if a.ndim != 2 or a.shape[1] != 2 or len(a) < 1 or not np.issubdtype(a.dtype, np.integer):
            raise BaselineError(f"search_team: {which}[{b}] must be an (H + 1, 2) integer array, got shape "
                                f"{a.shape} dtype {a.dtype}")
        if n is None:
            n = len(a)
        elif len(a) != n:
            raise BaselineError(f"search_team: {which}[{b}] has {len(a)} cells, boat 0 has {n}: one horizon")
        ok = (a[:, 0] >= 0) & (a[:, 0] < h) & (a[:, 1] >= 0) & (a[:, 1] < w)
        if not ok.all():
            t = int(np.argmin(ok))
            raise BaselineError(f"search_team: {which}[{b}] index {t} cell {tuple(a[t].tolist())} is outside the grid")
        ids = graph.index[a[:, 0], a[:, 1]]
        if (ids < 0).any():
            t = int(np.argmax(ids < 0))
            raise BaselineError(f"search_team: {which}[{b}] index {t} cell {tuple(a[t].tolist())} is not navigable")
        step = np.abs(np.diff(a, axis=0))
        legal = (step.sum(axis=1) <= 1) if moves == "four" else (step.max(axis=1) <= 1)
        if not waits:
            legal &= step.sum(axis=1) > 0
        if not legal.all():
            t = int(np.argmin(legal)) + 1
            raise BaselineError(f"search_team: {which}[{b}] index {t}: {tuple(a[t - 1].tolist())} -> "
                                f"{tuple(a[t].tolist())} is not a {moves!r} move{'' if waits else ' (waits off)'}")
        out.append(ids)
    starts = [tuple(a[0].tolist()) for a in arrs]
    return np.ascontiguousarray(np.stack(out)), starts


def search_team(
    grid: Grid,
    teams: Sequence[Sequence[np.ndarray]],
    gamma: float = 0.99,
    *,
    iterations: int = DEFAULT_ITERATIONS,
    seed: int = 0,
    moves: str = "four",
    waits: bool = True,
    time_limit: float | None = None,
    temperature: float = 0.0,
) -> SearchedTeam:
    """The best team found by improving each of ``teams`` (seed teams: lists of per-boat (H + 1, 2) paths, all
    from the same starts and horizon) with ``iterations`` neighbourhoods in all (module docstring).

    The result is never below the best seed team, keeps the seeds' starts and horizon, moves by ``moves``
    (``"four"``, or ``"eight"``) with waits where ``waits``, and its ``reward`` is ``evaluate_paths``'. Memory: per
    seed team two (62 x cells x 5) tables of the window programme, 20 MiB at 64 x 64. At 64 x 64, H = 400, 2 boats
    one window costs about 5 ms of CPU (bench_bound.py: 40 000 in 155-251 s).
    """
    t0, c0 = time.perf_counter(), time.process_time()
    gamma = check_gamma(gamma, "search_team")
    if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer) or iterations < 0:
        raise BaselineError(f"search_team: iterations must be an integer >= 0, got {iterations!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise BaselineError(f"search_team: seed must be an integer, got {seed!r}")
    if time_limit is not None and not (isinstance(time_limit, int | float) and time_limit > 0):
        raise BaselineError(f"search_team: time_limit must be a number of seconds > 0, got {time_limit!r}")
    if isinstance(temperature, bool) or not (isinstance(temperature, int | float) and temperature >= 0):
        raise BaselineError(f"search_team: temperature must be a number >= 0, got {temperature!r}")
    if not isinstance(waits, bool):
        raise BaselineError(f"search_team: waits must be True or False, got {waits!r}")
    graph = TimeGraph.build(grid.navigable, moves)  # names a bad ``moves``
    if isinstance(teams, np.ndarray) and teams.ndim == 2:
        raise BaselineError("search_team: teams must be a list of teams (each a list of paths), got one path")
    teams = list(teams)
    if not teams:
        raise BaselineError("search_team: teams is empty; give at least one seed team")
    seeds, starts0 = [], None
    for j, team in enumerate(teams):
        ids, starts = _check_paths(grid, graph, team, f"teams[{j}]", moves, waits)
        if starts0 is None:
            starts0, shape0 = starts, ids.shape
        elif ids.shape != shape0 or starts != starts0:
            raise BaselineError(f"search_team: teams[{j}] has starts {starts} and {ids.shape[0]} boats x "
                                f"{ids.shape[1] - 1} steps; teams[0] has {starts0}, {shape0[0]} x {shape0[1] - 1}")
        seeds.append(ids)
    v = np.ascontiguousarray(grid.scores[graph.cells[:, 0], graph.cells[:, 1]], dtype=np.float64)
    w = float(gamma) ** np.arange(shape0[1], dtype=np.float64)
    rng_root = np.random.default_rng([int(seed), 20])
    climbs = [_Search(graph, v, w, ids, waits, np.random.default_rng(rng_root.integers(2**63)))
              for ids in seeds]
    seed_rewards = [c.reward for c in climbs]
    # phase 1: a hill climb of every seed team (SCOUT_SHARE of the budget, equally); phase 2: the rest anneals the
    # leader from its best team, the temperature falling linearly to 0 (a pure hill climb at temperature 0)
    n_scout = int(iterations * SCOUT_SHARE) if len(climbs) > 1 else 0
    plan = [(j, n_scout // len(climbs) + (1 if j < n_scout % len(climbs) else 0)) for j in range(len(climbs))]
    plan.append((-1, int(iterations) - n_scout))
    done = accepted = 0
    best_j = int(np.argmax(seed_rewards))
    history: list[tuple[int, float]] = []
    for j, count in plan:
        annealing = j < 0
        if annealing:
            j = best_j
            climbs[j].paths, climbs[j].reward = climbs[j].best_paths.copy(), climbs[j].best_reward
        climb = climbs[j]
        for it in range(count):
            if time_limit is not None and time.perf_counter() - t0 > time_limit:
                break
            done += 1
            heat = temperature * (1.0 - it / count) if annealing else 0.0
            climb.temperature, climb.noise = heat * seed_rewards[j], heat * NOISE

            if climb.step():
                accepted += 1
                if climb.best_reward > climbs[best_j].best_reward or j == best_j:
                    best_j = j
                    history.append((done, float(climb.best_reward)))
    best = climbs[best_j]
    paths = [graph.cells[best.best_paths[b]].astype(np.int64) for b in range(best.k)]
    reward = float(evaluate_paths(grid, paths, gamma)["discounted_reward"])
    if abs(reward - best.best_reward) > 1e-9 * max(1.0, abs(reward)):
        raise AssertionError(f"search_team: compiled reward {best.best_reward!r} != evaluate_paths {reward!r}")
    return SearchedTeam(paths=paths, reward=reward, seed_rewards=seed_rewards, best_seed=best_j, iterations=done,
                        accepted=accepted, wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0,
                        history=history)
