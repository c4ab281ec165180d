"""Lawnmower (boustrophedon) baseline: one strip per boat, swept in lanes along the strip.

The navigable cells are listed lane by lane (columns for vertical strips, rows for horizontal ones) and cut
into K consecutive chunks of equal navigable-cell count (sizes differ by at most one), so a strip is a band of
whole lanes plus at most a partial lane at each end. Boats are matched to strips in the order of their start
along the cut axis (stable), which keeps transits short when boats start spread out.

Inside a strip the sweep runs lane by lane, alternating direction; of the four variants (first or last lane,
up or down) the one whose first cell is nearest (by BFS) to the boat's start is used. The boat goes to it by A*,
then follows the sweep; consecutive sweep cells that are not adjacent (an obstacle or the strip's ragged end)
are joined by A* over the navigable grid, so no non-navigable cell is ever entered. Cells the boat cannot reach
at all are skipped. After the sweep the boat waits.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..astar import astar
from ..grid import Cell, Grid
from . import BaselineError, append_route, fit_horizon, geodesic_distances, validate_starts


def lawnmower_strips(grid: Grid, n_strips: int, orientation: str = "auto") -> tuple[list[list[list[Cell]]], str]:
    """K strips, each a list of lanes (lists of cells in ascending order); also the orientation used."""
    if orientation not in ("auto", "vertical", "horizontal"):
        raise BaselineError(f"plan_lawnmower: orientation must be auto|vertical|horizontal, got {orientation!r}")
    h, w = grid.shape
    if orientation == "auto":
        orientation = "vertical" if w >= h else "horizontal"
    nav = grid.navigable
    if orientation == "vertical":
        lanes_all = [[(int(r), c) for r in np.flatnonzero(nav[:, c])] for c in range(w)]
    else:
        lanes_all = [[(r, int(c)) for c in np.flatnonzero(nav[r, :])] for r in range(h)]
    flat = [(li, cell) for li, lane in enumerate(lanes_all) for cell in lane]
    n = len(flat)
    cuts = [round(k * n / n_strips) for k in range(n_strips + 1)]
    strips: list[list[list[Cell]]] = []
    for k in range(n_strips):
        lanes: list[list[Cell]] = []
        last_lane = -1
        for li, cell in flat[cuts[k] : cuts[k + 1]]:
            if li != last_lane:
                lanes.append([])
                last_lane = li
            lanes[-1].append(cell)
        strips.append(lanes)
    return strips, orientation


def _sweeps(lanes: list[list[Cell]]) -> list[list[Cell]]:
    """The four boustrophedon orders of a strip: from first/last lane, first lane ascending/descending."""
    out = []
    for lane_order in (lanes, lanes[::-1]):
        for flip in (False, True):
            seq: list[Cell] = []
            for j, lane in enumerate(lane_order):
                seq.extend(lane if (j % 2 == 0) != flip else lane[::-1])
            out.append(seq)
    return out


def plan_lawnmower(grid: Grid, starts: Sequence[Cell], horizon: int, *, orientation: str = "auto"
                   ) -> list[np.ndarray]:
    """Each boat sweeps its own equal-count strip in boustrophedon lanes; deterministic (no randomness)."""
    starts = validate_starts(grid, starts, horizon, "plan_lawnmower")
    k = len(starts)
    strips, orientation = lawnmower_strips(grid, k, orientation)
    axis = 1 if orientation == "vertical" else 0
    order = sorted(range(k), key=lambda i: starts[i][axis])
    strip_of = {boat: s for s, boat in enumerate(order)}
    dist = geodesic_distances(grid.navigable, starts)
    paths = []
    for i, start in enumerate(starts):
        lanes = strips[strip_of[i]]
        reach = np.isfinite(dist[i])
        sweeps = [[c for c in seq if reach[c]] for seq in _sweeps(lanes)] if lanes else []
        sweeps = [s for s in sweeps if s]
        if not sweeps:
            paths.append(fit_horizon([start], horizon))
            continue
        seq = min(sweeps, key=lambda s: dist[i][s[0]])  # first minimum: deterministic
        route = astar(grid, start, seq[0])
        assert route is not None  # reachable by the filter above
        for cell in seq[1:]:
            if len(route) > horizon + 1:
                break
            append_route(grid, route, cell)
        paths.append(fit_horizon(route, horizon))
    return paths
