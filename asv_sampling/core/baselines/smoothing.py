"""Savitzky-Golay smoothing of an offline cell path into map-frame waypoints that never cross non-navigable cells.

Why: a cell path turns at right angles every few metres; a boat's autopilot follows a smooth curve better. But a
smoothed curve cuts corners, so every smoothed point and every segment between consecutive waypoints is checked
exactly against the grid (the segment's supercover: every cell it passes through, both side cells where it
passes exactly through a cell corner) and, where a check fails, the affected points fall back to their unsmoothed
cell centres. The unsmoothed polyline through 4-adjacent cell centres is always valid (each segment lies in two
navigable cells), and fallback only ever grows, so the repair terminates with a valid result.

Decimation (``max_waypoints``) keeps the first and last point and walks forward, keeping a point only where the
straight segment from the last kept point to the next one would leave the navigable cells (or the span would
exceed an even spacing); all kept segments are checked the same way.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import savgol_filter

from ..grid import Grid
from . import BaselineError


def segment_clear(grid: Grid, p: np.ndarray, q: np.ndarray) -> bool:
    """True iff the straight segment p -> q (map-frame x, y) stays inside the map over navigable cells only."""
    res = grid.resolution
    u0, v0 = (p[0] - grid.origin[0]) / res, (p[1] - grid.origin[1]) / res
    u1, v1 = (q[0] - grid.origin[0]) / res, (q[1] - grid.origin[1]) / res
    h, w = grid.shape
    nav = grid.navigable

    def ok(r: int, c: int) -> bool:
        return 0 <= r < h and 0 <= c < w and bool(nav[r, c])

    c, r = math.floor(u0), math.floor(v0)
    ce, re = math.floor(u1), math.floor(v1)
    if not ok(r, c) or not ok(re, ce):
        return False
    du, dv = u1 - u0, v1 - v0
    sc = 1 if du > 0 else -1
    sr = 1 if dv > 0 else -1
    t_du = abs(1.0 / du) if du != 0 else math.inf
    t_dv = abs(1.0 / dv) if dv != 0 else math.inf
    t_u = ((c + (sc > 0)) - u0) / du if du != 0 else math.inf
    t_v = ((r + (sr > 0)) - v0) / dv if dv != 0 else math.inf
    for _ in range(abs(ce - c) + abs(re - r) + 2):
        if (r, c) == (re, ce):
            return True
        if abs(t_u - t_v) < 1e-12:  # through a cell corner: both side cells must be clear (conservative)
            if not ok(r, c + sc) or not ok(r + sr, c):
                return False
            c += sc
            r += sr
            t_u += t_du
            t_v += t_dv
        elif t_u < t_v:
            c += sc
            t_u += t_du
        else:
            r += sr
            t_v += t_dv
        if not ok(r, c):
            return False
    return (r, c) == (re, ce)


def _check_path(grid: Grid, path: np.ndarray) -> np.ndarray:
    arr = np.asarray(path)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise BaselineError(f"smooth_path: path must be an (N, 2) array of [row, col], got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise BaselineError("smooth_path: path must hold integer [row, col] cells")
        arr = arr.astype(np.int64)
    for j, (r, c) in enumerate(arr):
        if not grid.is_navigable((int(r), int(c))):
            raise BaselineError(f"smooth_path: path[{j}] = ({int(r)}, {int(c)}) is not a navigable cell of the grid")
    return arr


def smooth_path(
    grid: Grid,
    path: np.ndarray,
    *,
    window: int = 7,
    polyorder: int = 2,
    max_waypoints: int | None = None,
) -> np.ndarray:
    """(M, 2) map-frame [x, y] waypoints: the cell path smoothed, repaired where it would cross an obstacle.

    ``window`` (odd, >= 3) and ``polyorder`` (< window) are the Savitzky-Golay parameters; repeated cells
    (waiting) are dropped first; the first and last waypoints are the exact start and end cell centres.
    """
    if isinstance(window, bool) or not isinstance(window, int) or window < 3 or window % 2 == 0:
        raise BaselineError(f"smooth_path: window must be an odd integer >= 3, got {window!r}")
    if isinstance(polyorder, bool) or not isinstance(polyorder, int) or not 0 <= polyorder < window:
        raise BaselineError(f"smooth_path: polyorder must be an integer in [0, window), got {polyorder!r}")
    if max_waypoints is not None and (
        isinstance(max_waypoints, bool) or not isinstance(max_waypoints, int) or max_waypoints < 2
    ):
        raise BaselineError(f"smooth_path: max_waypoints must be an integer >= 2 or None, got {max_waypoints!r}")
    cells = _check_path(grid, path)
    keep = np.ones(len(cells), dtype=bool)
    keep[1:] = np.any(cells[1:] != cells[:-1], axis=1)
    cells = cells[keep]
    raw = np.array([grid.cell_center((int(r), int(c))) for r, c in cells], dtype=np.float64)
    for j in range(len(raw) - 1):
        if not segment_clear(grid, raw[j], raw[j + 1]):
            raise BaselineError(
                f"smooth_path: path steps from {tuple(cells[j])} to {tuple(cells[j + 1])} across a non-navigable "
                "cell; offline paths must be 4-adjacent"
            )
    pts = raw.copy()
    n = len(raw)
    win = min(window, n if n % 2 == 1 else n - 1)
    if win >= 3 and polyorder < win:
        pts = savgol_filter(raw, win, polyorder, axis=0, mode="interp")
        pts[0], pts[-1] = raw[0], raw[-1]
    reverted = np.zeros(n, dtype=bool)
    reverted[0] = reverted[-1] = True
    while True:
        bad = np.zeros(n, dtype=bool)
        for j in range(n - 1):
            if not segment_clear(grid, pts[j], pts[j + 1]):
                bad[j] = bad[j + 1] = True
        if n == 1 and not segment_clear(grid, pts[0], pts[0]):
            bad[0] = True
        bad &= ~reverted
        if not bad.any():
            break
        pts[bad] = raw[bad]
        reverted |= bad
    if max_waypoints is None or n <= max_waypoints:
        return pts
    return _decimate(grid, pts, max_waypoints)


def _decimate(grid: Grid, pts: np.ndarray, max_waypoints: int) -> np.ndarray:
    n = len(pts)
    for span in (math.ceil((n - 1) / (max_waypoints - 1)), n):
        kept = [0]
        i = 0
        while i < n - 1:
            j = i + 1
            while j + 1 < n and j + 1 - i <= span and segment_clear(grid, pts[i], pts[j + 1]):
                j += 1
            kept.append(j)
            i = j
        if len(kept) <= max_waypoints:
            return pts[kept]
    raise BaselineError(
        f"smooth_path: max_waypoints = {max_waypoints} is too few for this path around the obstacles; "
        f"at least {len(kept)} waypoints are needed"
    )
