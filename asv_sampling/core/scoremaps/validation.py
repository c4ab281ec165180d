"""The loaders' error type and the value checks they share; every message names the file, field and value."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..grid import GridError


class LoaderError(GridError):
    """A scoremap file cannot be turned into a grid; the message names the file, field and value."""


def require_file(path: Path, what: str = "scoremap") -> None:
    """Refuse a missing path or a directory before any reader sees it."""
    if not path.exists():
        raise LoaderError(f"{path}: {what} file does not exist")
    if not path.is_file():
        raise LoaderError(f"{path}: {what} path is not a regular file")


def number(
    value: Any, src: str, name: str, *, positive: bool = False, unit: tuple[float, float] | None = None
) -> float:
    """A finite real (bools refused), optionally > 0 or within ``unit``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise LoaderError(f"{src}: {name} must be a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # an integer beyond float64
        raise LoaderError(f"{src}: {name} must be finite, got {str(value)[:40]}...") from None
    if not math.isfinite(v):
        raise LoaderError(f"{src}: {name} must be finite, got {value!r}")
    if positive and v <= 0:
        raise LoaderError(f"{src}: {name} must be > 0, got {value!r}")
    if unit is not None and not unit[0] <= v <= unit[1]:
        raise LoaderError(f"{src}: {name} must be in [{unit[0]}, {unit[1]}], got {value!r}")
    return v


def numbers(value: Any, src: str, name: str, length: int) -> tuple[float, ...]:
    """A list (or array) of exactly ``length`` finite numbers."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, list | tuple) or len(value) != length:
        raise LoaderError(f"{src}: {name} must be a list of {length} numbers, got {value!r}")
    return tuple(number(v, src, f"{name}[{i}]") for i, v in enumerate(value))


def lat_lon(value: Any, src: str) -> tuple[float, float] | None:
    """``[lat, lon]`` in degrees, or None when not given."""
    if value is None:
        return None
    lat, lon = numbers(value, src, "geo_origin", 2)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise LoaderError(f"{src}: geo_origin must be [lat, lon] in degrees, got {value!r}")
    return (lat, lon)
