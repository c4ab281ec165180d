"""Ground-station mission files: QGroundControl ``.plan`` (JSON) and MAVLink WPL 110 text, both ways.

Why here (core, pure json/text): the planners' offline paths leave as files a ground station opens, and the
survey area comes *in* from the same files (a ``.plan``'s geofence), so one module reads and writes both.
Positions are WGS-84 (lat, lon) degrees; boats sail at altitude 0 (MAV_FRAME_GLOBAL_RELATIVE_ALT).

Formats:
- ``.plan``: QGroundControl's plan JSON (``fileType: "Plan"``, ``version 1``): ``mission.items`` are
  ``SimpleItem`` with ``command`` 16 (MAV_CMD_NAV_WAYPOINT), ``frame`` 3 and ``params`` [hold, accept radius,
  pass radius, yaw, lat, lon, alt]; ``geoFence.polygons`` hold ``{"polygon": [[lat, lon], ...], "inclusion":
  bool}`` and ``geoFence.circles`` ``{"circle": {"center": [lat, lon], "radius": m}, "inclusion": bool}``.
- WPL 110 (``QGC WPL 110`` header, what ArduPilot's Mission Planner and MAVProxy ``wp load`` read): one
  tab-separated line per item ``index current frame command p1 p2 p3 p4 lat lon alt autocontinue``;
  item 0 is the home position (frame 0, as ArduPilot stores it).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_SURFACE_BOAT = 11
WPL_HEADER = "QGC WPL 110"

LatLon = tuple[float, float]


class MissionFileError(ValueError):
    """A mission file cannot be written or read; the message names the file, field and value."""


@dataclass(frozen=True)
class FenceCircle:
    lat: float
    lon: float
    radius: float
    inclusion: bool


@dataclass(frozen=True)
class MissionPlan:
    """What a ground station holds for one vehicle: waypoints in order, home, and the geofence."""

    waypoints: list[LatLon]
    home: LatLon | None = None
    fence: list[list[LatLon]] = field(default_factory=list)  # inclusion polygons (the boat stays inside)
    keep_out: list[list[LatLon]] = field(default_factory=list)  # exclusion polygons
    circles: list[FenceCircle] = field(default_factory=list)
    cruise_speed: float | None = None


def finite_number(v: Any) -> bool:
    """A JSON number that is a finite float (bools refused; an integer beyond float64 is not finite)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:  # int too large to convert to float
        return False


def _short(value: Any, limit: int = 80) -> str:
    """``repr`` cut to ``limit`` characters: a file's junk value goes into one readable error line."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def load_json(path: Path, error: type[ValueError], what: str) -> Any:
    """The JSON document of ``path``, or ``error`` naming the file (bad UTF-8 or JSON, a 4300+-digit number,
    nesting deeper than Python's stack); shared by every JSON-file reader of the core (.plan, GeoJSON)."""
    src = str(path)
    if not path.is_file():
        raise error(f"{src}: {what} file does not exist")
    try:
        return json.loads(path.read_bytes())
    except (ValueError, RecursionError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise error(f"{src}: not valid JSON ({str(exc)[:160]})") from None


def _latlon(value: Any, src: str, name: str) -> LatLon:
    if not isinstance(value, list | tuple) or len(value) < 2:
        raise MissionFileError(f"{src}: {name} must be [lat, lon], got {_short(value)}")
    lat, lon = value[0], value[1]
    for v in (lat, lon):
        if not finite_number(v):
            raise MissionFileError(f"{src}: {name} must be finite numbers [lat, lon], got {_short(value)}")
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise MissionFileError(f"{src}: {name} must be [lat, lon] degrees, got {_short(value)}")
    return (float(lat), float(lon))


def _check_points(points: Sequence[Sequence[float]], name: str, src: str) -> list[LatLon]:
    return [_latlon(list(p), src, f"{name}[{i}]") for i, p in enumerate(points)]


# ---------------------------------------------------------------------------------------------------------
# QGroundControl .plan
# ---------------------------------------------------------------------------------------------------------


def plan_document(plan: MissionPlan, *, source: str = "<plan>") -> dict[str, Any]:
    """The ``.plan`` JSON document for ``plan`` (validated: lat/lon in range, polygons of >= 3 vertices)."""
    wps = _check_points(plan.waypoints, "waypoints", source)
    if not wps:
        raise MissionFileError(f"{source}: a mission needs at least one waypoint")
    home = _latlon(list(plan.home), source, "home") if plan.home is not None else wps[0]
    items = [
        {
            "autoContinue": True, "command": MAV_CMD_NAV_WAYPOINT, "doJumpId": i + 1, "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
            "params": [0, 0, 0, None, lat, lon, 0], "type": "SimpleItem", "AltitudeMode": 1, "Altitude": 0,
        }
        for i, (lat, lon) in enumerate(wps)
    ]
    polygons = []
    for name, group, inclusion in (("fence", plan.fence, True), ("keep_out", plan.keep_out, False)):
        for k, poly in enumerate(group):
            pts = _check_points(poly, f"{name}[{k}]", source)
            if len(pts) < 3:
                raise MissionFileError(f"{source}: {name}[{k}] needs at least 3 vertices, got {len(pts)}")
            polygons.append({"inclusion": inclusion, "polygon": [list(p) for p in pts], "version": 1})
    circles = [
        {"circle": {"center": [c.lat, c.lon], "radius": c.radius}, "inclusion": c.inclusion, "version": 1}
        for c in plan.circles
    ]
    speed = plan.cruise_speed if plan.cruise_speed is not None else 2.0
    return {
        "fileType": "Plan",
        "geoFence": {"circles": circles, "polygons": polygons, "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": speed, "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA, "globalPlanAltitudeMode": 1,
            "hoverSpeed": speed, "items": items, "plannedHomePosition": [home[0], home[1], 0],
            "vehicleType": MAV_TYPE_SURFACE_BOAT, "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_plan(path: str | Path, plan: MissionPlan) -> None:
    """Write a QGroundControl ``.plan`` file."""
    doc = plan_document(plan, source=str(path))
    Path(path).write_text(json.dumps(doc, indent=2) + "\n")


def _field(doc: Any, key: str, kind: type | tuple[type, ...], src: str, where: str) -> Any:
    if not isinstance(doc, dict) or key not in doc:
        raise MissionFileError(f"{src}: missing field {where}{key}")
    value = doc[key]
    if not isinstance(value, kind):
        raise MissionFileError(f"{src}: field {where}{key} must be {getattr(kind, '__name__', kind)}, got {_short(value)}")
    return value


def _optional_list(doc: dict, key: str, src: str, where: str) -> list:
    """``doc[key]`` when it is a list, [] when absent; anything else is named."""
    return _field(doc, key, list, src, where) if key in doc else []


def read_plan(path: str | Path) -> MissionPlan:
    """Parse a ``.plan``: waypoints (MAV_CMD_NAV_WAYPOINT items, complex items refused), home, geofence."""
    p = Path(path)
    src = str(p)
    doc = load_json(p, MissionFileError, "plan")
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        got = doc.get("fileType") if isinstance(doc, dict) else type(doc).__name__
        raise MissionFileError(f"{src}: field fileType must be 'Plan' (a QGroundControl plan), got {_short(got)}")
    waypoints: list[LatLon] = []
    home = None
    speed = None
    if "mission" in doc:
        mission = _field(doc, "mission", dict, src, "")
        items = _field(mission, "items", list, src, "mission.")
        for i, item in enumerate(items):
            where = f"mission.items[{i}]."
            kind = _field(item, "type", str, src, where)
            if kind != "SimpleItem":
                raise MissionFileError(f"{src}: {where}type {_short(kind)} is not supported (only SimpleItem waypoints)")
            cmd = _field(item, "command", int, src, where)
            if cmd != MAV_CMD_NAV_WAYPOINT:
                continue  # speed changes, loiters etc. carry no survey waypoint
            params = _field(item, "params", list, src, where)
            if len(params) != 7:
                raise MissionFileError(f"{src}: {where}params must have 7 entries, got {len(params)}")
            waypoints.append(_latlon(params[4:6], src, f"{where}params[4:6]"))
        if "plannedHomePosition" in mission:
            home = _latlon(mission["plannedHomePosition"], src, "mission.plannedHomePosition")
        if "cruiseSpeed" in mission and finite_number(mission["cruiseSpeed"]):
            speed = float(mission["cruiseSpeed"])
    fence: list[list[LatLon]] = []
    keep_out: list[list[LatLon]] = []
    circles: list[FenceCircle] = []
    if "geoFence" in doc:
        gf = _field(doc, "geoFence", dict, src, "")
        for k, entry in enumerate(_optional_list(gf, "polygons", src, "geoFence.")):
            where = f"geoFence.polygons[{k}]."
            inclusion = _field(entry, "inclusion", bool, src, where)
            pts = _field(entry, "polygon", list, src, where)
            poly = [_latlon(v, src, f"{where}polygon[{j}]") for j, v in enumerate(pts)]
            if len(poly) < 3:
                raise MissionFileError(f"{src}: {where}polygon needs at least 3 vertices, got {len(poly)}")
            (fence if inclusion else keep_out).append(poly)
        for k, entry in enumerate(_optional_list(gf, "circles", src, "geoFence.")):
            where = f"geoFence.circles[{k}]."
            inclusion = _field(entry, "inclusion", bool, src, where)
            circle = _field(entry, "circle", dict, src, where)
            lat, lon = _latlon(_field(circle, "center", list, src, where + "circle."), src, where + "circle.center")
            radius = circle.get("radius")
            if not (finite_number(radius) and radius > 0):
                raise MissionFileError(f"{src}: {where}circle.radius must be > 0 metres, got {_short(radius)}")
            circles.append(FenceCircle(lat, lon, float(radius), inclusion))
    return MissionPlan(waypoints, home, fence, keep_out, circles, speed)


# ---------------------------------------------------------------------------------------------------------
# MAVLink WPL 110
# ---------------------------------------------------------------------------------------------------------


def wpl_text(waypoints: Sequence[LatLon], home: LatLon | None = None, *, source: str = "<wpl>") -> str:
    """WPL 110 text: item 0 = home (defaults to the first waypoint), then one MAV_CMD_NAV_WAYPOINT each."""
    wps = _check_points(waypoints, "waypoints", source)
    if not wps:
        raise MissionFileError(f"{source}: a mission needs at least one waypoint")
    h = _latlon(list(home), source, "home") if home is not None else wps[0]
    lines = [WPL_HEADER, f"0\t1\t{MAV_FRAME_GLOBAL}\t{MAV_CMD_NAV_WAYPOINT}\t0\t0\t0\t0\t{h[0]:.9f}\t{h[1]:.9f}\t0\t1"]
    for i, (lat, lon) in enumerate(wps, start=1):
        lines.append(
            f"{i}\t0\t{MAV_FRAME_GLOBAL_RELATIVE_ALT}\t{MAV_CMD_NAV_WAYPOINT}\t0\t0\t0\t0\t{lat:.9f}\t{lon:.9f}\t0\t1"
        )
    return "\n".join(lines) + "\n"


def write_wpl(path: str | Path, waypoints: Sequence[LatLon], home: LatLon | None = None) -> None:
    Path(path).write_text(wpl_text(waypoints, home, source=str(path)))


def read_wpl(path: str | Path) -> tuple[LatLon | None, list[LatLon]]:
    """(home, waypoints) from a WPL 110 file; non-waypoint commands are skipped, bad lines named."""
    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise MissionFileError(f"{src}: waypoint file does not exist")
    try:
        lines = p.read_text().splitlines()
    except UnicodeDecodeError as exc:
        raise MissionFileError(f"{src}: not a text file ({exc})") from None
    if not lines or lines[0].strip() != WPL_HEADER:
        raise MissionFileError(f"{src}: line 1 must be {WPL_HEADER!r}, got {(lines[0] if lines else '')[:40]!r}")
    home = None
    waypoints: list[LatLon] = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cols = line.split("\t") if "\t" in line else line.split()
        if len(cols) != 12:
            raise MissionFileError(f"{src}: line {n} must have 12 fields, got {len(cols)}: {line[:60]!r}")
        try:
            index, cmd = int(cols[0]), int(cols[3])
            lat, lon = float(cols[8]), float(cols[9])
        except ValueError:
            raise MissionFileError(f"{src}: line {n}: index/command must be integers, lat/lon numbers: {line[:60]!r}") from None
        point = _latlon([lat, lon], src, f"line {n} lat/lon")
        if index == 0:
            home = point
        elif cmd == MAV_CMD_NAV_WAYPOINT:
            waypoints.append(point)
    return home, waypoints
