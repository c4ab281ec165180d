"""Map frame (ENU metres about a geodetic origin) <-> WGS-84 latitude/longitude.

Why this model: an autopilot navigates in latitude/longitude while the planners work on a flat grid. We use
the *local tangent plane* at the grid's geodetic origin: a map point (x, y) is the orthographic projection onto
the tangent plane of a point on the WGS-84 ellipsoid (height 0). Both directions go through exact ECEF
geometry (no series), so ``geodetic_to_enu(*enu_to_geodetic(x, y, ...), ...)`` returns (x, y) to floating-point
rounding (~1e-9 m), and the only approximation is the flatness of the map itself:

* a distance measured in the map differs from the true geodesic distance on the ellipsoid by at most
  0.36 mm over a 5 km x 5 km field centred on the origin (pairs up to 7 km apart; measured against Vincenty's
  inverse formula in test/test_geodesy.py, which asserts < 1 mm, and benchmarks/bench_mavlink.py); the error
  grows as d^3/(6 R^2).
* a flat-earth (equirectangular) conversion with a spherical radius, as often used, is off by ~15 m over the
  same field; that is why we don't use it.

Pure numpy: scalars or arrays (broadcast) in, floats or arrays out. Points given as text (ROS parameters such as
``geo_origin:='43.7, 7.42'``) are read by :func:`parse_lat_lon` and :func:`parse_xy`, one form for all.
"""

from __future__ import annotations

import math

import numpy as np

WGS84_A = 6378137.0  # semi-major axis, metres
WGS84_F = 1.0 / 298.257223563  # flattening
WGS84_B = WGS84_A * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared


class GeodesyError(ValueError):
    """A latitude/longitude or map point is invalid (the message names the value)."""


def _valid_origin(lat0: float, lon0: float) -> bool:
    """Finite degrees with |lat| < 90 (the tangent plane is undefined at a pole) and |lon| <= 180."""
    return bool(np.isfinite(lat0) and np.isfinite(lon0)) and -90.0 < lat0 < 90.0 and -180.0 <= lon0 <= 180.0


def _check_origin(lat0: float, lon0: float) -> None:
    if not _valid_origin(lat0, lon0):
        raise GeodesyError(f"geodetic origin must be finite (lat, lon) degrees with |lat| < 90, got ({lat0}, {lon0})")


def parse_xy(text: object, name: str, form: str = "x, y") -> tuple[float, float] | None:
    """'' -> None (not given); 'a, b', 'a b' or '[a, b]' -> two finite floats; else GeodesyError naming ``name``."""
    if not isinstance(text, str):
        raise GeodesyError(f"{name} must be a string '{form}' or '', got {text!r}")
    s = text.strip().strip("[]()").strip()
    if not s:
        return None
    parts = s.replace(",", " ").split()
    try:
        a, b = (float(p) for p in parts)
    except ValueError:
        raise GeodesyError(f"{name} must be '' or two numbers '{form}', got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise GeodesyError(f"{name} must be finite, got {text!r}")
    return (a, b)


def parse_lat_lon(text: object, name: str = "geo_origin") -> tuple[float, float] | None:
    """'' -> None; 'lat, lon' (or '[lat, lon]') in degrees -> (lat, lon), usable as a geodetic origin."""
    point = parse_xy(text, name, "lat, lon")
    if point is not None and not _valid_origin(*point):
        raise GeodesyError(f"{name} = {text!r} is not a latitude/longitude in degrees (|lat| < 90, |lon| <= 180)")
    return point


def geodetic_to_ecef(lat, lon, h=0.0):
    """WGS-84 geodetic (degrees, metres) -> ECEF (metres)."""
    phi = np.radians(lat)
    lam = np.radians(lon)
    s, c = np.sin(phi), np.cos(phi)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * s * s)
    return ((n + h) * c * np.cos(lam), (n + h) * c * np.sin(lam), (n * (1.0 - WGS84_E2) + h) * s)


def ecef_to_geodetic(x, y, z):
    """ECEF -> WGS-84 geodetic (lat, lon degrees; h metres), Bowring's start and Newton refinement.

    Converges to < 1e-12 rad in three iterations for points near the surface, the only ones we use.
    """
    x, y, z = np.asarray(x, float), np.asarray(y, float), np.asarray(z, float)
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    # Bowring's initial value, then fixed-point iterations on latitude.
    ep2 = WGS84_E2 / (1.0 - WGS84_E2)
    theta = np.arctan2(z * WGS84_A, p * WGS84_B)
    lat = np.arctan2(z + ep2 * WGS84_B * np.sin(theta) ** 3, p - WGS84_E2 * WGS84_A * np.cos(theta) ** 3)
    for _ in range(3):
        s = np.sin(lat)
        n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * s * s)
        lat = np.arctan2(z + WGS84_E2 * n * s, p)
    s, c = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * s * s)
    h = np.where(np.abs(c) > 1e-9, p / np.where(np.abs(c) > 1e-9, c, 1.0) - n, np.abs(z) - WGS84_B)
    return np.degrees(lat), np.degrees(lon), h


def _enu_basis(lat0: float, lon0: float):
    phi, lam = math.radians(lat0), math.radians(lon0)
    sp, cp, sl, cl = math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam)
    east = np.array([-sl, cl, 0.0])
    north = np.array([-sp * cl, -sp * sl, cp])
    up = np.array([cp * cl, cp * sl, sp])
    return east, north, up


def geodetic_to_enu(lat, lon, lat0: float, lon0: float):
    """(lat, lon) degrees on the ellipsoid -> map-frame (x east, y north) metres about (lat0, lon0)."""
    _check_origin(lat0, lon0)
    lat = np.asarray(lat, float)
    lon = np.asarray(lon, float)
    if not (np.all(np.isfinite(lat)) and np.all(np.isfinite(lon))) or np.any(np.abs(lat) > 90.0):
        raise GeodesyError(f"latitude/longitude must be finite degrees with |lat| <= 90, got ({lat}, {lon})")
    east, north, _ = _enu_basis(lat0, lon0)
    x0 = np.array(geodetic_to_ecef(lat0, lon0, 0.0))
    px, py, pz = geodetic_to_ecef(lat, lon, 0.0)
    dx, dy, dz = px - x0[0], py - x0[1], pz - x0[2]
    e = dx * east[0] + dy * east[1] + dz * east[2]
    n = dx * north[0] + dy * north[1] + dz * north[2]
    if e.ndim == 0:
        return float(e), float(n)
    return e, n


def enu_to_geodetic(x, y, lat0: float, lon0: float):
    """Map-frame (x east, y north) metres about (lat0, lon0) -> (lat, lon) degrees on the ellipsoid.

    The ellipsoid point is found exactly: along the tangent plane's normal through (x, y), solve the
    quadratic for where the line meets the ellipsoid (the root nearest the plane).
    """
    _check_origin(lat0, lon0)
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise GeodesyError(f"map point must be finite metres, got ({x}, {y})")
    east, north, up = _enu_basis(lat0, lon0)
    o = np.array(geodetic_to_ecef(lat0, lon0, 0.0))
    # Point on the plane, then P(t) = q + t * up; ellipsoid: (X^2 + Y^2)/a^2 + Z^2/b^2 = 1.
    qx = o[0] + x * east[0] + y * north[0]
    qy = o[1] + x * east[1] + y * north[1]
    qz = o[2] + x * east[2] + y * north[2]
    ia2, ib2 = 1.0 / WGS84_A**2, 1.0 / WGS84_B**2
    qa = (up[0] ** 2 + up[1] ** 2) * ia2 + up[2] ** 2 * ib2
    qb = 2.0 * ((qx * up[0] + qy * up[1]) * ia2 + qz * up[2] * ib2)
    qc = (qx * qx + qy * qy) * ia2 + qz * qz * ib2 - 1.0
    disc = qb * qb - 4.0 * qa * qc
    if np.any(disc < 0):
        raise GeodesyError(f"map point ({x}, {y}) is too far from the origin to lie over the ellipsoid")
    sq = np.sqrt(disc)
    # Numerically stable root nearest t = 0 (the plane touches the ellipsoid at the origin).
    t = -2.0 * qc / (qb + np.where(qb >= 0, sq, -sq))
    lat, lon, _ = ecef_to_geodetic(qx + t * up[0], qy + t * up[1], qz + t * up[2])
    if lat.ndim == 0:
        return float(lat), float(lon)
    return lat, lon


def tangent_plane_crs(lat0: float, lon0: float) -> str:
    """This map frame as a PROJ CRS, for pyproj/GDAL: the ellipsoidal orthographic projection at (lat0, lon0).

    PROJ's ellipsoidal ``ortho`` (EPSG method 9840) is the same tangent plane as :func:`geodetic_to_enu`
    (agreement ~1e-9 m, test/test_geotiff.py), so rasters and polygons reprojected into it land where the
    bridge sends the boats.
    """
    _check_origin(lat0, lon0)
    return f"+proj=ortho +lat_0={lat0!r} +lon_0={lon0!r} +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs +type=crs"
