"""nav2 map_server YAML maps: occupancy gives navigability, an optional ``scores:`` entry gives the scores.

The keys nav2 uses (``image``, ``resolution``, ``origin``, ``negate``, ``occupied_thresh``, ``free_thresh``,
``mode``) mean what they mean to nav2_map_server; two extensions: ``geo_origin: [lat, lon]`` and ``scores:``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..grid import Grid
from ..yamldoc import YamlError, parse_yaml
from .arrays import ARRAY_EXTENSIONS, load_npz
from .expressions import BandExpression
from .images import load_image, name_bands
from .readers import IMAGE_EXTENSIONS, read_image_bands, read_npy
from .validation import LoaderError, lat_lon, number, numbers, require_file

YAML_EXTENSIONS = (".yaml", ".yml")
# nav2 map_server defaults (nav2_map_server map_saver / map_io).
NAV2_DEFAULT_OCCUPIED = 0.65
NAV2_DEFAULT_FREE = 0.25
NAV2_MODES = ("trinary", "scale", "raw")
NAV2_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")
YAML_EXTRA_KEYS = ("geo_origin", "scores")
# a ``scores:`` string with one of these suffixes names a file; anything else is a band expression
_FILE_SUFFIXES = ARRAY_EXTENSIONS + IMAGE_EXTENSIONS + YAML_EXTENSIONS


def nav2_occupancy(
    bands: Sequence[np.ndarray], *, negate: bool, occupied_thresh: float, free_thresh: float, mode: str
) -> np.ndarray:
    """nav2 map_server's occupancy values (0 free, 100 occupied, -1 unknown) in image order.

    Mirrors nav2_map_server map_io.cpp: shade = mean of the colour channels scaled to [0, 1] (in trinary
    mode a 4th alpha channel joins the mean as opacity); p = shade if negate else 1 - shade; trinary:
    occupied if p > occupied_thresh, free if p < free_thresh, unknown otherwise; scale: non-opaque pixels
    unknown, in-between cells get rint(100 (p - free) / (occupied - free)); raw: value = round(255 shade)
    used as is, values above 100 unknown.
    """
    first = np.asarray(bands[0])
    top = float(np.iinfo(first.dtype).max) if np.issubdtype(first.dtype, np.integer) else 1.0
    arrs = [np.asarray(b, dtype=np.float64) / top for b in bands]
    alpha = arrs[3] if len(arrs) == 4 else (arrs[1] if len(arrs) == 2 else None)
    colour = arrs[:3] if len(arrs) >= 3 else arrs[:1]
    channels = list(colour)
    if mode == "trinary" and alpha is not None:
        channels.append(alpha)
    shade = np.mean(channels, axis=0)
    occ = shade if negate else 1.0 - shade
    out = np.full(shade.shape, -1, dtype=np.int16)
    if mode == "raw":
        val = np.round(shade * 255.0)
        ok = (val >= 0) & (val <= 100)
        out[ok] = val[ok].astype(np.int16)
        return out
    occupied = occupied_thresh < occ
    free = occ < free_thresh
    if mode == "trinary":
        out[occupied] = 100
        out[free & ~occupied] = 0
        return out
    between = ~occupied & ~free
    out[between] = np.rint((occ[between] - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
    out[occupied] = 100
    out[free & ~occupied] = 0
    if alpha is not None:
        out[alpha < 1.0] = -1
    return out


def _yaml_bool01(value: Any, src: str, name: str) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    raise LoaderError(f"{src}: {name} must be 0, 1, true or false, got {value!r}")


def load_nav2_yaml(
    path: str | Path,
    *,
    clip_negative: bool = False,
    resolution: float | None = None,
    origin: Sequence[float] | None = None,
    geo_origin: Sequence[float] | None = None,
) -> Grid:
    """nav2 map_server YAML; the mask is nav2's occupancy: only FREE (0) cells are navigable.

    Extensions: ``geo_origin: [lat, lon]``; ``scores:`` either a band expression over the map image
    (``"gray"``), a file name (``.npy`` grid order / ``.npz`` / image, relative to the YAML's folder), or a
    mapping ``{file: ..., expression: ..., clip_negative: ...}``. Without ``scores`` every free cell
    scores 1 (a uniform prior). Relative paths resolve against the YAML's folder.
    """

    p = Path(path)
    require_file(p, "map YAML")
    src = str(p)
    try:
        doc = parse_yaml(p.read_text(encoding="utf-8"))
    except YamlError as exc:
        raise LoaderError(f"{src}: not valid YAML ({exc.problem}{exc.where()})") from None
    except UnicodeDecodeError as exc:
        raise LoaderError(f"{src}: not valid YAML (not UTF-8 text: byte {exc.start}: {exc.reason})") from None
    if not isinstance(doc, dict):
        raise LoaderError(f"{src}: must be a YAML mapping of map_server keys, got {type(doc).__name__}")
    unknown = sorted(str(k) for k in doc if k not in NAV2_KEYS + YAML_EXTRA_KEYS)
    if unknown:
        raise LoaderError(
            f"{src}: unknown key {unknown[0]!r}; allowed: {', '.join(NAV2_KEYS + YAML_EXTRA_KEYS)}"
        )
    for key in ("image", "resolution", "origin"):
        if key not in doc:
            raise LoaderError(f"{src}: missing required key {key!r}")
    image = doc["image"]
    if not isinstance(image, str) or not image:
        raise LoaderError(f"{src}: image must be a file name, got {image!r}")
    res = number(doc["resolution"], src, "resolution", positive=True)
    org = doc["origin"]
    if not isinstance(org, list | tuple) or len(org) not in (2, 3):
        raise LoaderError(f"{src}: origin must be [x, y, yaw], got {org!r}")
    org_xy = numbers(list(org[:2]), src, "origin", 2)
    if len(org) == 3 and number(org[2], src, "origin[2] (yaw)") != 0.0:
        raise LoaderError(f"{src}: origin yaw must be 0 (rotated maps are not supported), got {org[2]!r}")
    negate = _yaml_bool01(doc.get("negate", 0), src, "negate")
    occ_t = number(
        doc.get("occupied_thresh", NAV2_DEFAULT_OCCUPIED), src, "occupied_thresh", unit=(0.0, 1.0)
    )
    free_t = number(doc.get("free_thresh", NAV2_DEFAULT_FREE), src, "free_thresh", unit=(0.0, 1.0))
    if free_t > occ_t:
        raise LoaderError(f"{src}: free_thresh ({free_t}) must not exceed occupied_thresh ({occ_t})")
    mode = doc.get("mode", "trinary")
    if mode not in NAV2_MODES:
        raise LoaderError(f"{src}: mode must be one of {', '.join(NAV2_MODES)}, got {mode!r}")
    geo = lat_lon(doc.get("geo_origin"), src)

    img_path = (p.parent / image) if not Path(image).is_absolute() else Path(image)
    raw_bands = read_image_bands(img_path)
    occupancy = np.flipud(
        nav2_occupancy(raw_bands, negate=negate, occupied_thresh=occ_t, free_thresh=free_t, mode=mode)
    )
    nav = occupancy == 0
    shape = nav.shape
    scores = _yaml_scores(doc.get("scores"), p, raw_bands, shape, clip_negative)
    return Grid(
        scores,
        nav,
        res if resolution is None else resolution,
        org_xy if origin is None else tuple(origin),
        geo if geo_origin is None else lat_lon(geo_origin, src),
        source=src,
    )


def _yaml_scores(
    spec: Any, yaml_path: Path, map_bands: list[np.ndarray], shape: tuple[int, int], clip_negative: bool
) -> np.ndarray:
    src = str(yaml_path)
    if spec is None:
        return np.ones(shape)
    expression: str | None = None
    file: str | None = None
    if isinstance(spec, str):
        if Path(spec).suffix.lower() in _FILE_SUFFIXES:
            file = spec
        else:
            expression = spec
    elif isinstance(spec, dict):
        extra = sorted(str(k) for k in spec if k not in ("file", "expression", "clip_negative"))
        if extra:
            raise LoaderError(
                f"{src}: scores: unknown key {extra[0]!r}; allowed: file, expression, clip_negative"
            )
        file, expression = spec.get("file"), spec.get("expression")
        if file is not None and not isinstance(file, str):
            raise LoaderError(f"{src}: scores.file must be a file name, got {file!r}")
        if expression is not None and not isinstance(expression, str):
            raise LoaderError(f"{src}: scores.expression must be a string, got {expression!r}")
        if "clip_negative" in spec:
            clip_negative = _yaml_bool01(spec["clip_negative"], src, "scores.clip_negative")
        if file is None and expression is None:
            raise LoaderError(f"{src}: scores needs 'file' or 'expression', got {spec!r}")
    else:
        raise LoaderError(f"{src}: scores must be a band expression, a file name or a mapping, got {spec!r}")
    label = f"{src}: scores"
    if file is None:
        named = name_bands(map_bands, None, label)
        return np.flipud(BandExpression(expression, label).evaluate(named, clip_negative=clip_negative))
    fpath = (yaml_path.parent / file) if not Path(file).is_absolute() else Path(file)
    suffix = fpath.suffix.lower()
    if suffix in ARRAY_EXTENSIONS and expression is not None:
        raise LoaderError(f"{src}: scores.expression applies to images only, not to {file!r}")
    if suffix == ".npy":
        require_file(fpath, "scores")
        scores = read_npy(fpath)
    elif suffix == ".npz":
        scores = np.asarray(load_npz(fpath).scores)
    elif suffix in IMAGE_EXTENSIONS:
        scores = np.asarray(load_image(fpath, expression=expression, clip_negative=clip_negative).scores)
    else:
        raise LoaderError(f"{src}: scores file {file!r} must be .npy, .npz or an image")
    if scores.shape != shape:
        raise LoaderError(
            f"{src}: scores file {fpath} has shape {scores.shape}, the map image has shape {shape}"
        )
    return scores

