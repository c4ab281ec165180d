"""Action sets of one boat: the single source of move geometry for policies, training and simulators.

Conventions (docs/ARCHITECTURE.md): a move is ``(drow, dcol)``; North = +row, East = +col.

- ``"four"``: 0=N(+1,0), 1=E(0,+1), 2=S(-1,0), 3=W(0,-1). The heading argument is ignored; the heading
  returned by :func:`step` is the direction moved (0..7), so callers can switch action sets mid-run.
- ``"heading3"``: the paper's forward-only set over 8 headings ``h*45`` degrees counter-clockwise from East:
  0 = turn left 45 (new heading h+1), 1 = straight (h), 2 = turn right 45 (h-1). The new heading is the
  direction moved. Diagonal moves are allowed here only; a diagonal move needs just its target cell to be
  navigable (boats are not blocked by touching corners).

A move is *valid* when its target cell is inside the grid and navigable. Invalid moves are removed from the
softmax, never punished; with no valid move the boat stays.
"""

from __future__ import annotations

import numpy as np

from .grid import Cell

ACTION_SETS = ("four", "heading3")

# Headings 0..7, h*45 degrees counter-clockwise from East, as (drow, dcol).
HEADINGS: tuple[tuple[int, int], ...] = ((0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1))
HEADING_DR = np.array([d[0] for d in HEADINGS], dtype=np.int64)
HEADING_DC = np.array([d[1] for d in HEADINGS], dtype=np.int64)

FOUR_MOVES: tuple[tuple[int, int], ...] = ((1, 0), (0, 1), (-1, 0), (0, -1))
# Heading index (direction) of each "four" action: N=2, E=0, S=6, W=4.
FOUR_DIRECTIONS = np.array([2, 0, 6, 4], dtype=np.int64)

ACTION_SET_CODES = {"four": 0, "heading3": 1}


def check_action_set(action_set: str) -> str:
    if action_set not in ACTION_SETS:
        raise ValueError(f"unknown action_set {action_set!r}; expected one of {ACTION_SETS}")
    return action_set


def n_actions(action_set: str) -> int:
    return 4 if check_action_set(action_set) == "four" else 3


def action_direction(action_set: str, heading: int, action: int) -> int:
    """Heading index (0..7) of the direction an action moves in."""
    if check_action_set(action_set) == "four":
        if not 0 <= action < 4:
            raise ValueError(f"action {action} out of range for action_set 'four' (0..3)")
        return int(FOUR_DIRECTIONS[action])
    if not 0 <= action < 3:
        raise ValueError(f"action {action} out of range for action_set 'heading3' (0..2)")
    if not 0 <= heading < 8:
        raise ValueError(f"heading {heading} out of range (0..7)")
    return (heading + 1 - action) % 8


def step(action_set: str, cell: Cell, heading: int, action: int) -> tuple[Cell, int]:
    """Next cell and heading after an action (no validity check: see :func:`valid_mask`)."""
    d = action_direction(action_set, int(heading), int(action))
    return (int(cell[0]) + HEADINGS[d][0], int(cell[1]) + HEADINGS[d][1]), d


def valid_mask(navigable: np.ndarray, action_set: str, cell: Cell, heading: int) -> np.ndarray:
    """Boolean mask of the actions whose target cell is in the grid and navigable."""
    h, w = navigable.shape
    na = n_actions(action_set)
    out = np.zeros(na, dtype=bool)
    for a in range(na):
        (r, c), _ = step(action_set, cell, heading, a)
        out[a] = 0 <= r < h and 0 <= c < w and bool(navigable[r, c])
    return out
