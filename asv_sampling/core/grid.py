"""The survey area as a grid of prior scores: the one place for grid geometry.

Conventions (REP 103/105, same as nav_msgs/OccupancyGrid):
- ``scores[row, col]``; row 0 is the southmost row, col 0 the westmost column.
- ``origin`` is the map-frame (ENU, metres) position of the *outer corner* of cell (0, 0), as in
  ``OccupancyGrid.info.origin``; the centre of cell (r, c) is
  ``(origin_x + (c + 0.5) * resolution, origin_y + (r + 0.5) * resolution)``.
- North is +row (+y), East is +col (+x).
- ``geo_origin`` is the (latitude, longitude) in degrees of the map-frame origin (x = y = 0), used by the
  autopilot bridge to place the grid on the Earth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class GridError(ValueError):
    """A scoremap or its geometry is invalid; the message names the field and value."""


Cell = tuple[int, int]


@dataclass(frozen=True)
class Grid:
    """Prior scoremap plus navigability and geometry. Immutable: beliefs copy ``scores``."""

    scores: np.ndarray
    navigable: np.ndarray = field(default=None)  # type: ignore[assignment]
    resolution: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)
    geo_origin: tuple[float, float] | None = None
    source: str = "<array>"

    def __post_init__(self) -> None:
        src = self.source
        scores = np.asarray(self.scores)
        if scores.ndim != 2:
            raise GridError(f"{src}: scores must be a 2-D array, got shape {scores.shape}")
        if scores.size == 0:
            raise GridError(f"{src}: scores is empty (shape {scores.shape})")
        if not np.issubdtype(scores.dtype, np.number) or np.issubdtype(scores.dtype, np.complexfloating):
            raise GridError(f"{src}: scores must be real numbers, got dtype {scores.dtype}")
        scores = scores.astype(np.float64, copy=True)
        bad = ~np.isfinite(scores)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise GridError(
                f"{src}: scores contain {int(bad.sum())} non-finite value(s) (NaN/inf), first at "
                f"[row {r}, col {c}] = {scores[r, c]}"
            )
        if (scores < 0).any():
            r, c = np.argwhere(scores < 0)[0]
            raise GridError(
                f"{src}: scores must be >= 0; {int((scores < 0).sum())} negative, first at "
                f"[row {r}, col {c}] = {scores[r, c]}"
            )
        if self.navigable is None:
            nav = np.ones(scores.shape, dtype=bool)
        else:
            nav = np.asarray(self.navigable)
            if nav.shape != scores.shape:
                raise GridError(
                    f"{src}: navigable mask has shape {nav.shape}, scores have shape {scores.shape}"
                )
            if nav.dtype != bool:
                if not np.isin(nav, (0, 1)).all():
                    raise GridError(f"{src}: navigable must be boolean (0/1), got values {np.unique(nav)[:5]}")
                nav = nav.astype(bool)
            nav = nav.copy()
        if not nav.any():
            raise GridError(f"{src}: no navigable cell in the {scores.shape[0]}x{scores.shape[1]} grid")
        try:
            res = float(self.resolution)
        except (TypeError, ValueError):
            raise GridError(f"{src}: resolution must be a number, got {self.resolution!r}") from None
        if not np.isfinite(res) or res <= 0:
            raise GridError(f"{src}: resolution must be a positive number of metres, got {self.resolution!r}")
        origin = _pair(self.origin, "origin", src)
        geo = None if self.geo_origin is None else _pair(self.geo_origin, "geo_origin", src)
        if geo is not None and not (-90.0 <= geo[0] <= 90.0 and -180.0 <= geo[1] <= 180.0):
            raise GridError(f"{src}: geo_origin must be (lat, lon) in degrees, got {geo}")
        scores[~nav] = 0.0  # nothing is ever collected where a boat cannot go
        scores.setflags(write=False)
        nav.setflags(write=False)
        object.__setattr__(self, "scores", scores)
        object.__setattr__(self, "navigable", nav)
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "geo_origin", geo)

    # --- geometry -------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.scores.shape  # type: ignore[return-value]

    @property
    def d_max_cells(self) -> float:
        """The area's diagonal in cells: communication ranges are fractions of it."""
        h, w = self.shape
        return float(np.hypot(h, w))

    @property
    def d_max(self) -> float:
        """The area's diagonal in metres (D_max of the paper)."""
        return self.d_max_cells * self.resolution

    def in_bounds(self, cell: Cell) -> bool:
        r, c = cell
        return 0 <= r < self.shape[0] and 0 <= c < self.shape[1]

    def is_navigable(self, cell: Cell) -> bool:
        return self.in_bounds(cell) and bool(self.navigable[cell])

    def cell_center(self, cell: Cell) -> tuple[float, float]:
        """Map-frame (x, y) of a cell's centre, metres."""
        r, c = cell
        return (self.origin[0] + (c + 0.5) * self.resolution, self.origin[1] + (r + 0.5) * self.resolution)

    def cell_at(self, x: float, y: float) -> Cell | None:
        """The cell containing map-frame point (x, y), or None outside the grid."""
        c = int(np.floor((x - self.origin[0]) / self.resolution))
        r = int(np.floor((y - self.origin[1]) / self.resolution))
        return (r, c) if self.in_bounds((r, c)) else None

    def navigable_cells(self) -> np.ndarray:
        """(N, 2) int array of navigable [row, col] in row-major order."""
        return np.argwhere(self.navigable)

    def with_scores(self, scores: np.ndarray) -> Grid:
        """Same geometry and mask, new scores (validated)."""
        return Grid(scores, self.navigable, self.resolution, self.origin, self.geo_origin, self.source)


def _pair(value: object, name: str, src: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise GridError(f"{src}: {name} must be a pair of numbers, got {value!r}") from None
    if not (np.isfinite(a) and np.isfinite(b)):
        raise GridError(f"{src}: {name} must be finite, got {value!r}")
    return (a, b)
