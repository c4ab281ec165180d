"""Shortest paths on the navigable 4-connected grid (maxima search, coverage stitching)."""

from __future__ import annotations

import heapq

import numpy as np
from numba import njit

from .grid import Cell, Grid

_MOVES = ((1, 0), (0, 1), (-1, 0), (0, -1))


def astar(grid: Grid, start: Cell, goal: Cell) -> list[Cell] | None:
    """Shortest 4-connected path from start to goal (both included) or None if unreachable.

    Manhattan distance is admissible and consistent for unit moves, so the first pop of the goal is optimal.
    Ties are broken by insertion order, which keeps results deterministic.
    """
    start = (int(start[0]), int(start[1]))
    goal = (int(goal[0]), int(goal[1]))
    if not grid.is_navigable(start) or not grid.is_navigable(goal):
        return None
    if start == goal:
        return [start]
    nav = grid.navigable
    h_, w_ = grid.shape
    gr, gc = goal
    g_cost = {start: 0}
    parent: dict[Cell, Cell] = {}
    counter = 0
    heap = [(abs(start[0] - gr) + abs(start[1] - gc), 0, counter, start)]
    while heap:
        _, g, _, cell = heapq.heappop(heap)
        if cell == goal:
            path = [cell]
            while cell in parent:
                cell = parent[cell]
                path.append(cell)
            return path[::-1]
        if g > g_cost[cell]:
            continue
        r, c = cell
        for dr, dc in _MOVES:
            nr, nc = r + dr, c + dc
            if 0 <= nr < h_ and 0 <= nc < w_ and nav[nr, nc]:
                ng = g + 1
                nxt = (nr, nc)
                if ng < g_cost.get(nxt, 1 << 60):
                    g_cost[nxt] = ng
                    parent[nxt] = cell
                    counter += 1
                    heapq.heappush(heap, (ng + abs(nr - gr) + abs(nc - gc), ng, counter, nxt))
    return None


# --- breadth-first distances and the best of all shortest paths (maxima search) --------------------------------
_DR = np.array([1, 0, -1, 0], dtype=np.int64)  # the action order N, E, S, W (ARCHITECTURE.md)
_DC = np.array([0, 1, 0, -1], dtype=np.int64)
UNREACHED = -1


@njit(cache=True)
def _bfs(nav: np.ndarray, sr: int, sc: int, gr: int, gc: int, limit: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Move counts from (sr, sc) over navigable cells (UNREACHED beyond), the cells in visiting order and their
    number. Stops once every cell up to distance ``limit`` is labelled, or the layer of (gr, gc) (gr >= 0)."""
    h, w = nav.shape
    dist = np.full((h, w), UNREACHED, dtype=np.int32)
    order = np.empty((h * w, 2), dtype=np.int64)
    dist[sr, sc] = 0
    order[0, 0], order[0, 1] = sr, sc
    head, tail = 0, 1
    while head < tail:
        r, c = order[head, 0], order[head, 1]
        head += 1
        d = dist[r, c]
        if d >= limit or (gr >= 0 and dist[gr, gc] != UNREACHED and d >= dist[gr, gc]):
            break  # every later cell of the queue is at least this far
        for k in range(4):
            nr, nc = r + _DR[k], c + _DC[k]
            if 0 <= nr < h and 0 <= nc < w and nav[nr, nc] and dist[nr, nc] == UNREACHED:
                dist[nr, nc] = d + 1
                order[tail, 0], order[tail, 1] = nr, nc
                tail += 1
    return dist, order, tail


@njit(cache=True)
def _best_shortest_path(nav: np.ndarray, values: np.ndarray, sr: int, sc: int, gr: int, gc: int,
                        gamma: float) -> np.ndarray:
    ds, _, _ = _bfs(nav, sr, sc, gr, gc, 1 << 30)
    total = ds[gr, gc]
    if total == UNREACHED:
        return np.empty((0, 2), dtype=np.int64)
    dg, order, n = _bfs(nav, gr, gc, -1, -1, total)
    h, w = nav.shape
    worth = np.full((h, w), -1.0)  # >= 0 exactly on the shortest-path DAG: the best value from the cell on
    weight = np.empty(total + 1)
    weight[0] = 1.0
    for k in range(total):
        weight[k + 1] = weight[k] * gamma
    for q in range(n):  # the goal's BFS order: every successor of a cell (one move nearer the goal) comes first
        r, c = order[q, 0], order[q, 1]
        k = ds[r, c]
        if k == UNREACHED or k + dg[r, c] != total:
            continue
        nxt = 0.0
        for a in range(4):
            nr, nc = r + _DR[a], c + _DC[a]
            if 0 <= nr < h and 0 <= nc < w and ds[nr, nc] == k + 1 and worth[nr, nc] > nxt:
                nxt = worth[nr, nc]
        worth[r, c] = weight[k] * values[r, c] + nxt
    path = np.empty((total, 2), dtype=np.int64)
    r, c = sr, sc
    for k in range(total):
        br, bc, bv = -1, -1, -1.0
        for a in range(4):  # the most valuable successor; ties: the first in action order
            nr, nc = r + _DR[a], c + _DC[a]
            if 0 <= nr < h and 0 <= nc < w and ds[nr, nc] == k + 1 and worth[nr, nc] > bv:
                br, bc, bv = nr, nc, worth[nr, nc]
        r, c = br, bc
        path[k, 0], path[k, 1] = r, c
    return path


def distances(grid: Grid, start: Cell) -> np.ndarray:
    """(H, W) int32 move counts from ``start`` over navigable cells; UNREACHED (-1) where unreachable."""
    return _bfs(grid.navigable, int(start[0]), int(start[1]), -1, -1, 1 << 30)[0]


def best_shortest_path(grid: Grid, values: np.ndarray, start: Cell, goal: Cell, gamma: float = 0.99) -> list[Cell]:
    """Among all shortest 4-connected paths from ``start`` to ``goal``, one that collects the most.

    The value of a path is ``sum(gamma**k * values[cell_k])`` over its cells after the start (k = 1..d); every
    shortest path has the same length d, so this is the discounted reward of the leg. A dynamic programme over
    the shortest-path DAG (cells with ``dist_start + dist_goal == d``): two breadth-first searches, each within
    the distance d, and one pass in the goal search's order. Ties: the first successor in action order (N, E,
    S, W). Returns the cells after ``start`` up to ``goal`` ([] when they coincide), None when unreachable.
    """
    s = (int(start[0]), int(start[1]))
    g = (int(goal[0]), int(goal[1]))
    if not grid.is_navigable(s) or not grid.is_navigable(g):
        return None  # type: ignore[return-value]
    if s == g:
        return []
    path = _best_shortest_path(grid.navigable, np.asarray(values, dtype=np.float64), s[0], s[1], g[0], g[1],
                               float(gamma))
    if len(path) == 0:
        return None  # type: ignore[return-value]
    return [(int(r), int(c)) for r, c in path]
