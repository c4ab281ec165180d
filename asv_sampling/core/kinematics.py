"""Unicycle boat kinematics: a boat that turns toward its waypoint at a bounded rate and moves at a bounded speed.

Why: tests and rehearsals need boats that take time to reach a cell and cannot turn on the spot, without an
autopilot; the ``kinematic_sim`` node integrates this model on its timer. Pure: map metres, radians (ENU, yaw
counter-clockwise from east), seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SUBSTEP = 0.05  # seconds of simulated time per integration sub-step


@dataclass
class BoatState:
    """Position (map metres) and yaw (radians, ENU) of a simulated boat."""

    x: float
    y: float
    yaw: float


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def step_unicycle(
    state: BoatState,
    target: tuple[float, float] | None,
    dt: float,
    max_speed: float,
    max_turn_rate: float,
    tolerance: float,
) -> BoatState:
    """Advance ``state`` by ``dt`` seconds toward ``target`` (sub-stepped).

    The boat turns toward the target at most ``max_turn_rate`` and moves at ``max_speed * cos(heading error)``
    (no forward speed while pointing away), so it never orbits a close target; within ``tolerance`` it stops on it.
    """
    if target is None or dt <= 0:
        return state
    x, y, yaw = state.x, state.y, state.yaw
    n = max(1, math.ceil(dt / SUBSTEP))
    h = dt / n
    tx, ty = target
    for _ in range(n):
        dx, dy = tx - x, ty - y
        dist = math.hypot(dx, dy)
        if dist <= tolerance:
            x, y = tx, ty
            break
        bearing = math.atan2(dy, dx)
        err = wrap_angle(bearing - yaw)
        turn = max(-max_turn_rate * h, min(max_turn_rate * h, err))
        yaw = wrap_angle(yaw + turn)
        err = wrap_angle(bearing - yaw)
        advance = max_speed * max(0.0, math.cos(err)) * h
        if advance >= dist and abs(err) < 0.2:
            x, y = tx, ty
            break
        advance = min(advance, dist)
        x += advance * math.cos(yaw)
        y += advance * math.sin(yaw)
    return BoatState(x, y, yaw)
