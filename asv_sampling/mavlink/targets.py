"""The position target: when Rover acts on one, how it is sent, when it is sent again, when it is reached.

Why one place: what makes a target the vehicle acts on, when to send it again and what counts as arrived are
ArduPilot behaviour, and they change together (read from Rover's mode_guided.cpp, AR_WPNav.cpp, mode_loiter.cpp):

* Rover silently drops position targets outside GUIDED and those that do not ignore acceleration, so targets go
  out as SET_POSITION_TARGET_GLOBAL_INT, frame GLOBAL_RELATIVE_ALT_INT, type_mask 0x0DF8, only while the vehicle
  is in GUIDED (and, unless asked otherwise, armed).
* Arrival is the autopilot's: GUIDED reaches a destination when its (input-shaped) target is there and the boat
  is within WP_RADIUS (with GUID_OPTIONS S-curves also once past the finish line), sends MISSION_ITEM_REACHED(0)
  once, and a boat then *loiters at its stopping point*, not at the target: it drifts freely inside LOIT_RADIUS.
  So a boat may sit up to about WP_RADIUS + LOIT_RADIUS from the target and never get closer.
* A target sent while the boat loiters starts a new leg from where the boat is: re-sending a target the boat is
  within WP_RADIUS of counts as reached at once and moves the loiter point to the boat. Periodic re-sends make
  the boat follow its own drift. Targets are therefore sent again only when the autopilot lost them: it left and
  re-entered GUIDED (a rebooted vehicle comes back in another mode first), or, before arrival, its
  POSITION_TARGET_GLOBAL_INT names another point for longer than ``ECHO_GRACE`` autopilot seconds, doubling the wait after each such
  re-send (a ground station reading a backlog of old telemetry must not flood the link). After arrival the
  echo is the loiter point, and that is expected.
* A per-target progress watchdog: no progress of ``progress_min_m`` towards the target for ``progress_timeout_s``
  autopilot seconds (GUIDED, armed, not arrived) re-issues the target once; as long as there is still none after
  as long again, the boat is reported stuck.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

from asv_sampling.core.geodesy import geodetic_to_enu

from .config import ClientConfig
from .protocol import MODE_GUIDED, POSITION_TYPE_MASK, mavlink
from .vehicle import VehicleState

LOG = logging.getLogger("asv_sampling.mavlink")

Target = tuple[float, float, float]  # lat, lon degrees; alt metres (relative to home)
ECHO_TOLERANCE_DEG = 2e-7  # the echo is in 1e-7 degree integers: one step of rounding either way
ECHO_GRACE = 3.0  # autopilot s a differing echo is tolerated after a send (the echo streams at 1 Hz)
REACHED_BY_MESSAGE, REACHED_BY_DISTANCE = "MISSION_ITEM_REACHED", "NAV_CONTROLLER_OUTPUT"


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


def same_point(a: tuple[float, ...] | None, b: tuple[float, ...] | None) -> bool:
    return (a is not None and b is not None and abs(a[0] - b[0]) < ECHO_TOLERANCE_DEG
            and abs(a[1] - b[1]) < ECHO_TOLERANCE_DEG)


def echoes(st: VehicleState, target: Target) -> bool:
    """The vehicle reports ``target`` as its own (POSITION_TARGET_GLOBAL_INT)."""
    return same_point(st.target_echo, target)


def distance(st: VehicleState, target: Target | None) -> float | None:
    """Metres from the vehicle's last position to ``target`` (None: no target or no position yet)."""
    if target is None or st.lat is None or st.lon is None:
        return None
    x, y = geodetic_to_enu(st.lat, st.lon, target[0], target[1])
    return math.hypot(x, y)


@dataclass(frozen=True)
class TargetStatus:
    """The current target as the ground station knows it."""

    target: Target | None = None
    confirmed: bool = False  # the vehicle echoed it (POSITION_TARGET_GLOBAL_INT)
    reached: bool = False  # the autopilot declared arrival at it
    reached_by: str = ""  # REACHED_BY_MESSAGE or REACHED_BY_DISTANCE
    stuck: bool = False  # the watchdog saw no progress after a re-issue
    resends: int = 0  # re-sends of this target, all causes
    last_resend: str = ""  # why it was last re-sent


class Targets:
    """The target the vehicle should drive to, its arrival and its re-sends; safe to use from any thread.

    ``send(fn_name, *args)`` writes one pymavlink message (the client's link); ``cfg`` is read at each use, so a
    target system adopted from the first heartbeat is the one addressed. ``on_reached(target, how)`` runs on the
    I/O thread, outside the lock, once per target when the autopilot declares arrival.
    """

    def __init__(self, cfg: ClientConfig, send: Callable[..., bool],
                 on_reached: Callable[[Target, str], None] | None = None) -> None:
        self.cfg = cfg
        self._send = send
        self._on_reached = on_reached
        self._lock = threading.Lock()
        self._status = TargetStatus()
        self._sent_at = 0.0
        self._last_mode: int | None = None  # the last mode heard (a link loss in between is not a mode change)
        self._best: float | None = None
        self._progress_at = 0.0
        self._reissued = False
        self._echo_resends = 0  # re-sends of the current target for a differing echo (the backoff's exponent)
        self.sent_count = 0

    @property
    def current(self) -> Target | None:
        return self._status.target

    @property
    def status(self) -> TargetStatus:
        with self._lock:
            return self._status

    def set(self, lat: float, lon: float, alt: float, now: float) -> bool:
        """Make (lat, lon, alt) the target and send it now; False when the write failed (it stays the target).

        The same target again (a reconnect, a repeated waypoint) keeps its arrival: the planner was told once.
        """
        target = (float(lat), float(lon), float(alt))
        with self._lock:
            st = self._status
            if same_point(st.target, target):
                self._status = TargetStatus(target, st.confirmed, st.reached, st.reached_by, False, st.resends,
                                            st.last_resend)
            else:
                self._status = TargetStatus(target)
            self._sent_at = now
            self._echo_resends = 0
            self._last_mode = MODE_GUIDED  # only sent in GUIDED (``refusal``): not a re-entry for ``maintain``
            self._restart_watchdog(now)
        return self._write(*target)

    def clear(self) -> None:
        with self._lock:
            self._status = TargetStatus()

    def resend(self, reason: str, now: float) -> bool:
        """Send the current target again because the autopilot lost it (logged with ``reason``)."""
        with self._lock:
            st = self._status
            if st.target is None:
                return False
            self._status = TargetStatus(st.target, False, st.reached, st.reached_by, st.stuck, st.resends + 1, reason)
            self._sent_at = now
            target = st.target
        LOG.info("re-sent target (%.7f, %.7f): %s", target[0], target[1], reason)
        return self._write(*target)

    # ----- what the vehicle says (I/O thread) ---------------------------------------------------------------
    def on_echo(self, st: VehicleState, now: float, autopilot_second: float) -> None:
        """POSITION_TARGET_GLOBAL_INT: confirms the target, or, before arrival, says the autopilot lost it."""
        with self._lock:
            cur = self._status
            if cur.target is None or st.target_echo is None:
                return
            if same_point(st.target_echo, cur.target):
                if not cur.confirmed:
                    self._status = TargetStatus(cur.target, True, cur.reached, cur.reached_by, cur.stuck,
                                                cur.resends, cur.last_resend)
                return
            # _last_mode is maintain's: a GUIDED re-entry it has not handled yet is its re-send, not this one's
            lost = (not cur.reached and st.mode == MODE_GUIDED and st.armed and self._last_mode == MODE_GUIDED
                    and now - self._sent_at > ECHO_GRACE * autopilot_second * 2 ** min(self._echo_resends, 6))
            if lost:
                self._echo_resends += 1
        if lost:
            echo = st.target_echo
            self.resend(f"the vehicle reports target ({echo[0]:.7f}, {echo[1]:.7f}) instead", now)

    def on_mission_item_reached(self, seq: int, st: VehicleState) -> None:
        """MISSION_ITEM_REACHED(0) in GUIDED: arrival, if it is about the current target.

        A message already on its way when a new target went out would be about the previous one: it counts only
        once the vehicle has echoed the current target, or with the boat within WP_RADIUS of it.
        """
        if seq != 0 or st.mode != MODE_GUIDED:
            return
        with self._lock:
            cur = self._status
            if cur.target is None or cur.reached:
                return
            d = distance(st, cur.target)
            near = d is not None and st.wp_radius is not None and d <= st.wp_radius
            if not (cur.confirmed or near):
                LOG.debug("MISSION_ITEM_REACHED before the vehicle echoed the current target: taken as the last one's")
                return
        self._mark_reached(REACHED_BY_MESSAGE)

    def on_nav_output(self, wp_dist: int, st: VehicleState) -> None:
        """NAV_CONTROLLER_OUTPUT: the autopilot's distance to its destination within its WP_RADIUS counts as arrival,
        when that destination is the current target (echoed) and the boat's reported position agrees (wp_dist is
        whole metres, truncated)."""
        with self._lock:
            cur = self._status
            if cur.target is None or cur.reached or st.wp_radius is None or not same_point(st.target_echo, cur.target):
                return
            d = distance(st, cur.target)
            if not (st.mode == MODE_GUIDED and wp_dist <= st.wp_radius and d is not None and d <= st.wp_radius):
                return
        self._mark_reached(REACHED_BY_DISTANCE)

    def _mark_reached(self, how: str) -> None:
        with self._lock:
            cur = self._status
            if cur.target is None or cur.reached:
                return
            self._status = TargetStatus(cur.target, cur.confirmed, True, how, False, cur.resends, cur.last_resend)
            target = cur.target
        LOG.info("vehicle arrived at target (%.7f, %.7f) (%s)", target[0], target[1], how)
        if self._on_reached is not None:
            self._on_reached(target, how)

    # ----- periodic (I/O thread) --------------------------------------------------------------------------
    def maintain(self, now: float, st: VehicleState, autopilot_second: float) -> None:
        """Re-send after the vehicle re-entered GUIDED; run the progress watchdog.

        A link that drops and comes back with the vehicle still in GUIDED is no mode change: the target is still
        there if the echo says so, and the echo rule re-sends it if not (before arrival; after it the boat loiters
        where it arrived, as it should)."""
        entered = False
        if st.link_up and st.mode is not None:
            entered = st.mode == MODE_GUIDED and self._last_mode != MODE_GUIDED
            self._last_mode = st.mode
        if self.current is None:
            return
        if entered:
            self.resend("the vehicle is back in GUIDED (a mode change drops the target)", now)
            with self._lock:
                self._restart_watchdog(now)
            return
        self._watchdog(now, st, autopilot_second)

    def _restart_watchdog(self, now: float) -> None:
        self._best, self._progress_at, self._reissued = None, now, False

    def _watchdog(self, now: float, st: VehicleState, autopilot_second: float) -> None:
        with self._lock:
            cur = self._status
            d = distance(st, cur.target)
            if cur.reached or d is None or not (st.mode == MODE_GUIDED and st.armed and st.link_up):
                self._progress_at = now  # the clock only runs while the boat should be driving
                return
            if self._best is None or d < self._best - self.cfg.progress_min_m:
                self._best, self._progress_at = d, now
                if cur.stuck:
                    self._status = TargetStatus(cur.target, cur.confirmed, cur.reached, cur.reached_by, False,
                                                cur.resends, cur.last_resend)
                    LOG.info("boat moving towards its target again (%.1f m to go)", d)
                return
            if now - self._progress_at < self.cfg.progress_timeout_s * autopilot_second:
                return
            self._progress_at = now
            reissue = not self._reissued
            self._reissued = True
            if not reissue and not cur.stuck:
                self._status = TargetStatus(cur.target, cur.confirmed, cur.reached, cur.reached_by, True,
                                            cur.resends, cur.last_resend)
        if reissue:
            self.resend(f"no progress towards it for {self.cfg.progress_timeout_s:g} autopilot s ({d:.1f} m to go)",
                        now)
        elif not cur.stuck:
            LOG.error("boat stuck: no progress towards its target for %g autopilot s after a re-issue (%.1f m to go)",
                      2 * self.cfg.progress_timeout_s, d)

    def _write(self, lat: float, lon: float, alt: float) -> bool:
        ok = self._send(
            "set_position_target_global_int_send", 0, self.cfg.target_system, self.cfg.target_component,
            mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_TYPE_MASK, int(round(lat * 1e7)), int(round(lon * 1e7)),
            alt, 0, 0, 0, 0, 0, 0, 0, 0,
        )
        if ok:
            self.sent_count += 1
        return ok
