"""The fleet on its field: the mission's grid and truth, the dock's cell, every boat's start cell.

Why apart from loading: a fleet file is checked without its map; whatever needs the map (cells, geodetic points,
the truth field) is checked here, where it is used, so a setting that belongs to one field (the default fleet's
dock) never stops a mission on another field that does not use it.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from .model import OVERRIDES, FleetConfig, FleetConfigError, field_error, truth_seed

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
    and, where it is land or off the field, the nearest navigable cell (and, when ``--scoremap`` replaced the
    fleet file's field, that the file's dock was meant for the file's own field)."""
    from ..core.geodesy import GeodesyError, geodetic_to_enu
    from ..core.team import nearest_navigable

    dock = fleet.dock
    if dock is None:
        return None
    src, key = dock.named_in
    hint = _replaced_field_hint(fleet, src, "--dock R,C")
    if dock.cell is not None:
        cell, what = dock.cell, f"cell {list(dock.cell)}"
    else:
        lat, lon = dock.lat_lon  # type: ignore[misc]
        what = f"lat/lon ({lat}, {lon})"
        if grid.geo_origin is None:
            raise field_error(src, key, f"{what} needs a geodetic origin: the field has none; set "
                              f"geo_origin: [lat, lon] or give the dock as [row, col]{hint}")
        try:
            x, y = geodetic_to_enu(lat, lon, *grid.geo_origin)
        except GeodesyError as exc:
            raise field_error(src, key, f"{what}: {exc}") from None
        at = grid.cell_at(x, y)
        if at is None:
            raise field_error(src, key, f"{what} is {x:.0f} m E, {y:.0f} m N of the field's origin: "
                              f"outside the {grid.shape[0]}x{grid.shape[1]}-cell field{hint}")
        cell, what = at, f"{what} (cell {list(at)})"
    if not grid.is_navigable(cell):
        where = "outside the grid" if not grid.in_bounds(cell) else "not navigable (land or too shallow)"
        near = nearest_navigable(grid, (float(cell[0]), float(cell[1])))
        raise field_error(src, key, f"{what} is {where} on the {grid.shape[0]}x{grid.shape[1]}-cell "
                          f"field; the nearest navigable cell is {list(near)}{hint}")
    return (int(cell[0]), int(cell[1]))


def _replaced_field_hint(fleet: FleetConfig, src: str, what_to_pass: str) -> str:
    """'' unless a setting from the fleet file meets a field that ``--scoremap`` put in the file's field's place."""
    if fleet.field_source != OVERRIDES or src == OVERRIDES:
        return ""
    return (f" (it was set for the fleet file's own field, which --scoremap replaced by {Path(fleet.field).name}: "
            f"pass {what_to_pass})")


def with_starts(fleet: FleetConfig, grid: Grid) -> FleetConfig:
    """Fill every boat's start cell: per-boat starts win, the rest follow ``fleet.start`` as the core does
    (``dock``: every one from the dock's cell; ``corners``, the default, fits every field).

    Random starts use the team simulator's start stream (``default_rng([seed, STARTS_STREAM, 0])``) so a
    mission and ``simulate_team`` with the same seed start from the same cells.
    """
    import numpy as np

    from ..core.team import STARTS_STREAM, TeamError, resolve_starts

    spec = fleet.start if isinstance(fleet.start, str) else [list(c) for c in fleet.start]
    if spec == "dock":  # the dock is checked only here, where it is used: an unused dock fits every field
        spec = [list(dock_cell(fleet, grid))]  # type: ignore[arg-type]
    try:
        cells = resolve_starts(grid, spec, fleet.n_boats, np.random.default_rng([fleet.seed, STARTS_STREAM, 0]))
    except TeamError as exc:
        src = fleet.start_source
        raise field_error(src, "--start" if src == OVERRIDES else "start",
                          f"{exc}{_replaced_field_hint(fleet, src, '--start R,C;R,C or --start corners')}") from None
    boats = []
    for b, cell in zip(fleet.boats, cells, strict=True):
        start = b.start if b.start is not None else cell
        if not grid.is_navigable(start):
            hint = _replaced_field_hint(fleet, fleet.source, "--start R,C;R,C or --start corners")
            raise field_error(fleet.source, f"boats[{b.index}].start",
                              f"{start} is outside the grid or not navigable{hint}")
        boats.append(replace(b, start=(int(start[0]), int(start[1]))))
    return replace(fleet, boats=tuple(boats))


def time_limit_warning(fleet: FleetConfig, grid: Grid) -> str:
    """A warning when the simulated boats cannot take every sample before ``time_limit`` ('' = none).

    Why: the default fleet's ``time_limit`` (300 wall seconds) fits the built-in field's 5 m cells; on a field
    of coarser cells the same horizon takes longer, and a mission cut by its time limit is incomplete. The floor
    is one cell (``resolution`` metres) per sample at ``sim.max_speed``, at ``sim.time_scale`` times wall time;
    turns add to it (~15 % on the built-in field), so the warning comes once the floor passes 80 % of the limit.
    Boats on external autopilots (``mavlink``) move at their own speed and are left out.
    """
    import math

    if all(b.autopilot == "mavlink" for b in fleet.boats):
        return ""
    floor = fleet.horizon * grid.resolution / fleet.sim.max_speed / fleet.sim.time_scale
    if floor <= 0.8 * fleet.time_limit:
        return ""
    return (f"time_limit {fleet.time_limit:g} s may cut the mission short: {fleet.horizon} samples of "
            f"{grid.resolution:g} m cells at {fleet.sim.max_speed:g} m/s and x{fleet.sim.time_scale:g} take at "
            f"least {floor:.0f} s of wall time, more with turns; pass --time-limit {10 * math.ceil(floor / 5):d} "
            "(or a higher --time-scale)")
