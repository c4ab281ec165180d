"""What one vehicle has told the ground station: telemetry, the boot rule, link liveness, acks and texts.

Why apart from the client: this is the part a ground station must *believe* correctly, and each rule is
ArduPilot behaviour to live with. Incoming messages go through one handler table (message type -> method); each
handler updates the snapshot under ``cond`` and wakes the threads waiting on it. Rules kept here:

* the mode is only believed once two consecutive non-INITIALISING heartbeats agree after boot (SITL's first
  heartbeats say INITIALISING and sometimes flicker);
* the link is up from the first vehicle heartbeat and lost after ``link_timeout_s`` without one;
* one autopilot second, in wall seconds, is the median of the vehicle's 1 Hz heartbeat intervals (a SITL
  speedup makes it shorter), so periodic work can follow the autopilot's clock;
* MAVLink 2 STATUSTEXT chunks are joined into one text;
* a GLOBAL_POSITION_INT is a position only once the EKF has one: ArduPilot streams lat = lon = 0 before that,
  so a zero position, or one before home / the EKF origin is known or the EKF reports an absolute horizontal
  position, leaves ``lat``/``lon`` as they were and ``position_valid`` False;
* ... and only while the last GPS_RAW_INT said 3D fix or better: real SITL sends one GPS_RAW_INT with fix_type 1
  and a position ~70 km off just before its first fix, and a GPS that drops below 3D leaves the EKF
  dead-reckoning; neither is a position to plan from (``fix_type`` 0 until a GPS_RAW_INT is heard);
* WP_RADIUS and LOIT_RADIUS come from PARAM_VALUE (the client asks for them): arrival is the autopilot's.
"""

from __future__ import annotations

import collections
import logging
import math
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from .config import ClientConfig
from .protocol import (
    EKF_CONST_POS_MODE,
    EKF_POS_HORIZ_ABS,
    EKF_UNINITIALIZED,
    MODE_INITIALISING,
    MODE_NAMES,
    mavlink,
)

LOG = logging.getLogger("asv_sampling.mavlink")


@dataclass(frozen=True)
class VehicleState:
    """A snapshot of what the vehicle last reported (None: not heard yet)."""

    link_up: bool = False
    mode: int | None = None
    armed: bool = False
    system_status: int | None = None
    lat: float | None = None
    lon: float | None = None
    alt: float | None = None
    heading_deg: float | None = None
    vel_north: float = 0.0
    vel_east: float = 0.0
    position_stamp: float | None = None  # monotonic wall time of the last GLOBAL_POSITION_INT
    position_valid: bool = False  # the last GLOBAL_POSITION_INT was a real position (not pre-EKF zeros, 3D fix)
    time_boot_ms: int | None = None
    fix_type: int = 0
    satellites: int = 0
    ekf_flags: int | None = None
    home: tuple[float, float, float] | None = None
    last_statustext: str = ""
    target: tuple[float, float] | None = None
    target_echo: tuple[float, float] | None = None
    wp_dist: int | None = None  # NAV_CONTROLLER_OUTPUT: metres to the autopilot's destination (whole, truncated)
    wp_radius: float | None = None  # the autopilot's WP_RADIUS (PARAM_VALUE)
    loit_radius: float | None = None  # the autopilot's LOIT_RADIUS (PARAM_VALUE)
    reconnects: int = 0
    bad_signatures: int = 0  # signed, but not with our key (or altered): a wrong key, or a forger
    unsigned_refused: int = 0  # not signed at all while we hold a key: the vehicle has no key (SETUP_SIGNING)
    junk_bytes: int = 0

    @property
    def signature_refused(self) -> int:
        """Every message the signature check dropped, both kinds."""
        return self.bad_signatures + self.unsigned_refused

    @property
    def mode_name(self) -> str:
        return "UNKNOWN" if self.mode is None else MODE_NAMES.get(self.mode, str(self.mode))

    @property
    def ekf_ok(self) -> bool:
        f = self.ekf_flags
        return f is not None and bool(f & EKF_POS_HORIZ_ABS) and not f & (EKF_CONST_POS_MODE | EKF_UNINITIALIZED)

    @property
    def ready(self) -> bool:
        """Fit to navigate: heard, 3D fix, home set, EKF good for absolute position."""
        return self.link_up and self.mode is not None and self.fix_type >= 3 and self.home is not None and self.ekf_ok

    def missing(self) -> list[str]:
        """What keeps the vehicle from being :attr:`ready`, in words (for NotReady)."""
        out = []
        if not self.link_up:
            out.append("link down")
        if self.mode is None:
            out.append("vehicle still initialising")
        if self.fix_type < 3:
            out.append(f"GPS fix_type {self.fix_type} < 3 (3D)")
        if self.home is None:
            out.append("home / EKF origin not set")
        if not self.ekf_ok:
            out.append(f"EKF not good for absolute position (flags {self.ekf_flags})")
        return out


@dataclass
class _Ack:
    result: int
    stamp: float


Handler = Callable[[Any, float], "bool | None"]


class Vehicle:
    """The vehicle as heard: :meth:`handle` is fed by the I/O thread, everything else is safe from any thread.

    ``cfg.target_system`` 0 means "the first autopilot heard" and is set from its first heartbeat.
    ``on_link(up)`` runs (outside the lock, on the I/O thread) when the link goes up or down.
    """

    def __init__(self, cfg: ClientConfig, on_link: Callable[[bool], None]) -> None:
        self.cfg = cfg
        self._on_link = on_link
        self.cond = threading.Condition(threading.Lock())
        self._state = VehicleState()
        self._acks: dict[int, _Ack] = {}
        self._texts: collections.deque[tuple[float, str]] = collections.deque(maxlen=100)
        self._hb_intervals: collections.deque[float] = collections.deque(maxlen=6)
        self._last_hb: float | None = None
        self._pending_mode: int | None = None  # mode seen once after boot, awaiting confirmation
        self._booted = False
        self.down_reason = ""  # why the link last went down
        self._chunks: dict[tuple[int, int], list[str]] = {}
        # A handler returns False to keep a message from the client's listeners (a STATUSTEXT chunk not yet whole).
        self._handlers: dict[str, Handler] = {
            "HEARTBEAT": self._on_heartbeat,
            "STATUSTEXT": self._on_statustext,
            "GLOBAL_POSITION_INT": self._on_position,
            "GPS_RAW_INT": self._on_gps,
            "EKF_STATUS_REPORT": self._on_ekf,
            "HOME_POSITION": self._on_home,
            "GPS_GLOBAL_ORIGIN": self._on_origin,
            "COMMAND_ACK": self._on_ack,
            "POSITION_TARGET_GLOBAL_INT": self._on_target_echo,
            "NAV_CONTROLLER_OUTPUT": self._on_nav_output,
            "PARAM_VALUE": self._on_param_value,
        }

    # ----- reading -------------------------------------------------------------------------------------
    @property
    def state(self) -> VehicleState:
        with self.cond:
            return self._state

    def wait_for(self, pred: Callable[[VehicleState], bool], timeout_s: float) -> bool:
        """Block until ``pred(state)`` holds (True) or ``timeout_s`` wall seconds pass (False)."""
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while not pred(self._state):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.cond.wait(min(left, 0.1))
            return True

    def wait_change(self, timeout_s: float) -> None:
        """Sleep until the next update (or ``timeout_s``), for loops that also do something between checks."""
        with self.cond:
            self.cond.wait(max(timeout_s, 0.0))

    def forget_ack(self, command: int) -> None:
        with self.cond:
            self._acks.pop(command, None)

    def wait_ack(self, command: int, since: float, timeout_s: float) -> int | None:
        """The result of the first COMMAND_ACK for ``command`` stamped at or after ``since``; None on timeout."""
        deadline = since + timeout_s
        with self.cond:
            while True:
                ack = self._acks.get(command)
                if ack is not None and ack.stamp >= since:
                    return ack.result
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self.cond.wait(min(left, 0.1))

    def statustexts(self) -> list[str]:
        with self.cond:
            return [t for _, t in self._texts]

    def texts_since(self, t0: float) -> list[str]:
        with self.cond:
            return [t for s, t in self._texts if s >= t0]

    def autopilot_second(self) -> float:
        """Wall seconds per autopilot second, from the vehicle's 1 Hz heartbeat (SITL speedup aware)."""
        with self.cond:
            iv = list(self._hb_intervals)
        if len(iv) < 2:
            return 1.0
        return max(0.02, min(1.0, statistics.median(iv)))

    # ----- from the I/O thread --------------------------------------------------------------------------
    def handle(self, msg: Any, now: float) -> bool:
        """Take one decoded message; True when the client's listeners should see it (it is from our vehicle)."""
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self._count_bad_data(msg)
            return False
        if not self._from_our_vehicle(msg, mtype):
            return False
        handler = self._handlers.get(mtype)
        return handler is None or handler(msg, now) is not False

    def check_link(self, now: float) -> None:
        """Declare the link lost after ``link_timeout_s`` without a vehicle heartbeat.

        The mode and arming state are forgotten with it: the vehicle may come back rebooted (MANUAL, disarmed), and
        a stale GUIDED/armed would let ``engage`` skip a mode change and arming it really needs.
        """
        with self.cond:
            silent = (self._state.link_up and self._last_hb is not None
                      and now - self._last_hb > self.cfg.link_timeout_s)
        if silent:
            self.link_down(f"no heartbeat from system {self.cfg.target_system} for {self.cfg.link_timeout_s:.1f} s "
                           f"on {self.cfg.connection}")

    def link_down(self, why: str) -> None:
        """The link is gone (``why``, in words, kept in ``down_reason``): forget mode and arming, tell the client."""
        with self.cond:
            down = self._state.link_up
            if down:
                self.down_reason = why
                self._state = replace(self._state, link_up=False, mode=None, armed=False)
                self._booted, self._pending_mode = False, None
                self._hb_intervals.clear()
                self.cond.notify_all()
        if down:
            self._on_link(False)

    def _from_our_vehicle(self, msg: Any, mtype: str) -> bool:
        src = msg.get_srcSystem()
        if mtype == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                return False  # another ground station or a companion, not our vehicle
            if self.cfg.target_system == 0:
                self.cfg.target_system = src
                LOG.info("vehicle is system %d", src)
            return src == self.cfg.target_system and msg.get_srcComponent() == self.cfg.target_component
        if self.cfg.target_system and src != self.cfg.target_system:
            return False
        if mtype == "COMMAND_ACK" and getattr(msg, "target_system", 0) not in (0, self.cfg.source_system):
            return False  # the answer to another ground station
        return True

    def _update(self, **changes: Any) -> None:
        with self.cond:
            self._state = replace(self._state, **changes)
            self.cond.notify_all()

    def _count_bad_data(self, msg: Any) -> None:
        reason = str(getattr(msg, "reason", ""))
        with self.cond:
            st = self._state
            if "signature" in reason.lower():
                # the frame itself says which: MAVLink 2 (0xFD) with the signed flag in its incompat byte
                data = bytes(getattr(msg, "data", b""))
                if len(data) > 2 and data[0] == 0xFD and data[2] & 0x01:
                    self._state = replace(st, bad_signatures=st.bad_signatures + 1)
                else:
                    self._state = replace(st, unsigned_refused=st.unsigned_refused + 1)
            else:
                self._state = replace(st, junk_bytes=st.junk_bytes + len(getattr(msg, "data", b"")))

    # ----- the handler table's methods ------------------------------------------------------------------
    def _on_heartbeat(self, msg: Any, now: float) -> None:
        with self.cond:
            if self._last_hb is not None:
                self._hb_intervals.append(now - self._last_hb)
            self._last_hb = now
            st = self._state
            went_up = not st.link_up
            mode, armed = st.mode, st.armed
            cm = int(msg.custom_mode)
            if cm == MODE_INITIALISING or msg.system_status in (mavlink.MAV_STATE_UNINIT, mavlink.MAV_STATE_BOOT,
                                                                 mavlink.MAV_STATE_CALIBRATING):
                self._booted, self._pending_mode, mode = False, None, None  # booting: nothing to believe yet
            elif not self._booted:
                if self._pending_mode == cm:
                    self._booted, mode = True, cm
                    armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                else:
                    self._pending_mode = cm
            else:
                mode, armed = cm, bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self._state = replace(st, link_up=True, mode=mode, armed=armed, system_status=msg.system_status,
                                  reconnects=st.reconnects + (1 if went_up and st.position_stamp is not None else 0))
            self.cond.notify_all()
        if went_up:
            self._on_link(True)

    def _on_statustext(self, msg: Any, now: float) -> bool:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        whole = self._reassemble(msg.get_srcSystem(), msg, text.rstrip("\x00"))
        if whole is None:
            return False
        level = logging.WARNING if msg.severity <= mavlink.MAV_SEVERITY_WARNING else logging.INFO
        LOG.log(level, "vehicle %d: %s", msg.get_srcSystem(), whole)
        with self.cond:
            self._texts.append((now, whole))
            self._state = replace(self._state, last_statustext=whole)
            self.cond.notify_all()
        return True

    def _reassemble(self, src: int, msg: Any, text: str) -> str | None:
        """MAVLink 2 STATUSTEXT chunks (same id, chunk_seq 0..n): the text is complete on a short chunk."""
        tid = int(getattr(msg, "id", 0) or 0)
        if tid == 0:
            return text
        parts = self._chunks.setdefault((src, tid), [])
        parts.append(text)
        if len(text) == 50:
            if len(self._chunks) > 20:
                self._chunks.pop(next(iter(self._chunks)))
            return None
        return "".join(self._chunks.pop((src, tid)))

    def _on_position(self, msg: Any, now: float) -> None:
        st = self.state
        has_abs = st.ekf_flags is not None and bool(st.ekf_flags & EKF_POS_HORIZ_ABS)
        if not _on_earth(msg.lat, msg.lon):
            why = f"GLOBAL_POSITION_INT {msg.lat}, {msg.lon} is not on the Earth (degrees x 1e7)"
        elif (msg.lat == 0 and msg.lon == 0) or not (st.home is not None or has_abs):
            why = f"EKF not ready: GLOBAL_POSITION_INT {msg.lat}, {msg.lon}"
        elif st.fix_type < 3:
            why = f"GPS fix_type {st.fix_type} < 3 (3D)"
        else:
            why = ""
        if why:
            if st.position_valid or st.position_stamp is None:
                LOG.info("no position from the vehicle %s (%s)", "any more" if st.position_valid else "yet", why)
            self._update(position_stamp=now, position_valid=False, time_boot_ms=msg.time_boot_ms)
            return
        self._update(lat=msg.lat * 1e-7, lon=msg.lon * 1e-7, alt=msg.alt * 1e-3,
                     heading_deg=msg.hdg / 100.0 if msg.hdg < 36000 else None,  # 65535: unknown vel_north=msg.vx / 100.0,
                     vel_east=msg.vy / 100.0, position_stamp=now, position_valid=True, time_boot_ms=msg.time_boot_ms)

    def _on_gps(self, msg: Any, now: float) -> None:
        self._update(fix_type=msg.fix_type, satellites=msg.satellites_visible)

    def _on_ekf(self, msg: Any, now: float) -> None:
        self._update(ekf_flags=msg.flags)

    def _on_home(self, msg: Any, now: float) -> None:
        if not _on_earth(msg.latitude, msg.longitude):
            LOG.warning("ignored a %s off the Earth: %s, %s (degrees x 1e7)", msg.get_type(), msg.latitude,
                        msg.longitude)
            return
        self._update(home=(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3))

    def _on_origin(self, msg: Any, now: float) -> None:
        """The EKF origin stands in for home until a HOME_POSITION arrives."""
        if self.state.home is None:
            self._on_home(msg, now)

    def _on_ack(self, msg: Any, now: float) -> None:
        with self.cond:
            self._acks[msg.command] = _Ack(msg.result, now)
            self.cond.notify_all()

    def _on_target_echo(self, msg: Any, now: float) -> None:
        if _on_earth(msg.lat_int, msg.lon_int):  # else not an echo of any target we send
            self._update(target_echo=(msg.lat_int * 1e-7, msg.lon_int * 1e-7))

    def _on_nav_output(self, msg: Any, now: float) -> None:
        self._update(wp_dist=int(msg.wp_dist))

    def _on_param_value(self, msg: Any, now: float) -> None:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
        field = {"WP_RADIUS": "wp_radius", "LOIT_RADIUS": "loit_radius"}.get(name.rstrip("\x00"))
        if field is not None and not (math.isfinite(msg.param_value) and msg.param_value > 0.0):
            LOG.warning("ignored the vehicle's %s = %r (a radius must be a positive number)", name.rstrip("\x00"),
                        msg.param_value)
        elif field is not None:
            if getattr(self.state, field) != float(msg.param_value):
                LOG.info("vehicle %s = %g", name.rstrip("\x00"), msg.param_value)
            self._update(**{field: float(msg.param_value)})


def _on_earth(lat_e7: int, lon_e7: int) -> bool:
    """A MAVLink position (degrees x 1e7) that names a place: anything else is a corrupt or hostile message."""
    return -900_000_000 <= lat_e7 <= 900_000_000 and -1_800_000_000 <= lon_e7 <= 1_800_000_000
