"""Seeded synthetic scoremaps: the paper's training and test distributions."""

from __future__ import annotations

import numpy as np


def mixture_of_gaussians(
    shape: tuple[int, int],
    rng: np.random.Generator,
    n_components: int | None = None,
    width_range: tuple[float, float] = (0.04, 0.18),
    weight_range: tuple[float, float] = (0.3, 1.0),
) -> np.ndarray:
    """Sum of isotropic-ish Gaussian hotspots (paper Fig. 5a,b; the training distribution).

    Widths are fractions of the map's larger side so fields look alike at every map size; the result is
    scaled to a maximum of 1 so that features and rewards are comparable across training fields.
    """
    h, w = int(shape[0]), int(shape[1])
    if h <= 0 or w <= 0:
        raise ValueError(f"mixture_of_gaussians: shape must be positive, got {shape}")
    k = int(rng.integers(2, 9)) if n_components is None else int(n_components)
    if k < 1:
        raise ValueError(f"mixture_of_gaussians: n_components must be >= 1, got {n_components}")
    size = max(h, w)
    rows = np.arange(h, dtype=np.float64)[:, None]
    cols = np.arange(w, dtype=np.float64)[None, :]
    field = np.zeros((h, w))
    for _ in range(k):
        cr, cc = rng.uniform(0, h), rng.uniform(0, w)
        sr, sc = rng.uniform(*width_range, size=2) * size
        weight = rng.uniform(*weight_range)
        field += weight * np.exp(-0.5 * (((rows - cr) / sr) ** 2 + ((cols - cc) / sc) ** 2))
    peak = field.max()
    return field / peak if peak > 0 else field
