"""The exact optimum of small instances: the first-visit team problem as a MILP, solved by HiGHS (scipy.optimize.milp).

Formulation (one integer flow for the whole team: boats are interchangeable, since the team reward does not
depend on which boat takes a cell, so any decomposition of the flow into K walks from the starts is a team):

- ``x[a, t]`` in {0..K}: boats that take move a (a step to a neighbour, or a wait where ``waits``) from its cell at
  t to t + 1, only from cells a start reaches within t moves;
- conservation: the boats leaving a cell at t are the boats there: at t = 0 the boats starting there, later the
  boats that arrived;
- ``z[c, t]`` in [0, 1]: cell c is collected at t (t >= 1, valued cells only): at most the boats that *moved* into
  it at t (a wait enters nothing), and ``sum_t z[c, t] <= 1``. With x integral the best z is integral (the earliest
  entry of each entered cell, since ``gamma**t`` falls with t), so z needs no integrality;
- maximise ``sum gamma**t v(c) z[c, t]`` plus the start cells' values (collected at t = 0 by any team).

That is exactly the reward of ``metrics.evaluate_paths`` for the decomposed walks (lower index first changes who
collects, not the total). The LP relaxation of this model is the plain Lagrangian bound of
``baselines.lagrangian`` (the same coupling; its memory programme is tighter), so it is weak and the branch and bound works hard: use it on tiny grids and short horizons
only. ``time_limit`` stops HiGHS early; then the result is the best team found, HiGHS's dual bound, and the gap.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import csr_matrix

from ..grid import Cell, Grid
from ..metrics import evaluate_paths
from . import BaselineError, check_gamma, validate_starts
from .lagrangian import TimeGraph, _reach

DEFAULT_MAX_VARIABLES = 200_000


@dataclass
class Optimum:
    """``value``: the reward of ``paths`` (a team found; the optimum when ``status == "optimal"``);
    ``dual_bound``: no team does better; ``mip_gap`` = (dual_bound - value) / dual_bound."""

    status: str  # "optimal" | "time_limit" | "infeasible" | "error"
    value: float
    dual_bound: float
    mip_gap: float
    paths: list[np.ndarray] = field(default_factory=list)
    variables: int = 0
    constraints: int = 0
    wall_s: float = 0.0
    message: str = ""


def model_size(grid: Grid, starts: Sequence[Cell], horizon: int, moves: str = "four", waits: bool = True) -> int:
    """Variables of the MILP (to refuse an instance before building it)."""
    graph = TimeGraph.build(grid.navigable, moves)
    ids = sorted({int(graph.index[s]) for s in starts})
    reach = _reach(graph, ids)
    arcs = graph.deg + (1 if waits else (graph.deg == 0))
    per_t = [int(arcs[reach <= t].sum()) for t in range(int(horizon))]
    valued = grid.scores[graph.cells[:, 0], graph.cells[:, 1]] > 0
    return sum(per_t) + sum(int((valued & (reach <= t)).sum()) for t in range(1, int(horizon) + 1))


def exact_optimum(
    grid: Grid,
    starts: Sequence[Cell],
    horizon: int,
    gamma: float = 0.99,
    *,
    moves: str = "four",
    waits: bool = True,
    time_limit: float = 60.0,
    max_variables: int = DEFAULT_MAX_VARIABLES,
) -> Optimum:
    """The best team reward from ``starts`` over ``horizon`` steps (module docstring), and its walks."""
    t0 = time.perf_counter()
    cells = validate_starts(grid, starts, horizon, "exact_optimum")
    gamma = check_gamma(gamma, "exact_optimum")
    n_vars = model_size(grid, cells, horizon, moves, waits)
    if n_vars > max_variables:
        raise BaselineError(f"exact_optimum: the model would have {n_vars} variables, above max_variables="
                            f"{max_variables}; use a smaller grid or horizon")
    graph = TimeGraph.build(grid.navigable, moves)
    m, k_boats, horizon = len(graph.deg), len(cells), int(horizon)
    ids = [int(graph.index[s]) for s in cells]
    supply = np.bincount(ids, minlength=m)
    reach = _reach(graph, sorted(set(ids)))
    v = grid.scores[graph.cells[:, 0], graph.cells[:, 1]].astype(np.float64)
    const = float(v[supply > 0].sum())
    # arcs per step: (t, from, to, is_move)
    src, dst, mv, tt = [], [], [], []
    for t in range(horizon):
        here = np.flatnonzero(reach <= t)
        for kk in range(graph.nbr.shape[1]):
            ok = here[graph.deg[here] > kk]
            src.append(ok), dst.append(graph.nbr[ok, kk]), mv.append(np.ones(len(ok), bool))
            tt.append(np.full(len(ok), t))
        stay = here if waits else here[graph.deg[here] == 0]
        src.append(stay), dst.append(stay), mv.append(np.zeros(len(stay), bool)), tt.append(np.full(len(stay), t))
    src_a, dst_a, mv_a, t_a = (np.concatenate(x) for x in (src, dst, mv, tt))
    n_arcs = len(src_a)
    zc, zt = [], []
    for t in range(1, horizon + 1):
        c = np.flatnonzero((reach <= t) & (v > 0) & (supply == 0))
        zc.append(c), zt.append(np.full(len(c), t))
    z_c, z_t = np.concatenate(zc), np.concatenate(zt)
    n_z = len(z_c)
    n = n_arcs + n_z
    # rows: conservation per (cell, t) for t < H with arcs out; collection per z; once per cell
    node = lambda c, t: t * m + c  # noqa: E731
    out_node = node(src_a, t_a)
    in_node = node(dst_a, t_a + 1)
    nodes = np.unique(out_node)
    row_of = {int(x): i for i, x in enumerate(nodes)}
    r_out = np.fromiter((row_of[int(x)] for x in out_node), dtype=np.int64, count=n_arcs)
    has_row = np.isin(in_node, nodes)
    r_in = np.fromiter((row_of[int(x)] for x in in_node[has_row]), dtype=np.int64, count=int(has_row.sum()))
    rhs = np.zeros(len(nodes))
    first = nodes < m  # t = 0: the boats starting there
    rhs[first] = supply[nodes[first]]
    rows = [r_out, r_in]
    cols = [np.arange(n_arcs), np.flatnonzero(has_row)]
    vals = [np.ones(n_arcs), -np.ones(len(r_in))]
    base = len(nodes)
    z_node = node(z_c, z_t)
    z_row = {int(x): base + i for i, x in enumerate(z_node)}
    rows.append(base + np.arange(n_z)), cols.append(n_arcs + np.arange(n_z)), vals.append(np.ones(n_z))
    enter = mv_a & np.isin(in_node, z_node)
    rows.append(np.fromiter((z_row[int(x)] for x in in_node[enter]), dtype=np.int64, count=int(enter.sum())))
    cols.append(np.flatnonzero(enter)), vals.append(-np.ones(int(enter.sum())))
    base2 = base + n_z
    cell_rows = {int(c): base2 + i for i, c in enumerate(np.unique(z_c))}
    rows.append(np.fromiter((cell_rows[int(c)] for c in z_c), dtype=np.int64, count=n_z))
    cols.append(n_arcs + np.arange(n_z)), vals.append(np.ones(n_z))
    n_rows = base2 + len(cell_rows)
    a = csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_rows, n))
    lo = np.r_[rhs, np.full(n_z, -np.inf), np.full(len(cell_rows), -np.inf)]
    hi = np.r_[rhs, np.zeros(n_z), np.ones(len(cell_rows))]
    cost = np.zeros(n)
    cost[n_arcs:] = -(float(gamma) ** z_t) * v[z_c]
    integrality = np.r_[np.ones(n_arcs), np.zeros(n_z)]
    res = milp(cost, constraints=LinearConstraint(a, lo, hi), integrality=integrality,
               bounds=Bounds(np.zeros(n), np.r_[np.full(n_arcs, k_boats), np.ones(n_z)]),
               options={"time_limit": float(time_limit), "disp": False})
    wall = time.perf_counter() - t0
    dual = const - float(res.mip_dual_bound) if getattr(res, "mip_dual_bound", None) is not None else np.nan
    if res.x is None:
        status = "infeasible" if res.status == 2 else ("time_limit" if res.status == 1 else "error")
        return Optimum(status, float("nan"), dual, float("nan"), [], n, n_rows, wall, str(res.message))
    flow = np.rint(res.x[:n_arcs]).astype(np.int64)
    paths = _decompose(graph, flow, src_a, dst_a, t_a, ids, horizon)
    value = float(evaluate_paths(grid, paths, float(gamma))["discounted_reward"])
    status = "optimal" if res.status == 0 else "time_limit"
    if status == "optimal":
        dual = max(dual, value) if np.isfinite(dual) else value
    gap = (dual - value) / dual if dual > 0 else 0.0
    return Optimum(status, value, dual, max(gap, 0.0), paths, n, n_rows, wall, str(res.message))


def _decompose(graph: TimeGraph, flow: np.ndarray, src: np.ndarray, dst: np.ndarray, t: np.ndarray,
               starts: list[int], horizon: int) -> list[np.ndarray]:
    """K walks (one per start, in boat order) out of an integral team flow."""
    left: dict[tuple[int, int], list[int]] = {}
    for i in np.flatnonzero(flow > 0):
        left.setdefault((int(t[i]), int(src[i])), []).extend([int(dst[i])] * int(flow[i]))
    paths = []
    for s in starts:
        walk = [s]
        for step in range(horizon):
            walk.append(left[(step, walk[-1])].pop())
        paths.append(graph.cells[np.asarray(walk)].astype(np.int64))
    return paths
