"""``.npy`` and ``.npz`` scoremaps: arrays stored in grid order (row 0 = south), and the ``.npz`` writer.

An ``.npy`` holds only the 2-D scores (geometry from the arguments); an ``.npz`` may carry its own geometry
(``resolution``, ``origin``, ``geo_origin``) and a ``navigable`` mask. Arguments override the file's values.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..grid import Grid
from .readers import read_mask, read_npy, read_npz
from .validation import LoaderError, lat_lon, number, numbers, require_file

ARRAY_EXTENSIONS = (".npy", ".npz")
NPZ_KEYS = ("scores", "navigable", "resolution", "origin", "geo_origin")


def load_npy(
    path: str | Path,
    *,
    resolution: float = 1.0,
    origin: Sequence[float] = (0.0, 0.0),
    geo_origin: Sequence[float] | None = None,
    mask: str | Path | None = None,
) -> Grid:
    """A 2-D ``.npy`` score array in grid order (row 0 south); geometry from the arguments."""
    p = Path(path)
    require_file(p)
    src = str(p)
    scores = read_npy(p)
    if scores.ndim != 2:
        raise LoaderError(f"{src}: scores must be a 2-D array, got shape {scores.shape}")
    nav = None if mask is None else read_mask(Path(mask), scores.shape, src)
    return Grid(scores, nav, resolution, tuple(origin), lat_lon(geo_origin, src), source=src)


def load_npz(
    path: str | Path,
    *,
    resolution: float | None = None,
    origin: Sequence[float] | None = None,
    geo_origin: Sequence[float] | None = None,
) -> Grid:
    """``.npz`` with ``scores`` and optional ``navigable``/``resolution``/``origin``/``geo_origin``.

    Geometry arguments, when given, override the file's values (the file is the default, the caller wins).
    An archive holding ``depth`` and no ``scores`` is bathymetry: use :func:`load_bathymetry`.
    """
    p = Path(path)
    require_file(p)
    src = str(p)
    data = read_npz(p)
    if "scores" not in data:
        hint = " (it has 'depth': load it as bathymetry)" if "depth" in data else ""
        raise LoaderError(f"{src}: missing array 'scores'{hint}; arrays present: {sorted(data) or 'none'}")
    unknown = sorted(set(data) - set(NPZ_KEYS))
    if unknown:
        raise LoaderError(f"{src}: unknown array {unknown[0]!r}; allowed: {', '.join(NPZ_KEYS)}")
    return grid_from_arrays(data, "scores", src, resolution, origin, geo_origin)


def grid_from_arrays(
    data: Mapping[str, np.ndarray],
    key: str,
    src: str,
    resolution: float | None,
    origin: Sequence[float] | None,
    geo_origin: Sequence[float] | None,
    navigable: np.ndarray | None = None,
) -> Grid:
    """A Grid from the archive's ``key`` array and its optional mask/geometry (arguments win over the file).

    ``navigable``, when given, replaces the file's mask (bathymetry passes the mask its depth rule made).
    """
    scores = np.asarray(data[key])
    if scores.ndim != 2:
        raise LoaderError(f"{src}: array '{key}' must be 2-D, got shape {scores.shape}")
    nav = navigable
    if nav is None and "navigable" in data:
        nav = np.asarray(data["navigable"])
        if nav.shape != scores.shape:
            raise LoaderError(
                f"{src}: array 'navigable' has shape {nav.shape}, '{key}' has shape {scores.shape}"
            )
        if nav.dtype != bool and not np.isin(nav, (0, 1)).all():
            raise LoaderError(
                f"{src}: array 'navigable' must be boolean (0/1), got values {np.unique(nav)[:5]}"
            )
    res: Any = resolution
    if res is None:
        res = _scalar(data, "resolution") if "resolution" in data else 1.0
    res = number(res, src, "resolution", positive=True)
    org: Any = origin
    if org is None:
        org = _scalar(data, "origin") if "origin" in data else (0.0, 0.0)
    org = numbers(org, src, "origin", 2)
    geo: Any = geo_origin
    if geo is None and "geo_origin" in data:
        geo = _scalar(data, "geo_origin")
    return Grid(scores, nav, res, org, lat_lon(geo, src), source=src)


def _scalar(data: Mapping[str, np.ndarray], key: str) -> Any:
    """A stored 0-d array as a Python scalar, anything else as a list (geometry values)."""
    arr = np.asarray(data[key])
    if arr.ndim == 0:
        return arr.item()
    return arr.tolist()


def save_npz(grid: Grid, path: str | Path) -> None:
    """Write a grid as the ``.npz`` format :func:`load_npz` reads (exact float64 round trip)."""
    arrays: dict[str, np.ndarray] = {
        "scores": np.asarray(grid.scores, dtype=np.float64),
        "navigable": np.asarray(grid.navigable, dtype=bool),
        "resolution": np.float64(grid.resolution),
        "origin": np.asarray(grid.origin, dtype=np.float64),
    }
    if grid.geo_origin is not None:
        arrays["geo_origin"] = np.asarray(grid.geo_origin, dtype=np.float64)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
