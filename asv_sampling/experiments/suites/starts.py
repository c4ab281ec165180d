"""Start specifications of the suites: a named configuration (team.START_KINDS) or explicit cells R,C[;R,C...]."""

from __future__ import annotations

from ...core.grid import Grid
from ...core.team import START_KINDS, TeamError
from ...core.team import parse_cells as parse_team_cells
from ..runner import ExperimentError


def parse_cells(spec: str) -> list[tuple[int, int]] | None:
    """Explicit start cells ``R,C[;R,C...]`` or None for a named configuration; ExperimentError if malformed."""
    if spec in START_KINDS:
        return None
    try:
        return parse_team_cells(spec)
    except TeamError as exc:
        raise ExperimentError(f"--start: {spec!r} is neither same|random|corners nor R,C[;R,C...]: {exc}") from None


def check_start(grid: Grid, spec: str, n_boats: int) -> None:
    """Validate explicit start cells against the grid before any trial runs."""
    cells = parse_cells(spec)
    if cells is None:
        return
    if len(cells) not in (1, n_boats):
        raise ExperimentError(f"--start: {len(cells)} cells given for {n_boats} robots (give 1 or {n_boats})")
    for c in cells:
        if not grid.in_bounds(c):
            raise ExperimentError(f"--start: cell {c[0]},{c[1]} is outside the {grid.shape[0]}x{grid.shape[1]} grid")
        if not grid.is_navigable(c):
            raise ExperimentError(f"--start: cell {c[0]},{c[1]} is not navigable")

