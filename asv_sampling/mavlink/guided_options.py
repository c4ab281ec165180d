"""The interface of a guided mission (:class:`~asv_sampling.mavlink.guided_mission.GuidedMission`): how a boat is
driven (its options, the bridge's parameters of the same names) and what the mission tells its driver.

Why apart from the mission: a driver (the ROS bridge, a test, a boat's bring-up) builds options and handles events
without the mission's threads and rules, and the mission's module stays about the rules.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

from .mission import BOOT_TIMEOUT_S

END_ACTIONS = ("loiter", "rtl", "hold")


def parse_end_action(value: Any) -> str:
    """What the boat does when the planner is done or failed (one of END_ACTIONS)."""
    if value not in END_ACTIONS:
        raise ValueError(f"must be one of {', '.join(END_ACTIONS)}, got {value!r}")
    return value
@dataclass
class GuidedOptions:
    """How one boat is driven (the bridge's parameters of the same names). Times are wall seconds."""

    boat_index: int = 0  # in vehicle_state and logs
    arrival_radius: float = 3.0  # metres counted as at the target (vehicle_state.at_target)
    fence_margin: float = 0.0  # metres the grid bounds are shrunk by for the waypoint fence
    auto_arm: bool = True  # wait for readiness, GUIDED, arm on every link session
    require_signing: bool = True  # never arm over an unsigned link (a real boat: anyone with a radio could steer it)
    resume_after_failsafe: bool = True  # with auto_arm: engage again after "GCS Failsafe Cleared"
    connect_timeout: float = 60.0  # for the first vehicle heartbeat, before retrying
    ready_timeout: float = 120.0  # for fix / home / EKF, before retrying
    command_timeout: float = 5.0  # per mode / arm attempt
    command_retries: int = 5
    end_action: str = "loiter"  # when the planner is done or failed: loiter | rtl | hold
    upload_fence: bool = False  # the fence polygon as the autopilot's geofence, once connected
    boot_timeout: float = BOOT_TIMEOUT_S  # how long the geofence upload waits for a vehicle still initialising
    hold_on_exit: bool = True  # HOLD at close when the mission is not over
    clock_wait_reason: str = "the mission clock has not started"  # said when a waypoint waits for the clock

    def validate(self) -> GuidedOptions:
        try:
            parse_end_action(self.end_action)
        except ValueError as exc:
            raise ValueError(f"guided mission option end_action {exc}") from None
        for name in ("arrival_radius", "connect_timeout", "ready_timeout", "command_timeout", "boot_timeout",
                     "fence_margin"):
            v, zero_ok = getattr(self, name), name == "fence_margin"
            if not (isinstance(v, int | float) and math.isfinite(v) and (v > 0 or (zero_ok and v == 0))):
                raise ValueError(f"guided mission option {name} must be a number {'>=' if zero_ok else '>'} 0, "
                                 f"got {v!r}")
        return self

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


@dataclass(frozen=True, slots=True)
class Fix:
    """A real position the vehicle reported (GLOBAL_POSITION_INT once its EKF has one, with a 3D fix)."""

    lat: float
    lon: float
    alt: float  # metres above mean sea level
    fix_type: int  # GPS_RAW_INT fix type (3: 3D)


def _ignore(*_args: Any) -> None:
    return None


@dataclass
class GuidedEvents:
    """What the mission tells its driver; each runs on the client's I/O thread or the supervisor thread."""

    # each real position: the fix, and the map-frame pose (x, y m, yaw rad ENU) once the geodetic origin is known
    position: Callable[[Fix, tuple[float, float, float] | None], None] = _ignore
    state: Callable[[dict[str, Any]], None] = _ignore  # on change, when it matters, and at 1 Hz
    reached: Callable[[float, float], None] = _ignore  # the map target the autopilot declared arrival at
