"""Field families for evaluation away from the training fields: seeded generators that ``core.fields`` lacks.

Why here: a method tuned on the paper's fields (``core.fields``: Gaussian mixtures, reef, reaction-diffusion)
must be judged on fields it never saw. Each family is a function ``(side, index) -> Grid`` with its own random
stream ``default_rng([HELD_OUT_SEED, family code, side, index])``, never used by ``train_policy`` (seed 0 and
its validation seed) nor by the suites (their fields derive from ``--seed``). Scores are scaled to a maximum of
1 (like the training fields), land is not navigable and scores 0.

- ``mog``: the θ's training distribution (``core.fields.mixture_of_gaussians``, 2–24 hotspots, widths log-uniform
  in [0.005, 0.18] of the side) — the project's own kind of field, held-out seeds;
- ``bathy``: a reef survey built with the bathymetry loader's rule (a shore to the west, shoals, land);
- ``plumes``: anisotropic, rotated Gaussians on a weak background (elongated plumes, 1–6 of them), written
  here, not with ``core.fields``;
- ``fronts``: a meandering front (score falls with the distance to a random sinuous curve) plus small eddies;
- ``gp``: a smooth Gaussian random field (white noise under a Gaussian filter of 2–10 % of the side), its
  positive part: irregular blobs of every size;
- ``sparse``: 30–90 tiny hotspots (1–2 cells) on a faint background: many small prizes;
- ``islands``: a Gaussian mixture around islands (smooth noise above a threshold: 10–25 % land).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import ndimage

from ..core.fields import _smooth_noise, mixture_of_gaussians
from ..core.grid import Grid
from ..core.scoremaps.bathymetry import bathymetry_scores

HELD_OUT_SEED = 880_008  # never used by train_policy (seed 0) nor its validation set


def _rng(code: int, side: int, f: int) -> np.random.Generator:
    # the 64-cell mog and bathy fields keep the streams benchmarks/eval_coordination.py has always used
    return np.random.default_rng([HELD_OUT_SEED, code, f] if side == 64 and code <= 2 else
                                 [HELD_OUT_SEED, code, side, f])


def _unit(field: np.ndarray) -> np.ndarray:
    peak = float(field.max())
    return field / peak if peak > 0 else field


def _main_water(nav: np.ndarray) -> np.ndarray:
    """The largest 4-connected water body (a lake nobody can reach is no survey area)."""
    labels, n = ndimage.label(nav, structure=[[0, 1, 0], [1, 1, 1], [0, 1, 0]])
    if n <= 1:
        return nav
    sizes = ndimage.sum(nav, labels, range(1, n + 1))
    return labels == 1 + int(np.argmax(sizes))


def mog(side: int, f: int) -> Grid:
    rng = _rng(1, side, f)
    k = int(rng.integers(2, 25))
    return Grid(mixture_of_gaussians((side, side), rng, n_components=k, width_range=(0.005, 0.18), log_widths=True))


def bathy(side: int, f: int) -> Grid:
    rng = _rng(2, side, f)
    rows, cols = np.mgrid[0:side, 0:side].astype(np.float64)
    s = side / 64.0
    depth = 2.0 + 30.0 * cols / side + 10.0 * (_smooth_noise((side, side), rng, 6.0 * s) - 0.5)
    depth -= 6.0 * np.exp(-((cols - 3.0 * s) / (4.0 * s)) ** 2) * (0.5 + _smooth_noise((side, side), rng, 4.0 * s))
    for _ in range(int(rng.integers(3, 7))):  # shoals
        r0, c0 = rng.uniform(0, side), rng.uniform(0.2, 1.0) * side
        w, hgt = rng.uniform(2.5, 7.0) * s, rng.uniform(8, 22)
        depth -= hgt * np.exp(-0.5 * ((rows - r0) ** 2 + (cols - c0) ** 2) / w**2)
    scores, nav = bathymetry_scores(depth, min_depth=0.5, max_depth=15.0, deep="zero", source=f"bathy field {f}")
    nav = _main_water(nav)
    return Grid(np.where(nav, scores, 0.0), nav, 5.0)


def plumes(side: int, f: int) -> Grid:
    rng = _rng(3, side, f)
    rows, cols = np.mgrid[0:side, 0:side].astype(np.float64)
    field = 0.05 * _smooth_noise((side, side), rng, side / 8)
    for _ in range(int(rng.integers(1, 7))):
        r0, c0, ang = rng.uniform(0, side), rng.uniform(0, side), rng.uniform(0, np.pi)
        long_, short = rng.uniform(0.08, 0.3) * side, rng.uniform(0.01, 0.05) * side
        dr, dc = rows - r0, cols - c0
        u, v = dr * np.cos(ang) + dc * np.sin(ang), -dr * np.sin(ang) + dc * np.cos(ang)
        field += rng.uniform(0.3, 1.0) * np.exp(-0.5 * ((u / long_) ** 2 + (v / short) ** 2))
    return Grid(_unit(field))


def fronts(side: int, f: int) -> Grid:
    rng = _rng(4, side, f)
    rows, cols = np.mgrid[0:side, 0:side].astype(np.float64)
    base = rng.uniform(0.3, 0.7) * side
    amp, waves, phase = rng.uniform(0.05, 0.2) * side, rng.uniform(1, 3), rng.uniform(0, 2 * np.pi)
    curve = base + amp * np.sin(2 * np.pi * waves * rows / side + phase)  # the front: col = curve(row)
    width = rng.uniform(0.015, 0.05) * side
    field = np.exp(-(((cols - curve) / width) ** 2)) * (0.4 + 0.6 * _smooth_noise((side, side), rng, side / 10))
    for _ in range(int(rng.integers(2, 6))):  # eddies shed by the front
        r0, c0 = rng.uniform(0, side), base + rng.normal(0, 0.25) * side
        w = rng.uniform(0.02, 0.06) * side
        field += rng.uniform(0.2, 0.6) * np.exp(-0.5 * ((rows - r0) ** 2 + (cols - c0) ** 2) / w**2)
    return Grid(_unit(field))


def gp(side: int, f: int) -> Grid:
    rng = _rng(5, side, f)
    length = rng.uniform(0.02, 0.10) * side
    field = ndimage.gaussian_filter(rng.standard_normal((side, side)), sigma=length, mode="wrap")
    field = np.maximum(field - rng.uniform(0.0, 0.5) * field.std(), 0.0)
    return Grid(_unit(field))


def sparse(side: int, f: int) -> Grid:
    rng = _rng(6, side, f)
    field = 0.03 * _smooth_noise((side, side), rng, side / 6)
    n = int(rng.integers(30, 91))
    r, c = rng.integers(0, side, n), rng.integers(0, side, n)
    spikes = np.zeros((side, side))
    np.add.at(spikes, (r, c), rng.uniform(0.3, 1.0, n))
    field += ndimage.gaussian_filter(spikes, sigma=rng.uniform(0.6, 1.2)) * 6.0
    return Grid(_unit(field))


def islands(side: int, f: int) -> Grid:
    rng = _rng(7, side, f)
    land_noise = _smooth_noise((side, side), rng, side / 14)
    land = land_noise > np.quantile(land_noise, 1.0 - rng.uniform(0.10, 0.25))
    nav = _main_water(~land)
    scores = mixture_of_gaussians((side, side), rng, n_components=int(rng.integers(4, 16)),
                                  width_range=(0.01, 0.12), log_widths=True)
    scores = np.where(nav, scores, 0.0)
    return Grid(_unit(scores), nav)


FAMILIES: dict[str, Callable[[int, int], Grid]] = {
    "mog": mog, "bathy": bathy, "plumes": plumes, "fronts": fronts, "gp": gp, "sparse": sparse, "islands": islands,
}
HELD_OUT = ("plumes", "fronts", "gp", "sparse", "islands")  # never looked at while tuning (docs/EXPERIMENTS.md)


def family_field(family: str, side: int, f: int) -> Grid:
    """Field ``f`` of ``family`` at ``side`` x ``side`` cells; ValueError names an unknown family."""
    if family not in FAMILIES:
        raise ValueError(f"unknown field family {family!r}; expected one of {', '.join(FAMILIES)}")
    return FAMILIES[family](int(side), int(f))
