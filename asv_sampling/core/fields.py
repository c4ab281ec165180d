"""Seeded synthetic scoremaps: the paper's training and test distributions."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .grid import Grid


def mixture_of_gaussians(
    shape: tuple[int, int],
    rng: np.random.Generator,
    n_components: int | None = None,
    width_range: tuple[float, float] = (0.04, 0.18),
    weight_range: tuple[float, float] = (0.3, 1.0),
    log_widths: bool = False,
) -> np.ndarray:
    """Sum of isotropic-ish Gaussian hotspots (paper Fig. 5a,b; the training distribution).

    Widths are fractions of the map's larger side so fields look alike at every map size; the result is
    scaled to a maximum of 1 so that features and rewards are comparable across training fields.
    ``log_widths`` draws widths log-uniformly in ``width_range`` (as many narrow hotspots as broad ones over
    a wide range) instead of uniformly.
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
        if log_widths:
            sr, sc = np.exp(rng.uniform(np.log(width_range[0]), np.log(width_range[1]), size=2)) * size
        else:
            sr, sc = rng.uniform(*width_range, size=2) * size
        weight = rng.uniform(*weight_range)
        field += weight * np.exp(-0.5 * (((rows - cr) / sr) ** 2 + ((cols - cc) / sc) ** 2))
    peak = field.max()
    return field / peak if peak > 0 else field


# ---------------------------------------------------------------------------------------------------------
# the paper's five test distributions (Fig. 5) and the fleet demo field
# ---------------------------------------------------------------------------------------------------------

Seed = int | np.random.Generator


def _rng(seed: Seed) -> np.random.Generator:
    """An int seed gives a fresh generator (same seed, same field); a Generator is used as is."""
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise FieldError(f"seed must be an int or a numpy Generator, got {seed!r}")
    return np.random.default_rng(int(seed))


class FieldError(ValueError):
    """A field generator was asked for something it cannot make; the message names the argument."""


def _shape(shape: tuple[int, int], who: str) -> tuple[int, int]:
    try:
        h, w = (int(s) for s in shape)
    except (TypeError, ValueError):
        raise FieldError(f"{who}: shape must be (rows, cols), got {shape!r}") from None
    if h <= 0 or w <= 0:
        raise FieldError(f"{who}: shape must be positive, got {shape!r}")
    return h, w


def _resize(field: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Resample to ``shape``: area averaging when shrinking, bilinear (no overshoot) when growing."""
    import cv2

    h, w = shape
    if field.shape == (h, w):
        return field.copy()
    shrinking = h <= field.shape[0] and w <= field.shape[1]
    interp = cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR
    out = cv2.resize(np.ascontiguousarray(field, dtype=np.float64), (w, h), interpolation=interp)
    return np.maximum(out.reshape(h, w), 0.0)


def _unit_max(field: np.ndarray) -> np.ndarray:
    peak = float(field.max())
    return field / peak if peak > 0 else field


def _smooth_noise(shape: tuple[int, int], rng: np.random.Generator, sigma: float) -> np.ndarray:
    """Low-pass white noise scaled to [0, 1]: the texture of every synthetic image here."""
    from scipy.ndimage import gaussian_filter

    f = gaussian_filter(rng.standard_normal(shape), sigma=sigma, mode="reflect")
    span = float(np.ptp(f))
    return (f - f.min()) / span if span > 0 else np.zeros(shape)


def gauss_a(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """Fig. 5(a): a few (2-4) broad hotspots, widths 10-22% of the map."""
    k = int(rng.integers(2, 5))
    return mixture_of_gaussians(shape, rng, n_components=k, width_range=(0.10, 0.22), weight_range=(0.5, 1.0))


def gauss_b(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """Fig. 5(b): many (10-16) narrow hotspots, widths 2.5-7% of the map, uneven weights."""
    k = int(rng.integers(10, 17))
    return mixture_of_gaussians(
        shape, rng, n_components=k, width_range=(0.025, 0.07), weight_range=(0.2, 1.0)
    )


# --- (c) reef from an RGB aerial image --------------------------------------------------------------------

#: Reef index over the synthetic aerial image: brown coral has red well above blue, sand has them about
#: equal, deep water is blue (negative index, clipped to 0).
REEF_EXPRESSION = "clip((r - b) / (r + b + 1), 0, 1)"
REEF_IMAGE_SHAPE = (96, 96)
REEF_IMAGE_SEED = 0
_DEEP = np.array([15.0, 60.0, 110.0])
_SAND = np.array([200.0, 205.0, 180.0])
_CORAL = np.array([120.0, 95.0, 62.0])


def reef_rgb_image(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """A synthetic aerial image (H, W, 3) uint8 RGB, row 0 north: reef patches over sand and deep water.

    Depth grows toward a random offshore direction plus low-frequency noise; reef patches are blobs of
    mid-frequency noise in the shallows, with a coral-density texture; sensor noise on top. It stands in
    for the paper's aerial reef image (not redistributable), and is scored through the same band
    expression path as an image file.
    """
    h, w = _shape(shape, "reef_rgb_image")
    size = max(h, w)
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    angle = rng.uniform(0, 2 * np.pi)
    ramp = (np.cos(angle) * (cols / max(w - 1, 1)) + np.sin(angle) * (rows / max(h - 1, 1)) + 1.0) / 2.0
    depth = 0.65 * ramp + 0.35 * _smooth_noise((h, w), rng, size / 6.0)
    depth = (depth - depth.min()) / max(float(np.ptp(depth)), 1e-12)  # every image spans shore to deep
    depth = np.clip((depth - 0.3) / 0.5, 0.0, 1.0)
    depth = depth * depth * (3.0 - 2.0 * depth)  # smoothstep: a shelf, a drop-off, then deep water
    blobs = _smooth_noise((h, w), rng, size / 14.0)
    shallow = np.clip((0.75 - depth) / 0.35, 0.0, 1.0)
    reef = np.clip((blobs - 0.52) / 0.12, 0.0, 1.0) * shallow
    density = 0.55 + 0.45 * _smooth_noise((h, w), rng, max(size / 48.0, 0.7))
    water = (1.0 - depth)[..., None] * _SAND + depth[..., None] * _DEEP
    cover = (reef * density)[..., None]
    img = (1.0 - cover) * water + cover * _CORAL + rng.normal(0.0, 4.0, (h, w, 3))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def reef(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """Fig. 5(c): reef scoremap = :data:`REEF_EXPRESSION` over :func:`reef_rgb_image` (loader path)."""
    from .scoremaps import scores_from_image_array

    return scores_from_image_array(reef_rgb_image(shape, rng), REEF_EXPRESSION, source="reef_rgb_image")


# --- (d), (e) reaction-diffusion algae ---------------------------------------------------------------------

#: Gray-Scott nutrient-algae parameters (grid units: cell = 1, step = 1).
GS_DU, GS_DV = 0.16, 0.08
GS_FEED = (0.03, 0.05)
GS_KILL = 0.06
GS_STEPS = 1600
GS_SIM_SIDE = 128


def reaction_diffusion(
    shape: tuple[int, int],
    rng: np.random.Generator,
    *,
    steps: int = GS_STEPS,
    sim_side: int = GS_SIM_SIDE,
) -> np.ndarray:
    """Fig. 5(d): algae density from a Gray-Scott nutrient-algae reaction-diffusion model.

    With nutrient u and algae v on the grid (zero-flux borders, a closed bay)::

        du/dt = Du lap(u) - u v^2 + F(x) (1 - u)        nutrient: supplied toward 1, consumed by growth
        dv/dt = Dv lap(v) + u v^2 - (F(x) + k) v         algae: autocatalytic growth, loss

    Du = 0.16, Dv = 0.08, k = 0.06, and a seeded, smooth, spatially varying nutrient supply F(x) in
    [0.03, 0.05] (the "different nutrients" of Dai et al. 2014: each region grows its own pattern). It
    starts from u = 1, v = 0 with 4-7 seeded algae patches (u = 0.5, v = 0.25), and is integrated by
    explicit Euler, dt = 1, 5-point Laplacian, for ``steps`` steps (stable: dt * 4 Du = 0.64 < 1), so the
    patches spread as fronts with a labyrinth inside. The model runs on a grid whose longer side is
    ``sim_side`` (so the pattern looks alike at every map size and costs the same) and is resampled to
    ``shape``; the result is v scaled to a maximum of 1.
    """
    h, w = _shape(shape, "reaction_diffusion")
    return _resize(_gray_scott(_sim_shape((h, w), sim_side), rng, steps), (h, w))


def _sim_shape(shape: tuple[int, int], sim_side: int) -> tuple[int, int]:
    h, w = shape
    scale = sim_side / max(h, w)
    return max(8, round(h * scale)), max(8, round(w * scale))


def _gray_scott(shape: tuple[int, int], rng: np.random.Generator, steps: int) -> np.ndarray:
    h, w = shape
    u = np.ones((h, w))
    v = np.zeros((h, w))
    rows, cols = np.mgrid[0:h, 0:w]
    for _ in range(int(rng.integers(4, 8))):
        r0, c0, rad = rng.uniform(0, h), rng.uniform(0, w), rng.uniform(2.0, 4.0)
        patch = (rows - r0) ** 2 + (cols - c0) ** 2 < rad**2
        u[patch], v[patch] = 0.5, 0.25
    v += 0.01 * rng.random((h, w)) * (v > 0)  # break the patches' symmetry
    feed = GS_FEED[0] + (GS_FEED[1] - GS_FEED[0]) * _smooth_noise((h, w), rng, max(h, w) / 6.0)
    loss = feed + GS_KILL
    pu = np.empty((h + 2, w + 2))
    pv = np.empty((h + 2, w + 2))

    def laplacian(x: np.ndarray, pad: np.ndarray) -> np.ndarray:
        pad[1:-1, 1:-1] = x  # zero-flux border: ghost cells copy the edge
        pad[0, 1:-1], pad[-1, 1:-1] = x[0], x[-1]
        pad[1:-1, 0], pad[1:-1, -1] = x[:, 0], x[:, -1]
        return pad[:-2, 1:-1] + pad[2:, 1:-1] + pad[1:-1, :-2] + pad[1:-1, 2:] - 4.0 * x

    for _ in range(int(steps)):
        uvv = u * v * v
        lu = laplacian(u, pu)
        lv = laplacian(v, pv)
        u += GS_DU * lu - uvv + feed * (1.0 - u)
        v += GS_DV * lv + uvv - loss * v
    return _unit_max(np.maximum(v, 0.0))


def trim_window(field: np.ndarray, fraction: float = 0.5) -> tuple[int, int, int, int]:
    """(row0, col0, rows, cols) of the ``fraction``-sized window holding the most score.

    Candidates lie on a 9x9 lattice of offsets; the richest one wins (first on ties), so the trimmed
    section is never an empty stretch of water.
    """
    if not 0.0 < fraction <= 1.0:
        raise FieldError(f"trim_window: fraction must be in (0, 1], got {fraction!r}")
    h, w = field.shape
    th, tw = max(1, round(h * fraction)), max(1, round(w * fraction))
    csum = np.pad(np.cumsum(np.cumsum(field, 0), 1), ((1, 0), (1, 0)))
    best, best_mass = (0, 0), -1.0
    for r0 in np.unique(np.linspace(0, h - th, 9).round().astype(int)):
        for c0 in np.unique(np.linspace(0, w - tw, 9).round().astype(int)):
            mass = csum[r0 + th, c0 + tw] - csum[r0, c0 + tw] - csum[r0 + th, c0] + csum[r0, c0]
            if mass > best_mass + 1e-12:
                best, best_mass = (int(r0), int(c0)), float(mass)
    return best[0], best[1], th, tw


def reaction_diffusion_trimmed(
    shape: tuple[int, int], rng: np.random.Generator, *, fraction: float = 0.5, steps: int = GS_STEPS
) -> np.ndarray:
    """Fig. 5(e): a trimmed section of (d): the richest ``fraction`` window, rescaled to ``shape``.

    The same rng state gives the same underlying (d) simulation, so trimmed(seed) is a zoom into
    diffusion(seed).
    """
    h, w = _shape(shape, "reaction_diffusion_trimmed")
    full = _gray_scott(_sim_shape((h, w), GS_SIM_SIDE), rng, steps)
    r0, c0, th, tw = trim_window(full, fraction)
    return _unit_max(_resize(full[r0 : r0 + th, c0 : c0 + tw], (h, w)))


# --- registry --------------------------------------------------------------------------------------------

PAPER_DISTRIBUTIONS = ("gauss_a", "gauss_b", "reef", "diffusion", "diffusion_trimmed")
_GENERATORS = {
    "gauss_a": gauss_a,
    "gauss_b": gauss_b,
    "reef": reef,
    "diffusion": reaction_diffusion,
    "diffusion_trimmed": reaction_diffusion_trimmed,
}


def make_field(
    name: str,
    shape: tuple[int, int] = (64, 64),
    seed: Seed = 0,
    resolution: float = 1.0,
    geo_origin: tuple[float, float] | None = None,
) -> Grid:
    """One of :data:`PAPER_DISTRIBUTIONS` as a fully navigable Grid, scores scaled to a maximum of 1.

    The unit maximum matches the training fields, so a policy sees every distribution at the scale it
    was trained on. Same name, shape and int seed: identical field.
    """
    if name not in _GENERATORS:
        raise FieldError(f"unknown field {name!r}; valid: {', '.join(PAPER_DISTRIBUTIONS)}")
    hw = _shape(shape, f"make_field({name!r})")
    scores = _unit_max(np.asarray(_GENERATORS[name](hw, _rng(seed)), dtype=np.float64))
    label = seed if not isinstance(seed, np.random.Generator) else "generator"
    return Grid(scores, None, resolution, (0.0, 0.0), geo_origin, source=f"field {name} (seed {label})")


# --- built-in demo field -----------------------------------------------------------------------------------

DEMO_BAY_SHAPE = (40, 40)
DEMO_BAY_RESOLUTION = 5.0
DEMO_BAY_GEO_ORIGIN = (13.19, -59.64)  # off Holetown, west coast of Barbados (the paper's field trials)
DEMO_BAY_SEED = 2024


def demo_bay() -> Grid:
    """The fleet mission demo: a 40x40-cell, 5 m bay off Barbados with four hotspots, a coastline strip
    along the east edge and a small island, both non-navigable; every water cell is reachable.
    """
    rng = np.random.default_rng(DEMO_BAY_SEED)
    h, w = DEMO_BAY_SHAPE
    scores = mixture_of_gaussians(
        (h, w), rng, n_components=4, width_range=(0.06, 0.14), weight_range=(0.5, 1.0)
    )
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    coast = cols >= w - 4 + np.round(1.5 * np.sin(rows / h * 2.0 * np.pi))
    island = ((rows - 27.0) / 3.5) ** 2 + ((cols - 14.0) / 2.5) ** 2 <= 1.0
    navigable = ~(coast | island)
    return Grid(
        _unit_max(np.where(navigable, scores, 0.0)),
        navigable,
        DEMO_BAY_RESOLUTION,
        (0.0, 0.0),
        DEMO_BAY_GEO_ORIGIN,
        source="demo_bay()",
    )


def builtin_field_path(name: str) -> Path:
    """Path of a shipped field file under config/fields/ (source tree or ament share dir)."""
    from ..paths import share_path

    return share_path("config", "fields", name)


def write_builtin_fields(folder: str | Path) -> list[Path]:
    """Regenerate the shipped files: demo_bay.npz and reef_rgb.png (the (c) aerial image, seed 0)."""
    import cv2

    from .scoremaps import save_npz

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    bay = out / "demo_bay.npz"
    save_npz(demo_bay(), bay)
    png = out / "reef_rgb.png"
    rgb = reef_rgb_image(REEF_IMAGE_SHAPE, np.random.default_rng(REEF_IMAGE_SEED))
    if not cv2.imwrite(str(png), np.ascontiguousarray(rgb[:, :, ::-1])):  # OpenCV writes BGR
        raise OSError(f"{png}: OpenCV could not write the image")
    return [bay, png]


if __name__ == "__main__":  # python -m asv_sampling.core.fields [FOLDER]
    import sys

    for written in write_builtin_fields(sys.argv[1] if len(sys.argv) > 1 else "config/fields"):
        print(written)
