"""Fence and keep-out polygons -> the navigability mask, equal to shapely's own cell-centre rasterisation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine
from pyproj import Transformer
from shapely.geometry import Point, Polygon

from asv_sampling.core import geodesy
from asv_sampling.core.areas import AreaError, apply_area, load_area
from asv_sampling.core.grid import Grid
from asv_sampling.core.missionfiles import MissionPlan, write_plan
from asv_sampling.core.scoremaps import LoaderError, load_scoremap

EPSG = 32633
E0, N0 = 500_000.0, 6_640_000.0  # upper-left corner, zone 33 (lat ~59.9, lon ~15)
PIX, H, W = 20.0, 60, 80


def write_bay(path: Path) -> None:
    """Scores rising eastwards, land (nodata) over the western third of the raster."""
    data = np.tile(np.linspace(1.0, 5.0, W), (H, 1)).astype(np.float32)
    data[:, : W // 3] = -1.0
    with rasterio.open(path, "w", driver="GTiff", width=W, height=H, count=1, dtype="float32",
                       crs=f"EPSG:{EPSG}", transform=Affine(PIX, 0, E0, 0, -PIX, N0), nodata=-1.0) as ds:
        ds.write(data[None])


def utm_to_lonlat(points: list[tuple[float, float]]) -> list[list[float]]:
    t = Transformer.from_crs(f"EPSG:{EPSG}", "EPSG:4326", always_xy=True)
    return [list(t.transform(e, n)) for e, n in points]


# fence: a quadrilateral crossing the land/water line; keep-out: a square in the water
FENCE = utm_to_lonlat([(E0 + 200, N0 - 1100), (E0 + 1500, N0 - 100), (E0 + 1550, N0 - 1000), (E0 + 600, N0 - 1150)])
KEEP = utm_to_lonlat([(E0 + 1000, N0 - 700), (E0 + 1200, N0 - 700), (E0 + 1200, N0 - 500), (E0 + 1000, N0 - 500)])


def expected_mask(grid: Grid, raster_nav: np.ndarray) -> np.ndarray:
    """Shapely's rasterisation, point by point: the cell centre inside the fence and outside the keep-out."""
    t = Transformer.from_crs("EPSG:4326", geodesy.tangent_plane_crs(*grid.geo_origin), always_xy=True)
    fence = Polygon([t.transform(*p) for p in FENCE])
    keep = Polygon([t.transform(*p) for p in KEEP])
    out = np.zeros(grid.shape, bool)
    for r in range(grid.shape[0]):
        for c in range(grid.shape[1]):
            pt = Point(grid.cell_center((r, c)))
            out[r, c] = fence.contains(pt) and not keep.contains(pt)
    return out & raster_nav


def geojson(path: Path, rings: list[list[list[float]]], props: list[dict] | None = None) -> Path:
    feats = [{"type": "Feature", "properties": (props or [{}] * len(rings))[k],
              "geometry": {"type": "Polygon", "coordinates": [ring + [ring[0]]]}} for k, ring in enumerate(rings)]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return path


def kml(path: Path, rings: dict[str, list[list[float]]]) -> Path:
    marks = "".join(
        f"<Placemark><name>{name}</name><Polygon><outerBoundaryIs><LinearRing><coordinates>"
        + " ".join(f"{lon},{lat},0" for lon, lat in ring + [ring[0]])
        + "</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>"
        for name, ring in rings.items()
    )
    path.write_text(f'<?xml version="1.0"?><kml xmlns="http://www.opengis.net/kml/2.2"><Document>{marks}</Document></kml>')
    return path


def test_fence_crossing_land_equals_shapely_rasterisation(tmp_path):
    tif = tmp_path / "bay.tif"
    write_bay(tif)
    raw = load_scoremap(tif, cell_size=25.0)
    fence = geojson(tmp_path / "fence.geojson", [FENCE])
    keep = geojson(tmp_path / "keep.geojson", [KEEP])
    # the same grid geometry (geo_origin given) so the masks compare cell for cell
    g = load_scoremap(tif, cell_size=25.0, fence=fence, keep_out=keep, geo_origin=raw.geo_origin)
    full = load_scoremap(tif, cell_size=25.0, geo_origin=raw.geo_origin, bbox=_bounds(FENCE))
    assert g.shape == full.shape and g.origin == full.origin  # cropped to the fence's bounds
    want = expected_mask(g, full.navigable)
    assert np.array_equal(g.navigable, want)
    assert want.sum() > 100 and (full.navigable & ~want).sum() > 100  # both sides of the fence are present
    land = ~full.navigable
    assert (expected_mask(g, np.ones(g.shape, bool)) & land).sum() > 20  # the fence crosses land: it stays out
    assert np.all(g.scores[~g.navigable] == 0)


def _bounds(ring: list[list[float]]) -> list[float]:
    a = np.asarray(ring)
    return [a[:, 0].min(), a[:, 1].min(), a[:, 0].max(), a[:, 1].max()]


def test_kml_and_plan_geofence_give_the_same_mask(tmp_path):
    tif = tmp_path / "bay.tif"
    write_bay(tif)
    geo = load_scoremap(tif, cell_size=25.0).geo_origin
    a = load_scoremap(tif, cell_size=25.0, geo_origin=geo, fence=geojson(tmp_path / "f.geojson", [FENCE, KEEP],
                      [{}, {"inclusion": False}]))
    b = load_scoremap(tif, cell_size=25.0, geo_origin=geo, fence=kml(tmp_path / "f.kml", {"survey": FENCE, "keep out pier": KEEP}))
    plan = tmp_path / "f.plan"
    write_plan(plan, MissionPlan([(FENCE[0][1], FENCE[0][0])], fence=[[(la, lo) for lo, la in FENCE]],
                                 keep_out=[[(la, lo) for lo, la in KEEP]]))
    c = load_scoremap(tif, cell_size=25.0, geo_origin=geo, fence=plan)
    assert np.array_equal(a.navigable, b.navigable) and np.array_equal(a.navigable, c.navigable)
    assert np.array_equal(a.navigable, expected_mask(a, load_scoremap(tif, cell_size=25.0, geo_origin=geo,
                                                                        bbox=_bounds(FENCE)).navigable))


def test_fence_on_a_plain_grid_with_geo_origin_and_qgc_circle(tmp_path):
    lat0, lon0 = 59.9, 10.7
    grid = Grid(np.ones((40, 40)), resolution=5.0, origin=(-100.0, -100.0), geo_origin=(lat0, lon0))
    plan = tmp_path / "circle.plan"
    doc = {"fileType": "Plan", "version": 1, "geoFence": {"version": 2, "polygons": [], "circles": [
        {"circle": {"center": [lat0, lon0], "radius": 60.0}, "inclusion": True, "version": 1}]}}
    plan.write_text(json.dumps(doc))
    g = apply_area(grid, load_area(plan))
    cx, cy = np.meshgrid(-100 + 2.5 + 5 * np.arange(40), -100 + 2.5 + 5 * np.arange(40))
    r = np.hypot(cx, cy)
    assert np.all(g.navigable[r < 59.0]) and not np.any(g.navigable[r > 61.0])
    np.save(tmp_path / "s.npy", np.ones((40, 40)))
    with pytest.raises(AreaError, match="needs a georeferenced grid"):
        load_scoremap(tmp_path / "s.npy", fence=plan)
    g2 = load_scoremap(tmp_path / "s.npy", fence=plan, resolution=5.0, origin=[-100.0, -100.0], geo_origin=[lat0, lon0])
    assert np.array_equal(g2.navigable, g.navigable)


def test_bad_area_files_are_clear_errors(tmp_path):
    bad = tmp_path / "bad.geojson"
    bad.write_text(json.dumps({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [[[10, 59], [200, 59], [10, 60]]]}}))
    with pytest.raises(AreaError, match=r"bad.geojson: feature.geometry.coordinates\[0\]\[1\] = \[200, 59\] is not \[lon, lat\]"):
        load_area(bad)
    line = tmp_path / "line.geojson"
    line.write_text(json.dumps({"type": "LineString", "coordinates": [[10, 59], [11, 59]]}))
    with pytest.raises(AreaError, match="LineString' is not an area"):
        load_area(line)
    bow = tmp_path / "bow.geojson"
    bow.write_text(json.dumps({"type": "Polygon", "coordinates": [[[10, 59], [11, 60], [11, 59], [10, 60], [10, 59]]]}))
    with pytest.raises(AreaError, match="not a valid polygon .*Self-intersection"):
        load_area(bow)
    with pytest.raises(AreaError, match="does not exist"):
        load_area(tmp_path / "none.kml")
    tif = tmp_path / "bay.tif"
    write_bay(tif)
    far = geojson(tmp_path / "far.geojson", [[[30.0, 10.0], [30.1, 10.0], [30.1, 10.1]]])
    with pytest.raises(LoaderError, match="do not overlap"):
        load_scoremap(tif, fence=far)


def test_waypoint_fence_agrees_with_the_mask(tmp_path):
    """The bridge's fence (WaypointFence) and the grid's mask (area_mask) are one rule: same verdict per cell."""
    from asv_sampling.core.areas import WaypointFence, area_mask

    tif = tmp_path / "bay.tif"
    write_bay(tif)
    fence = geojson(tmp_path / "fence.geojson", [FENCE])
    keep = geojson(tmp_path / "keep.geojson", [KEEP])
    g = load_scoremap(tif, cell_size=50.0)
    wf = WaypointFence(fence, keep)
    mask = area_mask(g, wf.area)
    verdicts = np.array([[wf.violation(*g.cell_center((r, c)), g.geo_origin) is None for c in range(g.shape[1])]
                         for r in range(g.shape[0])])
    assert np.array_equal(verdicts, mask) and 0 < mask.sum() < mask.size
    reasons = {wf.violation(*g.cell_center(tuple(rc)), g.geo_origin) for rc in np.argwhere(~mask)}
    assert any("outside the fence polygon of" in str(r) for r in reasons)
    assert any("inside a keep-out zone of" in str(r) for r in reasons)
    assert "no geodetic origin" in wf.violation(0.0, 0.0, None)
    with pytest.raises(AreaError):
        WaypointFence(tmp_path / "missing.geojson")
