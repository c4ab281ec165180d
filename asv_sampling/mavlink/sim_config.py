"""The boat simulator's numbers and options: Rover's mode numbers, EKF flags, and :class:`BoatSimConfig`.

Why a module of its own: every part of the simulator (``sim_motion``, ``sim_modes``, ``sim_vehicle``,
``boat_sim``) reads these, and none of them may depend on another just to get a constant. The numbers are the
simulator's own copy of ArduPilot's on purpose (``protocol`` holds the client's): the simulator is the
independent model of Rover the client is tested against. ``SIM_PARAMS`` maps the ArduPilot parameters a
ground station may read or set (PARAM_REQUEST_READ / PARAM_SET) to their :class:`BoatSimConfig` fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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

MISSION_CAPACITY = 700  # mission items the storage holds once initialised (AP_Mission::num_commands_max)

# ArduPilot parameters a ground station may read or set -> the BoatSimConfig field (others are ignored, as ArduPilot
# ignores unknown names)
SIM_PARAMS = {"WP_RADIUS": "wp_radius", "LOIT_RADIUS": "loit_radius", "LOIT_SPEED_GAIN": "loit_speed_gain",
              "GUID_OPTIONS": "guid_options", "CRUISE_SPEED": "cruise_speed"}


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
    # AP_Mission::init(): before it, mission uploads are refused (MISSION_ACK NO_SPACE, "Only 0 items are
    # supported"); None = init_s, as Rover initialises its mission storage at the end of INITIALISING
    mission_init_s: float | None = None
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

    @property
    def mission_ready_s(self) -> float:
        """Boot time from which the mission storage takes uploads."""
        return self.init_s if self.mission_init_s is None else self.mission_init_s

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
        if self.mission_init_s is not None and not (isinstance(self.mission_init_s, int | float)
                                                    and math.isfinite(self.mission_init_s)
                                                    and self.mission_init_s >= 0):
            raise bad("mission_init_s", "must be a number >= 0 (or None: init_s)")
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

