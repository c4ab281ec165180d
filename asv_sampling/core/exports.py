"""Survey data out: samples and paths as GeoJSON (RFC 7946), CSV and KML, for QGIS and ground stations.

Why from the report dict and the Grid: ``fleet/report.py`` already holds what each boat sampled (``visited``
cells, ``sampled_at`` times and, when a sensor was wired, ``values`` aligned with ``visited``); the grid
places cells on the Earth through ``geo_origin`` with the bridge's own geodesy, so an exported point is where
the boat was sent. Pure json/csv/xml: no ROS, no GDAL.

RFC 7946: positions are ``[lon, lat]`` WGS-84 degrees, no ``crs`` member, LineStrings have >= 2 positions.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

import numpy as np

from .geodesy import enu_to_geodetic
from .grid import Grid

CSV_COLUMNS = ("boat", "index", "sample", "t", "row", "col", "x", "y", "lat", "lon", "prior_score", "value")
COORD_DECIMALS = 8  # ~1 mm of latitude


class ExportError(ValueError):
    """Data that cannot be exported as asked; the message names the field and value."""


def _require_geo(grid: Grid) -> tuple[float, float]:
    if grid.geo_origin is None:
        raise ExportError(
            f"{grid.source}: the grid has no geo_origin, so samples cannot be placed in latitude/longitude "
            "(load the scoremap with geo_origin=[lat, lon] or from a georeferenced raster)"
        )
    return grid.geo_origin


def to_lat_lon(grid: Grid, xy: np.ndarray) -> np.ndarray:
    """(N, 2) map-frame [x, y] metres -> (N, 2) [lat, lon] degrees through the grid's ``geo_origin``."""
    lat0, lon0 = _require_geo(grid)
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if not len(pts):
        return np.zeros((0, 2))
    lat, lon = enu_to_geodetic(pts[:, 0], pts[:, 1], lat0, lon0)
    return np.column_stack([np.atleast_1d(lat), np.atleast_1d(lon)])


def cell_centres(grid: Grid, cells: Sequence[Sequence[int]]) -> np.ndarray:
    """(N, 2) map-frame centres of ``cells`` ((row, col) pairs)."""
    return np.array([grid.cell_center((int(r), int(c))) for r, c in cells], dtype=np.float64).reshape(-1, 2)


def _value(v: Any, where: str) -> float | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating) or not math.isfinite(v):
        raise ExportError(f"report: {where} must be a finite number or null, got {v!r}")
    return float(v)


def sample_records(report: Mapping[str, Any], grid: Grid) -> list[dict[str, Any]]:
    """One record per sample, boats in index order, samples in order (the columns of :data:`CSV_COLUMNS`)."""
    _require_geo(grid)
    boats = report.get("boats")
    if not isinstance(boats, list):
        raise ExportError(f"report: field boats must be a list, got {type(boats).__name__}")
    out: list[dict[str, Any]] = []
    for i, b in enumerate(boats):
        name = str(b.get("name", f"boat{i}"))
        visited = b.get("visited", [])
        times = b.get("sampled_at", [])
        values = b.get("values")
        if values is not None and len(values) != len(visited):
            raise ExportError(
                f"report: boats[{i}] ({name}).values has {len(values)} entries, visited has {len(visited)}"
            )
        for k, cell in enumerate(visited):
            if len(cell) != 2:
                raise ExportError(f"report: boats[{i}].visited[{k}] must be [row, col], got {cell!r}")
            r, c = int(cell[0]), int(cell[1])
            if not grid.in_bounds((r, c)):
                raise ExportError(f"report: boats[{i}].visited[{k}] = {[r, c]} is outside the {grid.shape} grid")
            x, y = grid.cell_center((r, c))
            lat, lon = to_lat_lon(grid, np.array([[x, y]]))[0]
            out.append({
                "boat": name, "index": int(b.get("index", i)), "sample": k,
                "t": _value(times[k], f"boats[{i}].sampled_at[{k}]") if k < len(times) else None,
                "row": r, "col": c, "x": float(x), "y": float(y),
                "lat": round(float(lat), COORD_DECIMALS), "lon": round(float(lon), COORD_DECIMALS),
                "prior_score": float(grid.scores[r, c]),
                "value": _value(values[k], f"boats[{i}].values[{k}]") if values is not None else None,
            })
    return out


def samples_geojson(report: Mapping[str, Any], grid: Grid) -> dict[str, Any]:
    """A FeatureCollection of Points, one per sample; properties boat, t, cell, prior_score, value, ..."""
    feats = []
    for rec in sample_records(report, grid):
        props = {
            "boat": rec["boat"], "boat_index": rec["index"], "sample": rec["sample"], "t": rec["t"],
            "cell": [rec["row"], rec["col"]], "x": rec["x"], "y": rec["y"], "prior_score": rec["prior_score"],
            "value": rec["value"],
        }
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [rec["lon"], rec["lat"]]},
                      "properties": props})
    return {"type": "FeatureCollection", "features": feats}


def samples_csv(report: Mapping[str, Any], grid: Grid) -> str:
    """CSV text with a header row; empty cells where t or value is unknown."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    for rec in sample_records(report, grid):
        w.writerow({k: ("" if rec[k] is None else rec[k]) for k in CSV_COLUMNS})
    return buf.getvalue()


def report_paths(report: Mapping[str, Any], grid: Grid) -> dict[str, np.ndarray]:
    """Each boat's sampled cells as a map-frame polyline (cell centres), keyed by boat name."""
    return {str(b.get("name", f"boat{i}")): cell_centres(grid, b.get("visited", []))
            for i, b in enumerate(report.get("boats", []))}


def paths_geojson(paths: Mapping[str, np.ndarray], grid: Grid) -> dict[str, Any]:
    """One LineString per boat (map-frame polylines in); a one-point path becomes a Point."""
    feats = []
    for k, (name, xy) in enumerate(paths.items()):
        ll = to_lat_lon(grid, xy)
        if not len(ll):
            continue
        coords = [[round(float(lon), COORD_DECIMALS), round(float(lat), COORD_DECIMALS)] for lat, lon in ll]
        geom = {"type": "LineString", "coordinates": coords} if len(coords) >= 2 else {"type": "Point", "coordinates": coords[0]}
        feats.append({"type": "Feature", "geometry": geom,
                      "properties": {"boat": name, "boat_index": k, "waypoints": len(coords)}})
    return {"type": "FeatureCollection", "features": feats}


def paths_kml(paths: Mapping[str, np.ndarray], grid: Grid, *, name: str = "asv_sampling paths") -> str:
    """KML 2.2 document: one Placemark/LineString per boat, altitude clamped to the ground (sea surface)."""
    marks = []
    for boat, xy in paths.items():
        ll = to_lat_lon(grid, xy)
        if len(ll) < 2:
            continue
        coords = " ".join(f"{lon:.{COORD_DECIMALS}f},{lat:.{COORD_DECIMALS}f},0" for lat, lon in ll)
        marks.append(
            f"  <Placemark><name>{escape(boat)}</name><LineString><tessellate>1</tessellate>"
            f"<altitudeMode>clampToGround</altitudeMode><coordinates>{coords}</coordinates></LineString></Placemark>"
        )
    body = "\n".join(marks)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2">\n<Document>\n'
        f"  <name>{escape(name)}</name>\n{body}\n</Document>\n</kml>\n"
    )


def read_kml_paths(text: str) -> dict[str, list[tuple[float, float]]]:
    """(lat, lon) lists per Placemark name from :func:`paths_kml` output (for round-trip checks and tools)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ExportError(f"not valid KML ({exc})") from None
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    out: dict[str, list[tuple[float, float]]] = {}
    for pm in root.iterfind(".//k:Placemark", ns):
        nm = pm.findtext("k:name", default="", namespaces=ns)
        coords = pm.findtext(".//k:coordinates", default="", namespaces=ns)
        out[nm] = [(float(t.split(",")[1]), float(t.split(",")[0])) for t in coords.split()]
    return out


def write_exports(
    report: Mapping[str, Any], grid: Grid, out_dir: str | Path, *, paths: Mapping[str, np.ndarray] | None = None
) -> list[Path]:
    """samples.geojson, samples.csv, paths.geojson, paths.kml in ``out_dir``; ``paths`` default to the samples'."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    polylines = report_paths(report, grid) if paths is None else paths
    files = {
        "samples.geojson": json.dumps(samples_geojson(report, grid), indent=1) + "\n",
        "samples.csv": samples_csv(report, grid),
        "paths.geojson": json.dumps(paths_geojson(polylines, grid), indent=1) + "\n",
        "paths.kml": paths_kml(polylines, grid),
    }
    written = []
    for fname, text in files.items():
        p = out / fname
        tmp = p.with_name(p.name + ".tmp")
        tmp.write_text(text)
        tmp.replace(p)
        written.append(p)
    return written


def write_missions(
    paths: Mapping[str, np.ndarray],
    grid: Grid,
    out_dir: str | Path,
    *,
    area: Any = None,
    cruise_speed: float | None = None,
) -> list[Path]:
    """Per boat ``<boat>.plan`` (QGroundControl, with the area's geofence) and ``<boat>.waypoints`` (WPL 110).

    Home is each path's first waypoint (the boat's start cell). ``area`` is a ``core.areas.SurveyArea``.
    """
    from .missionfiles import FenceCircle, MissionPlan, write_plan, write_wpl

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fence = area.fence_rings() if area is not None else []
    keep = area.keep_out_rings() if area is not None else []
    circles = [FenceCircle(*c) for c in area.circles] if area is not None else []
    written = []
    for boat, xy in paths.items():
        ll = [(float(a), float(b)) for a, b in to_lat_lon(grid, xy)]
        if not ll:
            raise ExportError(f"path of {boat} is empty: nothing to fly")
        plan = MissionPlan(ll, ll[0], fence, keep, circles, cruise_speed)
        write_plan(out / f"{boat}.plan", plan)
        write_wpl(out / f"{boat}.waypoints", ll, ll[0])
        written += [out / f"{boat}.plan", out / f"{boat}.waypoints"]
    return written
