"""Spanning-tree coverage (Gabriely & Rimon STC) of one region, as DARP's per-robot coverage step.

STC on the 2x coarser grid: the region's fully-contained 2x2 blocks ("mega-cells") are joined by a spanning tree
(Kruskal, deterministic, horizontal edges first so the tree is a comb and the tour sweeps in long lanes) and the
tree is circumnavigated at the fine resolution, which visits each fine cell of the tree's mega-cells exactly once
and returns to where it began.

Real regions are not unions of aligned 2x2 blocks (odd sizes, obstacles, DARP's ragged borders). Handling:

1. The block alignment (row/col offset 0 or 1) is the one that fits the most full mega-cells in the region.
2. Each 4-connected component of full mega-cells gets its own spanning tree and circumnavigation cycle.
3. Every other region cell ("leftover": in a partial mega-cell) is covered by a detour: a BFS from the entry cell
   over the region builds a tree in which a whole cycle is attached at the first of its cells the BFS reaches; the
   tour is the Euler walk of that structure (cycles walked once around, leftover cells out and back).
4. Region cells not connected to the entry inside the region are reached afterwards by A* over the whole
   navigable grid (nearest first) and covered the same way, so a tour always visits every region cell that the
   entry can reach at all.

So for a connected region the tour is complete, 4-adjacent, starts at the entry and ends back at it; its length
is ``#cycle cells + #cycles + 2 * #leftover cells`` (no leftovers for a region of whole aligned blocks).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import label
from scipy.sparse.csgraph import dijkstra

from ..grid import Cell, Grid
from . import BaselineError, append_route, grid_graph

_FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]])
_MOVES = ((1, 0), (0, 1), (-1, 0), (0, -1))


def _best_offset(region: np.ndarray) -> tuple[tuple[int, int], np.ndarray]:
    """Block alignment with the most full 2x2 mega-cells, and the coarse mask of those mega-cells."""
    h, w = region.shape
    best: tuple[tuple[int, int], np.ndarray] | None = None
    for off in ((0, 0), (0, 1), (1, 0), (1, 1)):
        hc, wc = (h - off[0]) // 2, (w - off[1]) // 2
        if hc <= 0 or wc <= 0:
            full = np.zeros((max(hc, 0), max(wc, 0)), dtype=bool)
        else:
            block = region[off[0] : off[0] + 2 * hc, off[1] : off[1] + 2 * wc]
            full = block.reshape(hc, 2, wc, 2).all(axis=(1, 3))
        if best is None or full.sum() > best[1].sum():
            best = (off, full)
    assert best is not None
    return best


def stc_cycles(region: np.ndarray) -> list[list[Cell]]:
    """Circumnavigation cycles (fine cells in walking order) of spanning trees over the region's mega-cells.

    One cycle per 4-connected component of full mega-cells; each cell of each cycle is 4-adjacent to the next,
    and the last to the first.
    """
    (orow, ocol), full = _best_offset(region)
    if not full.any():
        return []
    hc, wc = full.shape
    # Kruskal: horizontal edges (weight 1) before vertical (weight 2), row-major within a weight.
    parent = np.arange(hc * wc)

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = int(parent[a])
        return a

    tree_e: list[tuple[int, int]] = []  # (R, C) east edge to (R, C + 1)
    tree_n: list[tuple[int, int]] = []  # (R, C) north edge to (R + 1, C)
    for kind in ("e", "n"):
        if kind == "e":
            cand = np.argwhere(full[:, :-1] & full[:, 1:])
        else:
            cand = np.argwhere(full[:-1, :] & full[1:, :])
        for rr, cc in cand:
            a = int(rr) * wc + int(cc)
            b = a + 1 if kind == "e" else a + wc
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[ra] = rb
                (tree_e if kind == "e" else tree_n).append((int(rr), int(cc)))

    def fine(rr: int, cc: int, a: int, b: int) -> Cell:
        return (orow + 2 * rr + a, ocol + 2 * cc + b)

    adj: dict[Cell, set[Cell]] = {}

    def link(p: Cell, q: Cell) -> None:
        adj.setdefault(p, set()).add(q)
        adj.setdefault(q, set()).add(p)

    def unlink(p: Cell, q: Cell) -> None:
        adj[p].discard(q)
        adj[q].discard(p)

    for rr, cc in np.argwhere(full):
        rr, cc = int(rr), int(cc)
        c00, c01, c10, c11 = (fine(rr, cc, 0, 0), fine(rr, cc, 0, 1), fine(rr, cc, 1, 0), fine(rr, cc, 1, 1))
        link(c00, c01)
        link(c01, c11)
        link(c11, c10)
        link(c10, c00)
    for rr, cc in tree_e:
        unlink(fine(rr, cc, 0, 1), fine(rr, cc, 1, 1))
        unlink(fine(rr, cc + 1, 0, 0), fine(rr, cc + 1, 1, 0))
        link(fine(rr, cc, 0, 1), fine(rr, cc + 1, 0, 0))
        link(fine(rr, cc, 1, 1), fine(rr, cc + 1, 1, 0))
    for rr, cc in tree_n:
        unlink(fine(rr, cc, 1, 0), fine(rr, cc, 1, 1))
        unlink(fine(rr + 1, cc, 0, 0), fine(rr + 1, cc, 0, 1))
        link(fine(rr, cc, 1, 0), fine(rr + 1, cc, 0, 0))
        link(fine(rr, cc, 1, 1), fine(rr + 1, cc, 0, 1))

    cycles: list[list[Cell]] = []
    seen: set[Cell] = set()
    for cell in sorted(adj):
        if cell in seen:
            continue
        order = [cell]
        seen.add(cell)
        prev, cur = cell, min(adj[cell])
        while cur != cell:
            order.append(cur)
            seen.add(cur)
            nxt = [n for n in adj[cur] if n != prev]
            if len(adj[cur]) != 2 or not nxt:  # the construction guarantees degree 2; fail loudly if not
                raise AssertionError(f"STC: cell {cur} has degree {len(adj[cur])}")
            prev, cur = cur, nxt[0]
        cycles.append(order)
    return cycles


def _tour_component(region: np.ndarray, entry: Cell, cycles: list[list[Cell]]) -> list[Cell]:
    """Euler walk from ``entry`` over the region cells it reaches inside the region (see module docstring)."""
    h, w = region.shape
    cycle_of: dict[Cell, int] = {}
    for k, cyc in enumerate(cycles):
        for cell in cyc:
            cycle_of[cell] = k
    children: dict[Cell, list[Cell]] = {}
    attach: dict[int, Cell] = {}  # cycle index -> cell where the BFS first reached it
    reached = {entry}
    queue: list[Cell] = []

    def absorb(cell: Cell) -> None:
        k = cycle_of.get(cell)
        if k is None:
            queue.append(cell)
            return
        attach[k] = cell
        cyc = cycles[k]
        i0 = cyc.index(cell)
        for c in cyc[i0:] + cyc[:i0]:
            reached.add(c)
            queue.append(c)

    absorb(entry)
    head = 0
    while head < len(queue):
        cell = queue[head]
        head += 1
        r, c = cell
        for dr, dc in _MOVES:
            nxt = (r + dr, c + dc)
            if 0 <= nxt[0] < h and 0 <= nxt[1] < w and region[nxt] and nxt not in reached:
                reached.add(nxt)
                children.setdefault(cell, []).append(nxt)
                absorb(nxt)

    tour: list[Cell] = []
    # Frames: [cells to walk (a cycle closed back to its start, or one tree cell), index, children iterator].
    def frame(cell: Cell) -> list:
        k = cycle_of.get(cell)
        if k is not None and attach.get(k) == cell:
            cyc = cycles[k]
            i0 = cyc.index(cell)
            walk = cyc[i0:] + cyc[:i0] + [cell]
        else:
            walk = [cell]
        tour.append(walk[0])
        return [walk, 0, iter(children.get(walk[0], ()))]

    stack = [frame(entry)]
    while stack:
        top = stack[-1]
        walk, i, kids = top
        child = next(kids, None)
        if child is not None:
            stack.append(frame(child))
            continue
        if i + 1 < len(walk):
            top[1] = i + 1
            cell = walk[i + 1]
            tour.append(cell)
            top[2] = iter(children.get(cell, ())) if i + 1 < len(walk) - 1 else iter(())
            continue
        stack.pop()
        if stack:
            below = stack[-1]
            tour.append(below[0][below[1]])
    return tour


def coverage_tour(grid: Grid, region: np.ndarray, entry: Cell) -> list[Cell]:
    """Coverage walk of ``region`` (bool mask) from ``entry``: every region cell reachable from it, 4-adjacent.

    The first connected part (inside the region) is an STC tour closed back at ``entry``; parts of the region
    disconnected from it are chained on by A* over the navigable grid, nearest first.
    """
    region = np.asarray(region, dtype=bool)
    if region.shape != grid.shape:
        raise BaselineError(f"coverage_tour: region has shape {region.shape}, grid has {grid.shape}")
    entry = (int(entry[0]), int(entry[1]))
    if not grid.is_navigable(entry):
        raise BaselineError(f"coverage_tour: entry {entry} is not a navigable cell")
    region = region & grid.navigable
    cycles = stc_cycles(region)
    work = region.copy()
    if not work[entry]:
        work[entry] = True  # the walk starts there; the cell itself is simply visited on the way
    tour = _tour_component(work, entry, [c for c in cycles if all(work[x] for x in c)])
    visited = np.zeros(grid.shape, dtype=bool)
    visited[tuple(np.array(tour).T)] = True
    remaining = region & ~visited
    if not remaining.any():
        return tour
    graph = grid_graph(grid.navigable)
    w = grid.shape[1]
    while remaining.any():
        last = tour[-1]
        dist = dijkstra(graph, directed=False, indices=last[0] * w + last[1], unweighted=True)
        dist = dist.reshape(grid.shape)
        cand = np.where(remaining & np.isfinite(dist), dist, np.inf)
        if not np.isfinite(cand).any():
            break  # the rest of the region cannot be reached from here at all
        target = np.unravel_index(int(np.argmin(cand)), grid.shape)
        target = (int(target[0]), int(target[1]))
        labels, _ = label(remaining, structure=_FOUR)
        part = labels == labels[target]
        append_route(grid, tour, target)
        sub_cycles = [c for c in cycles if all(part[x] for x in c)]
        sub = _tour_component(part, target, sub_cycles)
        tour.extend(sub[1:])
        visited[tuple(np.array(tour).T)] = True
        remaining = region & ~visited
    return tour
