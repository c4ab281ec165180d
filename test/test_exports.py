"""Exports: GeoJSON samples validated (RFC 7946 order and ranges, every sample), CSV, KML, .plan and WPL round trips."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from asv_sampling.core import geodesy
from asv_sampling.core.areas import load_area
from asv_sampling.core.exports import (
    ExportError,
    cell_centres,
    paths_geojson,
    paths_kml,
    read_kml_paths,
    samples_csv,
    samples_geojson,
    write_exports,
    write_missions,
)
from asv_sampling.core.grid import Grid
from asv_sampling.core.missionfiles import (
    MissionFileError,
    MissionPlan,
    read_plan,
    read_wpl,
    wpl_text,
    write_plan,
)

GEO = (59.9, 10.7)  # lat far from lon: a swapped pair is caught


def grid() -> Grid:
    rng = np.random.default_rng(0)
    return Grid(rng.random((30, 40)), resolution=5.0, origin=(-100.0, -75.0), geo_origin=GEO)


def report() -> dict:
    return {"boats": [
        {"name": "boat0", "index": 0, "visited": [[0, 0], [0, 1], [1, 1], [2, 1]], "sampled_at": [0.0, 1.5, 3.0, 4.5],
         "values": [0.1, None, 0.3, 0.4]},
        {"name": "boat1", "index": 1, "visited": [[29, 39], [28, 39]], "sampled_at": [0.0, 2.0]},
    ]}


def validate_feature_collection(doc: dict, kind: str) -> list[dict]:
    assert doc["type"] == "FeatureCollection" and "crs" not in doc
    for f in doc["features"]:
        assert f["type"] == "Feature" and f["geometry"]["type"] == kind
        coords = f["geometry"]["coordinates"]
        for lon, lat in [coords] if kind == "Point" else coords:
            assert -180 <= lon <= 180 and -90 <= lat <= 90
            assert abs(lon - GEO[1]) < 0.01 and abs(lat - GEO[0]) < 0.01  # lon first, lat second
    return doc["features"]


def test_samples_geojson_is_valid_and_complete():
    g, rep = grid(), report()
    doc = json.loads(json.dumps(samples_geojson(rep, g)))  # survives JSON as written
    feats = validate_feature_collection(doc, "Point")
    want = [(b["name"], k, tuple(c)) for b in rep["boats"] for k, c in enumerate(b["visited"])]
    got = [(f["properties"]["boat"], f["properties"]["sample"], tuple(f["properties"]["cell"])) for f in feats]
    assert got == want
    for f in feats:
        r, c = f["properties"]["cell"]
        lon, lat = f["geometry"]["coordinates"]
        x, y = geodesy.geodetic_to_enu(lat, lon, *GEO)
        assert np.hypot(*(np.subtract((x, y), g.cell_center((r, c))))) < 0.01
        assert f["properties"]["prior_score"] == pytest.approx(g.scores[r, c])
    assert [f["properties"]["value"] for f in feats] == [0.1, None, 0.3, 0.4, None, None]
    assert feats[2]["properties"]["t"] == 3.0


def test_samples_csv_has_every_sample():
    rows = list(csv.DictReader(io.StringIO(samples_csv(report(), grid()))))
    assert len(rows) == 6 and rows[0]["boat"] == "boat0" and rows[1]["value"] == "" and rows[2]["value"] == "0.3"
    assert float(rows[4]["lat"]) == pytest.approx(GEO[0], abs=0.01) and float(rows[4]["lon"]) == pytest.approx(GEO[1], abs=0.01)


def test_paths_geojson_and_kml_round_trip(tmp_path):
    g, rep = grid(), report()
    paths = {b["name"]: cell_centres(g, b["visited"]) for b in rep["boats"]}
    feats = validate_feature_collection(paths_geojson(paths, g), "LineString")
    assert [len(f["geometry"]["coordinates"]) for f in feats] == [4, 2]
    back = read_kml_paths(paths_kml(paths, g))
    for name, xy in paths.items():
        lat, lon = np.asarray(back[name]).T
        x, y = geodesy.geodetic_to_enu(lat, lon, *GEO)
        assert np.allclose(np.column_stack([x, y]), xy, atol=0.01)
    files = write_exports(rep, g, tmp_path)
    assert sorted(p.name for p in files) == ["paths.geojson", "paths.kml", "samples.csv", "samples.geojson"]
    validate_feature_collection(json.loads((tmp_path / "samples.geojson").read_text()), "Point")


def test_plan_and_wpl_round_trip(tmp_path):
    g = grid()
    xy = np.array([[0.0, 0.0], [12.5, 3.0], [40.0, -20.0], [-60.0, 50.0]])
    fence = tmp_path / "fence.geojson"
    ring = [[10.699, 59.8995], [10.701, 59.8995], [10.701, 59.9005], [10.699, 59.9005]]
    fence.write_text(json.dumps({"type": "Polygon", "coordinates": [ring + [ring[0]]]}))
    area = load_area(fence)
    files = write_missions({"boat0": xy, "boat1": xy[::-1]}, g, tmp_path, area=area, cruise_speed=1.5)
    assert [p.name for p in files] == ["boat0.plan", "boat0.waypoints", "boat1.plan", "boat1.waypoints"]
    plan = read_plan(tmp_path / "boat0.plan")
    home, wps = read_wpl(tmp_path / "boat0.waypoints")
    for pts in (plan.waypoints, wps):
        lat, lon = np.asarray(pts).T
        x, y = geodesy.geodetic_to_enu(lat, lon, *GEO)
        assert np.allclose(np.column_stack([x, y]), xy, atol=0.001)  # same waypoints, same order, < 1 mm
    assert home == pytest.approx(plan.waypoints[0], abs=1e-9) and plan.cruise_speed == 1.5
    assert len(plan.fence) == 1 and {(round(lo, 6), round(la, 6)) for la, lo in plan.fence[0]} == {tuple(p) for p in ring}
    doc = json.loads((tmp_path / "boat0.plan").read_text())
    assert doc["fileType"] == "Plan" and all(it["command"] == 16 for it in doc["mission"]["items"])
    assert doc["geoFence"]["polygons"][0]["inclusion"] is True


def test_mission_file_errors(tmp_path):
    with pytest.raises(MissionFileError, match=r"waypoints\[1\] must be \[lat, lon\] degrees"):
        write_plan(tmp_path / "x.plan", MissionPlan([(59.9, 10.7), (95.0, 10.7)]))
    bad = tmp_path / "bad.plan"
    bad.write_text(json.dumps({"fileType": "Plan", "mission": {"items": [{"type": "ComplexItem"}]}}))
    with pytest.raises(MissionFileError, match=r"mission.items\[0\].type 'ComplexItem' is not supported"):
        read_plan(bad)
    wpl = tmp_path / "bad.waypoints"
    wpl.write_text(wpl_text([(59.9, 10.7)]).replace("10.700000000", "ten"))
    with pytest.raises(MissionFileError, match="line 2"):
        read_wpl(wpl)
    with pytest.raises(ExportError, match="no geo_origin"):
        samples_geojson(report(), Grid(np.ones((30, 40))))
    rep = report()
    rep["boats"][0]["values"] = [1.0]
    with pytest.raises(ExportError, match=r"boats\[0\] \(boat0\).values has 1 entries, visited has 4"):
        samples_geojson(rep, grid())


def test_paths_figure_has_metric_axes_a_scale_bar_and_a_north_arrow(tmp_path):
    """The one path figure (fleet_mission, mission_recorder, plan_survey): checked on its matplotlib artists."""
    from matplotlib.text import Annotation
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    from asv_sampling.experiments.plots import (
        NORTH_ARROW_GID,
        SCALE_BAR_GID,
        map_figure,
        nice_length,
        save_map,
    )
    from asv_sampling.fleet.report import build_report, plot_report

    g = grid()
    cells = [[0, 0], [0, 1], [1, 1], [2, 1]]
    fig = map_figure(g, [("boat0", cell_centres(g, cells))], "t")
    ax = fig.axes[0]
    assert ax.get_xlim() == (-100.0, 100.0) and ax.get_ylim() == (-75.0, 75.0)  # map metres, not cells
    bars = [a for a in ax.artists if isinstance(a, AnchoredSizeBar) and a.get_gid() == SCALE_BAR_GID]
    assert len(bars) == 1
    label = bars[0].txt_label.get_children()[0].get_text()
    assert label == "20 m" == f"{nice_length(200.0):g} m"  # a round length, at most a fifth of the 200 m width
    arrows = [t for t in ax.texts if isinstance(t, Annotation) and t.get_gid() == NORTH_ARROW_GID]
    assert len(arrows) == 1 and arrows[0].get_text() == "N"
    (head_x, head_y), (tail_x, tail_y) = arrows[0].xy, arrows[0].xyann
    assert head_x == tail_x and head_y > tail_y  # points up: the map frame's +y is north
    line = ax.get_lines()[0]
    assert np.allclose(line.get_xydata(), cell_centres(g, cells))
    assert save_map(fig, tmp_path / "p.png").stat().st_size > 1000
    assert nice_length(7000.0) == 1000.0 and nice_length(12.0) == 2.0
    report = build_report(g, 0.99, [{"name": "boat0", "visited": cells, "sampled_at": [0, 1, 2, 3]}], {})
    files = plot_report(g, report, tmp_path)
    assert [f.name for f in files] == ["paths.png", "rewards.png"] and all(f.stat().st_size > 1000 for f in files)
