"""The truth field of a rehearsal and the simulated sensor that measures it.

Why: the prior scoremap is only a guess; in the field a boat measures the real quantity. A rehearsal that
planned on the prior and scored on the prior cannot show what a wrong prior costs, so simulation draws the
measured values from a *truth field* distinct from the prior (same grid geometry) plus seeded noise, and the
report can score both.

Truth specs (:func:`truth_field`), all on the prior's cells:
- a scoremap file (``*.npz``, ``*.tif``, ...): loaded with ``load_scoremap`` and read at each prior cell centre
  (through the map frame, so a georeferenced truth raster may have another resolution or extent);
- ``prior``: the prior itself (a perfect prior);
- ``shifted:DX,DY``: the prior moved DX metres east and DY north (hotspots not where the prior put them);
- ``perturbed:S``: the prior plus smooth seeded noise of relative strength S (0..1), clipped at 0;
- ``missing:A,W``: the prior plus a hotspot it lacks: a Gaussian of amplitude A × the prior's peak and width
  (standard deviation) W metres, centred on a seeded cell among the quarter of the water where the prior (blurred
  by W) is lowest;
- ``phantom:W``: a hotspot of the prior that is not in the water: the prior times ``1 - exp(-d²/2W²)``, d the
  distance in metres from the prior's highest cell;
- ``affine:G,B``: ``max(G × prior + B × peak, 0)`` (a sensor gain and offset the prior does not share);
- ``contrast:C``: ``peak × (prior / peak)**C`` (C > 1 sharper hotspots, C < 1 flatter);
- a distribution of ``fields.PAPER_DISTRIBUTIONS`` (``gauss_a``, ``reef``, ...): a fresh seeded field.

Noise (:class:`TruthSensor`): Gaussian, standard deviation ``noise_std``; the draw is keyed on
(seed, boat index, cell), so a rerun of the same mission gives the same values (same seed, same result) and
one boat measuring one cell twice reads the same value.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter

from .grid import Grid, GridError

SENSOR_STREAM = 0x5E45


class TruthError(GridError):
    """A truth spec cannot be built; the message names the spec and value."""


def check_truth_spec(spec: str) -> None:
    """Refuse a malformed spec or a missing truth file before any scoremap arrives (a node exits at start-up)."""
    from .fields import PAPER_DISTRIBUTIONS

    if not isinstance(spec, str) or not spec.strip():
        raise TruthError(f"truth: spec must be a non-empty string, got {spec!r}")
    s = spec.strip()
    if s.startswith("shifted:"):
        _numbers(s, 2)
    elif s.startswith("perturbed:"):
        (strength,) = _numbers(s, 1)
        if not 0.0 <= strength <= 1.0:
            raise TruthError(f"truth: {s!r}: strength must be in [0, 1]")
    elif s.startswith("missing:"):
        amp, width = _numbers(s, 2)
        if not (amp > 0 and width > 0):
            raise TruthError(f"truth: {s!r}: amplitude and width must be > 0")
    elif s.startswith("phantom:"):
        (width,) = _numbers(s, 1)
        if not width > 0:
            raise TruthError(f"truth: {s!r}: width must be > 0")
    elif s.startswith("affine:"):
        gain, _ = _numbers(s, 2)
        if not gain >= 0:
            raise TruthError(f"truth: {s!r}: gain must be >= 0")
    elif s.startswith("contrast:"):
        (power,) = _numbers(s, 1)
        if not power > 0:
            raise TruthError(f"truth: {s!r}: contrast must be > 0")
    elif s != "prior" and s not in PAPER_DISTRIBUTIONS:
        if not Path(s).suffix:
            raise TruthError(
                f"truth: {s!r} is not a file, 'prior', 'shifted:DX,DY', 'perturbed:S', 'missing:A,W', 'phantom:W', "
                f"'affine:G,B', 'contrast:C' or one of {', '.join(PAPER_DISTRIBUTIONS)}"
            )
        if not Path(s).is_file():
            raise TruthError(f"truth: {s}: truth file does not exist")


def truth_field(prior: Grid, spec: str, *, seed: int = 0) -> Grid:
    """The truth on the prior's geometry (see the module docstring for ``spec``)."""
    check_truth_spec(spec)
    s = spec.strip()
    rng = np.random.default_rng([int(seed), SENSOR_STREAM])
    if s == "prior":
        scores = np.array(prior.scores)
    elif s.startswith("shifted:"):
        scores = _shifted(prior, s)
    elif s.startswith("perturbed:"):
        scores = _perturbed(prior, s, rng)
    elif s.split(":", 1)[0] in ("missing", "phantom", "affine", "contrast"):
        scores = _edited(prior, s, rng)
    else:
        from .fields import PAPER_DISTRIBUTIONS, make_field

        if s in PAPER_DISTRIBUTIONS:
            scores = np.array(make_field(s, prior.shape, seed=int(seed)).scores)
        else:
            scores = _from_file(prior, s)
    return Grid(np.where(prior.navigable, scores, 0.0), prior.navigable, prior.resolution, prior.origin,
                prior.geo_origin, source=f"truth {s} (seed {seed})")


def _numbers(spec: str, n: int) -> list[float]:
    try:
        vals = [float(v) for v in spec.split(":", 1)[1].split(",")]
    except ValueError:
        vals = []
    if len(vals) != n or not all(np.isfinite(vals)):
        raise TruthError(f"truth: {spec!r} needs {n} number(s) after ':'")
    return vals


def _shifted(prior: Grid, spec: str) -> np.ndarray:
    dx, dy = _numbers(spec, 2)
    h, w = prior.shape
    rows, cols = np.mgrid[0:h, 0:w]
    src_r = np.clip(rows - int(round(dy / prior.resolution)), 0, h - 1)
    src_c = np.clip(cols - int(round(dx / prior.resolution)), 0, w - 1)
    return np.asarray(prior.scores)[src_r, src_c]


def _perturbed(prior: Grid, spec: str, rng: np.random.Generator) -> np.ndarray:
    (strength,) = _numbers(spec, 1)
    noise = gaussian_filter(rng.standard_normal(prior.shape), sigma=max(1.0, min(prior.shape) / 10.0))
    noise /= max(float(np.abs(noise).max()), 1e-12)
    peak = float(np.asarray(prior.scores).max()) or 1.0
    return np.clip(np.asarray(prior.scores) + strength * peak * noise, 0.0, None)


def _edited(prior: Grid, spec: str, rng: np.random.Generator) -> np.ndarray:
    """The ``missing``, ``phantom``, ``affine`` and ``contrast`` truths (module docstring)."""
    kind = spec.split(":", 1)[0]
    p = np.asarray(prior.scores, dtype=np.float64)
    nav = np.asarray(prior.navigable, dtype=bool)
    peak = float(p.max()) or 1.0
    h, w = prior.shape
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    if kind == "affine":
        gain, offset = _numbers(spec, 2)
        return np.clip(gain * p + offset * peak, 0.0, None)
    if kind == "contrast":
        (power,) = _numbers(spec, 1)
        return peak * (p / peak) ** power
    if kind == "phantom":
        (width,) = _numbers(spec, 1)
        r0, c0 = np.unravel_index(int(np.argmax(np.where(nav, p, -1.0))), p.shape)
        sig = width / prior.resolution
        return p * (1.0 - np.exp(-0.5 * ((rows - r0) ** 2 + (cols - c0) ** 2) / sig**2))
    amp, width = _numbers(spec, 2)
    sig = width / prior.resolution
    blurred = gaussian_filter(p, sigma=max(sig, 0.5))
    water = np.argwhere(nav)
    low = water[blurred[nav] <= np.quantile(blurred[nav], 0.25)]
    r0, c0 = low[int(rng.integers(len(low)))]
    return p + amp * peak * np.exp(-0.5 * ((rows - r0) ** 2 + (cols - c0) ** 2) / sig**2)


def _from_file(prior: Grid, path: str) -> np.ndarray:
    from .scoremaps import load_scoremap

    truth = load_scoremap(path)
    if truth.shape == prior.shape and truth.origin == prior.origin and truth.resolution == prior.resolution:
        return np.array(truth.scores)
    if (truth.geo_origin is None) != (prior.geo_origin is None):
        raise TruthError(f"truth: {path} and the prior must both be georeferenced or both not, to be aligned")
    offset = (0.0, 0.0)
    if truth.geo_origin is not None and truth.geo_origin != prior.geo_origin:
        from .geodesy import enu_to_geodetic, geodetic_to_enu

        lat, lon = enu_to_geodetic(0.0, 0.0, *prior.geo_origin)
        offset = geodetic_to_enu(lat, lon, *truth.geo_origin)
    out = np.zeros(prior.shape)
    for r, c in np.argwhere(prior.navigable):
        x, y = prior.cell_center((int(r), int(c)))
        cell = truth.cell_at(x + offset[0], y + offset[1])
        if cell is not None:
            out[r, c] = truth.scores[cell]
    return out


class TruthSensor:
    """A boat's simulated sensor: the truth at the cell under (x, y) plus keyed Gaussian noise."""

    def __init__(self, truth: Grid, *, noise_std: float = 0.0, seed: int = 0, boat_index: int = 0) -> None:
        if not (np.isfinite(noise_std) and noise_std >= 0):
            raise TruthError(f"truth sensor: noise_std must be >= 0, got {noise_std!r}")
        self.truth = truth
        self.noise_std = float(noise_std)
        self.seed = int(seed)
        self.boat_index = int(boat_index)

    def measure(self, x: float, y: float) -> float | None:
        """The value at map point (x, y); None off the grid or on land (nothing to measure)."""
        cell = self.truth.cell_at(x, y)
        return None if cell is None else self.at(cell)

    def at(self, cell: tuple[int, int]) -> float | None:
        """The value measured in ``cell`` (what :meth:`measure` gives anywhere in it); None on land."""
        cell = (int(cell[0]), int(cell[1]))
        if not self.truth.in_bounds(cell) or not self.truth.navigable[cell]:
            return None
        value = float(self.truth.scores[cell])
        if self.noise_std > 0:
            rng = np.random.default_rng([self.seed, SENSOR_STREAM, self.boat_index, cell[0], cell[1]])
            value += self.noise_std * float(rng.standard_normal())
        return value
