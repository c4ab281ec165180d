"""Shortest paths on the navigable 4-connected grid (maxima search, coverage stitching)."""

from __future__ import annotations

import heapq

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
