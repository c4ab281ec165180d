"""Bathymetry: depths (metres, positive down) -> scores where shallower water scores higher, land masked.

Read from ``.npy`` (grid order), ``.npz`` (``depth`` plus the ``.npz`` geometry) or a single-band TIFF:
a georeferenced one (GeoTIFF, CRS + geotransform) goes through ``geotiff.load_geotiff`` with a ``band_rule``
(reprojected onto the bridge's map frame at ``cell_size``, no-data not navigable, ``fence``/``keep_out``
polygons), a plain one is read north-up with a hand-given geometry. The depth band rule is :func:`bathymetry_scores`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..grid import Grid
from .arrays import grid_from_arrays
from .readers import read_image_bands, read_npy, read_npz
from .validation import LoaderError, number, require_file

BATHYMETRY_EXTENSIONS = (".npy", ".npz", ".tif", ".tiff")
DEEP_POLICIES = ("zero", "mask")


def bathymetry_scores(
    depth: np.ndarray,
    *,
    min_depth: float = 0.0,
    max_depth: float | None = None,
    deep: str = "zero",
    source: str = "<depth>",
) -> tuple[np.ndarray, np.ndarray]:
    """(scores, navigable) from depths in metres, positive down; shallower water scores higher.

    - land: depth <= 0, and no-data (NaN): not navigable;
    - too shallow: 0 < depth < ``min_depth`` (the boat's draft margin): not navigable;
    - too deep: depth > ``max_depth``: navigable with score 0 (``deep="zero"``) or not navigable
      (``deep="mask"``);
    - in the band: score = (d_hi - depth) / (d_hi - d_lo) in [0, 1], d_lo = shallowest in-band depth,
      d_hi = ``max_depth`` or the deepest in-band depth; 1 everywhere if the band holds one depth.
    """
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise LoaderError(f"{source}: depth must be a 2-D array, got shape {d.shape}")
    if np.isinf(d).any():
        r, c = np.argwhere(np.isinf(d))[0]
        raise LoaderError(f"{source}: depth contains inf at [row {r}, col {c}] (use NaN for no-data)")
    min_depth = number(min_depth, source, "min_depth")
    if min_depth < 0:
        raise LoaderError(f"{source}: min_depth must be >= 0, got {min_depth}")
    if max_depth is not None:
        max_depth = number(max_depth, source, "max_depth")
        if max_depth <= min_depth:
            raise LoaderError(f"{source}: max_depth ({max_depth}) must exceed min_depth ({min_depth})")
    if deep not in DEEP_POLICIES:
        raise LoaderError(f"{source}: deep must be one of {', '.join(DEEP_POLICIES)}, got {deep!r}")
    with np.errstate(invalid="ignore"):
        water = np.isfinite(d) & (d > 0) & (d >= min_depth)
        too_deep = water & (d > max_depth) if max_depth is not None else np.zeros(d.shape, bool)
    band = water & ~too_deep
    scores = np.zeros(d.shape)
    if band.any():
        d_lo = float(d[band].min())
        d_hi = float(max_depth) if max_depth is not None else float(d[band].max())
        scores[band] = 1.0 if d_hi <= d_lo else (d_hi - d[band]) / (d_hi - d_lo)
    nav = band | (too_deep if deep == "zero" else np.zeros(d.shape, bool))
    return scores, nav


def load_bathymetry(
    path: str | Path,
    *,
    min_depth: float = 0.0,
    max_depth: float | None = None,
    deep: str = "zero",
    elevation: bool = False,
    nodata: float | None = None,
    resolution: float | None = None,
    origin: Sequence[float] | None = None,
    geo_origin: Sequence[float] | None = None,
    cell_size: float | None = None,
    projection: str | None = None,
    bbox: Sequence[float] | None = None,
    resampling: str | None = None,
    max_misplacement: float | None = None,
    fence: Any = None,
    keep_out: Any = None,
) -> Grid:
    """Bathymetry (``.npy`` grid order, ``.npz`` with ``depth`` + geometry, single-band TIFF or GeoTIFF).

    Depths are metres positive down; ``elevation=True`` takes heights (negative under water) instead.
    ``nodata`` marks a sentinel value as no-data like NaN. See :func:`bathymetry_scores` for the rule.
    A georeferenced TIFF takes its geometry from the file: ``cell_size``, ``projection``, ``bbox``,
    ``resampling``, ``max_misplacement`` as ``load_geotiff`` (None: its defaults), ``geo_origin`` = map x = y = 0 (default the area's
    centre); ``resolution``/``origin`` are refused there. ``fence``/``keep_out``: polygon files (``core/areas.py``).
    """
    p = Path(path)
    require_file(p, "bathymetry")
    src = str(p)
    suffix = p.suffix.lower()
    geo_options = {"cell_size": cell_size, "projection": projection, "bbox": bbox, "resampling": resampling,
                   "max_misplacement": max_misplacement}
    if suffix in (".tif", ".tiff"):
        from .geotiff import is_georeferenced

        if is_georeferenced(p):
            return _georeferenced(p, geo_options, min_depth=min_depth, max_depth=max_depth, deep=deep,
                                  elevation=elevation, nodata=nodata, resolution=resolution, origin=origin,
                                  geo_origin=geo_origin, fence=fence, keep_out=keep_out)
    given = [k for k, v in geo_options.items() if v is not None]
    if given:
        raise LoaderError(f"{src}: option(s) {', '.join(given)} apply to georeferenced rasters (GeoTIFF) only")
    grid = _plain_bathymetry(p, min_depth=min_depth, max_depth=max_depth, deep=deep, elevation=elevation,
                             nodata=nodata, resolution=resolution, origin=origin, geo_origin=geo_origin)
    if fence is not None or keep_out is not None:
        from ..areas import apply_area, load_area

        grid = apply_area(grid, load_area(fence, keep_out))
    return grid


def _georeferenced(p: Path, geo_options: dict[str, Any], *, min_depth: float, max_depth: float | None, deep: str,
                   elevation: bool, nodata: float | None, resolution: float | None, origin: Sequence[float] | None,
                   geo_origin: Sequence[float] | None, fence: Any, keep_out: Any) -> Grid:
    """A GeoTIFF of depths: the file's geometry, reprojected like a score GeoTIFF, then the bathymetry rule."""
    from .geotiff import load_geotiff

    src = str(p)
    if resolution is not None or origin is not None:
        raise LoaderError(f"{src}: resolution/origin come from the GeoTIFF's geotransform; use cell_size "
                          "(metres) and geo_origin (lat, lon) instead")

    def rule(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return bathymetry_scores(-depth if elevation else depth, min_depth=min_depth, max_depth=max_depth,
                                 deep=deep, source=src)

    return load_geotiff(p, geo_origin=geo_origin, nodata=nodata, fence=fence, keep_out=keep_out, band_rule=rule,
                        **{k: v for k, v in geo_options.items() if v is not None})


def _plain_bathymetry(
    p: Path,
    *,
    min_depth: float,
    max_depth: float | None,
    deep: str,
    elevation: bool,
    nodata: float | None,
    resolution: float | None,
    origin: Sequence[float] | None,
    geo_origin: Sequence[float] | None,
) -> Grid:
    src = str(p)
    suffix = p.suffix.lower()
    data: dict[str, np.ndarray] = {}
    if suffix == ".npy":
        depth = read_npy(p)
    elif suffix == ".npz":
        data = read_npz(p)
        if "depth" not in data:
            raise LoaderError(f"{src}: missing array 'depth'; arrays present: {sorted(data) or 'none'}")
        allowed = ("depth", "navigable", "resolution", "origin", "geo_origin")
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            raise LoaderError(f"{src}: unknown array {unknown[0]!r}; allowed: {', '.join(allowed)}")
        depth = data["depth"]
    elif suffix in (".tif", ".tiff"):
        bands = read_image_bands(p)
        if len(bands) != 1:
            raise LoaderError(f"{src}: a bathymetry TIFF must have one band, got {len(bands)}")
        depth = np.flipud(bands[0])
    else:
        raise LoaderError(
            f"{src}: bathymetry must be .npy, .npz or .tif/.tiff, got {suffix or 'no extension'!r}"
        )
    dtype = np.asarray(depth).dtype
    if not np.issubdtype(dtype, np.number) or np.issubdtype(dtype, np.complexfloating):
        raise LoaderError(f"{src}: depth must be real numbers, got dtype {dtype}")
    d = np.asarray(depth, dtype=np.float64).copy()
    if nodata is not None:
        d[d == number(nodata, src, "nodata")] = np.nan
    if elevation:
        d = -d
    scores, nav = bathymetry_scores(d, min_depth=min_depth, max_depth=max_depth, deep=deep, source=src)
    if "navigable" in data:
        extra = np.asarray(data["navigable"])
        if extra.shape != nav.shape:
            raise LoaderError(
                f"{src}: array 'navigable' has shape {extra.shape}, 'depth' has shape {nav.shape}"
            )
        nav = nav & (extra != 0)
    return grid_from_arrays({**data, "scores": scores}, "scores", src, resolution, origin, geo_origin, nav)


def looks_like_bathymetry(path: Path) -> bool:
    """An ``.npz`` holding ``depth`` and no ``scores``: read as bathymetry without ``kind=``."""
    if path.suffix.lower() != ".npz":
        return False
    try:
        with np.load(path, allow_pickle=False) as data:
            files = set(getattr(data, "files", ()))
    except Exception:  # noqa: BLE001 - the loader proper reports the unreadable file
        return False
    return "depth" in files and "scores" not in files

