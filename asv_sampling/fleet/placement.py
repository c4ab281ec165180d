"""The fleet on its field: the mission's grid and truth, the dock's cell, every boat's start cell.

Why apart from loading: a fleet file is checked without its map; whatever needs the map (cells, geodetic points,
the truth field) is checked here, where it is used, so a setting that belongs to one field (the default fleet's
dock) never stops a mission on another field that does not use it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

from .model import FleetConfig, FleetConfigError, field_error, truth_seed

if TYPE_CHECKING:
    from ..core.grid import Cell, Grid


def load_field(fleet: FleetConfig) -> Grid:
    """The mission's Grid (core loader), with the fleet's geo_origin override; FleetConfigError on failure."""
    from ..core.grid import GridError
    from ..core.scoremaps import load_scoremap

    try:
        grid = load_scoremap(fleet.field, **dict(fleet.field_options))
    except (GridError, ValueError, TypeError) as exc:
        raise FleetConfigError(f"{fleet.source}: field {fleet.field!r}: {exc}") from None
    except OSError as exc:
        raise FleetConfigError(f"{fleet.source}: field {fleet.field!r}: {exc.strerror or exc}") from None
    if fleet.geo_origin is not None:
        grid = replace(grid, geo_origin=fleet.geo_origin)
    return grid


def load_truth(fleet: FleetConfig, grid: Grid) -> Grid | None:
    """The truth field on the mission grid, exactly as each sensor_sim builds it (None: no ``truth.field``)."""
    from ..core.grid import GridError
    from ..core.truth import truth_field

    if fleet.truth.field is None:
        return None
    try:
        return truth_field(grid, fleet.truth.field, seed=truth_seed(fleet))
    except (GridError, ValueError) as exc:
        raise field_error(fleet.source, "truth.field", str(exc)) from None
    except OSError as exc:
        raise field_error(fleet.source, "truth.field", f"{fleet.truth.field}: {exc.strerror or exc}") from None


def dock_cell(fleet: FleetConfig, grid: Grid) -> Cell | None:
    """The dock's cell on ``grid`` (a geodetic dock through the field's geo_origin); an error names the dock
    and, where it is land or off the field, the nearest navigable cell."""
    from ..core.geodesy import GeodesyError, geodetic_to_enu
    from ..core.team import nearest_navigable

    dock = fleet.dock
    if dock is None:
        return None
    src, key = dock.named_in
    if dock.cell is not None:
        cell, what = dock.cell, f"cell {list(dock.cell)}"
    else:
        lat, lon = dock.lat_lon  # type: ignore[misc]
        what = f"lat/lon ({lat}, {lon})"
        if grid.geo_origin is None:
            raise field_error(src, key, f"{what} needs a geodetic origin: the field has none; set "
                              "geo_origin: [lat, lon] or give the dock as [row, col]")
        try:
            x, y = geodetic_to_enu(lat, lon, *grid.geo_origin)
        except GeodesyError as exc:
            raise field_error(src, key, f"{what}: {exc}") from None
        at = grid.cell_at(x, y)
        if at is None:
            raise field_error(src, key, f"{what} is {x:.0f} m E, {y:.0f} m N of the field's origin: "
                              f"outside the {grid.shape[0]}x{grid.shape[1]}-cell field")
        cell, what = at, f"{what} (cell {list(at)})"
    if not grid.is_navigable(cell):
        where = "outside the grid" if not grid.in_bounds(cell) else "not navigable (land or too shallow)"
        near = nearest_navigable(grid, (float(cell[0]), float(cell[1])))
        raise field_error(src, key, f"{what} is {where} on the {grid.shape[0]}x{grid.shape[1]}-cell "
                          f"field; the nearest navigable cell is {list(near)}")
    return (int(cell[0]), int(cell[1]))


def with_starts(fleet: FleetConfig, grid: Grid) -> FleetConfig:
    """Fill every boat's start cell: per-boat starts win, the rest follow ``fleet.start`` as the core does
    (``dock``: every one from the dock's cell).

    Random starts use the team simulator's start stream (``default_rng([seed, STARTS_STREAM, 0])``) so a
    mission and ``simulate_team`` with the same seed start from the same cells.
    """
    import numpy as np

    from ..core.team import STARTS_STREAM, TeamError, resolve_starts

    dock = dock_cell(fleet, grid)  # checked whenever given, used by start: dock
    spec = fleet.start if isinstance(fleet.start, str) else [list(c) for c in fleet.start]
    if spec == "dock":
        spec = [list(dock)]  # type: ignore[arg-type]
    try:
        cells = resolve_starts(grid, spec, fleet.n_boats, np.random.default_rng([fleet.seed, STARTS_STREAM, 0]))
    except TeamError as exc:
        raise FleetConfigError(f"{fleet.source}: field 'start': {exc}") from None
    boats = []
    for b, cell in zip(fleet.boats, cells, strict=True):
        start = b.start if b.start is not None else cell
        if not grid.is_navigable(start):
            raise field_error(fleet.source, f"boats[{b.index}].start", f"{start} is outside the grid or not navigable")
        boats.append(replace(b, start=(int(start[0]), int(start[1]))))
    return replace(fleet, boats=tuple(boats))
