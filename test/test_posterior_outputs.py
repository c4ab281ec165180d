"""The fleet's posterior maps (fleet/posterior_outputs.py) without a ROS graph: the report section is the core's
fleet map of the report's measurements, and each GeoTIFF puts every cell's value where the map frame puts that
cell on the Earth (read back through PROJ, as QGIS reads it)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from asv_sampling.core.adaptive import AdaptiveSettings, fleet_map, map_rmse
from asv_sampling.core.fields import make_field
from asv_sampling.core.geodesy import enu_to_geodetic
from asv_sampling.core.truth import TruthSensor, truth_field
from asv_sampling.fleet.posterior_outputs import add_posterior, write_maps

rasterio = pytest.importorskip("rasterio")


def _report(grid, truth):
    sensor = TruthSensor(truth, noise_std=0.05, seed=1, boat_index=0)
    path = [(2, c) for c in range(2, 14)] + [(r, 13) for r in range(3, 12)]
    values = [sensor.at(c) for c in path]
    values[4] = None  # a sample without a reading: not measured, not mapped
    return {"boats": [{"name": "boat0", "visited": [list(c) for c in path], "values": values}]}, path, values


def test_the_fleet_map_of_a_report_is_written_georeferenced_on_the_map_frame(tmp_path):
    field = make_field("gauss_a", (16, 20), seed=2, resolution=5.0)
    nav = field.navigable.copy()
    nav[8:10, 4:6] = False
    grid = dataclasses.replace(field, navigable=nav, geo_origin=(13.19, -59.64))
    truth = truth_field(grid, "shifted:10,5", seed=1)
    report, path, values = _report(grid, truth)
    settings = AdaptiveSettings()
    fm = add_posterior(report, grid, "adaptive:coordinated", settings, truth, [{}])
    obs = [(r, c, v) for (r, c), v in zip(path, values, strict=True) if v is not None]
    want = fleet_map(grid, obs, settings)
    assert fm.observations == report["posterior"]["measurements"] == len(obs) == len(path) - 1
    assert report["posterior"]["observations"] == want.n  # distinct (cell, value) pairs
    assert fm.posterior.digest == want.digest
    assert report["truth"]["posterior_rmse"] == pytest.approx(map_rmse(want.mean(), truth))
    assert report["truth"]["map_rmse"] == report["truth"]["posterior_rmse"]  # an adaptive method: its posterior
    assert add_posterior({"boats": [{"visited": [[1, 1]], "values": [None]}]}, grid, "policy", settings, None,
                         [{}]) is None  # nothing measured, nothing to map
    files = write_maps(fm, grid, report, tmp_path)
    assert [p.name for p in files] == report["posterior"]["files"] == [
        "posterior_mean.tif", "posterior_std.tif", "posterior_mean.png", "posterior_std.png"]
    assert all(p.stat().st_size > 1000 for p in files)
    from pyproj import CRS, Transformer

    for name, field in (("posterior_mean.tif", fm.mean), ("posterior_std.tif", fm.std)):
        with rasterio.open(tmp_path / name) as ds:
            assert (ds.height, ds.width, ds.count) == grid.shape + (1,) and ds.crs is not None
            band = ds.read(1)
            to_wgs84 = Transformer.from_crs(CRS.from_wkt(ds.crs.to_wkt()), CRS.from_epsg(4326), always_xy=True)
            for cell in ((0, 0), (3, 17), (15, 19), (8, 4)):
                x, y = grid.cell_center(cell)
                row, col = ds.index(x, y)  # the pixel holding the cell's centre
                lon, lat = to_wgs84.transform(*ds.xy(row, col))
                want_lat, want_lon = enu_to_geodetic(x, y, *grid.geo_origin)
                assert (lat, lon) == pytest.approx((want_lat, want_lon), abs=1e-8)  # ~1 mm
                if grid.navigable[cell]:
                    assert band[row, col] == pytest.approx(field[cell], rel=1e-6)
                else:
                    assert np.isnan(band[row, col])  # land is no-data
    grid = dataclasses.replace(grid, geo_origin=None)  # no CRS to write: PNGs only, and the report says why
    report2 = _report(grid, truth)[0]
    files2 = write_maps(add_posterior(report2, grid, "policy", settings, truth, [{}]), grid, report2, tmp_path / "b")
    assert [p.suffix for p in files2] == [".png", ".png"] and "no geo_origin" in report2["posterior"]["geotiff"]
    assert report2["truth"]["map_rmse"] == report2["truth"]["prior_rmse"]  # a method that never learns: its prior
