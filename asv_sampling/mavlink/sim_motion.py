"""The simulated boat's motion: ArduPilot's flat-earth Location math, and how the hull moves and steers.

Why apart: this is the physics (where the boat is, how fast it turns and accelerates, where it would stop), the
same whatever mode drives it; ``sim_modes`` decides *where* to go, this decides how the boat gets there.

* The motion is integrated on the WGS-84 ellipsoid (local radii); navigation distance and bearing use ArduPilot's
  own flat-earth Location math (``ap_distance_bearing``, ``offset``, ``line_proportion``), so the simulator is
  independent of ``asv_sampling.core.geodesy``, which the client uses.
* Acceleration and turn rate are bounded (ATC_ACCEL_MAX, ATC_STR_RAT_MAX); with the motors off (HOLD, disarmed)
  the boat coasts to a stop. The ground velocity adds the drift (wind and current), felt most in HOLD.
* Steering towards a point slows down for sharp turns and to stop at the destination; the loiter law is
  ModeLoiter::update (inside LOIT_RADIUS drift, outside drive back at LOIT_SPEED_GAIN x the excess distance).
* The stopping point (AR_WPNav::get_stopping_location) is the position plus the braking distance along the
  ground velocity: where a new leg or a loiter starts.
"""

from __future__ import annotations

import math

from .sim_config import BoatSimConfig

LOCATION_SCALING_FACTOR = 0.011131884502145034  # ArduPilot: metres per 1e-7 degree of latitude
WGS84_A, WGS84_E2 = 6378137.0, 6.69437999014e-3


def ap_distance_bearing(lat1: float, lon1: float, lat2: float, lon2: float) -> tuple[float, float]:
    """ArduPilot's Location::get_distance / get_bearing (flat earth, its own scaling), metres and degrees."""
    dlat = (lat2 - lat1) * 1e7
    scale = max(0.01, min(1.0, math.cos(math.radians((lat1 + lat2) / 2.0))))
    dlon = (lon2 - lon1) * 1e7 * scale
    dist = math.hypot(dlat, dlon) * LOCATION_SCALING_FACTOR
    bearing = math.degrees(math.atan2(dlon, dlat)) % 360.0
    return dist, bearing


def wrap180(a: float) -> float:
    """An angle in degrees as -180 <= a < 180."""
    return (a + 180.0) % 360.0 - 180.0


def offset(lat: float, lon: float, dist: float, bearing_deg: float) -> tuple[float, float]:
    """ArduPilot's Location::offset_bearing (flat earth, its own scaling)."""
    b = math.radians(bearing_deg)
    dlat = dist * math.cos(b) / LOCATION_SCALING_FACTOR * 1e-7
    scale = max(0.01, math.cos(math.radians(lat)))
    dlon = dist * math.sin(b) / LOCATION_SCALING_FACTOR / scale * 1e-7
    return lat + dlat, lon + dlon


def line_proportion(p1: tuple[float, float], p2: tuple[float, float], here: tuple[float, float]) -> float:
    """Location::line_path_proportion: how far along p1 -> p2 ``here`` is (>= 1: past the finish line at p2)."""
    d1, b1 = ap_distance_bearing(*p1, *p2)
    d2, b2 = ap_distance_bearing(*p1, *here)
    if d1 * d1 < 0.001:
        return 1.0
    return d2 * math.cos(math.radians(b2 - b1)) / d1


class HullMotion:
    """The hull's state and its motion: a mixin of :class:`~asv_sampling.mavlink.sim_vehicle.BoatSim` (one vehicle
    state, one class split by concern across modules, as ArduPilot's Rover class is split across files)."""

    cfg: BoatSimConfig
    lat: float
    lon: float
    heading: float  # degrees from north
    speed: float  # m/s through the water, along the heading
    turn_rate: float  # deg/s
    loiter_point: tuple[float, float] | None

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
        return offset(self.lat, self.lon, d, math.degrees(math.atan2(east, north))) if d > 0 else (self.lat, self.lon)

    def _steer(self, goal: tuple[float, float], dist: float, bearing: float) -> tuple[float, float]:
        """Speed and turn rate towards ``goal``: slow down for sharp turns and to stop at the destination."""
        c = self.cfg
        err = wrap180(bearing - self.heading)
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
        err = wrap180(bearing - self.heading)
        want_speed = min((dist - c.loit_radius) * c.loit_speed_gain, c.cruise_speed)
        want_speed *= 1.0 - min(abs(err) / 90.0, 1.0) * 0.5
        return want_speed, max(-c.turn_rate_dps, min(c.turn_rate_dps, 2.0 * err))

    def _move(self, dt: float, want_speed: float, want_turn: float) -> None:
        """One step of ``dt`` s: speed towards ``want_speed`` within ATC_ACCEL_MAX, turn at ``want_turn``, and
        the position carried along the ground velocity on the WGS-84 ellipsoid."""
        c = self.cfg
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
