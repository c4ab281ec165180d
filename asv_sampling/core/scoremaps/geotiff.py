"""Georeferenced rasters (GeoTIFF and anything GDAL reads) -> a Grid in the bridge's map frame.

Why a reprojection and not the file's own pixels: the planners need square metric cells, and the autopilot
bridge turns map metres into latitude/longitude with the local tangent plane of ``core/geodesy.py``. The
default target frame (``projection="enu"``) *is* that tangent plane, written as PROJ's ellipsoidal orthographic
projection at ``geo_origin`` (EPSG method 9840: identical to geodesy's ENU to ~1e-9 m), so a cell centre the
planner picks is the point of the file the boat reaches. ``projection="utm"`` keeps the UTM zone of the area
as the grid (pixel-exact for a file already on that grid) and refuses when UTM's grid-north and scale differ
from the tangent plane by more than ``max_misplacement`` metres anywhere on the grid.

Band expressions are evaluated on the file's own pixels (a band ratio of averages is not the average of
ratios), then the one score band is resampled. No-data pixels (the file's nodata value, mask or alpha) and
cells outside the file are not navigable.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..geodesy import tangent_plane_crs
from ..grid import Grid
from .expressions import BandExpression
from .images import name_bands
from .validation import LoaderError, lat_lon, number, numbers, require_file

GDAL_EXTENSIONS = (".tif", ".tiff", ".vrt", ".jp2", ".img", ".asc")
PROJECTIONS = ("enu", "utm")
RESAMPLING = ("nearest", "bilinear", "cubic", "average")
MAX_CELLS = 25_000_000  # a 5000 x 5000 grid: beyond it the cell size is surely a typo (metres vs km)
_COLOUR_NAMES = {"red": "r", "green": "g", "blue": "b", "alpha": "a", "gray": "gray"}


def utm_epsg(lat: float, lon: float) -> int:
    """EPSG code of the WGS-84 UTM zone holding (lat, lon), from PROJ's database (Norway/Svalbard included)."""
    from pyproj.aoi import AreaOfInterest
    from pyproj.database import query_utm_crs_info

    found = query_utm_crs_info(datum_name="WGS 84", area_of_interest=AreaOfInterest(lon, lat, lon, lat))
    if not found:
        raise LoaderError(f"no WGS 84 UTM zone covers lat {lat}, lon {lon} (polar area: use projection='enu')")
    return int(found[0].code)


def is_georeferenced(path: Path) -> bool:
    """A raster GDAL opens with a CRS: read by :func:`load_geotiff` rather than as a plain image."""
    import rasterio
    from rasterio._err import CPLE_BaseError
    from rasterio.errors import RasterioIOError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # NotGeoreferencedWarning: exactly what is being asked
            with _quiet_gdal(), rasterio.open(path) as ds:
                return bool(ds.crs)  # an ungeoreferenced TIFF has an empty CRS in rasterio 1.4
    except (RasterioIOError, OSError, CPLE_BaseError):
        return False  # not a raster GDAL opens: the plain image reader says what is wrong with it


@contextmanager
def _gdal_errors(src: str) -> Iterator[None]:
    """GDAL's and PROJ's exceptions (a corrupt or truncated file, an unusable CRS) as one LoaderError naming the file.

    Why every GDAL call and not only ``rasterio.open``: a damaged strip or IFD is found when the pixels are read
    or warped, and rasterio raises GDAL's own CPLE_* errors there, which are not RasterioIOError.
    """
    from pyproj.exceptions import CRSError as ProjCRSError
    from pyproj.exceptions import ProjError
    from rasterio._err import CPLE_BaseError
    from rasterio.errors import CRSError, RasterioError

    try:
        yield
    except (CRSError, ProjCRSError, ProjError) as exc:
        raise LoaderError(f"{src}: its CRS is not understood by PROJ ({str(exc).splitlines()[0][:160]})") from None
    except (RasterioError, CPLE_BaseError) as exc:
        first = str(exc).splitlines()[0][:160] if str(exc) else ""
        raise LoaderError(f"{src}: cannot be read by GDAL ({type(exc).__name__}: {first})") from None


def _quiet_gdal() -> Any:
    """GDAL warns on stderr about files it half-understands; our errors say it once, clearly."""
    import rasterio

    return rasterio.Env(CPL_LOG="/dev/null", CPL_DEBUG=False)


BandRule = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def load_geotiff(
    path: str | Path,
    *,
    expression: str | None = None,
    clip_negative: bool = False,
    band_names: Sequence[str] | None = None,
    cell_size: float | None = None,
    projection: str = "enu",
    geo_origin: Sequence[float] | None = None,
    bbox: Sequence[float] | None = None,
    resampling: str = "bilinear",
    nodata: float | None = None,
    max_misplacement: float | None = None,
    fence: Any = None,
    keep_out: Any = None,
    band_rule: BandRule | None = None,
) -> Grid:
    """A georeferenced raster resampled onto square ``cell_size`` metre cells in the map frame.

    ``geo_origin`` (lat, lon of map x = y = 0) defaults to the centre of the area; ``cell_size`` to the file's
    pixel size in metres. ``bbox = [lon_min, lat_min, lon_max, lat_max]`` (WGS-84) crops the area, as does a
    ``fence`` (a polygon file or :class:`~asv_sampling.core.areas.SurveyArea`, see ``core/areas.py``), whose
    outside and ``keep_out`` polygons become non-navigable. ``nodata`` overrides the file's no-data value.
    ``band_rule`` (georeferenced bathymetry): the single band's resampled values as they are (grid order, NaN =
    no data; depths may be negative) -> (scores, navigable), instead of a band expression.
    """
    import rasterio
    from affine import Affine
    from rasterio.enums import Resampling

    p = Path(path)
    src = str(p)
    require_file(p, "raster")
    expr = BandExpression(expression, src) if expression is not None else None  # syntax errors first
    if projection not in PROJECTIONS:
        raise LoaderError(f"{src}: projection must be one of {', '.join(PROJECTIONS)}, got {projection!r}")
    if resampling not in RESAMPLING:
        raise LoaderError(f"{src}: resampling must be one of {', '.join(RESAMPLING)}, got {resampling!r}")
    cs = None if cell_size is None else number(cell_size, src, "cell_size", positive=True)
    origin_geo = lat_lon(geo_origin, src)
    box = None if bbox is None else _bbox(bbox, src)
    from ..areas import SurveyArea, load_area

    area = None
    if fence is not None or keep_out is not None:
        area = fence if isinstance(fence, SurveyArea) else load_area(fence, keep_out)
        if area.fence is not None:
            fb = area.fence.bounds
            box = fb if box is None else _intersect_boxes(box, fb, src, "bbox and the fence")
    with _gdal_errors(src), _quiet_gdal(), rasterio.open(p) as ds:
        crs = _crs_of(ds, src)
        _check_transform(ds, src)
        window, read_box = _window(ds, crs, box, src)
        lat0, lon0 = origin_geo if origin_geo is not None else _centre(read_box)
        dst_crs = _target_crs(projection, lat0, lon0)
        native = _native_pixel_size(ds, window, crs, dst_crs)
        cs = cs if cs is not None else float(f"{native:.3g}")  # the file's pixel size, 3 significant figures
        # A fine orthomosaic under coarse cells: read it averaged to about half a cell (GDAL overviews when
        # present), never the full-resolution stack. Not with a nodata override: sentinels must not be averaged.
        factor = max(1, int(cs / (2.0 * native))) if nodata is None else 1
        shape = (max(1, math.ceil(window.height / factor)), max(1, math.ceil(window.width / factor)))
        masked = ds.read(window=window, masked=True, out_shape=(ds.count, *shape),
                         resampling=Resampling.average if factor > 1 else Resampling.nearest)
        colour = [str(ci.name) for ci in ds.colorinterp]
        src_transform = ds.window_transform(window) @ Affine.scale(window.width / shape[1], window.height / shape[0])
        file_nodata = ds.nodata
    data = np.ma.getdata(masked).astype(np.float64)
    valid = ~np.ma.getmaskarray(masked).any(axis=0)
    if nodata is not None:
        nd = number(nodata, src, "nodata")
        valid &= ~(data == nd).any(axis=0)
    valid &= np.isfinite(data).all(axis=0)
    if not valid.any():
        what = f"nodata {nodata if nodata is not None else file_nodata!r}"
        raise LoaderError(f"{src}: every pixel of the {valid.shape[0]}x{valid.shape[1]} window is no-data ({what})")
    if band_rule is not None:
        if data.shape[0] != 1:
            raise LoaderError(f"{src}: a single-band raster is needed here, got {data.shape[0]} bands")
        scores = np.where(valid, data[0], np.nan)
    else:
        scores = _score_pixels(data, valid, colour, expr, band_names, clip_negative, src)
    with _gdal_errors(src):
        x0, y0, w, h = _target_grid(dst_crs, read_box, cs, src)
        values, inside = _resample(scores, valid, src_transform, crs, dst_crs, x0, y0, w, h, cs, resampling)
        if projection == "utm":
            # map frame = UTM metres relative to the UTM point of geo_origin
            e0, n0 = _utm_of(dst_crs, lat0, lon0)
            origin = (x0 - e0, y0 - n0)
            _check_misplacement(dst_crs, origin, (e0, n0), w, h, cs, lat0, lon0, max_misplacement, src)
        else:
            origin = (x0, y0)
    nav = inside & np.isfinite(values)
    if not nav.any():
        raise LoaderError(f"{src}: no valid pixel falls on the {h}x{w} grid of {cs:g} m cells")
    values, nav = np.flipud(np.where(nav, values, np.nan)), np.flipud(nav)
    if band_rule is not None:
        scores, rule_nav = band_rule(values)
        nav = nav & np.asarray(rule_nav, dtype=bool)
    else:
        scores = values
    grid = Grid(np.where(nav, np.nan_to_num(scores, nan=0.0), 0.0), nav, cs, origin, (lat0, lon0), source=src)
    if area is not None:
        from ..areas import apply_area

        grid = apply_area(grid, area)
    return grid


# ---------------------------------------------------------------------------------------------------------
# file checks
# ---------------------------------------------------------------------------------------------------------


def _crs_of(ds: Any, src: str) -> Any:
    if not ds.crs:
        hint = " (it has ground control points only: warp it first, gdalwarp)" if ds.gcps[0] else ""
        raise LoaderError(
            f"{src}: has no CRS{hint}; give it one, e.g. gdal_edit.py -a_srs EPSG:32633 {Path(src).name}"
        )
    crs = ds.crs
    if not (crs.is_projected or crs.is_geographic):
        raise LoaderError(f"{src}: CRS {crs.to_string()!r} is neither projected nor geographic")
    return crs


def _check_transform(ds: Any, src: str) -> None:
    t = ds.transform
    if t.is_identity:
        raise LoaderError(f"{src}: has a CRS but no geotransform (identity transform)")
    if t.b != 0.0 or t.d != 0.0:
        angle = math.degrees(math.atan2(t.d, t.a))
        raise LoaderError(
            f"{src}: geotransform is rotated or sheared (b={t.b!r}, d={t.d!r}, about {angle:.3g} deg); "
            "warp it north-up first: gdalwarp in.tif out.tif"
        )
    if t.a <= 0 or t.e >= 0:
        raise LoaderError(f"{src}: geotransform must be north-up (a > 0, e < 0), got a={t.a!r}, e={t.e!r}")


def _bbox(value: Any, src: str) -> tuple[float, float, float, float]:
    lon_min, lat_min, lon_max, lat_max = numbers(value, src, "bbox", 4)
    if not (-180 <= lon_min < lon_max <= 180 and -90 <= lat_min < lat_max <= 90):
        raise LoaderError(f"{src}: bbox must be [lon_min, lat_min, lon_max, lat_max] degrees, got {list(value)!r}")
    return (lon_min, lat_min, lon_max, lat_max)


def _intersect_boxes(a: Sequence[float], b: Sequence[float], src: str, what: str) -> tuple[float, float, float, float]:
    out = (max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3]))
    if out[0] >= out[2] or out[1] >= out[3]:
        raise LoaderError(f"{src}: {what} do not overlap: {list(a)} vs {list(b)} (lon/lat)")
    return out


def _window(ds: Any, crs: Any, box: tuple[float, ...] | None, src: str) -> tuple[Any, tuple[float, ...]]:
    """The pixel window to read and its lon/lat bounds (the whole file when there is no box)."""
    from rasterio.warp import transform_bounds
    from rasterio.windows import Window, from_bounds

    # Refuse coordinates no projection puts on the Earth before PROJ sees them: with 1e16-metre or NaN bounds its
    # bounds transform can crawl (a fuzzed file spent minutes in it on a loaded machine).
    limit = 1.0e3 if crs.is_geographic else 1.0e8  # degrees / metres (the Earth's circumference is 4e7 m)
    if not all(math.isfinite(v) and abs(v) <= limit for v in ds.bounds):
        raise LoaderError(
            f"{src}: its footprint is not on the Earth (bounds {[float(v) for v in ds.bounds]} in {crs.to_string()}):"
            " is the CRS right (projected metres labelled EPSG:4326?) and the geotransform sane?"
        )
    footprint = transform_bounds(crs, "EPSG:4326", *ds.bounds, densify_pts=21)
    lon_min, lat_min, lon_max, lat_max = footprint
    if not (-180.0 <= lon_min <= lon_max <= 180.0 and -90.0 < lat_min <= lat_max < 90.0):  # NaN fails too
        raise LoaderError(
            f"{src}: its footprint is not on the Earth (lon {lon_min:.6g}..{lon_max:.6g}, lat {lat_min:.6g}.."
            f"{lat_max:.6g} in {crs.to_string()}): is the CRS right (projected metres labelled EPSG:4326?) and the "
            "geotransform sane?"
        )
    if box is None:
        return Window(0, 0, ds.width, ds.height), footprint
    box = _intersect_boxes(footprint, box, src, "the raster's footprint and the requested area")
    native = transform_bounds("EPSG:4326", crs, *box, densify_pts=21)
    win = from_bounds(*native, transform=ds.transform).round_offsets(op="floor").round_lengths(op="ceil")
    win = win.intersection(Window(0, 0, ds.width, ds.height))
    if win.width < 1 or win.height < 1:
        raise LoaderError(f"{src}: the requested area {list(box)} holds no pixel of the raster (empty window)")
    return win, box


def _score_pixels(
    data: np.ndarray,
    valid: np.ndarray,
    colour: list[str],
    expr: BandExpression | None,
    band_names: Sequence[str] | None,
    clip_negative: bool,
    src: str,
) -> np.ndarray:
    """Scores per file pixel (NaN where no-data); the expression sees only valid pixel values."""
    filled = data.copy()
    first = tuple(np.argwhere(valid)[0])
    for b in range(filled.shape[0]):  # no-data pixels take a valid pixel's value: they never fail the checks
        filled[b][~valid] = data[b][first]
    if band_names is None:
        mapped = tuple(_COLOUR_NAMES.get(c) for c in colour)
        names: Sequence[str] | None = None  # the defaults of the image loader (gray / r g b [a])
        if all(mapped) and len(set(mapped)) == len(mapped):
            names = mapped  # type: ignore[assignment]
    else:
        names = band_names
    named = name_bands(list(filled), names, src)
    if expr is None:
        if "gray" not in named and len(filled) != 1:
            raise LoaderError(f"{src}: expression is required for a {len(filled)}-band raster; bands: {', '.join(named)}")
        expr = BandExpression("gray" if "gray" in named else "b0", src)
    out = expr.evaluate(named, clip_negative=clip_negative)
    out[~valid] = np.nan
    return out


# ---------------------------------------------------------------------------------------------------------
# target grid
# ---------------------------------------------------------------------------------------------------------


def _centre(box: Sequence[float]) -> tuple[float, float]:
    return ((box[1] + box[3]) / 2.0, (box[0] + box[2]) / 2.0)


def _target_crs(projection: str, lat0: float, lon0: float) -> Any:
    from rasterio.crs import CRS

    if projection == "utm":
        return CRS.from_epsg(utm_epsg(lat0, lon0))
    return CRS.from_proj4(tangent_plane_crs(lat0, lon0))


def _utm_of(dst_crs: Any, lat: float, lon: float) -> tuple[float, float]:
    from pyproj import Transformer

    e, n = Transformer.from_crs("EPSG:4326", dst_crs.to_wkt(), always_xy=True).transform(lon, lat)
    return float(e), float(n)


def _native_pixel_size(ds: Any, window: Any, crs: Any, dst_crs: Any) -> float:
    """The file's pixel size in target metres (GDAL's default output resolution for the window)."""
    from rasterio.warp import calculate_default_transform

    left, bottom, right, top = ds.window_bounds(window)
    t, _, _ = calculate_default_transform(crs, dst_crs, int(window.width), int(window.height), left, bottom, right, top)
    return float(max(abs(t.a), abs(t.e)))


def _target_grid(dst_crs: Any, box: Sequence[float], cs: float, src: str) -> tuple[float, float, int, int]:
    """Lower-left corner (target CRS), width and height; edges on multiples of the cell size."""
    from rasterio.warp import transform_bounds

    xmin, ymin, xmax, ymax = transform_bounds("EPSG:4326", dst_crs, *box, densify_pts=21)
    x0 = math.floor(xmin / cs) * cs
    y0 = math.floor(ymin / cs) * cs
    w = max(1, math.ceil((xmax - x0) / cs - 1e-9))
    h = max(1, math.ceil((ymax - y0) / cs - 1e-9))
    if w * h > MAX_CELLS:
        raise LoaderError(
            f"{src}: cell_size {cs:g} m gives a {h}x{w} grid (more than {MAX_CELLS} cells); choose a larger cell_size"
        )
    return x0, y0, w, h


def _resample(
    scores: np.ndarray,
    valid: np.ndarray,
    src_transform: Any,
    crs: Any,
    dst_crs: Any,
    x0: float,
    y0: float,
    w: int,
    h: int,
    cs: float,
    resampling: str,
) -> tuple[np.ndarray, np.ndarray]:
    """(values, inside) in image order (row 0 north); inside = the nearest file pixel is valid."""
    from affine import Affine
    from rasterio.warp import Resampling, reproject

    dst_transform = Affine(cs, 0.0, x0, 0.0, -cs, y0 + h * cs)
    values = np.full((h, w), np.nan)
    reproject(
        scores, values, src_transform=src_transform, src_crs=crs, src_nodata=np.nan, dst_transform=dst_transform,
        dst_crs=dst_crs, dst_nodata=np.nan, resampling=Resampling[resampling],
    )
    inside = np.zeros((h, w), dtype=np.uint8)
    reproject(
        valid.astype(np.uint8), inside, src_transform=src_transform, src_crs=crs, src_nodata=None,
        dst_transform=dst_transform, dst_crs=dst_crs, dst_nodata=0, resampling=Resampling.nearest,
    )
    return values, inside.astype(bool)


def _check_misplacement(
    dst_crs: Any,
    origin: tuple[float, float],
    utm0: tuple[float, float],
    w: int,
    h: int,
    cs: float,
    lat0: float,
    lon0: float,
    limit: float | None,
    src: str,
) -> None:
    """UTM is not the tangent plane: refuse a grid whose corners the bridge would misplace by more than ``limit``."""
    from pyproj import Geod, Transformer

    from ..geodesy import enu_to_geodetic

    limit = cs / 2.0 if limit is None else number(limit, src, "max_misplacement", positive=True)
    xs = np.array([origin[0], origin[0] + w * cs, origin[0], origin[0] + w * cs])
    ys = np.array([origin[1], origin[1], origin[1] + h * cs, origin[1] + h * cs])
    to_geo = Transformer.from_crs(dst_crs.to_wkt(), "EPSG:4326", always_xy=True)
    lon_utm, lat_utm = to_geo.transform(xs + utm0[0], ys + utm0[1])
    lat_b, lon_b = enu_to_geodetic(xs, ys, lat0, lon0)
    _, _, dist = Geod(ellps="WGS84").inv(lon_utm, lat_utm, lon_b, lat_b)
    worst = float(np.max(dist))
    if worst > limit:
        raise LoaderError(
            f"{src}: projection 'utm': the bridge's tangent plane misplaces grid corners by up to {worst:.2f} m "
            f"(limit max_misplacement={limit:g} m); use projection='enu' or a smaller area"
        )


def save_geotiff(grid: Grid, path: str | Path, *, crs: str | int | None = None, cell_size: float | None = None) -> None:
    """Write a georeferenced grid as a float32 GeoTIFF (non-navigable = nodata -1), by default in its UTM zone.

    Why: the prior goes to QGIS next to the exports, and a demo field becomes the kind of file a field team
    brings (a UTM raster), so the GeoTIFF path is exercised end to end.
    """
    import rasterio
    from affine import Affine
    from rasterio.crs import CRS
    from rasterio.warp import Resampling, calculate_default_transform, reproject

    if grid.geo_origin is None:
        raise LoaderError(f"{path}: cannot write {grid.source} as a GeoTIFF: the grid has no geo_origin")
    lat0, lon0 = grid.geo_origin
    src_crs = CRS.from_proj4(tangent_plane_crs(lat0, lon0))
    dst_crs = CRS.from_epsg(utm_epsg(lat0, lon0)) if crs is None else CRS.from_user_input(crs)
    h, w = grid.shape
    res = grid.resolution
    src_t = Affine(res, 0.0, grid.origin[0], 0.0, -res, grid.origin[1] + h * res)
    left, bottom, right, top = grid.origin[0], grid.origin[1], grid.origin[0] + w * res, grid.origin[1] + h * res
    kw = {"resolution": cell_size} if cell_size is not None else {}
    dst_t, dw, dh = calculate_default_transform(src_crs, dst_crs, w, h, left, bottom, right, top, **kw)
    scores = np.where(np.flipud(grid.navigable), np.flipud(grid.scores), np.nan)
    out = np.full((dh, dw), np.nan)
    reproject(scores, out, src_transform=src_t, src_crs=src_crs, src_nodata=np.nan, dst_transform=dst_t,
              dst_crs=dst_crs, dst_nodata=np.nan, resampling=Resampling.nearest)
    data = np.where(np.isfinite(out), out, -1.0).astype(np.float32)
    with _quiet_gdal(), rasterio.open(
        path, "w", driver="GTiff", width=dw, height=dh, count=1, dtype="float32", crs=dst_crs, transform=dst_t,
        nodata=-1.0, compress="deflate",
    ) as ds:
        ds.write(data[None])
