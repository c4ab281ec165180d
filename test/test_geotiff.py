"""GeoTIFF loader: a raster written in a UTM zone lands where pyproj says, in the bridge's map frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine
from pyproj import Transformer
from scipy.ndimage import binary_erosion

from asv_sampling.core import geodesy
from asv_sampling.core.scoremaps import LoaderError, load_scoremap
from asv_sampling.core.scoremaps.geotiff import load_geotiff, utm_epsg

# Near the eastern edge of UTM zone 32 (central meridian 9 E): grid north is ~2.6 deg off true north here,
# so a loader that took UTM metres for the tangent plane would be tens of metres off at the corners.
EPSG = 32632
E0, N0 = 612_000.0, 6_650_000.0  # upper-left corner of the raster, metres
PIX = 10.0
H, W = 150, 200


def write_ramp(path: Path, *, nodata_block: bool = False, transform: Affine | None = None, crs: object = EPSG,
               pix: float = PIX) -> None:
    """Two float64 bands holding each pixel centre's own easting/northing, offset so they stay > 0."""
    n = round(PIX / pix)
    cols, rows = np.meshgrid(np.arange(W * n), np.arange(H * n))
    east = E0 + (cols + 0.5) * pix
    north = N0 - (rows + 0.5) * pix
    data = np.stack([east - (E0 - 1000.0), north - (N0 - H * PIX - 1000.0)]).astype(np.float64)
    if nodata_block:
        data[:, 20:40, 30:60] = -9999.0
    profile = {
        "driver": "GTiff", "width": W * n, "height": H * n, "count": 2, "dtype": "float64",
        "crs": None if crs is None else rasterio.crs.CRS.from_epsg(crs),
        "transform": transform or Affine(pix, 0.0, E0, 0.0, -pix, N0), "nodata": -9999.0,
    }
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(data)


@pytest.mark.parametrize("pix", [PIX, 2.0])  # 2 m pixels under 10 m cells: read averaged to 4 m first
def test_cell_centres_within_half_a_metre_of_pyproj(tmp_path, pix):
    tif = tmp_path / "ramp.tif"
    write_ramp(tif, pix=pix)
    ge = load_scoremap(tif, expression="b0", cell_size=10.0)
    gn = load_scoremap(tif, expression="b1", cell_size=10.0)
    assert ge.resolution == 10.0 and ge.geo_origin is not None
    assert ge.shape == gn.shape and ge.origin == gn.origin
    # cells off the raster's edge (bilinear needs the neighbours): the value is the UTM coordinate sampled
    nav = ge.navigable & gn.navigable
    cells = np.argwhere(binary_erosion(nav, iterations=1, border_value=0))
    assert len(cells) > 0.8 * H * W
    east = ge.scores[cells[:, 0], cells[:, 1]] + (E0 - 1000.0)
    north = gn.scores[cells[:, 0], cells[:, 1]] + (N0 - H * PIX - 1000.0)
    lon, lat = Transformer.from_crs(f"EPSG:{EPSG}", "EPSG:4326", always_xy=True).transform(east, north)
    x, y = geodesy.geodetic_to_enu(lat, lon, *ge.geo_origin)
    cx = ge.origin[0] + (cells[:, 1] + 0.5) * ge.resolution
    cy = ge.origin[1] + (cells[:, 0] + 0.5) * ge.resolution
    err = np.hypot(x - cx, y - cy)
    assert err.max() < 0.5, err.max()  # measured: 1.5 mm
    # the map origin is geo_origin, and the grid covers the raster's footprint
    lat0, lon0 = ge.geo_origin
    e_c, n_c = Transformer.from_crs("EPSG:4326", f"EPSG:{EPSG}", always_xy=True).transform(lon0, lat0)
    assert E0 < e_c < E0 + W * PIX and N0 - H * PIX < n_c < N0


def test_tangent_plane_crs_is_geodesy():
    lat0, lon0 = 59.95, 10.71
    t = Transformer.from_crs("EPSG:4326", geodesy.tangent_plane_crs(lat0, lon0), always_xy=True)
    for x, y in [(1500.0, -800.0), (-4000.0, 3000.0)]:
        lat, lon = geodesy.enu_to_geodetic(x, y, lat0, lon0)
        px, py = t.transform(lon, lat)
        assert abs(px - x) < 1e-6 and abs(py - y) < 1e-6


def test_nodata_is_not_navigable_and_outside_cells_too(tmp_path):
    tif = tmp_path / "holes.tif"
    write_ramp(tif, nodata_block=True)
    g = load_geotiff(tif, expression="b0", cell_size=10.0)
    # the hole: file rows 20..40, cols 30..60 -> a block of non-navigable cells in the middle of water
    e = E0 + 45 * PIX
    n = N0 - 30 * PIX
    lon, lat = Transformer.from_crs(f"EPSG:{EPSG}", "EPSG:4326", always_xy=True).transform(e, n)
    x, y = geodesy.geodetic_to_enu(lat, lon, *g.geo_origin)
    assert not g.is_navigable(g.cell_at(x, y))
    assert g.scores[g.cell_at(x, y)] == 0.0
    # the grid is axis-aligned with true north, the raster with UTM grid north: corners fall outside it
    assert not g.navigable[0, 0] or not g.navigable[-1, -1] or not g.navigable[0, -1] or not g.navigable[-1, 0]
    assert g.navigable.sum() > 0.8 * H * W


def test_default_cell_size_is_the_pixel_size(tmp_path):
    tif = tmp_path / "ramp.tif"
    write_ramp(tif)
    g = load_geotiff(tif, expression="b0")
    assert 9.5 <= g.resolution <= 10.5


def test_bbox_crops_and_empty_window_is_an_error(tmp_path):
    tif = tmp_path / "ramp.tif"
    write_ramp(tif)
    full = load_geotiff(tif, expression="b0", cell_size=20.0)
    lat0, lon0 = full.geo_origin
    small = load_geotiff(tif, expression="b0", cell_size=20.0, bbox=[lon0 - 0.002, lat0 - 0.001, lon0 + 0.002, lat0 + 0.001])
    assert small.shape[0] < full.shape[0] and small.shape[1] < full.shape[1]
    with pytest.raises(LoaderError, match="do not overlap"):
        load_geotiff(tif, expression="b0", bbox=[lon0 + 1.0, lat0, lon0 + 1.1, lat0 + 0.1])


def test_missing_crs_and_rotated_transform_are_clear_errors(tmp_path):
    plain = tmp_path / "nocrs.tif"
    write_ramp(plain, crs=None)
    with pytest.raises(LoaderError, match=r"nocrs\.tif: has no CRS.*gdal_edit"):
        load_geotiff(plain, expression="b0")
    rotated = tmp_path / "rot.tif"
    write_ramp(rotated, transform=Affine(PIX, 2.0, E0, 1.0, -PIX, N0))
    with pytest.raises(LoaderError, match=r"rot\.tif: geotransform is rotated"):
        load_geotiff(rotated, expression="b0")
    with pytest.raises(LoaderError, match=r"projection must be one of"):
        load_geotiff(tmp_path / "rot.tif", projection="mercator")
    junk = tmp_path / "junk.tif"
    junk.write_bytes(b"not a tiff")
    with pytest.raises(LoaderError, match="junk.tif"):
        load_scoremap(junk)


def test_all_nodata_is_an_error(tmp_path):
    tif = tmp_path / "empty.tif"
    with rasterio.open(tif, "w", driver="GTiff", width=10, height=10, count=1, dtype="float32", crs="EPSG:32632",
                       transform=Affine(5.0, 0, E0, 0, -5.0, N0), nodata=0.0) as ds:
        ds.write(np.zeros((1, 10, 10), np.float32))
    with pytest.raises(LoaderError, match="every pixel .* is no-data"):
        load_geotiff(tif)


def test_band_expression_over_rgb_geotiff_and_dispatch(tmp_path):
    """A georeferenced .tif goes to the GeoTIFF loader; the image loader's r/g/b names and checks apply."""
    tif = tmp_path / "rgb.tif"
    rgb = np.zeros((3, 40, 50), np.uint8)
    rgb[0] = 40
    rgb[1, :, 25:] = 200  # greener east half
    rgb[1, :, :25] = 60
    with rasterio.open(tif, "w", driver="GTiff", width=50, height=40, count=3, dtype="uint8", crs="EPSG:4326",
                       transform=Affine(0.0001, 0, 10.7, 0, -0.0001, 59.95), photometric="RGB") as ds:
        ds.write(rgb)
    g = load_scoremap(tif, expression="(g - r) / (g + r)", cell_size=5.0, resampling="nearest")
    assert g.geo_origin is not None and g.resolution == 5.0
    nav = g.navigable
    west = g.scores[:, : g.shape[1] // 3][nav[:, : g.shape[1] // 3]]
    east = g.scores[:, -g.shape[1] // 3 :][nav[:, -g.shape[1] // 3 :]]
    assert np.allclose(east, 160 / 240) and np.allclose(west, 20 / 100)
    with pytest.raises(LoaderError, match="unknown band 'nir'"):
        load_scoremap(tif, expression="nir - r")
    with pytest.raises(LoaderError, match="negative"):
        load_scoremap(tif, expression="r - g")


def test_utm_projection_refuses_a_grid_the_bridge_would_misplace(tmp_path):
    tif = tmp_path / "ramp.tif"
    write_ramp(tif)
    with pytest.raises(LoaderError, match="misplaces grid corners by up to"):
        load_geotiff(tif, expression="b0", projection="utm", cell_size=10.0)
    g = load_geotiff(tif, expression="b0", projection="utm", cell_size=10.0, max_misplacement=200.0)
    assert g.resolution == 10.0


def test_utm_zone_lookup():
    assert utm_epsg(59.9, 10.7) == 32632
    assert utm_epsg(-33.9, 18.4) == 32734


def test_save_geotiff_round_trip_of_demo_bay(tmp_path):
    """demo_bay written in its UTM zone (21N) and read back: same geo_origin frame, same scores where both see water."""
    from asv_sampling.core.fields import demo_bay
    from asv_sampling.core.scoremaps.geotiff import save_geotiff

    bay = demo_bay()
    tif = tmp_path / "bay_utm.tif"
    save_geotiff(bay, tif)
    with rasterio.open(tif) as ds:
        assert ds.crs.to_epsg() == 32621 and ds.nodata == -1.0
    back = load_scoremap(tif, cell_size=bay.resolution, geo_origin=bay.geo_origin)
    both = 0
    for r in range(2, bay.shape[0] - 2):
        for c in range(2, bay.shape[1] - 4):
            cell = back.cell_at(*bay.cell_center((r, c)))
            if cell is not None and bay.navigable[r, c] and back.navigable[cell]:
                both += 1
                assert back.scores[cell] == pytest.approx(bay.scores[r, c], abs=0.05)
    assert both > 0.8 * bay.navigable.sum()


def test_bathymetry_geotiff_goes_through_the_georeferenced_reader(tmp_path):
    """kind=bathymetry on a UTM GeoTIFF: the file's CRS and geotransform place the depths, then the depth rule."""
    tif = tmp_path / "depth_utm.tif"
    h, w, pix = 40, 60, 10.0
    cols, rows = np.meshgrid(np.arange(w), np.arange(h))
    east = E0 + (cols + 0.5) * pix
    depth = ((east - (E0 + 100.0)) / 20.0).astype(np.float32)  # land (depth <= 0) on the western 100 m, 0..25 m
    depth[5:15, 30:40] = -9999.0  # a no-data hole in the water
    with rasterio.open(tif, "w", driver="GTiff", width=w, height=h, count=1, dtype="float32",
                       crs=rasterio.crs.CRS.from_epsg(EPSG), transform=Affine(pix, 0.0, E0, 0.0, -pix, N0),
                       nodata=-9999.0) as ds:
        ds.write(depth[None])
    g = load_scoremap(tif, kind="bathymetry", cell_size=10.0, max_depth=30.0)
    assert g.resolution == 10.0 and g.geo_origin is not None  # geometry from the file, not a hand-given one
    to_utm = Transformer.from_crs("EPSG:4326", f"EPSG:{EPSG}", always_xy=True)
    checked = 0
    expected = {}
    for r, c in np.ndindex(g.shape):
        lat, lon = geodesy.enu_to_geodetic(*g.cell_center((r, c)), *g.geo_origin)
        e, n = to_utm.transform(lon, lat)
        col, row = (e - E0) / pix, (N0 - n) / pix
        if not (1 <= col < w - 1 and 1 <= row < h - 1) or (4 <= row < 16 and 29 <= col < 41):
            continue  # edges and around the hole: resampling mixes neighbours
        expected[(r, c)] = (e - (E0 + 100.0)) / 20.0
    implied = []
    for (r, c), d in expected.items():
        if d < -1.0:
            assert not g.navigable[r, c], f"land cell {(r, c)} (depth {d:.2f}) is navigable"
        elif d > 1.0:
            assert g.navigable[r, c], f"water cell {(r, c)} (depth {d:.2f}) is not navigable"
            # shallower scores higher, linearly: score = (max_depth - d) / (max_depth - d_lo), one d_lo for all
            implied.append(30.0 - (30.0 - d) / g.scores[r, c])
            checked += 1
    assert np.ptp(implied) < 0.05 and 0.0 <= np.mean(implied) <= 1.0, (min(implied), max(implied))
    assert checked > 500
    # the no-data hole is not navigable
    inv = Transformer.from_crs(f"EPSG:{EPSG}", "EPSG:4326", always_xy=True)
    lon_h, lat_h = inv.transform(E0 + 35 * pix, N0 - 10 * pix)
    cell = g.cell_at(*geodesy.geodetic_to_enu(lat_h, lon_h, *g.geo_origin))
    assert cell is not None and not g.navigable[cell]
    with pytest.raises(LoaderError, match="resolution/origin come from the GeoTIFF"):
        load_scoremap(tif, kind="bathymetry", resolution=5.0)
    elev = load_scoremap(tif, kind="bathymetry", cell_size=20.0)
    assert elev.resolution == 20.0 and elev.navigable.sum() > 0
