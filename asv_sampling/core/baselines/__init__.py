"""Offline baselines and the upper bound: DARP + spanning-tree coverage, lawnmower, the relaxation bound and
Savitzky-Golay waypoint smoothing.

Every planner has the form ``plan_*(grid, starts, horizon, ...) -> list[np.ndarray]`` and returns, per boat, an
``(horizon + 1, 2)`` int array of [row, col]: the cells occupied at t = 0..H, start included, consecutive cells
4-adjacent or equal (a boat that has finished waits), never a non-navigable cell.

Import the planners from their modules (``baselines.darp``, ``baselines.coverage``, ``baselines.lawnmower``,
``baselines.bound``, ``baselines.smoothing``); this package module holds only the helpers they share, so that
importing one planner never imports the others.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ..grid import Cell, Grid


class BaselineError(ValueError):
    """Bad input to an offline planner; the message names the argument and the offending value."""


def validate_starts(grid: Grid, starts: Sequence[Cell], horizon: int, who: str) -> list[Cell]:
    """Check starts and horizon once for every planner, so each error names the argument and its value."""
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or int(horizon) < 0:
        raise BaselineError(f"{who}: horizon must be an integer >= 0, got {horizon!r}")
    try:
        cells = [(int(s[0]), int(s[1])) for s in starts]
    except (TypeError, ValueError, IndexError):
        raise BaselineError(f"{who}: starts must be a list of (row, col) cells, got {starts!r}") from None
    if not cells:
        raise BaselineError(f"{who}: starts is empty; at least one boat is needed")
    for i, cell in enumerate(cells):
        if not grid.in_bounds(cell):
            raise BaselineError(f"{who}: starts[{i}] = {cell} is outside the {grid.shape[0]}x{grid.shape[1]} grid")
        if not grid.navigable[cell]:
            raise BaselineError(f"{who}: starts[{i}] = {cell} is not a navigable cell")
    return cells


def check_gamma(gamma: float, who: str) -> float:
    """The discount of a bound or optimum, in (0, 1]; a BaselineError naming ``who`` otherwise."""
    if isinstance(gamma, bool) or not (isinstance(gamma, int | float | np.floating) and 0.0 < float(gamma) <= 1.0):
        raise BaselineError(f"{who}: gamma must be in (0, 1], got {gamma!r}")
    return float(gamma)


def neighbour_pairs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices (r * W + c) of every 4-adjacent pair of cells both in ``mask``: east pairs, then north pairs."""
    h, w = mask.shape
    idx = np.arange(h * w).reshape(h, w)
    east = mask[:, :-1] & mask[:, 1:]
    north = mask[:-1, :] & mask[1:, :]
    a = np.concatenate([idx[:, :-1][east], idx[:-1, :][north]])
    b = np.concatenate([idx[:, 1:][east], idx[1:, :][north]])
    return a, b


def grid_graph(navigable: np.ndarray) -> csr_matrix:
    """Unweighted 4-connected graph over all cells (index r * W + c); non-navigable cells stay isolated."""
    h, w = navigable.shape
    r, c = neighbour_pairs(navigable)
    data = np.ones(2 * r.size)
    return csr_matrix((data, (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(h * w, h * w))


def geodesic_distances(navigable: np.ndarray, sources: Sequence[Cell]) -> np.ndarray:
    """(len(sources), H, W) shortest 4-connected move counts over navigable cells; inf where unreachable.

    One C-level BFS per source (scipy csgraph), the basis of DARP's evaluation matrices, the bound's reachable
    sets and the lawnmower's choice of entry corner.
    """
    h, w = navigable.shape
    graph = grid_graph(navigable)
    flat = [int(r) * w + int(c) for r, c in sources]
    dist = dijkstra(graph, directed=False, indices=flat, unweighted=True)
    dist = np.asarray(dist, dtype=np.float64).reshape(len(flat), h, w)
    dist[:, ~navigable] = np.inf
    return dist


def fit_horizon(cells: list[Cell], horizon: int) -> np.ndarray:
    """Truncate a cell sequence to H + 1 entries or pad it by waiting at its last cell."""
    if len(cells) >= horizon + 1:
        cells = cells[: horizon + 1]
    else:
        cells = cells + [cells[-1]] * (horizon + 1 - len(cells))
    return np.asarray(cells, dtype=np.int64).reshape(horizon + 1, 2)


def append_route(grid: Grid, route: list[Cell], goal: Cell) -> bool:
    """Extend ``route`` to ``goal``: one step if adjacent, else the A* path; False (unchanged) if unreachable."""
    from ..astar import astar

    last = route[-1]
    if last == goal:
        return True
    if abs(last[0] - goal[0]) + abs(last[1] - goal[1]) == 1:
        route.append(goal)
        return True
    leg = astar(grid, last, goal)
    if leg is None:
        return False
    route.extend(leg[1:])
    return True
