"""A MAVLink boat that behaves like ArduPilot Rover (frame "motorboat") on the wire.

Why: the bridge must work unchanged against ArduPilot SITL and a real boat, and CI has neither. This emulator
reproduces what a ground station sees from Rover, taken from Rover's GCS_MAVLink_Rover.cpp, mode.cpp,
failsafe.cpp and AP_Arming behaviour:

* HEARTBEAT at 1 Hz (autopilot time): type MAV_TYPE_SURFACE_BOAT (11), autopilot ARDUPILOTMEGA (3),
  base_mode CUSTOM_MODE_ENABLED | SAFETY_ARMED | GUIDED_ENABLED (autopilot modes) | MANUAL_INPUT_ENABLED,
  system_status CALIBRATING while initialising, STANDBY in HOLD, CRITICAL in failsafe, else ACTIVE.
* Boot: plain-text junk on the port ("Init Gyro", "*") and custom mode 16 INITIALISING (optionally one
  flickering heartbeat), then MANUAL (0). Mode changes are refused ("Flight mode change failed", COMMAND_ACK
  FAILED) for ``mode_change_s``; modes that need a position (GUIDED, AUTO, RTL) need the EKF's (predicted)
  position; arming is refused with PreArm STATUSTEXTs until the EKF is good and home is set (``ready_s``).
* Modes MANUAL 0, HOLD 4, AUTO 10, RTL 11, GUIDED 15 via SET_MODE (acked with command = 11, as ArduPilot
  does) and MAV_CMD_DO_SET_MODE; MAV_CMD_COMPONENT_ARM_DISARM with COMMAND_ACK.
* SET_POSITION_TARGET_GLOBAL_INT: silently ignored outside GUIDED (like Rover); ignored with
  "Ignoring SET_POSITION_TARGET_GLOBAL_INT; set ACC_IGNORE in mask" when acceleration is not ignored; a target
  is stored in GUIDED and echoed in POSITION_TARGET_GLOBAL_INT, and the boat drives to it only when armed
  (Rover keeps a disarmed boat's motors off).
* Arrival and loiter as Rover's GUIDED (mode_guided.cpp, AR_WPNav.cpp, mode_loiter.cpp): a target starts a
  leg whose shaped target moves from the boat's stopping point to the destination at CRUISE_SPEED (position
  controller input shaping, GUID_OPTIONS 0); the destination is reached once the shaped target is there and the
  boat is within WP_RADIUS (default 2, as Rover; with GUID_OPTIONS bit 6, S-curves, also once past the finish
  line through the destination). Then MISSION_ITEM_REACHED(0), once per target, and the boat loiters at its
  stopping point (not at the target): inside LOIT_RADIUS it lets itself drift, outside it drives back at
  LOIT_SPEED_GAIN x (distance - LOIT_RADIUS). POSITION_TARGET_GLOBAL_INT and NAV_CONTROLLER_OUTPUT report the
  destination while driving and the loiter point while loitering. Entering GUIDED starts a loiter too.
* The re-send effect: a target sent while loitering starts a new leg from where the boat is, so a target the
  boat is already within WP_RADIUS of counts as reached at once and the loiter point moves to the boat.
* HOLD stops the motors: the boat coasts to a stop and drifts with ``drift_speed`` (wind and current).
* Before the EKF has a position (``ready_s``) GLOBAL_POSITION_INT carries lat = lon = 0, as ArduPilot sends it.
* Just before the first 3D fix one GPS_RAW_INT says fix_type 1 at a position ~70 km off (``prefix_glitch``; real
  SITL sends one such message as its simulated u-blox is detected). ``gps_outage`` (set from any thread) drops the
  GPS to fix_type 1 while GLOBAL_POSITION_INT carries on (the EKF dead-reckons), as a GPS losing its fix does.
* Stream requests (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM) received while INITIALISING are ACKed and lost
  (``early_streams_lost``), as real SITL ACKs and drops requests sent right after connecting.
* PARAM_REQUEST_READ / PARAM_SET of WP_RADIUS, LOIT_RADIUS, LOIT_SPEED_GAIN, GUID_OPTIONS, CRUISE_SPEED
  (PARAM_VALUE, REAL32); other names are ignored, as ArduPilot ignores unknown parameters.
* Streams GLOBAL_POSITION_INT, GPS_RAW_INT, SYS_STATUS, HOME_POSITION, GPS_GLOBAL_ORIGIN, EKF_STATUS_REPORT,
  ATTITUDE, VFR_HUD, POSITION_TARGET_GLOBAL_INT, NAV_CONTROLLER_OUTPUT at rates set by MAV_CMD_SET_MESSAGE_INTERVAL (or the legacy
  REQUEST_DATA_STREAM), one-shot MAV_CMD_REQUEST_MESSAGE and MAV_CMD_GET_HOME_POSITION.
* GCS failsafe: only once a heartbeat from SYSID_MYGCS was seen; silent for FS_GCS_TIMEOUT, then after
  FS_TIMEOUT "GCS Failsafe" and FS_ACTION (Hold), not while in HOLD or RTL; "GCS Failsafe Cleared" after.
* All times are autopilot (simulated) time; ``speedup`` runs it faster than the wall clock, like SITL.
* ``boot_until``: a test can hold the boot phases (initialising, mode changes refused, no fix, EKF not ready) at
  a boot time of its choosing while everything else (heartbeats, streams, failsafe) runs on, so it meets each
  phase by event rather than inside a wall-clock window.
* Mission protocol and AUTO (``sim_mission``): mission and fence uploads, downloads, clears like ArduPilot; AUTO (refused
  without a mission) drives to the current item, MISSION_ITEM_REACHED / MISSION_CURRENT on each arrival.
* Optional MAVLink 2 signing: outgoing messages signed, unsigned or wrongly signed input ignored.

The motion is integrated on the WGS-84 ellipsoid (local radii); navigation distance and bearing use ArduPilot's
own flat-earth Location math, so the simulator is independent of asv_sampling.core.geodesy.
"""

from __future__ import annotations

import logging
import math
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .sim_mission import FENCE_COMMANDS, MAV_MISSION_TYPE_FENCE, SimMission

LOG = logging.getLogger("asv_sampling.boat_sim")

MODE_MANUAL, MODE_HOLD, MODE_AUTO, MODE_RTL, MODE_GUIDED, MODE_INITIALISING = 0, 4, 10, 11, 15, 16
ROVER_MODES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW", 7: "SIMPLE",
               8: "DOCK", 9: "CIRCLE", 10: "AUTO", 11: "RTL", 12: "SMART_RTL", 15: "GUIDED", 16: "INITIALISING"}
SUPPORTED_MODES = (MODE_MANUAL, MODE_HOLD, MODE_AUTO, MODE_RTL, MODE_GUIDED)
POSITION_MODES = (MODE_AUTO, MODE_RTL, MODE_GUIDED)
AUTOPILOT_MODES = (MODE_HOLD, MODE_AUTO, MODE_RTL, MODE_GUIDED)

# EKF_STATUS_REPORT flags (ESTIMATOR_STATUS_FLAGS)
EKF_ATTITUDE, EKF_VEL_HORIZ, EKF_VEL_VERT, EKF_POS_HORIZ_REL, EKF_POS_HORIZ_ABS = 1, 2, 4, 8, 16
EKF_POS_VERT_ABS, EKF_CONST_POS_MODE, EKF_PRED_POS_HORIZ_REL, EKF_PRED_POS_HORIZ_ABS = 32, 128, 256, 512
EKF_UNINITIALIZED = 1024
EKF_FLAGS_GOOD = 831  # what a healthy ArduPilot EKF3 reports on the ground

MASK_POS_IGNORE, MASK_VEL_IGNORE, MASK_ACC_IGNORE = 0x007, 0x038, 0x1C0
LOCATION_SCALING_FACTOR = 0.011131884502145034  # ArduPilot: metres per 1e-7 degree of latitude

STREAM_IDS = {
    "SYS_STATUS": 1, "GPS_RAW_INT": 24, "ATTITUDE": 30, "GLOBAL_POSITION_INT": 33, "GPS_GLOBAL_ORIGIN": 49,
    "NAV_CONTROLLER_OUTPUT": 62, "VFR_HUD": 74, "POSITION_TARGET_GLOBAL_INT": 87, "EKF_STATUS_REPORT": 193, "HOME_POSITION": 242,
}
# Legacy REQUEST_DATA_STREAM groups, as ArduPilot maps them.
DATA_STREAMS = {
    2: (1, 24, 62, 87),  # EXTENDED_STATUS
    6: (33,),  # POSITION
    10: (30,),  # EXTRA1
    11: (74,),  # EXTRA2
    12: (193,),  # EXTRA3
}

WGS84_A, WGS84_E2 = 6378137.0, 6.69437999014e-3


class SimConfigError(ValueError):
    """A simulator option is invalid; the message names the option and value."""


@dataclass
class BoatSimConfig:
    """Options of one simulated boat (ArduPilot parameter names in comments). Times are autopilot seconds."""

    lat: float = 43.7
    lon: float = 7.42
    alt: float = 0.0  # home altitude above MSL, metres
    heading_deg: float = 0.0
    sysid: int = 1  # SYSID_THISMAV
    compid: int = 1
    speedup: float = 1.0
    cruise_speed: float = 2.0  # CRUISE_SPEED, m/s
    turn_rate_dps: float = 90.0  # ATC_STR_RAT_MAX, deg/s
    accel_max: float = 1.0  # ATC_ACCEL_MAX, m/s^2
    wp_radius: float = 2.0  # WP_RADIUS, m (Rover's default; SITL's rover.parm sets 3)
    loit_radius: float = 2.0  # LOIT_RADIUS, m
    loit_speed_gain: float = 0.5  # LOIT_SPEED_GAIN
    guid_options: int = 0  # GUID_OPTIONS: bit 6 (64) S-curves, which add the "past the finish line" arrival
    drift_speed: float = 0.0  # wind + current pushing the boat, m/s (SITL motorboat.parm: SIM_WIND_SPD 3)
    drift_dir_deg: float = 90.0  # direction the drift pushes towards, degrees from north
    init_s: float = 2.0  # INITIALISING phase
    mode_change_s: float = 3.0  # mode changes refused before this
    gps_fix_s: float = 6.0  # 3D fix from this time
    ready_s: float = 10.0  # EKF good, home/origin set, arming allowed (SITL: ~40 s)
    junk: bool = True  # plain-text "Init Gyro" / "*" on the port while initialising
    flicker: bool = True  # one spurious MANUAL heartbeat during INITIALISING
    fs_gcs_enable: int = 1  # FS_GCS_ENABLE
    fs_gcs_timeout: float = 5.0  # FS_GCS_TIMEOUT
    fs_timeout: float = 1.5  # FS_TIMEOUT
    fs_action: int = 2  # FS_ACTION: 0 none, 1 RTL, 2 Hold
    sysid_mygcs: int = 255  # SYSID_MYGCS
    default_stream_hz: float = 0.0  # SRx_* rates before any request
    prefix_glitch: bool = True  # one GPS_RAW_INT fix_type 1, ~70 km off, in the second before the first 3D fix
    early_streams_lost: bool = True  # stream requests while INITIALISING: ACKed ACCEPTED, not applied
    tick_hz: float = 50.0  # wall-clock loop rate (rates above it saturate)
    signing_key: bytes | None = None

    def validate(self) -> BoatSimConfig:
        def bad(name: str, why: str) -> SimConfigError:
            return SimConfigError(f"boat sim option {name}={getattr(self, name)!r}: {why}")

        if not (-90 < self.lat < 90):
            raise bad("lat", "must be a latitude in degrees, |lat| < 90")
        if not (-180 <= self.lon <= 180):
            raise bad("lon", "must be a longitude in degrees")
        for name in ("speedup", "cruise_speed", "turn_rate_dps", "accel_max", "wp_radius", "tick_hz",
                     "fs_gcs_timeout"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise bad(name, "must be a positive number")
        for name in ("init_s", "mode_change_s", "gps_fix_s", "ready_s", "fs_timeout", "default_stream_hz",
                     "loit_radius", "loit_speed_gain", "drift_speed"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise bad(name, "must be a number >= 0")
        if not (self.init_s <= self.ready_s and self.gps_fix_s <= self.ready_s):
            raise bad("ready_s", f"must be >= init_s ({self.init_s}) and gps_fix_s ({self.gps_fix_s})")
        for name in ("sysid", "compid", "sysid_mygcs"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 1 <= v <= 255):
                raise bad(name, "must be an integer 1..255")
        if not math.isfinite(self.drift_dir_deg):
            raise bad("drift_dir_deg", "must be a finite angle in degrees")
        if not (isinstance(self.guid_options, int) and self.guid_options >= 0):
            raise bad("guid_options", "must be an integer bitmask >= 0")
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise bad("signing_key", "must be 32 bytes")
        return self


def ap_distance_bearing(lat1: float, lon1: float, lat2: float, lon2: float) -> tuple[float, float]:
    """ArduPilot's Location::get_distance / get_bearing (flat earth, its own scaling), metres and degrees."""
    dlat = (lat2 - lat1) * 1e7
    scale = max(0.01, min(1.0, math.cos(math.radians((lat1 + lat2) / 2.0))))
    dlon = (lon2 - lon1) * 1e7 * scale
    dist = math.hypot(dlat, dlon) * LOCATION_SCALING_FACTOR
    bearing = math.degrees(math.atan2(dlon, dlat)) % 360.0
    return dist, bearing


def _wrap180(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


class BoatSim:
    """The vehicle: state machine, kinematics and MAVLink handling. Call ``advance(t)`` and ``handle(msg)``."""

    def __init__(self, cfg: BoatSimConfig, send: Callable[[object], None]) -> None:
        self.cfg = cfg.validate()
        self._send_fn = send
        self.mav = mavlink2.MAVLink(None, srcSystem=cfg.sysid, srcComponent=cfg.compid)
        self.t = 0.0
        self.boot_t = 0.0  # boot progress (autopilot s): the boot phases' clock; runs with t unless held
        self.boot_until: float | None = None  # hold boot_t here (None: it runs freely); set from any thread
        self.gps_outage = False  # True: the GPS lost its fix (fix_type 1), the EKF dead-reckons; from any thread
        self.glitch_sent = False  # the pre-fix GPS_RAW_INT ~70 km off went out
        self.streams_lost = 0  # stream requests ACKed and dropped while initialising
        self.mode = MODE_INITIALISING
        self.armed = False
        self.lat, self.lon = cfg.lat, cfg.lon
        self.heading = cfg.heading_deg % 360.0
        self.speed = 0.0
        self.turn_rate = 0.0
        self.target: tuple[float, float] | None = None  # GUIDED destination (None: none sent since GUIDED)
        self.reached = False  # the destination was reached (MISSION_ITEM_REACHED sent): loitering
        self.loiter_point: tuple[float, float] | None = None  # where GUIDED (or RTL) loiters, when it does
        self.shaped: tuple[float, float] | None = None  # the input-shaped target moving towards the destination
        self.leg_origin: tuple[float, float] | None = None  # the leg's start: the finish line's reference
        self.arrivals: list[tuple[float, float]] = []  # (autopilot s, metres from the destination) per arrival
        self.params = {"WP_RADIUS": "wp_radius", "LOIT_RADIUS": "loit_radius", "LOIT_SPEED_GAIN": "loit_speed_gain",
                       "GUID_OPTIONS": "guid_options", "CRUISE_SPEED": "cruise_speed"}
        self.home: tuple[float, float, float] | None = None
        self.last_gcs_heartbeat: float | None = None
        self.fs_bits_since: float | None = None
        self.fs_triggered = False
        self.intervals: dict[int, float] = {}
        self.next_due: dict[int, float] = {}
        if cfg.default_stream_hz > 0:
            for mid in (1, 24, 30, 33, 74, 87, 193):
                self.intervals[mid] = 1.0 / cfg.default_stream_hz
        self.next_heartbeat = 0.0
        self.flickered = False
        self.next_failsafe_check = 0.0
        self.ready_announced = False
        self.received: list[tuple[float, object]] = []  # (wall monotonic, msg) of SET_POSITION_TARGETs
        self._text_id = 0
        self.mission = SimMission(self.mav, self.send, self.statustext)
        self.fence = SimMission(self.mav, self.send, self.statustext, mission_type=MAV_MISSION_TYPE_FENCE,
                                commands=FENCE_COMMANDS, home_item=False)

    # ----- helpers ------------------------------------------------------------------------------------
    @property
    def time_boot_ms(self) -> int:
        return int(self.t * 1000.0)

    def send(self, msg) -> None:
        self._send_fn(msg)

    def statustext(self, severity: int, text: str) -> None:
        """Texts over 50 bytes go out in chunks sharing an id (MAVLink 2 STATUSTEXT chunking, as ArduPilot)."""
        LOG.info("boat %d STATUSTEXT: %s", self.cfg.sysid, text)
        data = text.encode()
        if len(data) <= 50:
            self.send(self.mav.statustext_encode(severity, data))
            return
        self._text_id = self._text_id % 65535 + 1
        for seq, i in enumerate(range(0, len(data), 50)):
            self.send(self.mav.statustext_encode(severity, data[i:i + 50], self._text_id, seq))

    def ekf_flags(self) -> int:
        c = self.cfg
        if self.boot_t < c.init_s:
            return EKF_UNINITIALIZED
        if self.boot_t < c.mode_change_s:
            return EKF_ATTITUDE | EKF_CONST_POS_MODE
        if self.boot_t < c.ready_s:
            return EKF_ATTITUDE | EKF_VEL_HORIZ | EKF_VEL_VERT | EKF_CONST_POS_MODE | EKF_PRED_POS_HORIZ_REL
        return EKF_FLAGS_GOOD

    def position_ok(self) -> bool:
        """Rover::ekf_position_ok: disarmed, a predicted position will do; armed, a real one without CONST_POS."""
        f = self.ekf_flags()
        if not self.armed:
            return bool(f & (EKF_POS_HORIZ_ABS | EKF_PRED_POS_HORIZ_ABS | EKF_POS_HORIZ_REL | EKF_PRED_POS_HORIZ_REL))
        return bool(f & (EKF_POS_HORIZ_ABS | EKF_POS_HORIZ_REL)) and not f & EKF_CONST_POS_MODE

    def fix_type(self) -> int:
        if self.boot_t < self.cfg.init_s:
            return 0
        return 3 if self.boot_t >= self.cfg.gps_fix_s and not self.gps_outage else 1

    def prearm_failure(self) -> str | None:
        """The first PreArm failure, in the words ArduPilot uses, or None when arming is allowed."""
        c = self.cfg
        if self.mode == MODE_INITIALISING or self.boot_t < c.init_s:
            return "PreArm: System not initialised"
        if self.boot_t < c.mode_change_s:
            return "PreArm: Gyros inconsistent"
        if self.boot_t < c.gps_fix_s:
            return "PreArm: AHRS: not using configured AHRS type"
        if self.boot_t < c.ready_s or self.home is None:
            return "PreArm: AHRS: waiting for home"
        return None

    # ----- mode / arming --------------------------------------------------------------------------------
    def set_mode(self, mode: int, reason: str = "GCS") -> bool:
        if mode == self.mode:
            return True
        if mode not in SUPPORTED_MODES:
            return False
        if self.boot_t < self.cfg.mode_change_s or self.mode == MODE_INITIALISING or (
            mode in POSITION_MODES and not self.position_ok()
        ) or (mode == MODE_AUTO and not self.mission.has_mission):
            self.statustext(mavlink2.MAV_SEVERITY_WARNING, "Flight mode change failed")
            return False
        old = self.mode
        self.mode = mode
        self.target, self.reached, self.shaped, self.loiter_point = None, False, None, None
        if mode == MODE_GUIDED:
            self._start_loiter()  # Rover's GUIDED, for a boat, starts loitering at the stopping point
        LOG.info("boat %d mode %s -> %s (%s)", self.cfg.sysid, ROVER_MODES.get(old), ROVER_MODES.get(mode), reason)
        return True

    def arm(self, force: bool = False) -> bool:
        if self.armed:
            return True
        why = None if force else self.prearm_failure()
        if why is not None:
            self.statustext(mavlink2.MAV_SEVERITY_CRITICAL, why)
            return False
        self.armed = True
        self.statustext(mavlink2.MAV_SEVERITY_INFO, "Throttle armed")
        return True

    def disarm(self) -> bool:
        if self.armed:
            self.armed = False
            self.statustext(mavlink2.MAV_SEVERITY_INFO, "Throttle disarmed")
        return True

    # ----- incoming ---------------------------------------------------------------------------------------
    def _for_me(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        return ts in (0, self.cfg.sysid)

    def handle(self, msg, wall: float | None = None) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        if mtype == "HEARTBEAT":
            if msg.get_srcSystem() == self.cfg.sysid_mygcs:
                self.last_gcs_heartbeat = self.t
            return
        if mtype == "SET_POSITION_TARGET_GLOBAL_INT":
            if self._for_me(msg):
                self.received.append((time.monotonic() if wall is None else wall, msg))
                del self.received[:-1000]
                self._handle_position_target(msg)
            return
        if mtype.startswith("MISSION_"):
            if self._for_me(msg):
                self.mission.handle(msg, self.t) or self.fence.handle(msg, self.t)
            return
        if mtype in ("PARAM_REQUEST_READ", "PARAM_SET"):
            if self._for_me(msg):
                self._param(msg)
            return
        if mtype == "SET_MODE":
            if self._for_me(msg):
                ok = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and self.set_mode(
                    int(msg.custom_mode)
                )
                self.ack(11, mavlink2.MAV_RESULT_ACCEPTED if ok else mavlink2.MAV_RESULT_FAILED, msg)
            return
        if mtype in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_me(msg) and getattr(msg, "target_component", 0) in (0, self.cfg.compid):
                self.ack(msg.command, self._command(msg), msg)
            return
        if mtype == "REQUEST_DATA_STREAM":
            if self._for_me(msg) and not self._lose_stream_request():
                ids = [m for s in DATA_STREAMS for m in DATA_STREAMS[s]] if msg.req_stream_id == 0 else list(
                    DATA_STREAMS.get(msg.req_stream_id, ())
                )
                for mid in ids:
                    self._set_interval(mid, 1.0 / msg.req_message_rate if msg.start_stop and msg.req_message_rate > 0 else -1)

    def _param(self, msg) -> None:
        """PARAM_REQUEST_READ / PARAM_SET by name: PARAM_VALUE back; unknown names are ignored (like ArduPilot)."""
        pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
        name = pid.rstrip("\x00")
        field = self.params.get(name)
        if field is None:
            return
        if msg.get_type() == "PARAM_SET":
            v = float(msg.param_value)
            if math.isfinite(v) and v >= 0:
                setattr(self.cfg, field, int(v) if field == "guid_options" else v)
        names = list(self.params)
        self.send(self.mav.param_value_encode(name.encode(), float(getattr(self.cfg, field)),
                                              mavlink2.MAV_PARAM_TYPE_REAL32, len(names), names.index(name)))

    def ack(self, command: int, result: int, msg) -> None:
        self.send(self.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _lose_stream_request(self) -> bool:
        if self.cfg.early_streams_lost and self.mode == MODE_INITIALISING:
            self.streams_lost += 1
            return True
        return False

    def _set_interval(self, mid: int, interval_s: float) -> None:
        if interval_s < 0:
            self.intervals.pop(mid, None)
            self.next_due.pop(mid, None)
        else:
            self.intervals[mid] = interval_s
            self.next_due[mid] = self.t

    def _command(self, msg) -> int:
        c = msg.command
        if c == mavlink2.MAV_CMD_DO_SET_MODE:
            if not int(msg.param1) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mavlink2.MAV_RESULT_DENIED
            return mavlink2.MAV_RESULT_ACCEPTED if self.set_mode(int(msg.param2)) else mavlink2.MAV_RESULT_FAILED
        if c == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 == 1.0:
                ok = self.arm(force=int(msg.param2) == 21196)
            elif msg.param1 == 0.0:
                ok = self.disarm()
            else:
                return mavlink2.MAV_RESULT_UNSUPPORTED
            return mavlink2.MAV_RESULT_ACCEPTED if ok else mavlink2.MAV_RESULT_FAILED
        if c == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, us = int(msg.param1), float(msg.param2)
            if mid not in STREAM_IDS.values():
                return mavlink2.MAV_RESULT_FAILED
            if self._lose_stream_request():
                return mavlink2.MAV_RESULT_ACCEPTED  # real SITL: ACCEPTED, and the rate stays what it was
            if us == 0:  # back to default
                self._set_interval(mid, 1.0 / self.cfg.default_stream_hz if self.cfg.default_stream_hz > 0 else -1)
            else:
                self._set_interval(mid, -1 if us < 0 else us / 1e6)
            return mavlink2.MAV_RESULT_ACCEPTED
        if c == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            mid = int(msg.param1)
            if mid not in STREAM_IDS.values():
                return mavlink2.MAV_RESULT_FAILED
            return mavlink2.MAV_RESULT_ACCEPTED if self._emit(mid, on_request=True) else mavlink2.MAV_RESULT_FAILED
        if c == mavlink2.MAV_CMD_GET_HOME_POSITION:
            return mavlink2.MAV_RESULT_ACCEPTED if self._emit(242, on_request=True) else mavlink2.MAV_RESULT_FAILED
        if c == mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return mavlink2.MAV_RESULT_ACCEPTED if self.set_mode(MODE_RTL) else mavlink2.MAV_RESULT_FAILED
        return mavlink2.MAV_RESULT_UNSUPPORTED

    def _handle_position_target(self, msg) -> None:
        if self.mode != MODE_GUIDED:
            return  # Rover: "exit if vehicle is not in Guided mode", no reply
        if msg.coordinate_frame not in (
            mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_INT, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT,
            mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
        ):
            return
        if (msg.type_mask & MASK_ACC_IGNORE) != MASK_ACC_IGNORE:
            self.statustext(mavlink2.MAV_SEVERITY_INFO, "Ignoring SET_POSITION_TARGET_GLOBAL_INT; set ACC_IGNORE in mask")
            return
        if msg.type_mask & MASK_POS_IGNORE:
            return  # velocity / heading control: not modelled, a survey boat needs positions only
        lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return
        if self.target is None or self.reached:
            # AR_WPNav: not active (loitering) -> the new leg starts at the stopping point, i.e. where the boat is
            start = self.stopping_point()
            self.shaped, self.leg_origin = start, start
        else:
            self.leg_origin = self.target  # en route: origin = the previous destination, the shaping carries on
        self.target = (lat, lon)
        self.reached = False
        self.loiter_point = None

    def ground_velocity(self) -> tuple[float, float]:
        """(north, east) m/s over ground: the boat's own speed plus the drift (wind and current)."""
        h, dh = math.radians(self.heading), math.radians(self.cfg.drift_dir_deg)
        return (self.speed * math.cos(h) + self.cfg.drift_speed * math.cos(dh),
                self.speed * math.sin(h) + self.cfg.drift_speed * math.sin(dh))

    def stopping_point(self) -> tuple[float, float]:
        """AR_WPNav::get_stopping_location: the position plus the braking distance along the *ground* velocity
        (drift included), so each new loiter point of a drifting boat lies downwind of it."""
        north, east = self.ground_velocity()
        v = math.hypot(north, east)
        d = v * v / (2.0 * self.cfg.accel_max)
        return _offset(self.lat, self.lon, d, math.degrees(math.atan2(east, north))) if d > 0 else (self.lat, self.lon)

    def _start_loiter(self) -> None:
        self.loiter_point = self.stopping_point()

    def _arrived(self, goal: tuple[float, float], dist: float) -> bool:
        """Rover's reached_destination for the current leg (input shaping, or S-curves with the finish line)."""
        if self.shaped is None or ap_distance_bearing(*self.shaped, *goal)[0] > 0.01:
            return False
        if dist <= self.cfg.wp_radius:
            return True
        if self.cfg.guid_options & 64 and self.leg_origin is not None:
            return _line_proportion(self.leg_origin, goal, (self.lat, self.lon)) >= 1.0
        return False

    # ----- outgoing -------------------------------------------------------------------------------------
    def base_mode(self) -> int:
        b = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.mode == MODE_MANUAL:
            b |= mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode in AUTOPILOT_MODES:
            b |= mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.mode != MODE_INITIALISING and self.armed:
            b |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        return b

    def system_status(self) -> int:
        if self.fs_triggered:
            return mavlink2.MAV_STATE_CRITICAL
        if self.mode == MODE_INITIALISING:
            return mavlink2.MAV_STATE_CALIBRATING
        if self.mode == MODE_HOLD:
            return mavlink2.MAV_STATE_STANDBY
        return mavlink2.MAV_STATE_ACTIVE

    def heartbeat(self, mode: int | None = None) -> None:
        self.send(self.mav.heartbeat_encode(
            mavlink2.MAV_TYPE_SURFACE_BOAT, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, self.base_mode(),
            self.mode if mode is None else mode, self.system_status(), 3,
        ))

    def _emit(self, mid: int, on_request: bool = False) -> bool:
        m = self.mav
        lat7, lon7 = int(round(self.lat * 1e7)), int(round(self.lon * 1e7))
        alt_mm = int(round(self.cfg.alt * 1000))
        hdg_rad = math.radians(self.heading)
        vn, ve = self.speed * math.cos(hdg_rad), self.speed * math.sin(hdg_rad)
        if mid == 24 and self._glitch_due():
            self.glitch_sent = True  # SITL: 13.0533,-59.0220 for a home at 13.19,-59.64 (15 km S, 67 km E)
            gl, gn = _offset(self.lat, self.lon, 15_000.0, 180.0)
            gl, gn = _offset(gl, gn, 67_000.0, 90.0)
            m_ = m.gps_raw_int_encode(0, 1, int(round(gl * 1e7)), int(round(gn * 1e7)), 0, 121, 200, 26, 18033, 3)
        elif mid == 33:
            if self.boot_t < self.cfg.ready_s:  # no EKF position yet: ArduPilot sends zeros
                lat7 = lon7 = 0
            m_ = m.global_position_int_encode(self.time_boot_ms, lat7, lon7, alt_mm, 0, int(round(vn * 100)),
                                              int(round(ve * 100)), 0, int(round(self.heading * 100)) % 36000)
        elif mid == 24:
            fix = self.fix_type()
            m_ = m.gps_raw_int_encode(int(self.t * 1e6), fix, lat7 if fix >= 2 else 0, lon7 if fix >= 2 else 0,
                                      alt_mm, 121 if fix >= 3 else 9999, 200 if fix >= 3 else 9999,
                                      int(self.speed * 100), int(self.heading * 100) % 36000, 10 if fix >= 3 else 3)
        elif mid == 1:
            sensors = 0x0020_FC2F  # gyro, accel, mag, abs pressure, GPS, motor outputs, AHRS, ...
            m_ = m.sys_status_encode(sensors, sensors, sensors, 150, 12600, 250, 90, 0, 0, 0, 0, 0, 0)
        elif mid == 30:
            m_ = m.attitude_encode(self.time_boot_ms, 0.0, 0.0, math.radians(_wrap180(self.heading)), 0.0, 0.0,
                                   math.radians(self.turn_rate))
        elif mid == 74:
            m_ = m.vfr_hud_encode(self.speed, self.speed, int(self.heading) % 360, 0, self.cfg.alt, 0.0)
        elif mid == 193:
            good = self.boot_t >= self.cfg.ready_s
            v = 0.05 if good else 0.9
            m_ = m.ekf_status_report_encode(self.ekf_flags(), v, v, v, v, 0.0, 0.0)
        elif mid == 242:
            if self.home is None:
                return False
            hl, hn, ha = self.home
            m_ = m.home_position_encode(int(round(hl * 1e7)), int(round(hn * 1e7)), int(round(ha * 1000)), 0.0, 0.0,
                                        0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.t * 1e6))
        elif mid == 49:
            if self.home is None:
                return False
            hl, hn, ha = self.home
            m_ = m.gps_global_origin_encode(int(round(hl * 1e7)), int(round(hn * 1e7)), int(round(ha * 1000)),
                                            int(self.t * 1e6))
        elif mid == 62:
            dest = self.destination()
            if self.mode not in AUTOPILOT_MODES or dest is None:
                return False
            dist, bearing = ap_distance_bearing(self.lat, self.lon, *dest)
            m_ = m.nav_controller_output_encode(0.0, 0.0, int(bearing), int(bearing), min(int(dist), 65535), 0.0,
                                                0.0, 0.0)
        elif mid == 87:
            dest = self.destination()
            if self.mode != MODE_GUIDED or dest is None:
                return False
            tl, tn = dest
            m_ = m.position_target_global_int_encode(
                self.time_boot_ms, mavlink2.MAV_FRAME_GLOBAL, 0xFDF8,
                int(round(tl * 1e7)), int(round(tn * 1e7)), self.cfg.alt, 0, 0, 0, 0, 0, 0, 0, 0)
        else:
            return False
        self.send(m_)
        return True

    def _glitch_due(self) -> bool:
        c = self.cfg
        return c.prefix_glitch and not self.glitch_sent and c.gps_fix_s - 1.0 <= self.boot_t < c.gps_fix_s

    def destination(self) -> tuple[float, float] | None:
        """What Rover reports as its desired location: the destination while driving, else the loiter point."""
        if self.mode in (MODE_GUIDED, MODE_RTL) and self.target is not None and not self.reached:
            return self.target
        if self.mode == MODE_RTL and self.home is not None and self.loiter_point is None:
            return (self.home[0], self.home[1])
        return self.loiter_point if self.mode in (MODE_GUIDED, MODE_RTL) else None

    # ----- time -----------------------------------------------------------------------------------------
    def advance(self, t_new: float) -> None:
        """Run the autopilot up to autopilot time ``t_new`` (seconds since boot)."""
        while self.t < t_new:
            dt = min(0.05, t_new - self.t)
            self._physics(dt)
            self.t += dt
            hold = self.boot_until
            self.boot_t += dt if hold is None else max(0.0, min(dt, hold - self.boot_t))
            self._housekeeping()

    def _housekeeping(self) -> None:
        c = self.cfg
        if self.mode == MODE_INITIALISING and self.boot_t >= c.init_s:
            self.mode = MODE_MANUAL
            self.statustext(mavlink2.MAV_SEVERITY_INFO, "ArduRover V4.5.7 (sim)")
            self.statustext(mavlink2.MAV_SEVERITY_INFO, "Frame: BOAT/motorboat")
        if not self.ready_announced and self.boot_t >= c.ready_s:
            self.ready_announced = True
            self.home = (self.lat, self.lon, c.alt)
            self.statustext(mavlink2.MAV_SEVERITY_INFO, "EKF3 IMU0 is using GPS")
            self.statustext(mavlink2.MAV_SEVERITY_INFO, "EKF3 IMU0 origin set")
            self._emit(242)  # ArduPilot sends HOME_POSITION when home is set
            self._emit(49)
        if self.t >= self.next_heartbeat:
            self.next_heartbeat += 1.0
            if self.next_heartbeat <= self.t:
                self.next_heartbeat = self.t + 1.0
            self.heartbeat()
        if c.flicker and not self.flickered and self.mode == MODE_INITIALISING and self.boot_t >= c.init_s * 0.5:
            self.flickered = True
            self.heartbeat(mode=MODE_MANUAL)  # SITL's early heartbeats may flicker; clients must not trust them
        self.mission.tick(self.t)
        self.fence.tick(self.t)
        if self.t >= self.next_failsafe_check:
            self.next_failsafe_check = self.t + 0.1
            self._gcs_failsafe()
        for mid, interval in list(self.intervals.items()):
            due = self.next_due.get(mid, self.t)
            if self.t >= due:
                self._emit(mid)
                nxt = due + interval
                self.next_due[mid] = nxt if nxt > self.t else self.t + interval

    def _gcs_failsafe(self) -> None:
        c = self.cfg
        if c.fs_gcs_enable == 0 or self.last_gcs_heartbeat is None:
            return
        lost = (self.t - self.last_gcs_heartbeat) >= c.fs_gcs_timeout
        if lost:
            if self.fs_bits_since is None:
                self.fs_bits_since = self.t
            if (not self.fs_triggered and self.t - self.fs_bits_since > c.fs_timeout
                    and self.mode not in (MODE_RTL, MODE_HOLD)):
                self.fs_triggered = True
                self.statustext(mavlink2.MAV_SEVERITY_WARNING, "GCS Failsafe")
                if c.fs_action == 1 and self.set_mode(MODE_RTL, "failsafe"):
                    return
                if c.fs_action in (1, 2):
                    self.set_mode(MODE_HOLD, "failsafe")
        else:
            self.fs_bits_since = None
            if self.fs_triggered:
                self.fs_triggered = False
                self.statustext(mavlink2.MAV_SEVERITY_INFO, "GCS Failsafe Cleared")

    def _auto_goal(self) -> tuple[float, float] | None:
        """AUTO's goal: the current mission item; items already within WP_RADIUS are reached on the way."""
        goal = self.mission.goal()
        while goal is not None and ap_distance_bearing(self.lat, self.lon, goal[0], goal[1])[0] <= self.cfg.wp_radius:
            self.mission.arrived()
            goal = self.mission.goal()
        self.reached = False
        return goal

    def _physics(self, dt: float) -> None:
        c = self.cfg
        want_speed, want_turn = 0.0, 0.0
        if self.armed and self.mode in (MODE_GUIDED, MODE_RTL):
            if self.mode == MODE_RTL and self.target is None and self.home is not None and not self.reached:
                self.target = (self.home[0], self.home[1])
                self.shaped = self.leg_origin = self.stopping_point()
            if self.target is not None and not self.reached:
                want_speed, want_turn = self._drive(dt)
            elif self.loiter_point is not None:
                want_speed, want_turn = self._loiter()
        elif self.armed and self.mode == MODE_AUTO:
            goal = self._auto_goal()
            if goal is not None:
                want_speed, want_turn = self._steer(goal, *ap_distance_bearing(self.lat, self.lon, goal[0], goal[1]))
        dv = max(-c.accel_max * dt, min(c.accel_max * dt, want_speed - self.speed))
        self.speed = max(0.0, self.speed + dv)  # HOLD / disarmed: motors off, the boat coasts to a stop
        self.turn_rate = want_turn
        self.heading = (self.heading + want_turn * dt) % 360.0
        north, east = self.ground_velocity()
        if north or east:
            phi = math.radians(self.lat)
            s2 = math.sin(phi) ** 2
            n = WGS84_A / math.sqrt(1 - WGS84_E2 * s2)
            m = WGS84_A * (1 - WGS84_E2) / (1 - WGS84_E2 * s2) ** 1.5
            self.lat += math.degrees(north * dt / m)
            self.lon += math.degrees(east * dt / (n * math.cos(phi)))

    def _drive(self, dt: float) -> tuple[float, float]:
        """One step towards the destination; on arrival MISSION_ITEM_REACHED (GUIDED) and a loiter."""
        c = self.cfg
        goal = self.target
        assert goal is not None
        if self.shaped is None:
            self.shaped = self.stopping_point()
        ds, bs = ap_distance_bearing(*self.shaped, *goal)
        self.shaped = goal if ds <= c.cruise_speed * dt else _offset(*self.shaped, c.cruise_speed * dt, bs)
        dist, bearing = ap_distance_bearing(self.lat, self.lon, goal[0], goal[1])
        if self._arrived(goal, dist):
            self.reached = True
            self.arrivals.append((self.t, dist))
            if self.mode == MODE_GUIDED:
                self.send(self.mav.mission_item_reached_encode(0))
            else:
                self.statustext(mavlink2.MAV_SEVERITY_INFO, "Reached destination")
            self._start_loiter()
            return self._loiter()
        return self._steer(goal, dist, bearing)

    def _steer(self, goal: tuple[float, float], dist: float, bearing: float) -> tuple[float, float]:
        """Speed and turn rate towards ``goal``: slow down for sharp turns and to stop at the destination."""
        c = self.cfg
        err = _wrap180(bearing - self.heading)
        want_turn = max(-c.turn_rate_dps, min(c.turn_rate_dps, 2.0 * err))
        want_speed = min(c.cruise_speed, math.sqrt(2.0 * c.accel_max * max(dist - 0.25 * c.wp_radius, 0.0)))
        want_speed *= max(0.1, math.cos(math.radians(min(abs(err), 90.0))))
        return want_speed, want_turn

    def _loiter(self) -> tuple[float, float]:
        """ModeLoiter::update: inside LOIT_RADIUS slow to a stop and drift; outside, drive back proportionally."""
        c = self.cfg
        assert self.loiter_point is not None
        dist, bearing = ap_distance_bearing(self.lat, self.lon, *self.loiter_point)
        if dist <= c.loit_radius:
            return 0.0, 0.0
        err = _wrap180(bearing - self.heading)
        want_speed = min((dist - c.loit_radius) * c.loit_speed_gain, c.cruise_speed)
        want_speed *= 1.0 - min(abs(err) / 90.0, 1.0) * 0.5
        return want_speed, max(-c.turn_rate_dps, min(c.turn_rate_dps, 2.0 * err))


def _offset(lat: float, lon: float, dist: float, bearing_deg: float) -> tuple[float, float]:
    """ArduPilot's Location::offset_bearing (flat earth, its own scaling)."""
    b = math.radians(bearing_deg)
    dlat = dist * math.cos(b) / LOCATION_SCALING_FACTOR * 1e-7
    scale = max(0.01, math.cos(math.radians(lat)))
    dlon = dist * math.sin(b) / LOCATION_SCALING_FACTOR / scale * 1e-7
    return lat + dlat, lon + dlon


def _line_proportion(p1: tuple[float, float], p2: tuple[float, float], here: tuple[float, float]) -> float:
    """Location::line_path_proportion: how far along p1 -> p2 ``here`` is (>= 1: past the finish line at p2)."""
    d1, b1 = ap_distance_bearing(*p1, *p2)
    d2, b2 = ap_distance_bearing(*p1, *here)
    if d1 * d1 < 0.001:
        return 1.0
    return d2 * math.cos(math.radians(b2 - b1)) / d1


# ---------------------------------------------------------------------------------------------------------
class _Link:
    """One connected ground station: its socket and its own parser (signing state is per link)."""

    def __init__(self, sock: socket.socket | None, addr, cfg: BoatSimConfig) -> None:
        self.sock = sock
        self.addr = addr
        self.parser = mavlink2.MAVLink(None, srcSystem=cfg.sysid, srcComponent=cfg.compid)
        self.parser.robust_parsing = True
        if cfg.signing_key is not None:
            self.parser.signing.secret_key = cfg.signing_key
            self.parser.signing.timestamp = _signing_timestamp()
            self.parser.signing.allow_unsigned_callback = lambda _mav, msgid: msgid == 109  # RADIO_STATUS
        self.bad_signatures = 0


def _signing_timestamp() -> int:
    return int(max(time.time() - 1420070400, 0) * 100_000)


class BoatSimServer:
    """Serves one BoatSim over TCP (as SITL's port 5760) and optionally UDP; runs in its own thread."""

    def __init__(self, cfg: BoatSimConfig, tcp_port: int | None = 5760, host: str = "127.0.0.1",
                 udp_out: tuple[str, int] | None = None,
                 on_receive: Callable[[float, object], None] | None = None) -> None:
        self.cfg = cfg.validate()
        self.on_receive = on_receive
        self._links: list[_Link] = []
        self._lock = threading.Lock()
        self.encoder = mavlink2.MAVLink(None, srcSystem=cfg.sysid, srcComponent=cfg.compid)
        if cfg.signing_key is not None:
            self.encoder.signing.secret_key = cfg.signing_key
            self.encoder.signing.sign_outgoing = True
            self.encoder.signing.link_id = 0
            self.encoder.signing.timestamp = _signing_timestamp()
        self.sim = BoatSim(cfg, self._broadcast)
        self._listen: socket.socket | None = None
        if tcp_port is not None:
            self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                self._listen.bind((host, tcp_port))
            except OSError as e:
                self._listen.close()
                raise SimConfigError(f"boat sim: cannot listen on tcp {host}:{tcp_port}: {e.strerror}") from None
            self._listen.listen(4)
            self._listen.setblocking(False)
        self.port = self._listen.getsockname()[1] if self._listen is not None else None
        self._udp: socket.socket | None = None
        if udp_out is not None:
            self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._udp.bind((host, 0))
            self._udp.setblocking(False)
            self._links.append(_Link(None, udp_out, cfg))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0_wall: float | None = None
        self.bytes_sent = 0

    @property
    def connection_string(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"

    def sim_time(self) -> float:
        return 0.0 if self._t0_wall is None else (time.monotonic() - self._t0_wall) * self.cfg.speedup

    def _broadcast(self, msg) -> None:
        data = msg.pack(self.encoder)
        with self._lock:
            links = list(self._links)
        for link in links:
            self._write(link, data)

    def _write(self, link: _Link, data: bytes) -> None:
        try:
            if link.sock is not None:
                link.sock.sendall(data)
            elif self._udp is not None:
                self._udp.sendto(data, link.addr)
            self.bytes_sent += len(data)
        except OSError:
            self._drop(link)

    def _drop(self, link: _Link) -> None:
        with self._lock:
            if link in self._links and link.sock is not None:
                self._links.remove(link)
                try:
                    link.sock.close()
                except OSError:
                    pass

    def _junk(self) -> None:
        """SITL prints calibration progress as plain text on its MAVLink port."""
        if self.cfg.junk and self.sim.mode == MODE_INITIALISING:
            with self._lock:
                links = [lk for lk in self._links if lk.sock is not None]
            for link in links:
                self._write(link, b"*")

    def start(self) -> BoatSimServer:
        self._t0_wall = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=f"boat_sim_{self.cfg.sysid}_{self.port}", daemon=True)
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        self._t0_wall = time.monotonic()
        self._run()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        with self._lock:
            links, self._links = self._links, []
        for link in links:
            if link.sock is not None:
                try:
                    link.sock.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                link.sock.close()
        for s in (self._listen, self._udp):
            if s is not None:
                s.close()

    def _run(self) -> None:
        period = 1.0 / self.cfg.tick_hz
        next_junk = 0.0
        while not self._stop.is_set():
            with self._lock:
                socks = [lk.sock for lk in self._links if lk.sock is not None]
            rlist = socks + [s for s in (self._listen, self._udp) if s is not None]
            try:
                ready, _, _ = select.select(rlist, [], [], period)
            except (OSError, ValueError):
                ready = []
            now = time.monotonic()
            for s in ready:
                if s is self._listen:
                    try:
                        conn, addr = s.accept()
                    except OSError:
                        continue
                    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    link = _Link(conn, addr, self.cfg)
                    with self._lock:
                        self._links.append(link)
                    if self.cfg.junk and self.sim.mode == MODE_INITIALISING:
                        self._write(link, b"Init Gyro")
                    LOG.info("boat %d: GCS connected from %s", self.cfg.sysid, addr)
                elif s is self._udp:
                    try:
                        data, _addr = s.recvfrom(65536)
                    except OSError:
                        continue
                    udp_links = [lk for lk in self._links if lk.sock is None]
                    if udp_links:
                        self._feed(udp_links[0], data, now)
                else:
                    link = next((lk for lk in self._links if lk.sock is s), None)
                    if link is None:
                        continue
                    try:
                        data = s.recv(65536)
                    except OSError:
                        data = b""
                    if not data:
                        LOG.info("boat %d: GCS %s disconnected", self.cfg.sysid, link.addr)
                        self._drop(link)
                        continue
                    self._feed(link, data, now)
            t = self.sim_time()
            self.sim.advance(t)
            if t >= next_junk:
                next_junk = t + 0.25
                self._junk()

    def _feed(self, link: _Link, data: bytes, wall: float) -> None:
        msgs = link.parser.parse_buffer(data) or []
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                if "signature" in str(getattr(msg, "reason", "")):
                    link.bad_signatures += 1
                continue
            if self.on_receive is not None:
                self.on_receive(wall, msg)
            self.sim.handle(msg, wall)

