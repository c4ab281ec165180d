"""The position target: when Rover acts on one, how it is sent, when it is sent again, how far off it is.

Why one place: what makes a target the vehicle acts on, when to send it again and what counts as arrived are
ArduPilot behaviour, and they change together. Rover silently drops position targets outside GUIDED and those
that do not ignore acceleration, so targets go out as SET_POSITION_TARGET_GLOBAL_INT, frame
GLOBAL_RELATIVE_ALT_INT, type_mask 0x0DF8, only while the vehicle is in GUIDED (and, unless asked otherwise,
armed). The current target is sent again every ``resend_period_s`` of autopilot time while the vehicle is in
GUIDED, and confirmed from the vehicle's POSITION_TARGET_GLOBAL_INT echo.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from asv_sampling.core.geodesy import geodetic_to_enu

from .protocol import MODE_GUIDED, POSITION_TYPE_MASK, mavlink
from .vehicle import VehicleState

if TYPE_CHECKING:
    from .client import ClientConfig

Target = tuple[float, float, float]  # lat, lon degrees; alt metres (relative to home)
ECHO_TOLERANCE_DEG = 2e-7  # the echo is in 1e-7 degree integers: one step of rounding either way


def refusal(lat: float, lon: float, st: VehicleState, require_armed: bool, connection: str) -> str | None:
    """Why the vehicle would not act on a target now (None: it would)."""
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        return f"target ({lat}, {lon}) is not a valid latitude/longitude"
    if not st.link_up:
        return f"link to {connection} is down"
    if st.mode != MODE_GUIDED:
        return f"vehicle is in {st.mode_name}, not GUIDED: ArduPilot Rover ignores position targets outside GUIDED"
    if require_armed and not st.armed:
        return "vehicle is disarmed: it would hold the target but not move"
    return None


def echoes(st: VehicleState, target: Target) -> bool:
    """The vehicle reports ``target`` as its own (POSITION_TARGET_GLOBAL_INT)."""
    e = st.target_echo
    return e is not None and abs(e[0] - target[0]) < ECHO_TOLERANCE_DEG and abs(e[1] - target[1]) < ECHO_TOLERANCE_DEG


def distance(st: VehicleState, target: Target | None) -> float | None:
    """Metres from the vehicle's last position to ``target`` (None: no target or no position yet)."""
    if target is None or st.lat is None:
        return None
    x, y = geodetic_to_enu(st.lat, st.lon, target[0], target[1])
    return math.hypot(x, y)


class Targets:
    """The target the vehicle should drive to (``current``, or None) and its re-send schedule.

    ``send(fn_name, *args)`` writes one pymavlink message (the client's link); ``cfg`` is read at each use, so a
    target system adopted from the first heartbeat is the one addressed.
    """

    def __init__(self, cfg: ClientConfig, send: Callable[..., bool]) -> None:
        self.cfg = cfg
        self._send = send
        self.current: Target | None = None
        self._next_resend = 0.0
        self.sent_count = 0

    def set(self, lat: float, lon: float, alt: float, now: float, autopilot_second: float) -> bool:
        """Make (lat, lon, alt) the target and send it now; False when the write failed (it stays the target)."""
        self.current = (float(lat), float(lon), float(alt))
        self._next_resend = now + self.cfg.resend_period_s * autopilot_second
        return self._write(*self.current)

    def clear(self) -> None:
        self.current = None

    def maintain(self, now: float, mode: int | None, autopilot_second: float) -> None:
        """From the I/O loop: re-send the current target when it is due and the vehicle is in GUIDED."""
        if self.current is not None and now >= self._next_resend:
            self._next_resend = now + self.cfg.resend_period_s * autopilot_second
            if mode == MODE_GUIDED:
                self._write(*self.current)

    def _write(self, lat: float, lon: float, alt: float) -> bool:
        ok = self._send(
            "set_position_target_global_int_send", 0, self.cfg.target_system, self.cfg.target_component,
            mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_TYPE_MASK, int(round(lat * 1e7)), int(round(lon * 1e7)),
            alt, 0, 0, 0, 0, 0, 0, 0, 0,
        )
        if ok:
            self.sent_count += 1
        return ok
