"""Images (PNG/JPEG/TIFF/PGM/BMP via OpenCV) scored by a band expression.

Image row 0 is north, grid row 0 is south, so every image-derived array is flipped here. Bands are named
``b0..bN`` in file order plus letter names (``gray``, ``r g b``, ``a``) or the caller's ``band_names``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..grid import Grid
from .expressions import BAND_FUNCTIONS, BandExpression
from .readers import read_image_bands, read_mask
from .validation import LoaderError, lat_lon


def default_band_names(n_bands: int) -> tuple[str, ...]:
    """Letter names for the common layouts; multispectral stacks get only ``b0..bN`` unless named."""
    return {1: ("gray",), 2: ("gray", "a"), 3: ("r", "g", "b"), 4: ("r", "g", "b", "a")}.get(n_bands, ())


def name_bands(
    bands: Sequence[np.ndarray], band_names: Sequence[str] | None = None, source: str = "<image>"
) -> dict[str, np.ndarray]:
    """Map band arrays to names: ``b0..bN`` always, plus letter names (defaults or ``band_names``).

    Values are float64 in the file's raw units (0..255 for 8-bit, 0..65535 for 16-bit), so that integer
    arithmetic never wraps inside an expression.
    """
    arrays = [np.asarray(b, dtype=np.float64) for b in bands]
    if band_names is None:
        names = default_band_names(len(arrays))
    else:
        if isinstance(band_names, str) or len(band_names) != len(arrays):
            raise LoaderError(
                f"{source}: band_names {band_names!r} must name each of the image's {len(arrays)} band(s)"
            )
        names = tuple(band_names)
        for nm in names:
            if not isinstance(nm, str) or not nm.isidentifier() or nm in BAND_FUNCTIONS:
                raise LoaderError(f"{source}: band_names entry {nm!r} is not a valid band name")
        if len(set(names)) != len(names):
            raise LoaderError(f"{source}: band_names {band_names!r} has duplicates")
    out: dict[str, np.ndarray] = {}
    for nm, arr in zip(names, arrays, strict=False):
        out[nm] = arr
    for i, arr in enumerate(arrays):
        out.setdefault(f"b{i}", arr)
    return out


def scores_from_image_array(
    image: np.ndarray,
    expression: str,
    *,
    clip_negative: bool = False,
    band_names: Sequence[str] | None = None,
    source: str = "<image>",
) -> np.ndarray:
    """Band expression over an in-memory image (H, W[, C]) in file band order, row 0 north.

    Returns scores in *grid* order (row 0 south). This is the same path the image loader takes, so
    generated images (fields.py) and image files are scored identically.
    """
    img = np.asarray(image)
    bands = [img] if img.ndim == 2 else [img[:, :, i] for i in range(img.shape[2])]
    named = name_bands(bands, band_names, source)
    return np.flipud(BandExpression(expression, source).evaluate(named, clip_negative=clip_negative))



def load_image(
    path: str | Path,
    *,
    expression: str | None = None,
    clip_negative: bool = False,
    band_names: Sequence[str] | None = None,
    alpha_navigable: bool = False,
    mask: str | Path | None = None,
    resolution: float = 1.0,
    origin: Sequence[float] = (0.0, 0.0),
    geo_origin: Sequence[float] | None = None,
) -> Grid:
    """An image scored by a band expression; image row 0 (north) becomes grid row H-1.

    ``expression`` defaults to ``"gray"`` for single-band images and is required otherwise. With
    ``alpha_navigable`` the alpha band (``a``) gives navigability (alpha > 0 = navigable); ``mask`` is a
    separate mask file (non-zero = navigable).
    """
    p = Path(path)
    src = str(p)
    expr = BandExpression(expression, src) if expression is not None else None  # syntax errors first
    raw = read_image_bands(p)
    bands = name_bands(raw, band_names, src)
    if expr is None:
        if "gray" not in bands:
            raise LoaderError(
                f"{src}: expression is required for a {len(raw)}-band image; bands: {', '.join(bands)}"
            )
        expr = BandExpression("gray", src)
    scores = np.flipud(expr.evaluate(bands, clip_negative=clip_negative))
    nav = None
    if alpha_navigable:
        if "a" not in bands:
            raise LoaderError(
                f"{src}: alpha_navigable=True but the image has no alpha band; bands: {', '.join(bands)}"
            )
        nav = np.flipud(bands["a"] > 0)
    if mask is not None:
        m = read_mask(Path(mask), scores.shape, src)
        nav = m if nav is None else (nav & m)
    return Grid(scores, nav, resolution, tuple(origin), lat_lon(geo_origin, src), source=src)

