"""Geodesy: exact round trip, and map distances against an independent geodesic reference (Vincenty)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asv_sampling.core.geodesy import (
    WGS84_A,
    WGS84_F,
    GeodesyError,
    ecef_to_geodetic,
    enu_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
    parse_lat_lon,
    parse_xy,
)

ORIGINS = [(43.7000, 7.4200), (-33.86, 151.21), (0.0, 0.0), (64.1, -21.9), (37.77, -122.42)]


def vincenty_inverse(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Geodesic distance on WGS-84 (Vincenty 1975), written independently of the module under test."""
    a, f = WGS84_A, WGS84_F
    b = (1 - f) * a
    u1 = math.atan((1 - f) * math.tan(math.radians(lat1)))
    u2 = math.atan((1 - f) * math.tan(math.radians(lat2)))
    big_l = math.radians(lon2 - lon1)
    lam = big_l
    su1, cu1, su2, cu2 = math.sin(u1), math.cos(u1), math.sin(u2), math.cos(u2)
    for _ in range(200):
        sl, cl = math.sin(lam), math.cos(lam)
        sin_sigma = math.hypot(cu2 * sl, cu1 * su2 - su1 * cu2 * cl)
        if sin_sigma == 0:
            return 0.0
        cos_sigma = su1 * su2 + cu1 * cu2 * cl
        sigma = math.atan2(sin_sigma, cos_sigma)
        sin_alpha = cu1 * cu2 * sl / sin_sigma
        cos2_alpha = 1 - sin_alpha**2
        cos_2sm = cos_sigma - 2 * su1 * su2 / cos2_alpha if cos2_alpha != 0 else 0.0
        c = f / 16 * cos2_alpha * (4 + f * (4 - 3 * cos2_alpha))
        lam_prev = lam
        lam = big_l + (1 - c) * f * sin_alpha * (
            sigma + c * sin_sigma * (cos_2sm + c * cos_sigma * (-1 + 2 * cos_2sm**2))
        )
        if abs(lam - lam_prev) < 1e-14:
            break
    u_sq = cos2_alpha * (a * a - b * b) / (b * b)
    big_a = 1 + u_sq / 16384 * (4096 + u_sq * (-768 + u_sq * (320 - 175 * u_sq)))
    big_b = u_sq / 1024 * (256 + u_sq * (-128 + u_sq * (74 - 47 * u_sq)))
    d_sigma = big_b * sin_sigma * (
        cos_2sm
        + big_b / 4 * (cos_sigma * (-1 + 2 * cos_2sm**2) - big_b / 6 * cos_2sm * (-3 + 4 * sin_sigma**2) * (-3 + 4 * cos_2sm**2))
    )
    return b * big_a * (sigma - d_sigma)


def test_vincenty_reference_sanity() -> None:
    # One degree of latitude at the equator on WGS-84 is 110574.4 m (textbook value).
    assert vincenty_inverse(0.0, 0.0, 1.0, 0.0) == pytest.approx(110574.4, abs=0.5)
    # One degree of longitude at the equator is a * pi / 180.
    assert vincenty_inverse(0.0, 0.0, 0.0, 1.0) == pytest.approx(WGS84_A * math.pi / 180, abs=1e-3)


@pytest.mark.parametrize("lat0,lon0", ORIGINS)
def test_round_trip_exact(lat0: float, lon0: float) -> None:
    rng = np.random.default_rng(7)
    xs = rng.uniform(-2500, 2500, 500)
    ys = rng.uniform(-2500, 2500, 500)
    lat, lon = enu_to_geodetic(xs, ys, lat0, lon0)
    x2, y2 = geodetic_to_enu(lat, lon, lat0, lon0)
    assert np.max(np.hypot(x2 - xs, y2 - ys)) < 1e-6
    lat3, lon3 = enu_to_geodetic(x2, y2, lat0, lon0)
    assert np.max(np.abs(lat3 - lat)) < 1e-11 and np.max(np.abs(lon3 - lon)) < 1e-11


def test_scalars_and_origin() -> None:
    lat, lon = enu_to_geodetic(0.0, 0.0, 43.7, 7.42)
    assert isinstance(lat, float) and lat == pytest.approx(43.7, abs=1e-12) and lon == pytest.approx(7.42, abs=1e-12)
    x, y = geodetic_to_enu(43.7, 7.42, 43.7, 7.42)
    assert abs(x) < 1e-9 and abs(y) < 1e-9


def test_axes_are_east_and_north() -> None:
    lat, lon = enu_to_geodetic(0.0, 1000.0, 43.7, 7.42)
    assert lat > 43.7 and lon == pytest.approx(7.42, abs=1e-9)
    lat, lon = enu_to_geodetic(1000.0, 0.0, 43.7, 7.42)
    assert lon > 7.42 and abs(lat - 43.7) < 1e-6  # the tangent plane drops below the parallel by ~d^2/2R


def test_ecef_round_trip() -> None:
    lat, lon, h = ecef_to_geodetic(*geodetic_to_ecef(51.5, -0.12, 35.0))
    assert float(lat) == pytest.approx(51.5, abs=1e-12)
    assert float(lon) == pytest.approx(-0.12, abs=1e-12)
    assert float(h) == pytest.approx(35.0, abs=1e-6)


def field_error(lat0: float, lon0: float, half: float = 2500.0, n: int = 21) -> tuple[float, float]:
    """Max |map distance - geodesic distance| over a (2*half)^2 field: origin->point and corner->point."""
    g = np.linspace(-half, half, n)
    xs, ys = np.meshgrid(g, g)
    lat, lon = enu_to_geodetic(xs.ravel(), ys.ravel(), lat0, lon0)
    worst_tlp = 0.0
    worst_flat = 0.0
    r_sphere = 6371000.0
    anchors = [(0.0, 0.0), (-half, -half)]
    for ax, ay in anchors:
        alat, alon = enu_to_geodetic(ax, ay, lat0, lon0)
        for x, y, la, lo in zip(xs.ravel(), ys.ravel(), lat, lon, strict=True):
            ref = vincenty_inverse(alat, alon, la, lo)
            worst_tlp = max(worst_tlp, abs(math.hypot(x - ax, y - ay) - ref))
            # Naive flat earth on a sphere (what the tangent plane replaces).
            fx = math.radians(lo - alon) * r_sphere * math.cos(math.radians(lat0))
            fy = math.radians(la - alat) * r_sphere
            worst_flat = max(worst_flat, abs(math.hypot(fx, fy) - ref))
    return worst_tlp, worst_flat


@pytest.mark.parametrize("lat0,lon0", ORIGINS[:3])
def test_accuracy_over_5km_field(lat0: float, lon0: float) -> None:
    """Over a 5 km x 5 km field the map's distances match the ellipsoid's geodesics to 1 mm."""
    tlp, flat = field_error(lat0, lon0)
    assert tlp < 1e-3, f"tangent-plane distance error {tlp:.2e} m at origin ({lat0}, {lon0})"
    assert flat > 10 * tlp  # the reference really discriminates: a spherical flat-earth is far worse


def test_bad_input() -> None:
    with pytest.raises(GeodesyError, match="origin"):
        enu_to_geodetic(0.0, 0.0, 95.0, 0.0)
    with pytest.raises(GeodesyError, match="finite"):
        enu_to_geodetic(float("nan"), 0.0, 40.0, 0.0)
    with pytest.raises(GeodesyError, match="latitude"):
        geodetic_to_enu(91.0, 0.0, 40.0, 0.0)


def test_points_as_text() -> None:
    """One reader for 'lat, lon' and 'x, y' parameters: the bridge's and the scoremap publisher's forms alike."""
    assert parse_lat_lon("43.7, 7.42") == (43.7, 7.42) == parse_lat_lon("[43.7, 7.42]") == parse_lat_lon("43.7 7.42")
    assert parse_lat_lon("") is None and parse_lat_lon("  ") is None and parse_xy("", "origin") is None
    assert parse_xy("-4, 8.5", "origin") == (-4.0, 8.5)
    with pytest.raises(GeodesyError, match=r"geo_origin must be '' or two numbers 'lat, lon', got '43.7'"):
        parse_lat_lon("43.7")
    with pytest.raises(GeodesyError, match=r"origin must be finite"):
        parse_xy("nan, 1", "origin")
    for bad in ("91, 0", "90, 0", "0, 181"):
        with pytest.raises(GeodesyError, match=rf"geo_origin = '{bad}' is not a latitude/longitude"):
            parse_lat_lon(bad)
    with pytest.raises(GeodesyError, match="must be a string"):
        parse_lat_lon(43.7)  # type: ignore[arg-type]
