"""A Lagrangian upper bound on the discounted team reward: the time-expanded first-visit LP, tightened below it.

The problem (metrics.py): K boats walk from their start cells over the navigable grid for H steps; a cell pays
``gamma**t * v(c)`` at the first index t any boat enters it. Exact form on the time-expanded graph: boat i collects
``z[i, c, t]`` in {0, 1} only where it enters c at t, and every cell is collected at most once over all boats and
times, ``sum_{i,t} z[i, c, t] <= 1``. Relax that coupling with a multiplier ``lam[c] >= 0`` per cell. For any lam,
every feasible team's reward is at most::

    L(lam) = sum_c lam[c] + sum_i P_i(lam),   P_i(lam) = max over walks of boat i of sum_t max(0, gamma**t v(c_t) - lam[c_t])

(a walk may now collect a cell at every entry: dropping the coupling only enlarges the feasible set). ``P_i`` is a
longest-path dynamic programme over the time-expanded grid, backwards from t = H, O(H x cells x moves): exact, so
**every lam gives a valid bound**, and the smallest is the LP relaxation's optimum (the subproblem has integral
vertices). A walk may also stay in place at any step (``waits``), collecting nothing: the evaluator accepts such
paths (a finished offline plan waits, a failed boat stays), so the bound covers them too. ``moves="eight"`` lets a
walk step diagonally as well: a valid bound for the heading-constrained action set (its moves are a subset).
Start cells pay at t = 0 whatever the team does: they are a constant and drop out of the programme.

**The memory programme** (``memory=True``, the default) tightens the subproblem below the LP: a walk collects
nothing when it steps straight back to the cell it came from (c -> d -> c, with or without waits at d). No real
boat collects there (it was at c two moves before, so c is already taken), so every feasible team is still a
feasible choice of walks and every lam still gives a valid bound; at each lam it is <= the plain ``P_i``. The state
is (cell, the move it came by), so one evaluation costs about the plain one times the moves (an exact DP again).
On 64 x 64 MoG fields the plain LP's argmax walks get 41-78 % of their value from such returns (a fluid share of
a boat bouncing between two high cells collects them again and again, so a hotspot costs it a fraction of the
boat's time); longer cycles (4-24 moves, looping within a hotspot) remain after it, and remembering the last 3 or 5
moves (every 4- or 6-cycle) gained < 0.1 % more there at 25 x / 600 x the cost, so it is not offered.

Finding a good lam: L is convex and piecewise linear. We minimise smoothed versions ``L_tau`` of the plain
programme (the max in the programme and in each collection replaced by tau * log-sum-exp, which only *raises* every
value, so ``L_tau >= L``) with L-BFGS-B over lam >= 0 for a decreasing sequence of tau, the gradient coming from a
forward pass of the soft policy's occupancies; then L itself (hard max) is evaluated at each tau's minimiser and the
smallest value kept (``plain``). From there, projected subgradient steps on the memory programme's L (Polyak steps
towards 10 % below the best value; after ``subgradient_patience`` steps without progress, back to the best point
with half the step; the subgradient is 1 - the argmax walks' collections per cell), keeping the smallest value seen (``lagrangian``). The reported bound is
``min(lagrangian, relaxation)`` with ``relaxation`` the assignment bound of ``baselines.bound`` (both valid), times
``1 + 1e-9`` against rounding.

Why this relaxation, and what it cannot do (docs/EXPERIMENTS.md, "Upper bounds"): even with the memory, the
relaxation lets a boat split into fractional walks that each collect a share of every cell they pass and loop back
later for another share; so the fluid boat pays little for the travel between hotspots, which is what real teams
lose most. A walk that collects each cell once (elementary: an orienteering problem per boat) would close most of
what remains on MoG fields; the exact optimum (``baselines.optimum``) shows the remaining gap on small instances.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit, prange
from scipy.optimize import minimize
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ..grid import Cell, Grid
from . import BaselineError, check_gamma, validate_starts
from .bound import upper_bound

STAY = -1  # a wait in the choice table
MOVES = {"four": ((1, 0), (0, 1), (-1, 0), (0, -1)),
         "eight": ((1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))}
DEFAULT_TAUS = (0.03, 0.01, 0.003, 0.001)  # smoothing temperatures, relative to the largest cell value
SAFETY = 1e-9  # relative margin against floating-point rounding


@dataclass(frozen=True)
class TimeGraph:
    """The navigable cells as a compact graph: ``cells[k]`` = (row, col), ``nbr[k, :deg[k]]`` = its successors."""

    cells: np.ndarray
    index: np.ndarray  # (H, W) -> compact id, -1 off water
    nbr: np.ndarray
    deg: np.ndarray
    rev: np.ndarray  # rev[k, j]: the slot of k among the successors of nbr[k, j] (the way back)
    direction: np.ndarray  # direction[k, j]: the index in MOVES[moves] of the move k -> nbr[k, j]

    @staticmethod
    def build(navigable: np.ndarray, moves: str = "four") -> TimeGraph:
        if moves not in MOVES:
            raise BaselineError(f"moves must be one of {', '.join(MOVES)}, got {moves!r}")
        nav = np.asarray(navigable, dtype=bool)
        h, w = nav.shape
        cells = np.argwhere(nav)
        index = np.full((h, w), -1, dtype=np.int64)
        index[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
        dirs = MOVES[moves]
        nbr = np.full((len(cells), len(dirs)), -1, dtype=np.int64)
        direction = np.full_like(nbr, -1)
        deg = np.zeros(len(cells), dtype=np.int64)
        for d, (dr, dc) in enumerate(dirs):
            r, c = cells[:, 0] + dr, cells[:, 1] + dc
            ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
            ok[ok] = nav[r[ok], c[ok]]
            k = np.flatnonzero(ok)
            nbr[k, deg[k]] = index[r[k], c[k]]
            direction[k, deg[k]] = d
            deg[k] += 1
        rev = np.full_like(nbr, -1)
        own = np.arange(len(cells))
        for j in range(len(dirs)):
            has = nbr[:, j] >= 0
            back = nbr[np.maximum(nbr[:, j], 0)] == own[:, None]  # the move sets are symmetric: one slot matches
            rev[has, j] = np.argmax(back[has], axis=1)
        return TimeGraph(cells, index, nbr, deg, rev, direction)


# --- the programmes (numba) --------------------------------------------------------------------------------------
def _hard_py(nbr, deg, v, lam, w, horizon, waits):
    """A[c] = the best reduced value of a walk from c at t = 0 (collecting c there)."""
    m = len(v)
    a = np.empty(m)
    b = np.zeros(m)
    a2 = np.empty(m)
    b2 = np.empty(m)
    for c in range(m):
        r = w[horizon] * v[c] - lam[c]
        a[c] = r if r > 0.0 else 0.0
    for t in range(horizon - 1, -1, -1):
        wt = w[t]
        for c in prange(m):
            best = b[c] if (waits or deg[c] == 0) else -1.0
            for k in range(deg[c]):
                x = a[nbr[c, k]]
                if x > best:
                    best = x
            b2[c] = best
            r = wt * v[c] - lam[c]
            a2[c] = best + (r if r > 0.0 else 0.0)
        a, a2 = a2, a
        b, b2 = b2, b
    return a


def _memory_py(nbr, deg, rev, v, lam, w, horizon, waits, start, choice):
    """The programme with a one-move memory: a walk collects nothing when it steps straight back to the cell it
    came from (c -> d -> c, waits in between or not), which no real boat collects either (it was there).

    State (c, j): at c, having come from ``nbr[c, j]``; the start has no previous cell (``vs``). Values exclude
    the collection at c itself. Returns V_0(start); ``choice[t, c, j]`` / ``choice[t, start, D]`` = the move
    taken (its slot, or STAY) for the argmax walk."""
    m, dmax = nbr.shape
    val = np.zeros((m, dmax))
    nxt = np.empty((m, dmax))
    top = np.empty(m)  # a cell's best move that collects, for the start's no-previous state
    top_move = np.empty(m, dtype=np.int64)
    vs = 0.0
    for t in range(horizon - 1, -1, -1):
        wt = w[t + 1]
        for c in prange(m):
            b1 = -1e300
            b2 = -1e300
            k1 = STAY
            k2 = STAY
            for k in range(deg[c]):
                d = nbr[c, k]
                r = wt * v[d] - lam[d]
                x = val[d, rev[c, k]] + (r if r > 0.0 else 0.0)
                if x > b1:
                    b2, k2 = b1, k1
                    b1, k1 = x, k
                elif x > b2:
                    b2, k2 = x, k
            top[c], top_move[c] = b1, k1
            for j in range(deg[c]):
                best = val[c, j] if waits else -1e300
                arg = STAY
                x = val[nbr[c, j], rev[c, j]]  # straight back: nothing collected
                if x > best:
                    best = x
                    arg = j
                alt, ka = (b2, k2) if k1 == j else (b1, k1)
                if alt > best:
                    best = alt
                    arg = ka
                nxt[c, j] = best
                choice[t, c, j] = arg
        stay = vs if (waits or deg[start] == 0) else -1e300
        vs, choice[t, start, dmax] = (top[start], top_move[start]) if top[start] > stay else (stay, STAY)
        val, nxt = nxt, val
    return vs


def _memory_walk_py(nbr, rev, v, lam, w, horizon, start, choice, weight, counts, cells, paid):
    """Follow ``choice`` from the start, adding ``weight`` to ``counts`` of each cell the walk collects;
    ``cells[t]`` = the walk's cell at t, ``paid[t]`` = whether it collects there (arrays of H + 1)."""
    dmax = nbr.shape[1]
    c, j = start, dmax
    cells[0] = start
    paid[0] = False
    for t in range(horizon):
        k = choice[t, c, j]
        paid[t + 1] = False
        if k != STAY:
            d = nbr[c, k]
            if k != j and w[t + 1] * v[d] - lam[d] > 0.0:
                counts[d] += weight
                paid[t + 1] = True
            c, j = d, rev[c, k]
        cells[t + 1] = c


@njit(cache=True)
def _softplus(r, tau):
    if r > 30.0 * tau:
        return r
    if r < -30.0 * tau:
        return 0.0
    return tau * np.log1p(np.exp(r / tau)) if r <= 0.0 else r + tau * np.log1p(np.exp(-r / tau))


def _soft_backward_py(nbr, deg, v, lam, w, horizon, waits, tau, sa, sb):
    """Soft programme: sa[t, c] (arrived at c at t, collecting), sb[t, c] (there without collecting)."""
    m = len(v)
    for c in range(m):
        sa[horizon, c] = _softplus(w[horizon] * v[c] - lam[c], tau)
        sb[horizon, c] = 0.0
    for t in range(horizon - 1, -1, -1):
        wt = w[t]
        for c in prange(m):
            stay = waits or deg[c] == 0
            mx = sb[t + 1, c] if stay else -1e300
            for k in range(deg[c]):
                x = sa[t + 1, nbr[c, k]]
                if x > mx:
                    mx = x
            s = 0.0
            if stay:
                e = (sb[t + 1, c] - mx) / tau
                if e > -40.0:
                    s += np.exp(e)
            for k in range(deg[c]):
                e = (sa[t + 1, nbr[c, k]] - mx) / tau
                if e > -40.0:
                    s += np.exp(e)
            sb[t, c] = mx + tau * np.log(s)
            sa[t, c] = sb[t, c] + _softplus(wt * v[c] - lam[c], tau)


def _soft_forward_py(nbr, deg, v, lam, w, horizon, waits, tau, sa, sb, start, weight, counts):
    """Add ``weight`` x the soft walk's expected collections of each cell (from ``start``) to ``counts``.

    The move sets are symmetric, so the cells a cell is entered from are its own neighbours: a gather per cell."""
    m = len(v)
    ma = np.zeros(m)
    mb = np.zeros(m)
    ma[start] = 1.0
    na = np.empty(m)
    nb = np.empty(m)
    for t in range(horizon + 1):
        wt = w[t]
        for c in range(m):
            if ma[c] > 0.0:
                e = (wt * v[c] - lam[c]) / tau
                if e > 40.0:
                    counts[c] += weight * ma[c]
                elif e > -40.0:
                    counts[c] += weight * ma[c] / (1.0 + np.exp(-e))
        if t == horizon:
            break
        for n in prange(m):
            acc = 0.0
            top = sa[t + 1, n]
            for k in range(deg[n]):
                c = nbr[n, k]
                mu = ma[c] + mb[c]
                if mu > 1e-300:
                    e = (top - sb[t, c]) / tau
                    if e > -40.0:
                        acc += mu * np.exp(e)
            na[n] = acc
            stay = 0.0
            mu = ma[n] + mb[n]
            if (waits or deg[n] == 0) and mu > 1e-300:
                e = (sb[t + 1, n] - sb[t, n]) / tau
                if e > -40.0:
                    stay = mu * np.exp(e)
            nb[n] = stay
        ma, na = na, ma
        mb, nb = nb, mb


def _variants(fn):
    """A serial and a threaded build of one kernel: threads only pay on big tables (and a loaded machine makes
    small threaded loops crawl: a descheduled thread stalls every barrier)."""
    return njit(cache=True)(fn), njit(cache=True, parallel=True)(fn)


_HARD = _variants(_hard_py)
_SOFT_BACKWARD = _variants(_soft_backward_py)
_SOFT_FORWARD = _variants(_soft_forward_py)
_MEMORY = _variants(_memory_py)
_memory_walk = njit(cache=True)(_memory_walk_py)
PARALLEL_MIN = 2_000_000  # (H + 1) x cells from which the threaded kernels are used


# --- the bound ---------------------------------------------------------------------------------------------------
@dataclass
class LagrangianBound:
    """The result: ``bound`` (valid, the smaller of the two), both parts, and what the search cost."""

    bound: float
    lagrangian: float
    relaxation: float
    plain: float  # the plain LP's best L (no memory), before the memory programme's subgradient steps
    evaluations: int
    wall_s: float
    history: list[tuple[float, float, float]] = field(default_factory=list)  # (tau, smoothed L, hard L)
    multipliers: np.ndarray | None = None  # per navigable cell (TimeGraph order), of the best hard L


class _Problem:
    def __init__(self, grid: Grid, starts: list[Cell], horizon: int, gamma: float, moves: str, waits: bool):
        self.graph = TimeGraph.build(grid.navigable, moves)
        g = self.graph
        self.v = np.ascontiguousarray(grid.scores[g.cells[:, 0], g.cells[:, 1]], dtype=np.float64)
        ids = [int(g.index[s]) for s in starts]
        self.const = float(sum(self.v[s] for s in set(ids)))  # start cells pay at t = 0 in every team
        self.v[list(set(ids))] = 0.0
        self.groups = {s: ids.count(s) for s in dict.fromkeys(ids)}  # boats per distinct start
        self.w = float(gamma) ** np.arange(horizon + 1, dtype=np.float64)
        self.horizon, self.waits = int(horizon), bool(waits)
        self.m = len(self.v)
        self.par = int((self.horizon + 1) * self.m >= PARALLEL_MIN)
        self.choice: np.ndarray | None = None  # the memory programme's moves, (H, cells, moves + 1) int8

    def hard(self, lam: np.ndarray) -> float:
        g = self.graph
        a = _HARD[self.par](g.nbr, g.deg, self.v, lam, self.w, self.horizon, self.waits)
        return self.const + float(lam.sum()) + sum(k * float(a[s]) for s, k in self.groups.items())

    def memory(self, lam: np.ndarray) -> tuple[float, np.ndarray]:
        """L(lam) with the one-move memory (<= ``hard``), and a subgradient from the argmax walks."""
        val = self.const + float(lam.sum())
        counts = np.zeros(self.m)
        for s, k in self.groups.items():
            val += k * float(self.memory_walk(lam, s, float(k), counts)[0])
        return val, 1.0 - counts

    def memory_walk(self, lam: np.ndarray, start: int, weight: float, counts: np.ndarray
                    ) -> tuple[float, np.ndarray, np.ndarray]:
        """One start's memory programme: its value, and its argmax walk's cells and collections by step."""
        g = self.graph
        if self.choice is None:
            self.choice = np.empty((max(self.horizon, 1), self.m, g.nbr.shape[1] + 1), dtype=np.int8)
        value = _MEMORY[self.par](g.nbr, g.deg, g.rev, self.v, lam, self.w, self.horizon, self.waits, start,
                                  self.choice)
        cells = np.empty(self.horizon + 1, dtype=np.int64)
        paid = np.empty(self.horizon + 1, dtype=np.bool_)
        _memory_walk(g.nbr, g.rev, self.v, lam, self.w, self.horizon, start, self.choice, weight, counts, cells,
                     paid)
        return value, cells, paid

    def soft(self, lam: np.ndarray, tau: float, sa: np.ndarray, sb: np.ndarray) -> tuple[float, np.ndarray]:
        g = self.graph
        _SOFT_BACKWARD[self.par](g.nbr, g.deg, self.v, lam, self.w, self.horizon, self.waits, tau, sa, sb)
        counts = np.zeros(self.m)
        val = self.const + float(lam.sum())
        for s, k in self.groups.items():
            val += k * float(sa[0, s])
            _SOFT_FORWARD[self.par](g.nbr, g.deg, self.v, lam, self.w, self.horizon, self.waits, tau, sa, sb, s, float(k),
                          counts)
        return val, 1.0 - counts


def _reach(graph: TimeGraph, sources: list[int]) -> np.ndarray:
    """Fewest moves from the nearest source to each compact cell (inf where unreachable)."""
    rows = np.repeat(np.arange(len(graph.deg)), graph.deg)
    cols = graph.nbr[graph.nbr >= 0]
    adj = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(graph.deg),) * 2)
    return np.asarray(dijkstra(adj, indices=sources, unweighted=True, min_only=True), dtype=np.float64)


def _assignment_prices(prob: _Problem, reach: np.ndarray, boats: int) -> np.ndarray:
    """Starting multipliers from the assignment relaxation: a step's price is the best value its K slots leave
    over (greedy, ``mu_t = gamma**t u_t``), a cell's price what it pays beyond that, ``max_t (w_t v - mu_t)``."""
    horizon, v, w = prob.horizon, prob.v, prob.w
    order = np.argsort(reach, kind="stable")
    heap: list[float] = []
    ptr = 0
    mu = np.zeros(horizon + 1)
    for t in range(horizon + 1):
        while ptr < len(order) and reach[order[ptr]] <= t:
            heapq.heappush(heap, -float(v[order[ptr]]))
            ptr += 1
        for _ in range(min(boats, len(heap))):
            heapq.heappop(heap)
        mu[t] = w[t] * (-heap[0] if heap else 0.0)
    lam = np.zeros(prob.m)
    for t in range(horizon + 1):
        np.maximum(lam, np.where(reach <= t, w[t] * v - mu[t], 0.0), out=lam)
    return lam


def _subgradient(prob: _Problem, lam: np.ndarray, steps: int, patience: int, deadline: float | None
                 ) -> tuple[float, np.ndarray, int]:
    """Projected subgradient steps on the memory programme's L (every iterate a valid bound): Polyak steps towards
    a target 10 % below the best value found; after ``patience`` steps without a new best, back to the best point
    with half the step. Returns the best value, its multipliers and the evaluations made."""
    val, grad = prob.memory(lam)
    best, best_lam, best_grad = val, lam.copy(), grad.copy()
    alpha, since, evals = 1.0, 0, 1
    for _ in range(int(steps)):
        if deadline is not None and time.perf_counter() > deadline:
            break
        grad[(lam <= 0.0) & (grad > 0.0)] = 0.0  # the projection onto lam >= 0
        norm2 = float(grad @ grad)
        if norm2 == 0.0:  # 0 is a subgradient: lam is optimal
            break
        lam = np.maximum(lam - alpha * (val - 0.9 * best) / norm2 * grad, 0.0)
        val, grad = prob.memory(lam)
        evals += 1
        if val < best:
            best, best_lam, best_grad, since = val, lam.copy(), grad.copy(), 0
        else:
            since += 1
            if since >= patience:
                alpha, since = alpha / 2.0, 0
                lam, val, grad = best_lam.copy(), best, best_grad.copy()
    return best, best_lam, evals


@dataclass(frozen=True)
class RelaxedWalk:
    """One argmax walk of the memory programme at given multipliers: what the relaxation lets a boat do.

    ``path``: (H + 1, 2) cells from the start; ``collections``: (t, (row, col), reduced gain, again) at each entry
    the programme pays for (``gamma**t v - lam`` > 0, not straight back), ``again`` when the walk had entered that
    cell before: what a real boat cannot collect, the relaxation's slack that the one-move memory does not remove
    (loops of 4 moves and more); ``value`` the gains' sum (the boat's part of L), ``again`` the part collected
    again."""

    start: Cell
    boats: int  # boats sharing this start (each takes this walk in the relaxation)
    path: np.ndarray
    collections: list[tuple[int, Cell, float, bool]]
    value: float
    again: float


def relaxed_walks(grid: Grid, starts: Sequence[Cell], horizon: int, multipliers: np.ndarray, gamma: float = 0.99,
                  *, moves: str = "four", waits: bool = True) -> list[RelaxedWalk]:
    """The memory programme's argmax walk per distinct start at ``multipliers`` (``LagrangianBound.multipliers``:
    per navigable cell in row-major order). Why: the bound is only as tight as these walks are real; where they
    collect a cell again the bound pays for something no team can do (docs/EXPERIMENTS.md, "Upper bounds")."""
    cells = validate_starts(grid, starts, horizon, "relaxed_walks")
    gamma = check_gamma(gamma, "relaxed_walks")
    prob = _Problem(grid, cells, int(horizon), float(gamma), moves, waits)
    lam = np.asarray(multipliers, dtype=np.float64)
    if lam.shape != (prob.m,):
        raise BaselineError(f"relaxed_walks: multipliers must be {prob.m} finite values >= 0 (one per navigable "
                            f"cell), got shape {lam.shape}")
    bad = ~np.isfinite(lam) | (lam < 0)
    if bad.any():
        i = int(np.argmax(bad))
        raise BaselineError(f"relaxed_walks: multipliers must be finite and >= 0; {int(bad.sum())} are not, first "
                            f"at cell {tuple(int(x) for x in prob.graph.cells[i])}: {lam[i]}")
    g = prob.graph
    lam = np.ascontiguousarray(lam)
    out = []
    for s, k in prob.groups.items():
        _, ids, paid = prob.memory_walk(lam, s, 1.0, np.zeros(prob.m))
        first = {}
        for t, c in enumerate(ids.tolist()):
            first.setdefault(c, t)
        got = [(t, (int(g.cells[c, 0]), int(g.cells[c, 1])), float(prob.w[t] * prob.v[c] - lam[c]), first[c] < t)
               for t, c in enumerate(ids.tolist()) if paid[t]]
        out.append(RelaxedWalk((int(g.cells[s, 0]), int(g.cells[s, 1])), int(k), g.cells[ids],
                               got, float(sum(x[2] for x in got)), float(sum(x[2] for x in got if x[3]))))
    return out


def lagrangian_bound(
    grid: Grid,
    starts: Sequence[Cell],
    horizon: int,
    gamma: float = 0.99,
    *,
    moves: str = "four",
    waits: bool = True,
    taus: Sequence[float] = DEFAULT_TAUS,
    evaluations_per_tau: int = 60,
    memory: bool = True,
    subgradient_steps: int = 600,
    subgradient_patience: int = 20,
    time_limit: float | None = None,
) -> LagrangianBound:
    """The Lagrangian upper bound on any team's discounted reward from ``starts`` over ``horizon`` steps.

    ``taus``: smoothing temperatures relative to the largest value (module docstring), each given at most
    ``evaluations_per_tau`` smoothed evaluations of the plain programme; then, with ``memory``, up to
    ``subgradient_steps`` evaluations of the memory programme; ``memory=False`` gives the plain LP bound.
    ``time_limit`` (s) stops either phase early (the bound stays valid: it is the best L seen). Memory: two
    (H + 1) x cells float64 tables for the smoothed programme, an (H, cells, moves + 1) int8 table of the memory
    programme's moves.
    """
    t0 = time.perf_counter()
    cells = validate_starts(grid, starts, horizon, "lagrangian_bound")
    gamma = check_gamma(gamma, "lagrangian_bound")
    # the assignment bound measures reach in four-connected moves: valid for "four" only
    relaxation = upper_bound(grid, cells, int(horizon), float(gamma)) if moves == "four" else float("inf")
    prob = _Problem(grid, cells, int(horizon), float(gamma), moves, waits)
    reach = _reach(prob.graph, list(prob.groups))
    lam = _assignment_prices(prob, reach, len(cells))
    best_val, best_lam = prob.hard(lam), lam.copy()
    history: list[tuple[float, float, float]] = []
    evals = 1
    vmax = float(prob.v.max()) if prob.m else 0.0
    if vmax > 0.0 and horizon > 0:
        sa = np.empty((int(horizon) + 1, prob.m))
        sb = np.empty((int(horizon) + 1, prob.m))
        for tau_rel in taus:
            if time_limit is not None and time.perf_counter() - t0 > time_limit:
                break
            tau = float(tau_rel) * vmax
            res = minimize(lambda x, tau=tau: prob.soft(x, tau, sa, sb), lam, jac=True, method="L-BFGS-B",
                           bounds=[(0.0, None)] * prob.m,
                           options={"maxiter": int(evaluations_per_tau), "maxfun": int(evaluations_per_tau),
                                    "maxcor": 20})
            evals += int(res.nfev) + 1
            lam = np.maximum(res.x, 0.0)
            hard = prob.hard(lam)
            history.append((float(tau_rel), float(res.fun), hard))
            if hard < best_val:
                best_val, best_lam = hard, lam.copy()
    plain = best_val
    if memory and vmax > 0.0 and horizon > 0:
        deadline = None if time_limit is None else t0 + time_limit
        best_val, best_lam, n = _subgradient(prob, best_lam, subgradient_steps, subgradient_patience, deadline)
        evals += n
    lag = best_val * (1.0 + SAFETY)
    return LagrangianBound(bound=min(lag, relaxation * (1.0 + SAFETY)), lagrangian=lag, relaxation=relaxation,
                           plain=plain * (1.0 + SAFETY), evaluations=evals, wall_s=time.perf_counter() - t0,
                           history=history, multipliers=best_lam)
