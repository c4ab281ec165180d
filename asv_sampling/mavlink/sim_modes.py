"""The simulated Rover's modes: boot phases, mode changes and arming, GUIDED legs, RTL, AUTO and the GCS failsafe.

Why apart: this is *what the autopilot decides* (Rover's mode.cpp, mode_guided.cpp, AR_WPNav.cpp,
mode_loiter.cpp, failsafe.cpp, AP_Arming), the behaviour the ground station must live with; ``sim_motion``
moves the hull and ``sim_vehicle`` speaks MAVLink.

* Boot phases on ``boot_t``: INITIALISING until ``init_s``, mode changes refused ("Flight mode change failed")
  until ``mode_change_s``, 3D fix from ``gps_fix_s``, EKF good, home set and arming allowed from ``ready_s``
  (PreArm STATUSTEXTs until then); modes that need a position (GUIDED, AUTO, RTL) need the EKF's (predicted)
  position. MANUAL 0, HOLD 4, AUTO 10 (refused without a mission), RTL 11, GUIDED 15.
* SET_POSITION_TARGET_GLOBAL_INT: silently ignored outside GUIDED (like Rover); ignored with "Ignoring
  SET_POSITION_TARGET_GLOBAL_INT; set ACC_IGNORE in mask" when acceleration is not ignored; a target is stored in
  GUIDED, and the boat drives to it only when armed (Rover keeps a disarmed boat's motors off).
* Arrival and loiter as Rover's GUIDED: a target starts a leg whose shaped target moves from the boat's stopping
  point to the destination at CRUISE_SPEED (position controller input shaping, GUID_OPTIONS 0); the destination
  is reached once the shaped target is there and the boat is within WP_RADIUS (with GUID_OPTIONS bit 6, S-curves,
  also once past the finish line through the destination). Then MISSION_ITEM_REACHED(0), once per target, and
  the boat loiters at its stopping point (not at the target). Entering GUIDED starts a loiter too.
* The re-send effect: a target sent while loitering starts a new leg from where the boat is, so a target the
  boat is already within WP_RADIUS of counts as reached at once and the loiter point moves to the boat.
* HOLD stops the motors: the boat coasts to a stop and drifts. RTL drives home and loiters there ("Reached
  destination"). AUTO drives to the current mission item (``sim_mission``); items within WP_RADIUS are reached
  on the way.
* GCS failsafe: only once a heartbeat from SYSID_MYGCS was seen; silent for FS_GCS_TIMEOUT, then after
  FS_TIMEOUT "GCS Failsafe" and FS_ACTION (Hold), not while in HOLD or RTL; "GCS Failsafe Cleared" after.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .sim_config import (
    EKF_ATTITUDE,
    EKF_CONST_POS_MODE,
    EKF_FLAGS_GOOD,
    EKF_POS_HORIZ_ABS,
    EKF_POS_HORIZ_REL,
    EKF_PRED_POS_HORIZ_ABS,
    EKF_PRED_POS_HORIZ_REL,
    EKF_UNINITIALIZED,
    EKF_VEL_HORIZ,
    EKF_VEL_VERT,
    MODE_AUTO,
    MODE_GUIDED,
    MODE_HOLD,
    MODE_INITIALISING,
    MODE_RTL,
    POSITION_MODES,
    ROVER_MODES,
    SUPPORTED_MODES,
    BoatSimConfig,
)
from .sim_mission import SimMission
from .sim_motion import ap_distance_bearing, line_proportion, offset

LOG = logging.getLogger("asv_sampling.boat_sim")

MASK_POS_IGNORE, MASK_VEL_IGNORE, MASK_ACC_IGNORE = 0x007, 0x038, 0x1C0
GLOBAL_FRAMES = (
    mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_INT, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
)


class RoverModes:
    """Modes, arming and navigation: a mixin of :class:`~asv_sampling.mavlink.sim_vehicle.BoatSim` (which owns the
    state declared here and the hull's motion, ``sim_motion.HullMotion``)."""

    cfg: BoatSimConfig
    t: float
    boot_t: float
    gps_outage: bool
    mode: int
    armed: bool
    lat: float
    lon: float
    home: tuple[float, float, float] | None
    target: tuple[float, float] | None
    reached: bool
    loiter_point: tuple[float, float] | None
    shaped: tuple[float, float] | None
    leg_origin: tuple[float, float] | None
    arrivals: list[tuple[float, float]]
    last_gcs_heartbeat: float | None
    fs_bits_since: float | None
    fs_triggered: bool
    mission: SimMission
    mav: mavlink2.MAVLink
    send: Callable[[object], None]
    statustext: Callable[[int, str], None]
    stopping_point: Callable[[], tuple[float, float]]
    _steer: Callable[[tuple[float, float], float, float], tuple[float, float]]
    _loiter: Callable[[], tuple[float, float]]

    # ----- boot phases -----------------------------------------------------------------------------------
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

    # ----- GUIDED targets ----------------------------------------------------------------------------------
    def _handle_position_target(self, msg) -> None:
        if self.mode != MODE_GUIDED:
            return  # Rover: "exit if vehicle is not in Guided mode", no reply
        if msg.coordinate_frame not in GLOBAL_FRAMES:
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

    def _start_loiter(self) -> None:
        self.loiter_point = self.stopping_point()

    def _arrived(self, goal: tuple[float, float], dist: float) -> bool:
        """Rover's reached_destination for the current leg (input shaping, or S-curves with the finish line)."""
        if self.shaped is None or ap_distance_bearing(*self.shaped, *goal)[0] > 0.01:
            return False
        if dist <= self.cfg.wp_radius:
            return True
        if self.cfg.guid_options & 64 and self.leg_origin is not None:
            return line_proportion(self.leg_origin, goal, (self.lat, self.lon)) >= 1.0
        return False

    def destination(self) -> tuple[float, float] | None:
        """What Rover reports as its desired location: the destination while driving, else the loiter point."""
        if self.mode in (MODE_GUIDED, MODE_RTL) and self.target is not None and not self.reached:
            return self.target
        if self.mode == MODE_RTL and self.home is not None and self.loiter_point is None:
            return (self.home[0], self.home[1])
        return self.loiter_point if self.mode in (MODE_GUIDED, MODE_RTL) else None

    # ----- each step ---------------------------------------------------------------------------------------
    def _navigate(self, dt: float) -> tuple[float, float]:
        """The speed and turn rate the current mode asks of the hull for this step (0, 0: motors off)."""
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
        return want_speed, want_turn

    def _drive(self, dt: float) -> tuple[float, float]:
        """One step towards the destination; on arrival MISSION_ITEM_REACHED (GUIDED) and a loiter."""
        c = self.cfg
        goal = self.target
        assert goal is not None
        if self.shaped is None:
            self.shaped = self.stopping_point()
        ds, bs = ap_distance_bearing(*self.shaped, *goal)
        self.shaped = goal if ds <= c.cruise_speed * dt else offset(*self.shaped, c.cruise_speed * dt, bs)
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

    def _auto_goal(self) -> tuple[float, float] | None:
        """AUTO's goal: the current mission item; items already within WP_RADIUS are reached on the way."""
        goal = self.mission.goal()
        while goal is not None and ap_distance_bearing(self.lat, self.lon, goal[0], goal[1])[0] <= self.cfg.wp_radius:
            self.mission.arrived()
            goal = self.mission.goal()
        self.reached = False
        return goal

    def _gcs_failsafe(self) -> None:
        """failsafe.cpp: FS_ACTION once the GCS heartbeat has been missing for FS_GCS_TIMEOUT + FS_TIMEOUT."""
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
