"""The simulated Rover on the wire: one vehicle's state, its clock, and its GCS_MAVLink side.

Why apart from the server (``boat_sim``): this is the vehicle, stepped by ``advance(t)`` and fed by
``handle(msg)`` whatever carries its bytes (the TCP/UDP server, or a test calling it directly, deterministic).
Behaviour from Rover's GCS_MAVLink_Rover.cpp and GCS_Common.cpp; the modes are ``sim_modes``, the motion
``sim_motion``, the mission protocol ``sim_mission``:

* HEARTBEAT at 1 Hz (autopilot time): type MAV_TYPE_SURFACE_BOAT (11), autopilot ARDUPILOTMEGA (3),
  base_mode CUSTOM_MODE_ENABLED | SAFETY_ARMED | GUIDED_ENABLED (autopilot modes) | MANUAL_INPUT_ENABLED,
  system_status CALIBRATING while initialising, STANDBY in HOLD, CRITICAL in failsafe, else ACTIVE; custom mode 16
  INITIALISING (optionally one flickering MANUAL heartbeat) until the boot ends.
* Boot STATUSTEXTs as real SITL sends them ("Calibrating barometer", "Barometer 1 calibration complete", "Beginning
  INS calibration. Do not move vehicle", then "ArduPilot Ready" as INITIALISING ends); until AP_Mission::init()
  (``mission_init_s``, default the end of INITIALISING) MISSION_COUNT gets NO_SPACE and "Only 0 items are
  supported"; a fence upload's MISSION_REQUEST waits for the end of the boot (real SITL, measured).
* SET_MODE (acked with command = 11, as ArduPilot does) and MAV_CMD_DO_SET_MODE; MAV_CMD_COMPONENT_ARM_DISARM
  with COMMAND_ACK; MAV_CMD_NAV_RETURN_TO_LAUNCH.
* Streams GLOBAL_POSITION_INT, GPS_RAW_INT, SYS_STATUS, HOME_POSITION, GPS_GLOBAL_ORIGIN, EKF_STATUS_REPORT,
  ATTITUDE, VFR_HUD, POSITION_TARGET_GLOBAL_INT, NAV_CONTROLLER_OUTPUT at rates set by
  MAV_CMD_SET_MESSAGE_INTERVAL (or the legacy REQUEST_DATA_STREAM), one-shot MAV_CMD_REQUEST_MESSAGE and
  MAV_CMD_GET_HOME_POSITION. POSITION_TARGET_GLOBAL_INT and NAV_CONTROLLER_OUTPUT report the destination while
  driving and the loiter point while loitering.
* Stream requests (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM) received while INITIALISING are ACKed and lost
  (``early_streams_lost``), as real SITL ACKs and drops requests sent right after connecting.
* Before the EKF has a position (``ready_s``) GLOBAL_POSITION_INT carries lat = lon = 0, as ArduPilot sends it.
* Just before the first 3D fix one GPS_RAW_INT says fix_type 1 at a position ~70 km off (``prefix_glitch``; real
  SITL sends one such message as its simulated u-blox is detected). ``gps_outage`` (set from any thread) drops the
  GPS to fix_type 1 while GLOBAL_POSITION_INT carries on (the EKF dead-reckons), as a GPS losing its fix does.
* PARAM_REQUEST_READ / PARAM_SET of the names in ``sim_config.SIM_PARAMS`` (PARAM_VALUE, REAL32); other names
  are ignored, as ArduPilot ignores unknown parameters.
* STATUSTEXTs over 50 bytes go out in MAVLink 2 chunks sharing an id, as ArduPilot sends them.
* All times are autopilot (simulated) time. ``boot_until``: a test can hold the boot phases (initialising, mode
  changes refused, no fix, EKF not ready) at a boot time of its choosing while everything else (heartbeats,
  streams, failsafe) runs on, so it meets each phase by event rather than inside a wall-clock window.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .sim_config import (
    AUTOPILOT_MODES,
    MISSION_CAPACITY,
    MODE_GUIDED,
    MODE_HOLD,
    MODE_INITIALISING,
    MODE_MANUAL,
    MODE_RTL,
    SIM_PARAMS,
    BoatSimConfig,
)
from .sim_mission import FENCE_COMMANDS, MAV_MISSION_TYPE_FENCE, SimMission
from .sim_modes import RoverModes
from .sim_motion import HullMotion, ap_distance_bearing, offset, wrap180

LOG = logging.getLogger("asv_sampling.boat_sim")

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


# Rover's boot as real SITL reports it (Rover::init_ardupilot: barometer, then INS, then the mission storage and the
# first mode), at fractions of init_s (SITL: INITIALISING ~2.3 autopilot s, the barometer done at ~1.7)
BOOT_TEXTS = ((0.0, "Calibrating barometer"), (0.73, "Barometer 1 calibration complete"),
              (0.73, "Barometer 2 calibration complete"), (0.74, "Beginning INS calibration. Do not move vehicle"))


class BoatSim(RoverModes, HullMotion):
    """The vehicle: its state and clock, its MAVLink handling, and (mixins) its modes and its motion.

    Call ``advance(t)`` with the autopilot time and ``handle(msg)`` with each message from a ground station;
    ``send(msg)`` is called with each message the vehicle sends.
    """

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
        self.params = dict(SIM_PARAMS)  # ArduPilot parameter name -> BoatSimConfig field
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
        # the mission storage holds nothing until AP_Mission::init() (``mission_init_s``); the fence's is static
        self.mission = SimMission(self.mav, self.send, self.statustext,
                                  max_items=0 if cfg.mission_ready_s > 0 else MISSION_CAPACITY)
        self.fence = SimMission(self.mav, self.send, self.statustext, mission_type=MAV_MISSION_TYPE_FENCE,
                                commands=FENCE_COMMANDS, home_item=False)
        self.fence.requests_held = True  # until the boot ends
        self._boot_texts = list(BOOT_TEXTS)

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
            gl, gn = offset(self.lat, self.lon, 15_000.0, 180.0)
            gl, gn = offset(gl, gn, 67_000.0, 90.0)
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
            m_ = m.attitude_encode(self.time_boot_ms, 0.0, 0.0, math.radians(wrap180(self.heading)), 0.0, 0.0,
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
        if self.mission.max_items == 0 and self.boot_t >= c.mission_ready_s:
            self.mission.max_items = MISSION_CAPACITY  # AP_Mission::init() sized the storage
        while self._boot_texts and self.boot_t >= self._boot_texts[0][0] * c.init_s and self.mode == MODE_INITIALISING:
            self.statustext(mavlink2.MAV_SEVERITY_INFO, self._boot_texts.pop(0)[1])
        if self.mode == MODE_INITIALISING and self.boot_t >= c.init_s:
            self.mode = MODE_MANUAL
            self.fence.requests_held = False
            self.statustext(mavlink2.MAV_SEVERITY_INFO, "ArduPilot Ready")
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

    def _physics(self, dt: float) -> None:
        """One step: the mode decides what it asks of the hull, the hull moves."""
        self._move(dt, *self._navigate(dt))
