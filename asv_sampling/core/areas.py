"""Survey area and keep-out zones as polygons -> the grid's navigability mask.

Why polygons: a field team draws the area in QGIS or a ground station, not as a pixel mask. A fence (the
inclusion polygons: a boat stays inside their union) and keep-out polygons (piers, moorings, swimming zones)
come from GeoJSON (RFC 7946, lon/lat), KML, or the geofence of a QGroundControl ``.plan``; they are kept in
WGS-84 and projected with pyproj into the grid's map frame, the tangent plane at ``geo_origin`` that the bridge
uses (``scoremaps.geotiff.tangent_plane_crs``). A cell is inside when its *centre* is (shapely's
``contains_xy``), the rule the planner's cell-centre waypoints need: the boat is sent to the centre.

Roles in one file: every polygon of a ``fence=`` file is a fence, of a ``keep_out=`` file a keep-out zone,
except where the file says otherwise: a GeoJSON feature with ``properties.inclusion: false`` (QGC's word) or
``properties.role: "keep_out"``, a KML placemark named ``keep_out...``, a ``.plan`` polygon's ``inclusion``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .grid import Grid, GridError
from .missionfiles import MissionFileError, finite_number, load_json, read_plan

AREA_EXTENSIONS = (".geojson", ".json", ".kml", ".plan")
_MAX_NESTING = 8  # GeometryCollections inside GeometryCollections


class AreaError(GridError):
    """A fence or keep-out file is unusable; the message names the file, field and value."""


@dataclass(frozen=True)
class SurveyArea:
    """Fence (union of inclusion polygons; None = the whole raster) and keep-out polygons, lon/lat WGS-84.

    ``circles`` are QGC geofence circles (lat, lon, radius m, inclusion), built as discs in the map frame.
    """

    fence: Any = None  # shapely Polygon / MultiPolygon in (lon, lat)
    keep_out: tuple[Any, ...] = ()
    circles: tuple[tuple[float, float, float, bool], ...] = ()
    source: str = "<area>"

    def fence_rings(self) -> list[list[tuple[float, float]]]:
        """The fence's exterior rings as (lat, lon) lists (for a ``.plan`` or an autopilot fence upload)."""
        if self.fence is None:
            return []
        polys = getattr(self.fence, "geoms", [self.fence])
        return [[(lat, lon) for lon, lat in list(p.exterior.coords)[:-1]] for p in polys]

    def keep_out_rings(self) -> list[list[tuple[float, float]]]:
        return [[(lat, lon) for lon, lat in list(p.exterior.coords)[:-1]] for p in self.keep_out]


# ---------------------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------------------


def _polygon(rings: Sequence[Sequence[Sequence[float]]], src: str, where: str) -> Any:
    """A shapely polygon from (lon, lat) rings, checked: >= 3 vertices, coordinates in range, valid."""
    from shapely.geometry import Polygon
    from shapely.validation import explain_validity

    if not isinstance(rings, list | tuple) or not rings:
        raise AreaError(f"{src}: {where} must be a list of linear rings, got {str(rings)[:60]!r}")
    clean = []
    for k, ring in enumerate(rings):
        pts = []
        if not isinstance(ring, list | tuple):
            raise AreaError(f"{src}: {where}[{k}] must be a list of [lon, lat] positions, got {str(ring)[:60]!r}")
        for j, pos in enumerate(ring):
            if not isinstance(pos, list | tuple) or len(pos) < 2 or not all(finite_number(v) for v in pos[:2]):
                raise AreaError(f"{src}: {where}[{k}][{j}] must be [lon, lat] numbers, got {str(pos)[:60]!r}")
            lon, lat = float(pos[0]), float(pos[1])
            if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
                raise AreaError(f"{src}: {where}[{k}][{j}] = {list(pos)!r} is not [lon, lat] degrees")
            pts.append((lon, lat))
        if len({p for p in pts}) < 3:
            raise AreaError(f"{src}: {where}[{k}] needs at least 3 distinct vertices, got {len(set(pts))}")
        clean.append(pts)
    poly = Polygon(clean[0], clean[1:])
    if not poly.is_valid:
        raise AreaError(f"{src}: {where} is not a valid polygon ({explain_validity(poly)})")
    return poly


def _geojson_polygons(doc: Any, src: str) -> list[tuple[Any, bool | None]]:
    """(polygon, inclusion or None = the file's role) for every Polygon/MultiPolygon in a GeoJSON object."""
    out: list[tuple[Any, bool | None]] = []

    def members(g: dict, key: str, where: str) -> list:
        value = g.get(key)
        if not isinstance(value, list):
            raise AreaError(f"{src}: {where}.{key} must be a list, got {str(value)[:60]!r}")
        return value

    def geometry(g: Any, role: bool | None, where: str, depth: int = 0) -> None:
        if not isinstance(g, dict) or "type" not in g:
            raise AreaError(f"{src}: {where} is not a GeoJSON geometry object")
        t = g["type"]
        if t == "Polygon":
            out.append((_polygon(g.get("coordinates"), src, where + ".coordinates"), role))
        elif t == "MultiPolygon":
            for k, rings in enumerate(members(g, "coordinates", where)):
                out.append((_polygon(rings, src, f"{where}.coordinates[{k}]"), role))
        elif t == "GeometryCollection":
            if depth >= _MAX_NESTING:  # RFC 7946 3.1.8: nested collections SHOULD be avoided
                raise AreaError(f"{src}: {where} nests GeometryCollections deeper than {_MAX_NESTING}")
            for k, sub in enumerate(members(g, "geometries", where)):
                geometry(sub, role, f"{where}.geometries[{k}]", depth + 1)
        else:
            raise AreaError(f"{src}: {where}.type {str(t)[:40]!r} is not an area (Polygon or MultiPolygon)")

    def feature(f: Any, where: str) -> None:
        if not isinstance(f, dict) or f.get("type") != "Feature":
            raise AreaError(f"{src}: {where} is not a GeoJSON Feature")
        props = f.get("properties") or {}
        role: bool | None = None
        if isinstance(props, dict):
            if isinstance(props.get("inclusion"), bool):
                role = props["inclusion"]
            if props.get("role") in ("fence", "keep_out"):
                role = props["role"] == "fence"
        if f.get("geometry") is not None:
            geometry(f["geometry"], role, where + ".geometry")

    if not isinstance(doc, dict):
        raise AreaError(f"{src}: GeoJSON must be an object, got {type(doc).__name__}")
    if doc.get("type") == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list):
            raise AreaError(f"{src}: field features must be a list")
        for k, f in enumerate(feats):
            feature(f, f"features[{k}]")
    elif doc.get("type") == "Feature":
        feature(doc, "feature")
    else:
        geometry(doc, None, "geometry")
    return out


def _kml_polygons(path: Path, src: str) -> list[tuple[Any, bool | None]]:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise AreaError(f"{src}: not valid KML/XML ({exc})") from None

    def local(tag: str) -> str:
        return tag.rsplit("}", 1)[-1]

    def coords(el: Any, where: str) -> list[list[float]]:
        text = next((c.text for c in el.iter() if local(c.tag) == "coordinates"), None)
        if not text or not text.strip():
            raise AreaError(f"{src}: {where} has no <coordinates>")
        pts = []
        for tok in text.split():
            try:
                pts.append([float(v) for v in tok.split(",")[:2]])
            except ValueError:
                raise AreaError(f"{src}: {where}: coordinate {tok!r} is not lon,lat[,alt]") from None
        return pts

    out: list[tuple[Any, bool | None]] = []
    placemarks = [el for el in root.iter() if local(el.tag) == "Placemark"] or [root]
    for k, pm in enumerate(placemarks):
        name = next((c.text or "" for c in pm if local(c.tag) == "name"), "")
        role = False if name.strip().lower().replace("-", "_").replace(" ", "_").startswith("keep_out") else None
        for j, poly in enumerate(el for el in pm.iter() if local(el.tag) == "Polygon"):
            where = f"Placemark[{k}] {name!r} Polygon[{j}]"
            rings = []
            for part in poly:
                if local(part.tag) in ("outerBoundaryIs", "innerBoundaryIs"):
                    rings.append((local(part.tag) == "outerBoundaryIs", coords(part, where)))
            outer = [r for is_outer, r in rings if is_outer]
            if len(outer) != 1:
                raise AreaError(f"{src}: {where} must have one outerBoundaryIs, got {len(outer)}")
            out.append((_polygon(outer + [r for is_outer, r in rings if not is_outer], src, where), role))
    return out


def read_polygons(path: str | Path) -> tuple[list[tuple[Any, bool | None]], list[tuple[float, float, float, bool]]]:
    """(polygon, inclusion-or-None) pairs and QGC circles from a GeoJSON, KML or ``.plan`` file."""
    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise AreaError(f"{src}: area file does not exist")
    suffix = p.suffix.lower()
    if suffix == ".plan":
        try:
            plan = read_plan(p)
        except MissionFileError as exc:
            raise AreaError(str(exc)) from None
        polys: list[tuple[Any, bool | None]] = []
        for group, inclusion in ((plan.fence, True), (plan.keep_out, False)):
            for k, ring in enumerate(group):
                polys.append((_polygon([[(lon, lat) for lat, lon in ring]], src, f"geoFence.polygons[{k}]"), inclusion))
        return polys, [(c.lat, c.lon, c.radius, c.inclusion) for c in plan.circles]
    if suffix == ".kml":
        return _kml_polygons(p, src), []
    if suffix in (".geojson", ".json"):
        return _geojson_polygons(load_json(p, AreaError, "area"), src), []
    raise AreaError(f"{src}: unknown area file extension {suffix!r}; known: {', '.join(AREA_EXTENSIONS)}")


def load_area(fence: str | Path | None = None, keep_out: str | Path | Iterable[str | Path] | None = None) -> SurveyArea:
    """A :class:`SurveyArea` from a fence file and keep-out file(s) (see the module docstring for roles)."""
    from shapely import union_all

    fences: list[Any] = []
    zones: list[Any] = []
    circles: list[tuple[float, float, float, bool]] = []
    sources = []
    if fence is not None:
        polys, circ = read_polygons(fence)
        sources.append(str(fence))
        if not polys and not any(c[3] for c in circ):
            raise AreaError(f"{fence}: holds no fence polygon")
        for poly, role in polys:
            (fences if role in (None, True) else zones).append(poly)
        circles += circ
    keep_files = [keep_out] if isinstance(keep_out, str | Path) else list(keep_out or [])
    for kf in keep_files:
        polys, circ = read_polygons(kf)
        sources.append(str(kf))
        for poly, role in polys:
            (fences if role is True else zones).append(poly)
        circles += [(la, lo, r, False if inc is None else inc) for la, lo, r, inc in circ]
    fence_geom = union_all(fences) if fences else None
    return SurveyArea(fence_geom, tuple(zones), tuple(circles), " + ".join(sources) or "<area>")


# ---------------------------------------------------------------------------------------------------------
# projecting and rasterising
# ---------------------------------------------------------------------------------------------------------


def to_map_frame(geom: Any, geo_origin: tuple[float, float]) -> Any:
    """A lon/lat shapely geometry in the map frame (metres east/north of ``geo_origin``), via pyproj."""
    import shapely
    from pyproj import Transformer

    from .geodesy import tangent_plane_crs

    t = Transformer.from_crs("EPSG:4326", tangent_plane_crs(*geo_origin), always_xy=True)
    return shapely.transform(geom, lambda xy: np.column_stack(t.transform(xy[:, 0], xy[:, 1])))


def _circles_in_map(circles: Sequence[tuple[float, float, float, bool]], geo_origin: tuple[float, float], inclusion: bool) -> list[Any]:
    from shapely.geometry import Point

    out = []
    for lat, lon, radius, inc in circles:
        if inc == inclusion:
            centre = to_map_frame(Point(lon, lat), geo_origin)
            out.append(centre.buffer(radius, quad_segs=32))
    return out


class MapArea:
    """A :class:`SurveyArea` projected once into the map frame at ``geo_origin``: the one inside/outside rule.

    Why: the grid's navigability mask (:func:`area_mask`, cell centres) and the autopilot bridge's waypoint fence
    (:meth:`violation`, one target) must agree on what is inside; both ask this class.
    """

    def __init__(self, area: SurveyArea, geo_origin: tuple[float, float]) -> None:
        import shapely
        from shapely import union_all

        self.area = area
        inside = ([to_map_frame(area.fence, geo_origin)] if area.fence is not None else [])
        inside += _circles_in_map(area.circles, geo_origin, True)
        outside = [to_map_frame(z, geo_origin) for z in area.keep_out]
        outside += _circles_in_map(area.circles, geo_origin, False)
        self.inside = union_all(inside) if inside else None
        self.outside = union_all(outside) if outside else None
        for geom in (self.inside, self.outside):
            if geom is not None:
                shapely.prepare(geom)

    def contains(self, x: Any, y: Any) -> np.ndarray:
        """Map points (arrays) inside the fence and outside every keep-out zone."""
        import shapely

        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        mask = shapely.contains_xy(self.inside, x, y) if self.inside is not None else np.ones(x.shape, bool)
        if self.outside is not None:
            mask &= ~shapely.contains_xy(self.outside, x, y)
        return np.asarray(mask)

    def violation(self, x: float, y: float) -> str | None:
        """Why map point (x, y) is outside the area (None: inside), naming the area's file."""
        import shapely

        if self.inside is not None and not shapely.contains_xy(self.inside, x, y):
            return f"outside the fence polygon of {self.area.source}"
        if self.outside is not None and shapely.contains_xy(self.outside, x, y):
            return f"inside a keep-out zone of {self.area.source}"
        return None


class WaypointFence:
    """An autopilot bridge's fence from a polygon file: refuses map-frame targets outside the survey area.

    Why here and not in the bridge: the same polygon that cut the grid (``fence=`` of ``load_scoremap``) must
    fence the autopilot, with the same rule (:class:`MapArea`). The map frame is placed with the bridge's own
    ``geo_origin``; the projection is rebuilt only when that origin changes.
    """

    def __init__(self, fence: str | Path, keep_out: str | Path | Iterable[str | Path] | None = None) -> None:
        self.area = load_area(fence, keep_out)
        self._map: MapArea | None = None
        self._geo: tuple[float, float] | None = None

    def violation(self, x: float, y: float, geo_origin: tuple[float, float] | None) -> str | None:
        """Why map point (x, y) must not be sent (None: inside); no geodetic origin: refused (cannot be placed)."""
        if geo_origin is None:
            return f"no geodetic origin to place the fence polygon of {self.area.source}"
        geo = (float(geo_origin[0]), float(geo_origin[1]))
        if self._map is None or self._geo != geo:
            self._map, self._geo = MapArea(self.area, geo), geo
        return self._map.violation(x, y)


def area_mask(grid: Grid, area: SurveyArea) -> np.ndarray:
    """Cells (grid order) whose centre is inside the fence and outside every keep-out zone."""
    if grid.geo_origin is None:
        raise AreaError(
            f"{area.source}: a fence needs a georeferenced grid, but {grid.source} has no geo_origin "
            "(give geo_origin=[lat, lon] to the loader)"
        )
    h, w = grid.shape
    xs = grid.origin[0] + (np.arange(w) + 0.5) * grid.resolution
    ys = grid.origin[1] + (np.arange(h) + 0.5) * grid.resolution
    cx, cy = np.meshgrid(xs, ys)
    return MapArea(area, grid.geo_origin).contains(cx, cy)


def apply_area(grid: Grid, area: SurveyArea) -> Grid:
    """``grid`` with the cells outside the fence or inside a keep-out zone made non-navigable."""
    mask = area_mask(grid, area)
    nav = np.asarray(grid.navigable) & mask
    if not nav.any():
        raise AreaError(
            f"{area.source}: the fence and keep-out zones leave no navigable cell of {grid.source} "
            f"({int(mask.sum())} cell centres inside the area, {int(np.asarray(grid.navigable).sum())} navigable "
            "in the raster): does the area overlap the raster?"
        )
    return Grid(grid.scores, nav, grid.resolution, grid.origin, grid.geo_origin, grid.source)
