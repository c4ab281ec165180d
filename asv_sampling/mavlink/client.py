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
* Rover silently drops position targets outside GUIDED and those not ignoring acceleration, declares arrival
  itself (MISSION_ITEM_REACHED, within its WP_RADIUS) and then loiters where it stopped; a re-sent target
  moves that loiter point to the boat. So targets are never re-sent periodically, only when the autopilot
  lost them, and WP_RADIUS / LOIT_RADIUS are read (PARAM_REQUEST_READ) on every link session (``targets``).
* Stream-rate requests sent while the autopilot is still INITIALISING can be ACKed ACCEPTED and lost (real
  SITL, requests 0.15 s after connecting): they are sent again after the first believed (non-INITIALISING)
  heartbeat of every link session, and whenever a stream the client needs arrives at under half the asked
  rate (asked again with back-off, only for the streams that are short). Rates are counted between the
  vehicle's own 1 Hz heartbeats in the order the bytes came, so they are autopilot-time rates whatever the
  SITL speedup, a late reader's bursts or the machine's load.
* Link loss (no vehicle heartbeat for ``link_timeout_s``) is reported and the connection re-opened; every link
  state change is an INFO (or WARNING) log line: lost, reconnecting (with the reason), reconnected, ready.

The parts, one concept a module: ``config`` (:class:`ClientConfig`), ``link`` (connection strings, signing
keys, the pymavlink connection), ``vehicle`` (what the vehicle reported: a handler table per message type, the
boot rule, link liveness), ``targets`` (the GUIDED target and its re-sends), ``protocol`` (dialect and Rover
numbers), ``errors``. They import one way (config <- vehicle <- targets <- client); :class:`MavlinkClient` ties
them together with the I/O thread and is the public API (``ClientConfig`` is re-exported here).
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from . import targets
from .config import ClientConfig
from .errors import (
    ArmingRefused,
    ConnectionFailed,
    ConnectionStringError,
    LinkLost,
    MavlinkError,
    ModeChangeRefused,
    NotReady,
    SigningError,
    TargetRejected,
)
from .link import Link, load_signing_key, parse_connection
from .protocol import (
    MODE_GUIDED,
    MODE_HOLD,
    MODE_INITIALISING,
    MODE_NAMES,
    MSG_IDS,
    POSITION_TYPE_MASK,
    RESULT_NAMES,
    ROVER_MODES,
    SET_MODE_ACK,
    mavlink,
)
from .vehicle import Vehicle, VehicleState

__all__ = [
    "MODE_GUIDED", "MODE_HOLD", "MODE_INITIALISING", "MODE_NAMES", "MSG_IDS", "POSITION_TYPE_MASK", "ROVER_MODES",
    "ArmingRefused", "ClientConfig", "ConnectionFailed", "ConnectionStringError", "LinkLost", "MavlinkClient",
    "MavlinkError", "ModeChangeRefused", "NotReady", "SigningError", "TargetRejected", "VehicleState",
    "load_signing_key", "mavlink", "parse_connection",
]

LOG = logging.getLogger("asv_sampling.mavlink")

# Streams ArduPilot sends in every mode once asked (NAV_CONTROLLER_OUTPUT, POSITION_TARGET_GLOBAL_INT and
# HOME_POSITION depend on the mode or on home, so their absence says nothing): their rates are checked.
EXPECTED_STREAMS = ("GLOBAL_POSITION_INT", "GPS_RAW_INT", "EKF_STATUS_REPORT", "SYS_STATUS")
STREAM_WINDOW = 3  # vehicle heartbeats (autopilot s) over which a stream's rate is counted


class MavlinkClient:
    """One vehicle. ``connect`` starts the I/O thread; everything else is safe to call from any thread."""

    def __init__(self, config: ClientConfig | str, **overrides: Any) -> None:
        cfg = ClientConfig(connection=config) if isinstance(config, str) else config
        self.cfg = replace(cfg, **overrides).validate()
        self._key = load_signing_key(self.cfg.signing_key_file) if self.cfg.signing_key_file else None
        self._link = Link(self.cfg.connection, self.cfg.baud, self.cfg.source_system, self.cfg.source_component,
                          self._key, self.cfg.signing_link_id)
        self._vehicle = Vehicle(self.cfg, self._on_link)
        self._targets = targets.Targets(self.cfg, self._send, self._on_reached)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._listeners: list[Callable[[Any], None]] = []
        self._link_listeners: list[Callable[[bool], None]] = []
        self._arrival_listeners: list[Callable[[tuple[float, float, float], str], None]] = []
        self._last_hb = -1e9
        self._streams_after_boot = False  # requested again once the vehicle's mode is believed (this session)
        self._stream_backoff = 1  # x the check window between re-requests of short streams; doubles to 8
        self._stream_counts = dict.fromkeys(EXPECTED_STREAMS, 0)
        # the counts at each vehicle heartbeat since the last stream request (the last STREAM_WINDOW seconds)
        self._stream_marks: collections.deque[dict[str, int]] = collections.deque(maxlen=STREAM_WINDOW + 1)
        self._beats_since_request = 0
        self._mission: Any = None
        self._params_requested_at: float | None = None
        self._reconnect_failures = 0
        self._full_passes = 0
        self._backlog_warned = -1e9
        self._last_reconnect_reason = ""

    # ----- plumbing --------------------------------------------------------------------------------
    def add_listener(self, fn: Callable[[Any], None]) -> None:
        """Called from the I/O thread with every decoded vehicle message; keep it quick."""
        self._listeners.append(fn)

    def add_link_listener(self, fn: Callable[[bool], None]) -> None:
        """Called from the I/O thread when the link goes up (True) or down (False)."""
        self._link_listeners.append(fn)

    def add_arrival_listener(self, fn: Callable[[tuple[float, float, float], str], None]) -> None:
        """Called from the I/O thread, once per target, with (target, how) when the autopilot declares arrival."""
        self._arrival_listeners.append(fn)

    def _on_reached(self, target: tuple[float, float, float], how: str) -> None:
        for fn in self._arrival_listeners:
            try:
                fn(target, how)
            except Exception:  # noqa: BLE001 - a listener's bug must not kill the link
                LOG.exception("arrival listener failed")

    def _open(self) -> None:
        self._link.open()
        self._streams_after_boot = False

    def _send(self, fn_name: str, *args: Any) -> bool:
        return self._link.send(fn_name, *args)

    def send_message(self, fn_name: str, *args: Any) -> bool:
        """Send one message by its pymavlink ``<name>_send`` method (protocol modules such as ``mission``)."""
        return self._send(fn_name, *args)

    @property
    def signed(self) -> bool:
        """True when this link signs (a key): a vehicle holding a key then hears only us, and we only it."""
        return self._key is not None

    @property
    def target_system(self) -> int:
        return self.cfg.target_system

    @property
    def target_sent_count(self) -> int:
        return self._targets.sent_count

    # ----- lifecycle ---------------------------------------------------------------------------------
    def connect(self, timeout_s: float = 30.0) -> VehicleState:
        """Open the link, start heartbeats, wait for the first autopilot heartbeat."""
        if self._thread is None:
            self._open()
            self._stop.clear()
            self._thread = threading.Thread(target=self._io_loop, name="mavlink_io", daemon=True)
            self._thread.start()
        if not self._vehicle.wait_for(lambda s: s.link_up, timeout_s):
            st = self._vehicle.state
            hint = ""
            if st.bad_signatures:
                hint = (f" ({st.bad_signatures} messages refused for another key's signature: wrong signing key "
                        "file, or the vehicle holds another key?)")
            elif st.unsigned_refused:
                hint = (f" ({st.unsigned_refused} messages refused for no signature: the vehicle does not sign; install "
                        "the key on it (fleet_keys install-signing) or connect without a signing key)")
            elif self._key is None and st.junk_bytes:
                hint = f" ({st.junk_bytes} bytes of non-MAVLink data seen)"
            raise ConnectionFailed(
                f"no HEARTBEAT from an autopilot on {self.cfg.connection} within {timeout_s:g} s{hint}",
                self._vehicle.texts_since(0.0),
            )
        return self._vehicle.state

    def close(self, hold: bool = True, timeout_s: float = 5.0) -> str:
        """Stop: put the boat in HOLD (if asked), stop heartbeats, close the port; what happened, in words."""
        outcome = "HOLD not requested"
        try:
            st = self.state()
            if not hold:
                pass
            elif self._thread is None or not st.link_up:
                outcome = "HOLD not sent: the link is down"
            elif st.mode == MODE_HOLD:
                outcome = "boat already in HOLD"
            elif st.mode is None:
                outcome = "HOLD not sent: the vehicle is still initialising"
            else:
                self._targets.clear()
                try:
                    self.set_mode(MODE_HOLD, timeout_s=timeout_s, retries=1)
                    outcome = "boat in HOLD (confirmed by its heartbeat)"
                except MavlinkError as e:
                    outcome = f"HOLD failed: {e}"
                    LOG.warning("HOLD on close failed: %s", e)
        finally:
            self._stop.set()
            if self._thread is not None:
                self._thread.join(3.0)
                self._thread = None
            self._link.close()
        return outcome

    def __enter__(self) -> MavlinkClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def state(self) -> VehicleState:
        target = self._targets.current
        return replace(self._vehicle.state, target=None if target is None else target[:2])

    @property
    def link_down_reason(self) -> str:
        """Why the link last went down, in words ('' : it has not)."""
        return self._vehicle.down_reason

    def statustexts(self) -> list[str]:
        return self._vehicle.statustexts()

    # ----- I/O thread ------------------------------------------------------------------------------------
    def _io_loop(self) -> None:
        next_open = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            self._vehicle.check_link(now)
            if not self._link.is_open:
                # A TCP peer that hung up (or a failed read) closed it: nothing more can come, the link is lost now.
                self._vehicle.link_down(f"{self._link.closed_reason or 'connection closed'} on {self.cfg.connection}")
                if now < next_open:
                    self._stop.wait(min(0.05, next_open - now))
                    continue
                try:
                    self._open()
                    LOG.info("reconnecting: re-opened %s, waiting for the vehicle's heartbeat", self.cfg.connection)
                    self._reconnect_failures, self._last_reconnect_reason = 0, ""
                except MavlinkError as e:
                    self._reconnect_failed(str(e))
                    next_open = now + self.cfg.reconnect_period_s
                    continue
            got = self._pump()
            now = time.monotonic()
            # Period recomputed every pass: it shrinks as soon as the vehicle's clock rate is known.
            if now >= self._last_hb + self._vehicle.autopilot_second() / self.cfg.heartbeat_hz:
                self._last_hb = now
                self._send("heartbeat_send", mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                           mavlink.MAV_STATE_ACTIVE)
            self._maintain(now)
            if not got:
                self._link.wait_readable(0.01)

    def _pump(self) -> bool:
        """Read and dispatch everything available (at most 200 messages a pass); True if anything came.

        Passes that all end full mean the telemetry arrives faster than it is read: what the client believes
        (position, target echo) is old, and says so (WARNING, at most every 10 s)."""
        got = False
        for _ in range(200):
            msg = self._link.recv()
            if msg is None:
                self._full_passes = 0
                return got
            got = True
            self._dispatch(msg)
        self._full_passes += 1
        now = time.monotonic()
        if self._full_passes >= 5 and now - self._backlog_warned > 10.0:
            self._backlog_warned = now
            LOG.warning("telemetry backlog on %s: messages arrive faster than they are read (machine overloaded? "
                        "lower the stream rates): position and target echo are late", self.cfg.connection)
        return got

    def _dispatch(self, msg: Any) -> None:
        now = time.monotonic()
        if not self._vehicle.handle(msg, now):
            return
        mtype = msg.get_type()
        if mtype in self._stream_counts:
            self._stream_counts[mtype] += 1
        elif mtype == "HEARTBEAT":
            self._stream_marks.append(dict(self._stream_counts))
            self._beats_since_request += 1
        if mtype == "POSITION_TARGET_GLOBAL_INT":
            self._targets.on_echo(self._vehicle.state, now, self._vehicle.autopilot_second())
        elif mtype == "MISSION_ITEM_REACHED":
            self._targets.on_mission_item_reached(int(msg.seq), self._vehicle.state)
        elif mtype == "NAV_CONTROLLER_OUTPUT":
            self._targets.on_nav_output(int(msg.wp_dist), self._vehicle.state)
        for fn in self._listeners:
            try:
                fn(msg)
            except Exception:  # noqa: BLE001 - a listener's bug must not kill the link
                LOG.exception("listener failed on %s", msg.get_type())

    def _reconnect_failed(self, reason: str) -> None:
        """INFO on the first failure and whenever the reason changes, then every 30th: visible, not a flood."""
        self._reconnect_failures += 1
        if reason != self._last_reconnect_reason or self._reconnect_failures % 30 == 1:
            LOG.info("reconnecting to %s: %s (attempt %d, again every %g s)", self.cfg.connection, reason,
                     self._reconnect_failures, self.cfg.reconnect_period_s)
        self._last_reconnect_reason = reason

    def _on_link(self, up: bool) -> None:
        """From the I/O thread, when the vehicle's heartbeat starts or stops."""
        if up:
            again = self._vehicle.state.reconnects > 0
            LOG.info("link %s: %s (system %d)", "re-established" if again else "up", self.cfg.connection,
                     self.cfg.target_system)
            self._request_streams()
            self._params_requested_at = None
        else:
            self._streams_after_boot = False
            LOG.warning("link lost: %s", self._vehicle.down_reason)
        for fn in self._link_listeners:
            fn(up)
        if not up and self.cfg.reconnect and self.cfg.connection.startswith(("tcp:", "udpout:")):
            LOG.info("reconnecting to %s: closing the connection to re-open it", self.cfg.connection)
            self._link.close()

    def _maintain(self, now: float) -> None:
        st = self._vehicle.state
        if not st.link_up:
            return
        aps = self._vehicle.autopilot_second()
        if st.mode is not None and not self._streams_after_boot:
            self._streams_after_boot = True  # an INITIALISING autopilot may have ACKed and dropped the first ones
            LOG.info("vehicle %d booted (mode %s): stream rates requested again", self.cfg.target_system, st.mode_name)
            self._request_streams()
        self._check_streams(st)
        if st.wp_radius is None and (self._params_requested_at is None or now - self._params_requested_at > 2.0 * aps):
            self._params_requested_at = now
            for name in (b"WP_RADIUS", b"LOIT_RADIUS"):
                self._send("param_request_read_send", self.cfg.target_system, self.cfg.target_component, name, -1)
        self._targets.maintain(now, st, aps)

    def _stream_rates(self) -> dict[str, float]:
        """The telemetry the client asks for, in messages per autopilot second."""
        return {"GLOBAL_POSITION_INT": self.cfg.position_rate_hz, "GPS_RAW_INT": self.cfg.status_rate_hz,
                "EKF_STATUS_REPORT": self.cfg.status_rate_hz, "SYS_STATUS": self.cfg.status_rate_hz,
                "POSITION_TARGET_GLOBAL_INT": self.cfg.status_rate_hz,
                "NAV_CONTROLLER_OUTPUT": self.cfg.status_rate_hz, "HOME_POSITION": 0.5}

    def _request_streams(self, names: list[str] | None = None) -> None:
        self._stream_marks.clear()
        self._beats_since_request = 0
        for name, hz in self._stream_rates().items():
            if names is None or name in names:
                self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, MSG_IDS[name], 1e6 / hz)

    def short_streams(self) -> list[str] | None:
        """The always-sent streams that came at under half their asked rate over the last STREAM_WINDOW vehicle
        heartbeats; None until that many heartbeats were heard since the last request."""
        marks = list(self._stream_marks)
        if len(marks) <= STREAM_WINDOW:
            return None
        rates = self._stream_rates()
        return [name for name in EXPECTED_STREAMS
                if marks[-1][name] - marks[0][name] < 0.5 * rates[name] * STREAM_WINDOW]

    def _check_streams(self, st: VehicleState) -> None:
        """Ask again for the short streams, once the last request had a window (plus a second) to act."""
        if st.mode is None or self._beats_since_request < STREAM_WINDOW * self._stream_backoff + 1:
            return  # (booting: two heartbeats a second, and the boot re-request is still to come)
        short = self.short_streams()
        if short is None:
            return
        if not short:
            self._stream_backoff = 1
            return
        LOG.info("vehicle %d: %s below half the asked rate: asking again", self.cfg.target_system, ", ".join(short))
        self._stream_backoff = min(8, self._stream_backoff * 2)
        self._request_streams(short)

    # ----- commands ------------------------------------------------------------------------------------
    def command_long(self, command: int, *params: float) -> bool:
        p = list(params) + [0.0] * (7 - len(params))
        return self._send("command_long_send", self.cfg.target_system, self.cfg.target_component, command, 0, *p)

    def _command_and_ack(self, command: int, params: tuple, timeout_s: float) -> int | None:
        self._vehicle.forget_ack(command)
        t0 = time.monotonic()
        self.command_long(command, *params)
        return self._vehicle.wait_ack(command, t0, timeout_s)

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
                LOG.info("vehicle ready: 3D fix (%d satellites), home set, EKF good", st.satellites)
                return st
            now = time.monotonic()
            if now >= deadline:
                texts = self._vehicle.texts_since(t0)
                raise NotReady(
                    f"vehicle on {self.cfg.connection} not ready after {timeout_s:g} s: " + ", ".join(st.missing()),
                    [t for t in texts if "PreArm" in t or "EKF" in t or "fail" in t.lower()] or texts,
                )
            if st.link_up and st.home is None and now >= next_home_request:
                next_home_request = now + 2.0 * self._vehicle.autopilot_second()
                self.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, MSG_IDS["HOME_POSITION"])
            self._vehicle.wait_change(min(0.1, deadline - now))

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
                # Older firmware answers only SET_MODE.
                self._vehicle.forget_ack(SET_MODE_ACK)
                self._send("set_mode_send", self.cfg.target_system, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
            elif res != mavlink.MAV_RESULT_ACCEPTED:
                last = f"COMMAND_ACK {RESULT_NAMES.get(res, res)}"
                LOG.warning("mode %s refused (%s), attempt %d/%d", name, last, attempt + 1, retries)
                continue
            if self._vehicle.wait_for(lambda s: s.mode == mode, timeout_s):
                LOG.info("mode %s confirmed by heartbeat", name)
                return
            last = "heartbeat never showed it"
        raise ModeChangeRefused(f"mode change to {name} refused ({last}) after {max(1, retries)} attempt(s)",
                                self._vehicle.texts_since(t0))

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
                if self._vehicle.wait_for(lambda s: s.armed, timeout_s):
                    LOG.info("armed")
                    return
                last = "heartbeat never showed armed"
            else:
                last = "no COMMAND_ACK" if res is None else f"COMMAND_ACK {RESULT_NAMES.get(res, res)}"
                LOG.warning("arming refused (%s), attempt %d/%d", last, attempt + 1, retries)
        raise ArmingRefused(f"arming refused ({last}) after {max(1, retries)} attempt(s)",
                            self._vehicle.texts_since(t0))

    def disarm(self, timeout_s: float = 5.0) -> None:
        res = self._command_and_ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0, 0), timeout_s)
        if res != mavlink.MAV_RESULT_ACCEPTED or not self._vehicle.wait_for(lambda s: not s.armed, timeout_s):
            raise ArmingRefused(f"disarm not confirmed (ack {res})", self.statustexts()[-3:])

    def engage(self, ready_timeout_s: float = 90.0, mode_timeout_s: float = 5.0, retries: int = 5,
               auto_arm: bool = True) -> VehicleState:
        """The usual sequence: wait for readiness, GUIDED, arm."""
        self.wait_ready(ready_timeout_s)
        self.set_mode(MODE_GUIDED, timeout_s=mode_timeout_s, retries=retries)
        if auto_arm:
            self.arm(timeout_s=mode_timeout_s, retries=retries)
        return self.state()

    # ----- targets ---------------------------------------------------------------------------------------
    def set_target(self, lat: float, lon: float, alt: float = 0.0, require_armed: bool = True) -> None:
        """Send (and keep re-sending) a position target; TargetRejected when the vehicle would ignore it."""
        why = targets.refusal(lat, lon, self.state(), require_armed, self.cfg.connection)
        if why is not None:
            raise TargetRejected(why)
        if not self._targets.set(lat, lon, alt, time.monotonic()):
            raise TargetRejected(f"could not write to {self.cfg.connection}")

    def clear_target(self) -> None:
        self._targets.clear()

    def target_status(self) -> targets.TargetStatus:
        """The current target: echoed, reached (and how), stuck, re-sends."""
        return self._targets.status

    def wait_reached(self, timeout_s: float) -> targets.TargetStatus:
        """Block until the autopilot declares arrival at the current target; TargetRejected on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ts = self._targets.status
            if ts.reached:
                return ts
            self._vehicle.wait_change(0.05)
        raise TargetRejected(f"the autopilot did not declare arrival within {timeout_s:g} s "
                             f"(distance {self.distance_to_target()})", self.statustexts()[-3:])

    def wait_target_echo(self, timeout_s: float = 5.0) -> None:
        """Confirm the vehicle took the target (POSITION_TARGET_GLOBAL_INT echo within 2e-7 degrees)."""
        target = self._targets.current
        if target is None:
            raise TargetRejected("no target set")
        if not self._vehicle.wait_for(lambda s: targets.echoes(s, target), timeout_s):
            st = self.state()
            raise TargetRejected(f"vehicle did not echo target ({target[0]:.7f}, {target[1]:.7f}) within "
                                 f"{timeout_s:g} s (mode {st.mode_name}, armed {st.armed})", self.statustexts()[-3:])

    def distance_to_target(self) -> float | None:
        return targets.distance(self._vehicle.state, self._targets.current)

    def at_target(self, radius: float | None = None) -> bool:
        d = self.distance_to_target()
        return d is not None and d <= (self.cfg.arrival_radius if radius is None else radius)

    def wait_arrival(self, timeout_s: float, radius: float | None = None) -> float:
        """Block until within the arrival radius; returns the distance. TargetRejected on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.at_target(radius):
                return float(self.distance_to_target())  # type: ignore[arg-type]
            self._vehicle.wait_change(0.05)
        raise TargetRejected(f"not within {radius or self.cfg.arrival_radius} m of the target after {timeout_s:g} s "
                             f"(distance {self.distance_to_target()})", self.statustexts()[-3:])

    def hold(self, timeout_s: float = 5.0) -> None:
        self._targets.clear()
        self.set_mode(MODE_HOLD, timeout_s=timeout_s)

    # ----- missions (mavlink.mission) ----------------------------------------------------------------------
    def mission(self) -> Any:
        """This vehicle's :class:`~asv_sampling.mavlink.mission.MissionLink` (mission/fence upload, AUTO progress)."""
        if self._mission is None:
            from .mission import MissionLink

            self._mission = MissionLink(self)
        return self._mission

    def upload_mission(self, waypoints: Any, home: tuple[float, float] | None = None, **kw: Any) -> Any:
        """Upload (lat, lon) waypoints as the AUTO mission (item 0 = home); returns the MissionLink."""
        from .mission import waypoint_items

        link = self.mission()
        link.upload(waypoint_items(waypoints, home), **kw)
        return link
