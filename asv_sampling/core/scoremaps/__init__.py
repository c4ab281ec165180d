"""Scoremap files on disk -> validated :class:`~asv_sampling.core.grid.Grid`, one module per format.

Every format ends in the same ``Grid`` constructor, so the array checks (NaN, inf, negative, empty, mask
shape, no navigable cell) live in one place; the format modules add the file-level checks and pass
``source=`` (the file path) so every error names the file. Formats (details in docs/FIELDS.md):

- ``arrays``: ``.npy`` (2-D scores in grid order, row 0 = south) and ``.npz`` (``scores`` + optional mask
  and geometry);
- ``images``: PNG/JPEG/TIFF/PGM/BMP scored by a band expression (``expressions``); rows flipped (north-up);
- ``nav2``: nav2 map_server YAML, extended with ``geo_origin`` and ``scores``;
- ``bathymetry``: depth arrays, shallower water scores higher, land and no-data masked.

Adding a format: write its module (a ``load_x(path, *, keyword options) -> Grid``) and add one
:class:`ScoremapFormat` to :data:`FORMATS`; :func:`load_scoremap` dispatches on it and checks the options.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..grid import Grid
from .arrays import load_npy, load_npz, save_npz
from .bathymetry import BATHYMETRY_EXTENSIONS, bathymetry_scores, load_bathymetry, looks_like_bathymetry
from .expressions import BandExpression, evaluate_band_expression
from .geotiff import GDAL_EXTENSIONS, is_georeferenced, load_geotiff
from .images import load_image, scores_from_image_array
from .nav2 import YAML_EXTENSIONS, load_nav2_yaml, nav2_occupancy
from .readers import IMAGE_EXTENSIONS, read_image_bands
from .validation import LoaderError, require_file


@dataclass(frozen=True)
class ScoremapFormat:
    """One file format: what it holds (``kind``), the extensions it reads, and its loader.

    ``detect`` lets a format claim a file without ``kind=`` being given (content sniffing for an extension that
    several formats share); formats without it are chosen by ``kind`` (default ``"scores"``) and extension.
    """

    kind: str
    extensions: tuple[str, ...]
    load: Callable[..., Grid]
    detect: Callable[[Path], bool] | None = None


FORMATS: tuple[ScoremapFormat, ...] = (
    ScoremapFormat("scores", (".npy",), load_npy),
    ScoremapFormat("scores", (".npz",), load_npz),
    ScoremapFormat("scores", IMAGE_EXTENSIONS, load_image),
    ScoremapFormat("scores", GDAL_EXTENSIONS, load_geotiff, detect=is_georeferenced),
    ScoremapFormat("scores", YAML_EXTENSIONS, load_nav2_yaml),
    ScoremapFormat("bathymetry", BATHYMETRY_EXTENSIONS, load_bathymetry, detect=looks_like_bathymetry),
)
KINDS = tuple(dict.fromkeys(f.kind for f in FORMATS))
KNOWN_EXTENSIONS = tuple(dict.fromkeys(ext for f in FORMATS for ext in f.extensions))
_GENERIC_OPTIONS = ["kind", "normalize", "fence", "keep_out"]


def _format_of(path: Path, kind: str | None) -> ScoremapFormat:
    """The format that reads ``path``: a detecting format first (without ``kind``), then kind + extension."""
    suffix = path.suffix.lower()
    if kind is None:
        for f in FORMATS:
            if f.detect is not None and suffix in f.extensions and f.detect(path):
                return f
        kind = "scores"
    for f in FORMATS:
        if f.kind == kind and suffix in f.extensions:
            return f
    exts = [e for f in FORMATS if f.kind == kind for e in f.extensions]
    raise LoaderError(f"{path}: {kind} must be one of {', '.join(exts)}, got {suffix!r}")


def load_scoremap(path: str | Path, **options: Any) -> Grid:
    """Load any supported scoremap file, dispatching on :data:`FORMATS` by ``kind`` and extension.

    ``kind="bathymetry"`` reads .npy/.npz/.tif as depths (an .npz holding ``depth`` and no ``scores`` is
    bathymetry automatically). ``band_expression`` is an alias of ``expression``. ``fence`` / ``keep_out`` (polygon
    files, ``core/areas.py``) make the cells outside the fence or inside a keep-out zone non-navigable (the grid
    needs a ``geo_origin``). ``normalize=True`` rescales
    the scores so the maximum is 1 (the scale the policy was trained on). Other options go to the format's
    loader; an option the format does not take is an error naming it.
    """
    p = Path(path)
    src = str(p)
    kind = options.pop("kind", None)
    if "band_expression" in options:  # alias: the name the docs and node parameters use for it
        if "expression" in options:
            raise LoaderError(f"{src}: give either expression or band_expression, not both")
        options["expression"] = options.pop("band_expression")
    normalize = options.pop("normalize", False)
    area_options = {k: v for k in ("fence", "keep_out") if (v := options.pop(k, None)) is not None}
    if not isinstance(normalize, bool):
        raise LoaderError(f"{src}: option normalize must be true or false, got {normalize!r}")
    if kind is not None and kind not in KINDS:
        raise LoaderError(f"{src}: option kind must be one of {', '.join(KINDS)}, got {kind!r}")
    suffix = p.suffix.lower()
    if suffix not in KNOWN_EXTENSIONS:
        raise LoaderError(
            f"{src}: unknown scoremap extension {suffix or '(none)'!r}; known: {', '.join(KNOWN_EXTENSIONS)}"
        )
    require_file(p)
    loader = _format_of(p, kind).load
    accepted = [n for n, prm in inspect.signature(loader).parameters.items() if prm.kind is prm.KEYWORD_ONLY]
    if area_options and "fence" in accepted:  # the format crops to the fence itself (GeoTIFF)
        options.update(area_options)
        area_options = {}
    for name in options:
        if name not in accepted:
            raise LoaderError(
                f"{src}: option {name!r} does not apply to {loader.__name__} ({suffix}); "
                f"valid: {', '.join(accepted + _GENERIC_OPTIONS)}"
            )
    grid = loader(p, **options)
    if area_options:
        from ..areas import apply_area, load_area

        grid = apply_area(grid, load_area(area_options.get("fence"), area_options.get("keep_out")))
    if normalize:
        peak = float(grid.scores.max())
        if peak > 0:
            grid = grid.with_scores(grid.scores / peak)
    return grid


__all__ = [
    "FORMATS", "KINDS", "KNOWN_EXTENSIONS", "BandExpression", "LoaderError", "ScoremapFormat", "bathymetry_scores",
    "evaluate_band_expression", "load_bathymetry", "load_image", "load_nav2_yaml", "load_npy", "load_npz",
    "load_scoremap", "nav2_occupancy", "read_image_bands", "save_npz", "scores_from_image_array",
]
