"""plan_survey: a UTM GeoTIFF + fence -> per-boat .plan/WPL missions inside the fence, GIS files; --help without ROS."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from asv_sampling.cli.plan_survey import main
from asv_sampling.core.fields import demo_bay
from asv_sampling.core.geodesy import enu_to_geodetic
from asv_sampling.core.missionfiles import read_plan, read_wpl
from asv_sampling.core.scoremaps.geotiff import save_geotiff


def test_help_needs_no_ros():
    code = ("import sys; from asv_sampling.cli import plan_survey\n"
            "try:\n    plan_survey.main(['--help'])\nexcept SystemExit as e:\n    assert e.code == 0\n"
            "assert 'rclpy' not in sys.modules and 'rasterio' not in sys.modules, sorted(sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "--fence" in out.stdout and "--smooth" in out.stdout


def _fence(tmp_path):
    bay = demo_bay()
    # a quadrilateral over the bay's western two thirds, crossing the island (map metres -> lon/lat)
    corners = [(10.0, 10.0), (140.0, 20.0), (130.0, 185.0), (15.0, 170.0)]
    ring = [list(enu_to_geodetic(x, y, *bay.geo_origin))[::-1] for x, y in corners]
    path = tmp_path / "fence.geojson"
    path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring + [ring[0]]]}))
    return path, Polygon([(lon, lat) for lon, lat in ring])


def test_geotiff_with_fence_to_missions(tmp_path, capsys):
    tif = tmp_path / "bay_utm.tif"
    save_geotiff(demo_bay(), tif)
    fence, poly = _fence(tmp_path)
    out = tmp_path / "out"
    rc = main([str(tif), "--out", str(out), "--cell-size", "5", "--fence", str(fence), "--boats", "3",
               "--horizon", "40", "--method", "darp", "--starts", "corners"])
    assert rc == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["boat0.plan", "boat0.waypoints", "boat1.plan", "boat1.waypoints", "boat2.plan",
                            "boat2.waypoints", "paths.geojson", "paths.kml", "paths.png", "samples.csv",
                            "samples.geojson", "plan.json"])
    summary = json.loads((out / "plan.json").read_text())
    assert summary["discounted_reward"] > 0
    shapely.prepare(poly)
    for b in summary["boats"]:
        plan = read_plan(out / f"{b['name']}.plan")
        _, wpl = read_wpl(out / f"{b['name']}.waypoints")
        want = np.asarray(b["waypoints_latlon"])
        assert np.allclose(np.asarray(plan.waypoints), want, atol=1e-9)
        assert np.allclose(np.asarray(wpl), want, atol=1e-8)
        assert all(poly.contains(Point(lon, lat)) for lat, lon in plan.waypoints)  # every waypoint in the fence
        assert len(plan.fence) == 1
    samples = json.loads((out / "samples.geojson").read_text())["features"]
    assert len(samples) == sum(len(b["cells"]) for b in summary["boats"])


def test_smoothed_plan_and_errors(tmp_path, capsys):
    np.save(tmp_path / "f.npy", np.ones((20, 20)))
    out = tmp_path / "o"
    assert main([str(tmp_path / "f.npy"), "--out", str(out), "--resolution", "5", "--geo-origin", "59.9", "10.7",
                 "--smooth", "--max-waypoints", "8", "--method", "lawnmower", "--boats", "2", "--horizon", "60"]) == 0
    for b in ("boat0", "boat1"):
        assert 2 <= len(read_plan(out / f"{b}.plan").waypoints) <= 8
    capsys.readouterr()
    assert main([str(tmp_path / "f.npy"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no geo_origin" in err
    assert main([str(tmp_path / "f.npy"), "--out", str(out), "--geo-origin", "59.9", "10.7", "--fence",
                 str(tmp_path / "none.geojson")]) == 2
    assert "none.geojson: area file does not exist" in capsys.readouterr().err
