"""A Lagrangian upper bound on the discounted team reward: the LP relaxation of the time-expanded first-visit problem.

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

Finding a good lam: L is convex and piecewise linear. We minimise smoothed versions ``L_tau`` (the max in the
programme and in each collection replaced by tau * log-sum-exp, which only *raises* every value, so ``L_tau >= L``)
with L-BFGS-B over lam >= 0 for a decreasing sequence of tau, the gradient coming from a forward pass of the soft
policy's occupancies; then L itself (hard max) is evaluated at each tau's minimiser and the smallest value kept.
The reported bound is ``min(L, relaxation)`` with ``relaxation`` the assignment bound of ``baselines.bound``
(both valid), times ``1 + 1e-9`` against rounding.

Why this relaxation, and what it cannot do (docs/EXPERIMENTS.md, "Upper bounds"): the LP lets a boat split into
fractional walks that each collect a share of every cell they pass, and come back later for another share; so the
fluid boat never pays for the travel between hotspots, which is what real teams lose most. On held-out 64 x 64
fields it is a few per cent below the assignment bound, not more; the exact optimum (``baselines.optimum``) shows
the remaining gap on small instances.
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
        deg = np.zeros(len(cells), dtype=np.int64)
        for dr, dc in dirs:
            r, c = cells[:, 0] + dr, cells[:, 1] + dc
            ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
            ok[ok] = nav[r[ok], c[ok]]
            k = np.flatnonzero(ok)
            nbr[k, deg[k]] = index[r[k], c[k]]
            deg[k] += 1
        return TimeGraph(cells, index, nbr, deg)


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
PARALLEL_MIN = 2_000_000  # (H + 1) x cells from which the threaded kernels are used


# --- the bound ---------------------------------------------------------------------------------------------------
@dataclass
class LagrangianBound:
    """The result: ``bound`` (valid, the smaller of the two), both parts, and what the search cost."""

    bound: float
    lagrangian: float
    relaxation: float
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

    def hard(self, lam: np.ndarray) -> float:
        g = self.graph
        a = _HARD[self.par](g.nbr, g.deg, self.v, lam, self.w, self.horizon, self.waits)
        return self.const + float(lam.sum()) + sum(k * float(a[s]) for s, k in self.groups.items())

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
    time_limit: float | None = None,
) -> LagrangianBound:
    """The Lagrangian (LP) upper bound on any team's discounted reward from ``starts`` over ``horizon`` steps.

    ``taus``: smoothing temperatures relative to the largest value (module docstring), each given at most
    ``evaluations_per_tau`` smoothed evaluations; ``time_limit`` (s) stops the search early (the bound stays valid:
    it is the best hard L seen). Memory: two (H + 1) x cells float64 tables for the smoothed programme.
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
    lag = best_val * (1.0 + SAFETY)
    return LagrangianBound(bound=min(lag, relaxation * (1.0 + SAFETY)), lagrangian=lag, relaxation=relaxation,
                           evaluations=evals, wall_s=time.perf_counter() - t0, history=history,
                           multipliers=best_lam)
