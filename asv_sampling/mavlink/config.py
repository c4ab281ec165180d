"""How the ground-station client reaches one vehicle and how patient it is: :class:`ClientConfig`.

Why a module of its own: the client, the vehicle model (``vehicle``) and the target logic (``targets``) all read
these options; with the dataclass in ``client`` they imported each other in a circle. Here it depends on
nothing of theirs (only ``link`` for the connection-string check), so imports run one way:
``config`` <- ``vehicle`` <- ``targets`` <- ``client``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .link import parse_connection


@dataclass
class ClientConfig:
    """How to reach one vehicle and how patient to be. Times are wall seconds unless noted."""

    connection: str
    source_system: int = 255  # ArduPilot's SYSID_MYGCS default: only its heartbeats count for the failsafe
    source_component: int = 190  # MAV_COMP_ID_MISSIONPLANNER
    target_system: int = 0  # 0: the first autopilot heard
    target_component: int = 1
    heartbeat_hz: float = 1.0  # of autopilot time
    link_timeout_s: float = 3.0
    reconnect: bool = True
    reconnect_period_s: float = 1.0
    position_rate_hz: float = 5.0  # GLOBAL_POSITION_INT, autopilot time
    status_rate_hz: float = 1.0  # GPS_RAW_INT, EKF_STATUS_REPORT, SYS_STATUS, POSITION_TARGET_GLOBAL_INT, NAV_...
    progress_timeout_s: float = 30.0  # autopilot s without progress towards the target: re-issue, then stuck
    progress_min_m: float = 0.5  # what counts as progress
    arrival_radius: float = 3.0
    signing_key_file: str | None = None
    signing_link_id: int = 1
    baud: int = 57600

    def validate(self) -> ClientConfig:
        for name in ("heartbeat_hz", "link_timeout_s", "reconnect_period_s", "position_rate_hz", "status_rate_hz",
                     "progress_timeout_s", "progress_min_m", "arrival_radius"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"mavlink client option {name} must be a positive number, got {v!r}")
        for name in ("source_system", "source_component", "target_component"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 1 <= v <= 255):
                raise ValueError(f"mavlink client option {name} must be an integer 1..255, got {v!r}")
        if not (isinstance(self.target_system, int) and 0 <= self.target_system <= 255):
            raise ValueError(f"mavlink client option target_system must be 0..255, got {self.target_system!r}")
        parse_connection(self.connection, self.baud)
        return self
