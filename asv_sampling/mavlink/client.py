"""A ground-station MAVLink client for one ArduPilot Rover boat, on pymavlink, usable without ROS.

Why it is shaped this way (ArduPilot behaviour it must live with):
* ArduPilot's GCS failsafe fires without a GCS HEARTBEAT, so one is sent from ``connect`` to ``close`` from a
  background thread, at 1 Hz of *autopilot* time: the period follows the vehicle's own 1 Hz heartbeat, so a
  SITL run with a speedup does not trip FS_GCS_TIMEOUT.
* SITL writes plain text onto its MAVLink port while it calibrates and its first heartbeats say INITIALISING
  (custom mode 16), sometimes flickering: junk is skipped (robust parsing) and the mode is only believed once
  two consecutive non-INITIALISING heartbeats agree after boot.
* Commands are refused early after boot ("Flight mode change failed", "PreArm: ..."): ``wait_ready`` waits
  for a 3D fix, home and an EKF good for absolute position; ``set_mode``/``arm`` retry with bounded timeouts
  and raise specific exceptions carrying the STATUSTEXTs the vehicle sent.
* Rover silently drops position targets outside GUIDED and those not ignoring acceleration, so targets go out
  as SET_POSITION_TARGET_GLOBAL_INT, frame GLOBAL_RELATIVE_ALT_INT, type_mask 0x0DF8, only when the vehicle
  is in GUIDED and armed; they are re-sent periodically and confirmed from POSITION_TARGET_GLOBAL_INT.
* Link loss (no vehicle heartbeat for ``link_timeout_s``) is reported and the connection re-opened.
"""

from __future__ import annotations

import collections
import hashlib
import logging
import math
import os
import select
import socket
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

os.environ["MAVLINK20"] = "1"  # MAVLink 2 from the first byte (signing, extensions); before importing mavutil
from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")  # re-selects the v2 dialect if mavutil was imported earlier
mavlink = mavutil.mavlink

from asv_sampling.core.geodesy import geodetic_to_enu  # noqa: E402

LOG = logging.getLogger("asv_sampling.mavlink")

ROVER_MODES = {"MANUAL": 0, "ACRO": 1, "STEERING": 3, "HOLD": 4, "LOITER": 5, "FOLLOW": 6, "SIMPLE": 7,
               "DOCK": 8, "CIRCLE": 9, "AUTO": 10, "RTL": 11, "SMART_RTL": 12, "GUIDED": 15, "INITIALISING": 16}
MODE_NAMES = {v: k for k, v in ROVER_MODES.items()}
MODE_HOLD, MODE_GUIDED, MODE_INITIALISING = 4, 15, 16
POSITION_TYPE_MASK = 0x0DF8  # use x/y/z only: ignore velocity, acceleration, yaw and yaw rate
EKF_POS_HORIZ_ABS, EKF_CONST_POS_MODE, EKF_UNINITIALIZED = 16, 128, 1024
MSG_IDS = {"SYS_STATUS": 1, "GPS_RAW_INT": 24, "GLOBAL_POSITION_INT": 33, "POSITION_TARGET_GLOBAL_INT": 87,
           "EKF_STATUS_REPORT": 193, "HOME_POSITION": 242}
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
                5: "IN_PROGRESS", 6: "CANCELLED"}


# ----- errors -------------------------------------------------------------------------------------------
class MavlinkError(RuntimeError):
    """Base of the client's errors; ``statustexts`` holds what the vehicle said meanwhile."""

    def __init__(self, message: str, statustexts: list[str] | None = None) -> None:
        self.statustexts = list(statustexts or [])
        if self.statustexts:
            message = f"{message}; vehicle said: " + " | ".join(self.statustexts[-6:])
        super().__init__(message)


class ConnectionStringError(MavlinkError, ValueError):
    """The connection string is not one pymavlink understands."""


class ConnectionFailed(MavlinkError):
    """No autopilot heartbeat arrived (wrong port, wrong signing key, vehicle off)."""


class SigningError(MavlinkError, ValueError):
    """The signing key file is missing or malformed."""


class LinkLost(MavlinkError):
    """The vehicle stopped sending heartbeats."""


class NotReady(MavlinkError):
    """The vehicle did not become ready (fix, home, EKF) within the timeout."""


class ModeChangeRefused(MavlinkError):
    """The vehicle refused or did not confirm the mode change."""


class ArmingRefused(MavlinkError):
    """The vehicle refused to arm (PreArm checks) or did not confirm it."""


class TargetRejected(MavlinkError):
    """A position target cannot be sent now, or the vehicle ignored it."""


# ----- configuration and state -----------------------------------------------------------------------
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
    status_rate_hz: float = 2.0  # GPS_RAW_INT, EKF_STATUS_REPORT, SYS_STATUS, POSITION_TARGET_GLOBAL_INT
    resend_period_s: float = 1.0  # of autopilot time
    arrival_radius: float = 3.0
    signing_key_file: str | None = None
    signing_link_id: int = 1
    baud: int = 57600

    def validate(self) -> ClientConfig:
        for name in ("heartbeat_hz", "link_timeout_s", "reconnect_period_s", "position_rate_hz", "status_rate_hz",
                     "resend_period_s", "arrival_radius"):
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
    time_boot_ms: int | None = None
    fix_type: int = 0
    satellites: int = 0
    ekf_flags: int | None = None
    home: tuple[float, float, float] | None = None
    last_statustext: str = ""
    target: tuple[float, float] | None = None
    target_echo: tuple[float, float] | None = None
    reconnects: int = 0
    bad_signatures: int = 0
    junk_bytes: int = 0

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


def parse_connection(connection: str, baud: int = 57600) -> tuple[str, int]:
    """(device, baud) for mavutil; accepts udpin:/udpout:/udp:/tcp:/tcpin:/udpbcast:, 'dev,baud' and /dev/..."""
    if not isinstance(connection, str) or not connection.strip():
        raise ConnectionStringError(f"connection string must be non-empty, got {connection!r}")
    c = connection.strip()
    for prefix in ("tcp:", "tcpin:", "udp:", "udpin:", "udpout:", "udpbcast:"):
        if c.startswith(prefix):
            hostport = c[len(prefix):]
            host, _, port = hostport.rpartition(":")
            if not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise ConnectionStringError(f"connection {connection!r}: expected {prefix}HOST:PORT")
            return c, baud
    if "," in c:
        dev, _, b = c.rpartition(",")
        if not b.strip().isdigit():
            raise ConnectionStringError(f"connection {connection!r}: serial form is DEVICE,BAUD with an integer baud")
        return dev.strip(), int(b)
    if c.startswith("/dev/") or c.upper().startswith("COM"):
        return c, baud
    raise ConnectionStringError(
        f"connection {connection!r} not understood: use tcp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT or DEVICE,BAUD"
    )


def load_signing_key(path: str | Path) -> bytes:
    """A 32-byte MAVLink 2 key from a file: 32 raw bytes, 64 hex digits, or a passphrase (SHA-256, as MAVProxy)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise SigningError(f"signing key file {p}: {e.strerror}") from None
    text = raw.strip()
    if len(raw) == 32 and not all(32 <= b < 127 for b in raw):
        return raw
    try:
        s = text.decode("ascii")
    except UnicodeDecodeError:
        raise SigningError(f"signing key file {p}: expected 32 raw bytes, 64 hex digits or a passphrase") from None
    if len(s) == 64 and all(ch in "0123456789abcdefABCDEF" for ch in s):
        return bytes.fromhex(s)
    if not s:
        raise SigningError(f"signing key file {p}: empty")
    return hashlib.sha256(s.encode()).digest()


# ----- the client ------------------------------------------------------------------------------------
@dataclass
class _Ack:
    result: int
    stamp: float


@dataclass
class _Shared:
    state: VehicleState = field(default_factory=VehicleState)
    acks: dict[int, _Ack] = field(default_factory=dict)
    texts: collections.deque = field(default_factory=lambda: collections.deque(maxlen=100))  # (stamp, text)
    hb_intervals: collections.deque = field(default_factory=lambda: collections.deque(maxlen=6))
    last_vehicle_hb: float | None = None
    pending_mode: int | None = None  # mode seen once after boot, awaiting confirmation
    booted: bool = False
    reached_seq_stamp: float | None = None


class MavlinkClient:
    """One vehicle. ``connect`` starts the I/O thread; everything else is safe to call from any thread."""

    def __init__(self, config: ClientConfig | str, **overrides) -> None:
        cfg = ClientConfig(connection=config) if isinstance(config, str) else config
        self.cfg = replace(cfg, **overrides).validate()
        self._key = load_signing_key(self.cfg.signing_key_file) if self.cfg.signing_key_file else None
        self._conn = None
        self._io_lock = threading.RLock()  # pymavlink objects are not thread safe
        self._cond = threading.Condition(threading.Lock())
        self._sh = _Shared()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._listeners: list[Callable[[object], None]] = []
        self._link_listeners: list[Callable[[bool], None]] = []
        self._last_hb = -1e9
        self._next_resend = 0.0
        self._streams_requested_at: float | None = None
        self._target: tuple[float, float, float] | None = None
        self.target_sent_count = 0
        self._chunks: dict[tuple[int, int], list[str]] = {}

    # ----- plumbing --------------------------------------------------------------------------------
    def add_listener(self, fn: Callable[[object], None]) -> None:
        """Called from the I/O thread with every decoded vehicle message; keep it quick."""
        self._listeners.append(fn)

    def add_link_listener(self, fn: Callable[[bool], None]) -> None:
        """Called from the I/O thread when the link goes up (True) or down (False)."""
        self._link_listeners.append(fn)

    def _open(self) -> None:
        device, baud = parse_connection(self.cfg.connection, self.cfg.baud)
        try:
            conn = mavutil.mavlink_connection(
                device, baud=baud, source_system=self.cfg.source_system,
                source_component=self.cfg.source_component, autoreconnect=False, retries=0,
            )
        except (OSError, ValueError) as e:
            raise ConnectionFailed(f"cannot open {self.cfg.connection}: {e}") from None
        conn.mav.robust_parsing = True
        if self._key is not None:
            conn.setup_signing(self._key, sign_outgoing=True, allow_unsigned_callback=None,
                               link_id=self.cfg.signing_link_id)
        with self._io_lock:
            self._conn = conn
        self._streams_requested_at = None

    def _close_conn(self) -> None:
        with self._io_lock:
            conn, self._conn = self._conn, None
        if conn is not None:
            try:
                conn.close()
            except OSError:
                pass

    def _send(self, fn_name: str, *args) -> bool:
        with self._io_lock:
            conn = self._conn
            if conn is None:
                return False
            try:
                getattr(conn.mav, fn_name)(*args)
                return True
            except OSError as e:
                LOG.debug("send %s failed: %s", fn_name, e)
                return False

    def _autopilot_second(self) -> float:
        """Wall seconds per autopilot second, from the vehicle's 1 Hz heartbeat (SITL speedup aware)."""
        with self._cond:
            iv = list(self._sh.hb_intervals)
        if len(iv) < 2:
            return 1.0
        return max(0.02, min(1.0, statistics.median(iv)))

    @property
    def target_system(self) -> int:
        return self.cfg.target_system

    # ----- lifecycle ---------------------------------------------------------------------------------
    def connect(self, timeout_s: float = 30.0) -> VehicleState:
        """Open the link, start heartbeats, wait for the first autopilot heartbeat."""
        if self._thread is None:
            self._open()
            self._stop.clear()
            self._thread = threading.Thread(target=self._io_loop, name="mavlink_io", daemon=True)
            self._thread.start()
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not self._sh.state.link_up:
                left = deadline - time.monotonic()
                if left <= 0:
                    st = self._sh.state
                    hint = ""
                    if st.bad_signatures:
                        hint = f" ({st.bad_signatures} messages failed the MAVLink 2 signature check: wrong signing key?)"
                    elif self._key is None and st.junk_bytes:
                        hint = f" ({st.junk_bytes} bytes of non-MAVLink data seen)"
                    raise ConnectionFailed(
                        f"no HEARTBEAT from an autopilot on {self.cfg.connection} within {timeout_s:g} s{hint}",
                        self._texts_since(0.0),
                    )
                self._cond.wait(min(left, 0.1))
            return self._sh.state

    def close(self, hold: bool = True, timeout_s: float = 5.0) -> None:
        """Stop: put the boat in HOLD (if linked and not already there), stop heartbeats, close the port."""
        try:
            if hold and self._thread is not None and self.state().link_up and self.state().mode not in (None, MODE_HOLD):
                self._target = None
                try:
                    self.set_mode(MODE_HOLD, timeout_s=timeout_s, retries=1)
                except MavlinkError as e:
                    LOG.warning("HOLD on close failed: %s", e)
        finally:
            self._stop.set()
            if self._thread is not None:
                self._thread.join(3.0)
                self._thread = None
            self._close_conn()

    def __enter__(self) -> MavlinkClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def state(self) -> VehicleState:
        with self._cond:
            return replace(self._sh.state, target=None if self._target is None else self._target[:2])

    def statustexts(self) -> list[str]:
        with self._cond:
            return [t for _, t in self._sh.texts]

    def _texts_since(self, t0: float) -> list[str]:
        return [t for s, t in self._sh.texts if s >= t0]

    # ----- I/O thread ------------------------------------------------------------------------------------
    def _io_loop(self) -> None:
        next_open = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            self._check_link(now)
            if self._conn is None:
                if now < next_open:
                    self._stop.wait(min(0.05, next_open - now))
                    continue
                try:
                    self._open()
                    LOG.info("re-opened %s", self.cfg.connection)
                except MavlinkError as e:
                    LOG.debug("reconnect failed: %s", e)
                    next_open = now + self.cfg.reconnect_period_s
                    continue
            got = self._pump()
            now = time.monotonic()
            # Period recomputed every pass: it shrinks as soon as the vehicle's clock rate is known.
            if now >= self._last_hb + self._autopilot_second() / self.cfg.heartbeat_hz:
                self._last_hb = now
                self._send("heartbeat_send", mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                           mavlink.MAV_STATE_ACTIVE)
            self._maintain(now)
            if not got:
                self._wait_readable(0.01)

    def _wait_readable(self, timeout: float) -> None:
        with self._io_lock:
            conn = self._conn
        if conn is None:
            return
        port = getattr(conn, "port", None)
        fd = getattr(conn, "fd", None)
        try:
            if isinstance(port, socket.socket):
                r, _, _ = select.select([port], [], [], timeout)
                if r and isinstance(conn, mavutil.mavtcp):
                    if port.recv(1, socket.MSG_PEEK) == b"":
                        LOG.warning("%s: connection closed by the vehicle", self.cfg.connection)
                        self._close_conn()
            elif fd is not None:
                select.select([fd], [], [], timeout)
            else:
                time.sleep(timeout)
        except (OSError, ValueError):
            self._close_conn()

    def _pump(self) -> bool:
        """Read and dispatch everything available; True if anything came."""
        got = False
        for _ in range(200):
            with self._io_lock:
                conn = self._conn
                if conn is None:
                    return got
                try:
                    msg = conn.recv_msg()
                except (OSError, ValueError) as e:
                    LOG.warning("%s: read failed (%s)", self.cfg.connection, e)
                    self._close_conn()
                    return got
            if msg is None:
                return got
            got = True
            self._dispatch(msg)
        return got

    def _dispatch(self, msg) -> None:
        mtype = msg.get_type()
        now = time.monotonic()
        if mtype == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            with self._cond:
                st = self._sh.state
                if "signature" in reason.lower():
                    self._sh.state = replace(st, bad_signatures=st.bad_signatures + 1)
                else:
                    self._sh.state = replace(st, junk_bytes=st.junk_bytes + len(getattr(msg, "data", b"")))
            return
        src = msg.get_srcSystem()
        if mtype == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                return  # another ground station or a companion, not our vehicle
            if self.cfg.target_system == 0:
                self.cfg.target_system = src
                LOG.info("vehicle is system %d", src)
            if src != self.cfg.target_system or msg.get_srcComponent() != self.cfg.target_component:
                return
            self._on_heartbeat(msg, now)
        elif self.cfg.target_system and src != self.cfg.target_system:
            return
        elif mtype == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            text = text.rstrip("\x00")
            text = self._reassemble(src, msg, text)
            if text is None:
                return
            level = logging.WARNING if msg.severity <= mavlink.MAV_SEVERITY_WARNING else logging.INFO
            LOG.log(level, "vehicle %d: %s", src, text)
            with self._cond:
                self._sh.texts.append((now, text))
                self._sh.state = replace(self._sh.state, last_statustext=text)
                self._cond.notify_all()
        elif mtype == "GLOBAL_POSITION_INT":
            with self._cond:
                self._sh.state = replace(
                    self._sh.state, lat=msg.lat * 1e-7, lon=msg.lon * 1e-7, alt=msg.alt * 1e-3,
                    heading_deg=None if msg.hdg == 65535 else msg.hdg / 100.0, vel_north=msg.vx / 100.0,
                    vel_east=msg.vy / 100.0, position_stamp=now, time_boot_ms=msg.time_boot_ms,
                )
                self._cond.notify_all()
        elif mtype == "GPS_RAW_INT":
            with self._cond:
                self._sh.state = replace(self._sh.state, fix_type=msg.fix_type, satellites=msg.satellites_visible)
        elif mtype == "EKF_STATUS_REPORT":
            with self._cond:
                self._sh.state = replace(self._sh.state, ekf_flags=msg.flags)
                self._cond.notify_all()
        elif mtype in ("HOME_POSITION", "GPS_GLOBAL_ORIGIN"):
            if mtype == "HOME_POSITION" or self._sh.state.home is None:
                with self._cond:
                    self._sh.state = replace(
                        self._sh.state, home=(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
                    )
                    self._cond.notify_all()
        elif mtype == "COMMAND_ACK":
            if getattr(msg, "target_system", 0) not in (0, self.cfg.source_system):
                return
            with self._cond:
                self._sh.acks[msg.command] = _Ack(msg.result, now)
                self._cond.notify_all()
        elif mtype == "POSITION_TARGET_GLOBAL_INT":
            with self._cond:
                self._sh.state = replace(self._sh.state, target_echo=(msg.lat_int * 1e-7, msg.lon_int * 1e-7))
                self._cond.notify_all()
        elif mtype == "MISSION_ITEM_REACHED":
            with self._cond:
                self._sh.reached_seq_stamp = now
        for fn in self._listeners:
            try:
                fn(msg)
            except Exception:  # noqa: BLE001 - a listener's bug must not kill the link
                LOG.exception("listener failed on %s", mtype)

    def _reassemble(self, src: int, msg, text: str) -> str | None:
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

    def _on_heartbeat(self, msg, now: float) -> None:
        went_up = False
        with self._cond:
            sh = self._sh
            if sh.last_vehicle_hb is not None:
                sh.hb_intervals.append(now - sh.last_vehicle_hb)
            sh.last_vehicle_hb = now
            st = sh.state
            if not st.link_up:
                went_up = True
            mode, armed = st.mode, st.armed
            cm = int(msg.custom_mode)
            if cm == MODE_INITIALISING or msg.system_status in (mavlink.MAV_STATE_UNINIT, mavlink.MAV_STATE_BOOT,
                                                                 mavlink.MAV_STATE_CALIBRATING):
                sh.booted, sh.pending_mode, mode = False, None, None  # booting: nothing to believe yet
            elif not sh.booted:
                if sh.pending_mode == cm:
                    sh.booted, mode = True, cm
                    armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                else:
                    sh.pending_mode = cm
            else:
                mode, armed = cm, bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            sh.state = replace(st, link_up=True, mode=mode, armed=armed, system_status=msg.system_status,
                               reconnects=st.reconnects + (1 if went_up and st.position_stamp is not None else 0))
            self._cond.notify_all()
        if went_up:
            LOG.info("link up: %s (system %d)", self.cfg.connection, self.cfg.target_system)
            self._request_streams()
            for fn in self._link_listeners:
                fn(True)

    def _check_link(self, now: float) -> None:
        with self._cond:
            sh = self._sh
            down = sh.state.link_up and sh.last_vehicle_hb is not None and now - sh.last_vehicle_hb > self.cfg.link_timeout_s
            if down:
                sh.state = replace(sh.state, link_up=False)
                sh.booted, sh.pending_mode = False, None
                sh.hb_intervals.clear()
                self._cond.notify_all()
        if down:
            LOG.warning("link lost: no heartbeat from system %d for %.1f s on %s", self.cfg.target_system,
                        self.cfg.link_timeout_s, self.cfg.connection)
            for fn in self._link_listeners:
                fn(False)
            if self.cfg.reconnect and self.cfg.connection.startswith(("tcp:", "udpout:")):
                self._close_conn()

    def _maintain(self, now: float) -> None:
        st = self._sh.state
        if not st.link_up:
            return
        # Streams: re-request until positions flow (a booting autopilot may drop the first requests).
        if (st.position_stamp is None or now - st.position_stamp > 3.0 * self._autopilot_second() + 1.0) and (
            self._streams_requested_at is None or now - self._streams_requested_at > 2.0
        ):
            self._request_streams()
        if self._target is not None and now >= self._next_resend:
            self._next_resend = now + self.cfg.resend_period_s * self._autopilot_second()
            if st.mode == MODE_GUIDED:
                self._send_target(*self._target)

    def _request_streams(self) -> None:
        self._streams_requested_at = time.monotonic()
        rates = {"GLOBAL_POSITION_INT": self.cfg.position_rate_hz, "GPS_RAW_INT": self.cfg.status_rate_hz,
                 "EKF_STATUS_REPORT": self.cfg.status_rate_hz, "SYS_STATUS": self.cfg.status_rate_hz,
                 "POSITION_TARGET_GLOBAL_INT": self.cfg.status_rate_hz, "HOME_POSITION": 0.5}
        for name, hz in rates.items():
            self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, MSG_IDS[name], 1e6 / hz)

    # ----- commands ------------------------------------------------------------------------------------
    def command_long(self, command: int, *params: float) -> bool:
        p = list(params) + [0.0] * (7 - len(params))
        return self._send("command_long_send", self.cfg.target_system, self.cfg.target_component, command, 0, *p)

    def _command_and_ack(self, command: int, params: tuple, timeout_s: float) -> int | None:
        with self._cond:
            self._sh.acks.pop(command, None)
        t0 = time.monotonic()
        self.command_long(command, *params)
        deadline = t0 + timeout_s
        with self._cond:
            while True:
                ack = self._sh.acks.get(command)
                if ack is not None and ack.stamp >= t0:
                    return ack.result
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(min(left, 0.1))

    def request_message_interval(self, name_or_id: str | int, hz: float, timeout_s: float = 3.0) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL (rates are autopilot time); True when ACCEPTED."""
        mid = MSG_IDS.get(name_or_id, name_or_id) if isinstance(name_or_id, str) else name_or_id
        if not isinstance(mid, int):
            raise ValueError(f"unknown message {name_or_id!r}")
        res = self._command_and_ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (mid, 1e6 / hz if hz > 0 else -1), timeout_s)
        return res == mavlink.MAV_RESULT_ACCEPTED

    def wait_ready(self, timeout_s: float = 90.0) -> VehicleState:
        """Block until fix, home and EKF are good; NotReady lists what is missing and the PreArm texts."""
        t0 = time.monotonic()
        deadline = t0 + timeout_s
        next_home_request = 0.0
        while True:
            st = self.state()
            if st.ready:
                return st
            now = time.monotonic()
            if now >= deadline:
                raise NotReady(
                    f"vehicle on {self.cfg.connection} not ready after {timeout_s:g} s: " + ", ".join(st.missing()),
                    [t for t in self._texts_since(t0) if "PreArm" in t or "EKF" in t or "fail" in t.lower()]
                    or self._texts_since(t0),
                )
            if st.link_up and st.home is None and now >= next_home_request:
                next_home_request = now + 2.0 * self._autopilot_second()
                self.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, MSG_IDS["HOME_POSITION"])
            with self._cond:
                self._cond.wait(min(0.1, max(deadline - now, 0.0)))

    def set_mode(self, mode: int | str, timeout_s: float = 5.0, retries: int = 3, retry_delay_s: float = 1.0) -> None:
        """Change mode (MAV_CMD_DO_SET_MODE, SET_MODE fallback) and confirm it from the heartbeat."""
        if isinstance(mode, str):
            if mode.upper() not in ROVER_MODES:
                raise ModeChangeRefused(f"unknown Rover mode {mode!r}; known: {', '.join(ROVER_MODES)}")
            mode = ROVER_MODES[mode.upper()]
        name = MODE_NAMES.get(mode, str(mode))
        t0 = time.monotonic()
        last = "no reply"
        for attempt in range(max(1, retries)):
            if attempt:
                self._stop.wait(retry_delay_s)
            if self.state().mode == mode:
                return
            res = self._command_and_ack(mavlink.MAV_CMD_DO_SET_MODE,
                                        (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode), min(timeout_s, 2.0))
            if res is None:
                # Older firmware answers only SET_MODE (its ack carries command id 11).
                with self._cond:
                    self._sh.acks.pop(11, None)
                self._send("set_mode_send", self.cfg.target_system, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
            elif res != mavlink.MAV_RESULT_ACCEPTED:
                last = f"COMMAND_ACK {RESULT_NAMES.get(res, res)}"
                LOG.warning("mode %s refused (%s), attempt %d/%d", name, last, attempt + 1, retries)
                continue
            if self._wait_for(lambda s: s.mode == mode, timeout_s):
                LOG.info("mode %s confirmed by heartbeat", name)
                return
            last = "heartbeat never showed it"
        raise ModeChangeRefused(f"mode change to {name} refused ({last}) after {max(1, retries)} attempt(s)",
                                self._texts_since(t0))

    def arm(self, timeout_s: float = 5.0, retries: int = 3, retry_delay_s: float = 1.0, force: bool = False) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM; confirmed by COMMAND_ACK and the heartbeat's armed flag."""
        t0 = time.monotonic()
        last = "no reply"
        for attempt in range(max(1, retries)):
            if attempt:
                self._stop.wait(retry_delay_s)
            if self.state().armed:
                return
            res = self._command_and_ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1, 21196 if force else 0),
                                        min(timeout_s, 2.0))
            if res == mavlink.MAV_RESULT_ACCEPTED:
                if self._wait_for(lambda s: s.armed, timeout_s):
                    LOG.info("armed")
                    return
                last = "heartbeat never showed armed"
            else:
                last = "no COMMAND_ACK" if res is None else f"COMMAND_ACK {RESULT_NAMES.get(res, res)}"
                LOG.warning("arming refused (%s), attempt %d/%d", last, attempt + 1, retries)
        raise ArmingRefused(f"arming refused ({last}) after {max(1, retries)} attempt(s)", self._texts_since(t0))

    def disarm(self, timeout_s: float = 5.0) -> None:
        res = self._command_and_ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0, 0), timeout_s)
        if res != mavlink.MAV_RESULT_ACCEPTED or not self._wait_for(lambda s: not s.armed, timeout_s):
            raise ArmingRefused(f"disarm not confirmed (ack {res})", self.statustexts()[-3:])

    def _wait_for(self, pred: Callable[[VehicleState], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not pred(self._sh.state):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.1))
            return True

    def engage(self, ready_timeout_s: float = 90.0, mode_timeout_s: float = 5.0, retries: int = 5,
               auto_arm: bool = True) -> VehicleState:
        """The usual sequence: wait for readiness, GUIDED, arm."""
        self.wait_ready(ready_timeout_s)
        self.set_mode(MODE_GUIDED, timeout_s=mode_timeout_s, retries=retries)
        if auto_arm:
            self.arm(timeout_s=mode_timeout_s, retries=retries)
        return self.state()

    # ----- targets ---------------------------------------------------------------------------------------
    def _send_target(self, lat: float, lon: float, alt: float) -> bool:
        ok = self._send(
            "set_position_target_global_int_send", 0, self.cfg.target_system, self.cfg.target_component,
            mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_TYPE_MASK, int(round(lat * 1e7)), int(round(lon * 1e7)),
            alt, 0, 0, 0, 0, 0, 0, 0, 0,
        )
        if ok:
            self.target_sent_count += 1
        return ok

    def set_target(self, lat: float, lon: float, alt: float = 0.0, require_armed: bool = True) -> None:
        """Send (and keep re-sending) a position target; TargetRejected when the vehicle would ignore it."""
        if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
            raise TargetRejected(f"target ({lat}, {lon}) is not a valid latitude/longitude")
        st = self.state()
        if not st.link_up:
            raise TargetRejected(f"link to {self.cfg.connection} is down")
        if st.mode != MODE_GUIDED:
            raise TargetRejected(
                f"vehicle is in {st.mode_name}, not GUIDED: ArduPilot Rover ignores position targets outside GUIDED"
            )
        if require_armed and not st.armed:
            raise TargetRejected("vehicle is disarmed: it would hold the target but not move")
        with self._cond:
            self._sh.reached_seq_stamp = None
        self._target = (float(lat), float(lon), float(alt))
        self._next_resend = time.monotonic() + self.cfg.resend_period_s * self._autopilot_second()
        if not self._send_target(lat, lon, alt):
            raise TargetRejected(f"could not write to {self.cfg.connection}")

    def clear_target(self) -> None:
        self._target = None

    def wait_target_echo(self, timeout_s: float = 5.0) -> None:
        """Confirm the vehicle took the target (POSITION_TARGET_GLOBAL_INT echo within 2e-7 degrees)."""
        if self._target is None:
            raise TargetRejected("no target set")
        lat, lon, _ = self._target

        def match(s: VehicleState) -> bool:
            e = s.target_echo
            return e is not None and abs(e[0] - lat) < 2e-7 and abs(e[1] - lon) < 2e-7

        if not self._wait_for(match, timeout_s):
            st = self.state()
            raise TargetRejected(f"vehicle did not echo target ({lat:.7f}, {lon:.7f}) within {timeout_s:g} s "
                                 f"(mode {st.mode_name}, armed {st.armed})", self.statustexts()[-3:])

    def distance_to_target(self) -> float | None:
        st = self.state()
        if self._target is None or st.lat is None:
            return None
        x, y = geodetic_to_enu(st.lat, st.lon, self._target[0], self._target[1])
        return math.hypot(x, y)

    def at_target(self, radius: float | None = None) -> bool:
        d = self.distance_to_target()
        return d is not None and d <= (self.cfg.arrival_radius if radius is None else radius)

    def wait_arrival(self, timeout_s: float, radius: float | None = None) -> float:
        """Block until within the arrival radius; returns the distance. TargetRejected on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.at_target(radius):
                return float(self.distance_to_target())  # type: ignore[arg-type]
            with self._cond:
                self._cond.wait(0.05)
        raise TargetRejected(f"not within {radius or self.cfg.arrival_radius} m of the target after {timeout_s:g} s "
                             f"(distance {self.distance_to_target()})", self.statustexts()[-3:])

    def hold(self, timeout_s: float = 5.0) -> None:
        self._target = None
        self.set_mode(MODE_HOLD, timeout_s=timeout_s)
