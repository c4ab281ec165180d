"""The posterior belief: the prior scoremap corrected by the values the boats measured.

Why: a prior map is always wrong somewhere (last month's survey, another tide, a drifted bloom) and the boats
measure the truth at every sample. A boat that plans on ``prior − visited`` keeps sampling where the prior said;
one that plans on the posterior goes where the water is.

Model. A measurement ``y`` at cell ``x`` is ``y = m0(x) + f(x) + ε`` with

- ``m0(x) = g · prior(x − s) + b``: the prior, optionally *re-registered* (a shift ``s`` in whole cells, a gain
  ``g`` and an offset ``b``; identity ``s = 0, g = 1, b = 0`` unless the data support more, below);
- ``f ~ GP(0, σf² k)``, ``k(d) = exp(−d² / 2ℓ²)`` (squared exponential, ``d`` in cells): what the registered
  prior still gets wrong, smooth over ℓ;
- ``ε ~ N(0, σn²)``: the sensor's noise.

The posterior mean ``m0(x) + σf² Σᵢ wᵢ k(x − xᵢ)``, ``w = (K + σn² I)⁻¹ (y − m0(X))``, is what unvisited cells of
the belief take (``core.adaptive``); ``variance()`` gives ``σ²(x)`` for ``β σ`` optimism and the map output.

Fitting (deterministic, no random restarts): at data counts ``first_fit, ⌈first_fit·growth⌉, ...`` (a geometric
schedule: a refit at 1,000 samples costs ~10 ms and happens every ~300 samples) the hyperparameters are chosen by
the log marginal likelihood on a grid of length scales × noise/signal ratios λ = σn²/σf² within bounds, with σf²
profiled out in closed form (``σf² = rᵀ (C + λI)⁻¹ r / m``); past ``fit_points`` data the fit uses an evenly
spaced subsample. At each refit the mean function is chosen among *identity*, *affine* (``g, b`` at s = 0) and
*shifted* (the integer shift within ``max_shift`` whose least-squares affine fit leaves the least residual),
each by its best marginal likelihood minus ``penalty`` nats per extra parameter (the shift search counts as
two parameters plus the log of the number of shifts tried: many candidates, more evidence needed).

Cost. Between refits a sample is one row of an incremental Cholesky factor (a triangular solve, O(n²)) and a
rank-one update of the mean field: ``Δm(x) = c(x) · (y − m(x_new)) / s²`` with ``c`` the posterior covariance with
the new point, a sum of truncated kernels over the data whose weight in it exceeds ``1e-4`` of the largest (the
neighbours along the path), so only the new point's surroundings are touched. Every ``exact_every`` samples and
at each refit the mean is recomputed exactly: a sum of truncated kernels (radius ``truncate · ℓ``, weight
exp(−truncate²/2) = 3e-4 of the peak at the edge) over the data: O(n ℓ²) patch sums in a numba kernel while
that is cheaper, else one FFT convolution of the scattered weights with the kernel (O(H W log(H W)), whatever
n and ℓ) — never the dense O(n · H · W) cross-covariance. ``benchmarks/bench_posterior.py`` measures it against scikit-learn's
GaussianProcessRegressor and dense scipy solves.

Threads: the posterior's linear algebra runs on one BLAS thread (``threadpoolctl``). Its matrices are small
(≤ a few hundred rows in a fit), and a multi-threaded OpenBLAS on a shared, loaded 2-core machine spin-waits:
a 200×200 Cholesky measured 21 ms with 2 threads against 1 ms with one.

Determinism: the state is a function of the ordered list of observations given to :meth:`add` (refits happen at
fixed counts inside a batch, not at batch ends), so two boats that absorb the same observations in the same
order hold bit-identical posteriors. ``digest`` identifies that list.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import fft
from scipy.linalg import LinAlgError, cho_solve, cholesky, solve_triangular
from threadpoolctl import ThreadpoolController

from .grid import Grid

REGISTRATIONS = ("full", "affine", "offset", "none")
_THREADS = ThreadpoolController()


def _one_thread(fn):
    """Run ``fn`` with BLAS on one thread (module docstring: small matrices, shared cores)."""

    def wrapped(*args, **kwargs):
        with _THREADS.limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    wrapped.__doc__, wrapped.__name__ = fn.__doc__, fn.__name__
    return wrapped


class PosteriorError(ValueError):
    """An invalid posterior setting or observation; the message names the field and value."""


@dataclass(frozen=True)
class PosteriorSettings:
    """How the posterior is fitted (module docstring). Lengths in metres; None: derived from the map.

    ``length_m``: bounds of the length scale ℓ (default: one cell to a quarter of the map's shorter side).
    ``ratio``: bounds of λ = σn²/σf². ``register``: ``full`` (shift, gain, offset), ``affine`` (gain, offset),
    ``offset`` (a constant mean always fitted: the no-prior GP of gp_ucb), ``none``. ``max_shift_m``: the largest
    shift tried (default a third of the shorter side). ``penalty``: nats of marginal likelihood an extra mean
    parameter must earn. ``first_fit`` / ``growth``: the refit schedule. ``fit_points``: the fit's subsample.
    """

    length_m: tuple[float, float] | None = None
    ratio: tuple[float, float] = (1e-3, 4.0)
    register: str = "full"
    max_shift_m: float | None = None
    penalty: float = 2.0
    first_fit: int = 12
    growth: float = 1.4
    fit_points: int = 200
    truncate: float = 4.0
    exact_every: int = 64  # samples between exact recomputations of the incrementally updated mean
    lengths: int = 10  # grid points of the length-scale search
    ratios: int = 6  # grid points of the λ search

    def __post_init__(self) -> None:
        if self.register not in REGISTRATIONS:
            raise PosteriorError(f"posterior register must be one of {REGISTRATIONS}, got {self.register!r}")
        if self.length_m is not None:
            lo, hi = (float(v) for v in self.length_m)
            if not 0 < lo <= hi or not math.isfinite(hi):
                raise PosteriorError(f"posterior length_m must be 0 < low <= high, got {self.length_m!r}")
        lo, hi = (float(v) for v in self.ratio)
        if not 0 < lo <= hi or not math.isfinite(hi):
            raise PosteriorError(f"posterior ratio must be 0 < low <= high, got {self.ratio!r}")
        if self.max_shift_m is not None and not float(self.max_shift_m) >= 0:
            raise PosteriorError(f"posterior max_shift_m must be >= 0, got {self.max_shift_m!r}")
        if not float(self.penalty) >= 0:
            raise PosteriorError(f"posterior penalty must be >= 0, got {self.penalty!r}")
        if int(self.first_fit) != self.first_fit or self.first_fit < 3:
            raise PosteriorError(f"posterior first_fit must be an integer >= 3, got {self.first_fit!r}")
        if not float(self.growth) > 1.0:
            raise PosteriorError(f"posterior growth must be > 1, got {self.growth!r}")
        if int(self.fit_points) != self.fit_points or self.fit_points < 10:
            raise PosteriorError(f"posterior fit_points must be an integer >= 10, got {self.fit_points!r}")
        if not 1.0 <= float(self.truncate) <= 8.0:
            raise PosteriorError(f"posterior truncate must be in [1, 8] length scales, got {self.truncate!r}")
        for name in ("lengths", "ratios"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise PosteriorError(f"posterior {name} must be an integer >= 1, got {v!r}")


@dataclass(frozen=True)
class Registration:
    """The mean function ``g · prior(x − s) + b``; ``shift`` = (rows, cols) = (north, east) in cells."""

    shift: tuple[int, int] = (0, 0)
    gain: float = 1.0
    offset: float = 0.0
    kind: str = "identity"  # identity | affine | shifted | offset


# ----------------------------------------------------------------------------------------------- kernels
@njit(cache=True)
def _kernel_sum(out, rows, cols, weights, table, radius):
    """out[x] += Σᵢ weights[i] · table[|Δr|] · table[|Δc|] over the (2·radius+1)² patch of each datum i."""
    hh, ww = out.shape
    for i in range(rows.shape[0]):
        wi = weights[i]
        if wi == 0.0:
            continue
        r0, c0 = rows[i], cols[i]
        for r in range(max(r0 - radius, 0), min(r0 + radius + 1, hh)):
            kr = wi * table[abs(r - r0)]
            for c in range(max(c0 - radius, 0), min(c0 + radius + 1, ww)):
                out[r, c] += kr * table[abs(c - c0)]


@njit(cache=True)
def _pair_variance(out, rows, cols, ainv, table, radius, sf2):
    """out[x] -= sf2² Σᵢⱼ kᵢ(x) Ainv[i, j] kⱼ(x) over pairs whose truncated patches overlap."""
    hh, ww = out.shape
    n = rows.shape[0]
    for i in range(n):
        for j in range(i, n):
            dr = abs(rows[i] - rows[j])
            dc = abs(cols[i] - cols[j])
            if dr > 2 * radius or dc > 2 * radius:
                continue
            a = ainv[i, j] * sf2 * sf2
            if i != j:
                a *= 2.0
            r_lo = max(max(rows[i], rows[j]) - radius, 0)
            r_hi = min(min(rows[i], rows[j]) + radius + 1, hh)
            c_lo = max(max(cols[i], cols[j]) - radius, 0)
            c_hi = min(min(cols[i], cols[j]) + radius + 1, ww)
            for r in range(r_lo, r_hi):
                kr = a * table[abs(r - rows[i])] * table[abs(r - rows[j])]
                for c in range(c_lo, c_hi):
                    out[r, c] -= kr * table[abs(c - cols[i])] * table[abs(c - cols[j])]


@njit(cache=True)
def _forward(chol, b, n):
    """Solve L x = b for the leading n x n block of a lower-triangular factor (rows contiguous: no copy)."""
    x = b.copy()
    for j in range(n):
        s = x[j]
        for k in range(j):
            s -= chol[j, k] * x[k]
        x[j] = s / chol[j, j]
    return x


@njit(cache=True)
def _backward(chol, b, n):
    """Solve Lᵀ x = b for the leading n x n block (row-oriented: each row of L is read once, contiguously)."""
    x = b.copy()
    for j in range(n - 1, -1, -1):
        x[j] = x[j] / chol[j, j]
        xj = x[j]
        for k in range(j):
            x[k] -= chol[j, k] * xj
    return x


def _sq_dists(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    dr = rows[:, None].astype(np.float64) - rows[None, :]
    dc = cols[:, None].astype(np.float64) - cols[None, :]
    return dr * dr + dc * dc


def _log_ml(chol: np.ndarray, resid: np.ndarray, sf2_bounds: tuple[float, float]) -> tuple[float, float]:
    """(log marginal likelihood, σf²) of residuals under σf² (C + λI) with its Cholesky ``chol`` (of C + λI)."""
    m = resid.shape[0]
    alpha = cho_solve((chol, True), resid)
    quad = float(resid @ alpha)
    sf2 = min(max(quad / m, sf2_bounds[0]), sf2_bounds[1])
    logdet = 2.0 * float(np.log(np.diag(chol)).sum()) + m * math.log(sf2)
    return -0.5 * quad / sf2 - 0.5 * logdet - 0.5 * m * math.log(2 * math.pi), sf2


class Posterior:
    """The GP residual posterior over one prior (module docstring). Observations come through :meth:`add`."""

    def __init__(
        self, prior: Grid, settings: PosteriorSettings | None = None, *, zero_prior: bool = False,
        memo: dict | None = None,
    ) -> None:
        """``zero_prior``: no prior at all (gp_ucb: a constant mean). ``memo``: a dict shared by posteriors of
        one simulated team, where refits are kept by :attr:`digest` (boats in contact fit the same data: once)."""
        self.settings = s = settings if settings is not None else PosteriorSettings()
        self.memo = memo
        self.grid = prior
        self.shape = prior.shape
        self.nav = np.asarray(prior.navigable, dtype=bool)
        self.prior = np.zeros(prior.shape) if zero_prior else np.asarray(prior.scores, dtype=np.float64)
        raw_peak = float(np.asarray(prior.scores).max())
        self.peak = raw_peak if raw_peak > 0 else 1.0  # the scale of the field (units of the measurements)
        res = float(prior.resolution)
        short = min(self.shape)
        lo, hi = s.length_m if s.length_m is not None else (res, max(res, short * res / 4.0))
        self.length_bounds = (max(lo / res, 0.5), max(hi / res, lo / res, 0.5))
        self.max_shift = int(round((s.max_shift_m if s.max_shift_m is not None else short * res / 3.0) / res))
        self.sf2_bounds = ((1e-4 * self.peak) ** 2, (4.0 * self.peak) ** 2)
        self.registration = Registration(kind="offset" if s.register == "offset" else "identity")
        # hyperparameters before the first fit: a middling length scale, residuals ~10 % of the peak
        self.length = math.sqrt(self.length_bounds[0] * self.length_bounds[1])
        self.sf2 = (0.1 * self.peak) ** 2
        self.sn2 = (0.05 * self.peak) ** 2
        self.n = 0
        cap = 64
        self._rows = np.zeros(cap, dtype=np.int64)
        self._cols = np.zeros(cap, dtype=np.int64)
        self._y = np.zeros(cap)
        self._chol = np.zeros((cap, cap))
        self._z = np.zeros(cap)  # L⁻¹ (y − m0(X))
        self.next_fit = int(s.first_fit)
        self.fits = 0
        self._hash = 0x9E3779B97F4A7C15
        self._m0: np.ndarray | None = None
        self._mean: np.ndarray | None = None  # kept up to date sample by sample (module docstring)
        self._var: np.ndarray | None = None  # tracked incrementally once computed (between refits)
        self._set_kernel()
        self._mean = self._exact_mean()

    # --- state ------------------------------------------------------------------------------------------
    @property
    def rows(self) -> np.ndarray:
        return self._rows[: self.n]

    @property
    def cols(self) -> np.ndarray:
        return self._cols[: self.n]

    @property
    def values(self) -> np.ndarray:
        return self._y[: self.n]

    @property
    def digest(self) -> int:
        """A 63-bit identity of the ordered observations absorbed (the state is a function of them)."""
        return self._hash & 0x7FFFFFFFFFFFFFFF

    @property
    def hyper(self) -> dict[str, float]:
        return {"length_cells": self.length, "signal_std": math.sqrt(self.sf2), "noise_std": math.sqrt(self.sn2)}

    def _set_kernel(self) -> None:
        self.radius = max(1, int(math.ceil(self.settings.truncate * self.length)))
        d = np.arange(self.radius + 1, dtype=np.float64)
        self._table = np.exp(-0.5 * (d / self.length) ** 2)
        self._kfft: np.ndarray | None = None  # the kernel's transform for FFT sums, built when first needed

    def _sum(self, rows: np.ndarray, cols: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Σᵢ weights[i] k(x − xᵢ) on every cell: patch sums while they are cheaper, else one FFT convolution."""
        h, w = self.shape
        if len(rows) * (2 * self.radius + 1) ** 2 > 12 * (h + self.radius) * (w + self.radius):
            return self._fft_sum(rows, cols, weights)
        out = np.zeros(self.shape)
        _kernel_sum(out, rows, cols, weights, self._table, self.radius)
        return out

    def _fft_sum(self, rows: np.ndarray, cols: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Σᵢ weights[i] k(x − xᵢ) on every cell by one circular convolution padded beyond the kernel's reach."""
        h, w = self.shape
        rad = min(self.radius, max(h, w))
        ph, pw = fft.next_fast_len(h + rad, real=True), fft.next_fast_len(w + rad, real=True)
        if self._kfft is None or self._kfft_shape != (ph, pw):
            t = self._table[: rad + 1]
            kr = np.zeros(ph)
            kc = np.zeros(pw)
            kr[: rad + 1], kc[: rad + 1] = t, t
            kr[ph - rad :], kc[pw - rad :] = t[1:][::-1], t[1:][::-1]
            self._kfft = fft.rfft2(np.outer(kr, kc), workers=1)
            self._kfft_shape = (ph, pw)
        img = np.zeros((ph, pw))
        np.add.at(img, (rows, cols), weights)
        return fft.irfft2(fft.rfft2(img, workers=1) * self._kfft, s=(ph, pw), workers=1)[:h, :w]

    def _grow(self) -> None:
        cap = self._rows.shape[0] * 2
        for name in ("_rows", "_cols", "_y", "_z"):
            old = getattr(self, name)
            new = np.zeros(cap, dtype=old.dtype)
            new[: old.shape[0]] = old
            setattr(self, name, new)
        chol = np.zeros((cap, cap))
        chol[: self.n, : self.n] = self._chol[: self.n, : self.n]
        self._chol = chol

    # --- observations -----------------------------------------------------------------------------------
    @_one_thread
    def add(self, observations) -> None:
        """Absorb observations ``(row, col, value)`` in the order given (refits at their scheduled counts)."""
        for r, c, v in observations:
            r, c, v = int(r), int(c), float(v)
            if not (0 <= r < self.shape[0] and 0 <= c < self.shape[1]) or not math.isfinite(v):
                raise PosteriorError(f"posterior observation ({r}, {c}, {v}) is outside the map or not finite")
            if self.n == self._rows.shape[0]:
                self._grow()
            i = self.n
            self._rows[i], self._cols[i], self._y[i] = r, c, v
            self._hash = ((self._hash ^ (r * 0x100000001B3 + c)) * 0xBF58476D1CE4E5B9
                          + int(np.float64(v).view(np.int64))) & 0xFFFFFFFFFFFFFFFF
            self.n += 1
            if self.n >= self.next_fit:
                self._refit()
                while self.next_fit <= self.n:
                    self.next_fit = int(math.ceil(self.next_fit * self.settings.growth))
            else:
                self._append(i)

    def _kvec(self, i: int) -> np.ndarray:
        dr = self._rows[:i] - self._rows[i]
        dc = self._cols[:i] - self._cols[i]
        return self.sf2 * np.exp(-0.5 * (dr * dr + dc * dc) / (self.length * self.length))

    def _append(self, i: int) -> None:
        """Extend the Cholesky factor of K + σn² I by datum i (no refit)."""
        k = self._kvec(i)
        chol = self._chol
        lrow = _forward(chol, k, i) if i else k
        d2 = self.sf2 + self.sn2 - float(lrow @ lrow)
        d = math.sqrt(max(d2, 1e-12 * (self.sf2 + self.sn2)))
        chol[i, :i] = lrow
        chol[i, i] = d
        resid = self._y[i] - self._m0_at(i)
        self._z[i] = (resid - float(lrow @ self._z[:i])) / d
        a = _backward(chol, lrow, i) if i else np.zeros(0)
        if self._var is not None:  # Δσ² = −(sf2 c)² / s², c/sf2 = k(x, x_i) − Σ_j a_j k(x, x_j) over all the data
            cov = self._sum(np.append(self._rows[i], self._rows[:i]), np.append(self._cols[i], self._cols[:i]),
                            np.append(1.0, -a))
            self._var = np.maximum(self._var - self.sf2 * self.sf2 * cov * cov / (d * d), 0.0)
        if self.n % int(self.settings.exact_every) == 0 or self._mean is None:
            self._mean = self._exact_mean()
            return
        # the mean's rank-one update Δm = sf2 c · innovation / s² (innovation / s² = z_i / d), with c summed over
        # the data that weigh in it (|a_j| > 1e-4 of the largest: the new point's neighbours along the path)
        keep = np.flatnonzero(np.abs(a) > 1e-4 * float(np.abs(a).max())) if i else np.zeros(0, dtype=np.int64)
        cov = self._sum(np.append(self._rows[keep], self._rows[i]), np.append(self._cols[keep], self._cols[i]),
                        np.append(-a[keep], 1.0))
        cov[~self.nav] = 0.0
        delta = cov * (self.sf2 * float(self._z[i]) / d)
        self._mean += delta

    # --- the mean function --------------------------------------------------------------------------------
    def _m0_field(self) -> np.ndarray:
        if self._m0 is None:
            reg = self.registration
            h, w = self.shape
            if reg.shift != (0, 0):
                rr = np.clip(np.arange(h) - reg.shift[0], 0, h - 1)
                cc = np.clip(np.arange(w) - reg.shift[1], 0, w - 1)
                base = self.prior[np.ix_(rr, cc)]
            else:
                base = self.prior
            self._m0 = reg.gain * base + reg.offset
        return self._m0

    def _m0_at(self, i: int) -> float:
        return float(self._m0_field()[self._rows[i], self._cols[i]])

    def _shifted_prior_at(self, rows: np.ndarray, cols: np.ndarray, shifts: np.ndarray) -> np.ndarray:
        """prior(x − s) at the data for each shift (S, 2): (S, n)."""
        h, w = self.shape
        rr = np.clip(rows[None, :] - shifts[:, :1], 0, h - 1)
        cc = np.clip(cols[None, :] - shifts[:, 1:], 0, w - 1)
        return self.prior[rr, cc]

    def _candidates(self, rows: np.ndarray, cols: np.ndarray, y: np.ndarray) -> list[tuple[Registration, float]]:
        """Mean functions to compare, each with its penalty in nats (module docstring)."""
        mode, pen = self.settings.register, float(self.settings.penalty)
        if mode == "offset":
            return [(Registration(offset=float(y.mean()), gain=0.0, kind="offset"), 0.0)]
        out = [(Registration(), 0.0)]
        if mode == "none" or len(y) < 4:
            return out
        p = self.prior[rows, cols]
        out.append((_affine(p, y, (0, 0), "affine"), 2 * pen))
        if mode == "full" and self.max_shift > 0:
            k = self.max_shift
            stride = max(1, k // 10)  # coarse to fine past 10 cells: a lattice, then every shift round its best
            lattice = np.arange(-(k // stride) * stride, k + 1, stride)
            s, p_best = self._best_shift(rows, cols, y, lattice, lattice)
            if stride > 1:
                fr = np.arange(max(s[0] - stride, -k), min(s[0] + stride, k) + 1)
                fc = np.arange(max(s[1] - stride, -k), min(s[1] + stride, k) + 1)
                s, p_best = self._best_shift(rows, cols, y, fr, fc)
            if s != (0, 0):
                out.append((_affine(p_best, y, s, "shifted"), 4 * pen + math.log((2 * k + 1) ** 2)))
        return out

    def _best_shift(self, rows: np.ndarray, cols: np.ndarray, y: np.ndarray, srows: np.ndarray,
                    scols: np.ndarray) -> tuple[tuple[int, int], np.ndarray]:
        """The shift of the lattice srows × scols whose least-squares affine fit leaves the least residual."""
        sr, sc = np.meshgrid(srows, scols, indexing="ij")
        shifts = np.stack([sr.ravel(), sc.ravel()], axis=1)
        ps = self._shifted_prior_at(rows, cols, shifts)  # (S, n)
        pc = ps - ps.mean(axis=1, keepdims=True)
        yc = y - y.mean()
        var = (pc * pc).sum(axis=1)
        cov = pc @ yc
        gain = np.clip(np.where(var > 0, cov / np.where(var > 0, var, 1.0), 0.0), 0.0, 10.0)
        sse = (yc @ yc) - 2 * gain * cov + gain * gain * var
        best = int(np.argmin(sse + 1e-12 * (shifts * shifts).sum(axis=1)))  # ties: the smallest shift
        return (int(shifts[best, 0]), int(shifts[best, 1])), ps[best]

    # --- fitting ------------------------------------------------------------------------------------------
    def _fit_subset(self) -> np.ndarray:
        n, m = self.n, int(self.settings.fit_points)
        if n <= m:
            return np.arange(n)
        return np.unique(np.linspace(0, n - 1, m).round().astype(np.int64))

    def _refit(self) -> None:
        """Choose the mean function and (ℓ, λ, σf²) by marginal likelihood, then refactor everything."""
        key = (self.digest, self.n)
        hit = self.memo.get(key) if self.memo is not None else None
        if hit is None:
            hit = self._search()
            if self.memo is not None:
                self.memo[key] = hit
        if hit is not None:
            reg, ell, sf2, sn2 = hit
            self.registration, self.length, self.sf2, self.sn2 = reg, ell, sf2, sn2
        self.fits += 1
        self._m0 = None
        self._set_kernel()
        self._refactor()

    def _search(self) -> tuple[Registration, float, float, float] | None:
        """The grid search of the refit: (registration, ℓ, σf², σn²), or None when nothing factorised."""
        s = self.settings
        idx = self._fit_subset()
        rows, cols, y = self._rows[idx], self._cols[idx], self._y[idx]
        d2 = _sq_dists(rows, cols)
        lengths = np.geomspace(*self.length_bounds, int(s.lengths))
        ratios = np.geomspace(*s.ratio, int(s.ratios))
        cands = self._candidates(rows, cols, y)
        resids = []
        for reg, _ in cands:
            base = reg.gain * self._shifted_prior_at(rows, cols, np.array([reg.shift]))[0] + reg.offset
            resids.append(y - base)
        best: tuple[float, Registration, float, float, float] | None = None
        eye = np.eye(len(idx))
        for ell in lengths:
            corr = np.exp(-0.5 * d2 / (ell * ell))
            for lam in ratios:
                try:
                    chol = cholesky(corr + lam * eye, lower=True, check_finite=False)
                except LinAlgError:
                    continue
                for (reg, pen), resid in zip(cands, resids, strict=True):
                    lml, sf2 = _log_ml(chol, resid, self.sf2_bounds)
                    score = lml - pen
                    if best is None or score > best[0] + 1e-9:
                        best = (score, reg, float(ell), float(lam), sf2)
        if best is None:
            return None
        _, reg, ell, lam, sf2 = best
        return reg, ell, sf2, max(lam * sf2, (1e-3 * self.peak) ** 2)

    def _refactor(self) -> None:
        n = self.n
        rows, cols = self._rows[:n], self._cols[:n]
        k = self.sf2 * np.exp(-0.5 * _sq_dists(rows, cols) / (self.length * self.length))
        k[np.diag_indices(n)] += self.sn2
        self._chol[:n, :n] = cholesky(k, lower=True, check_finite=False)
        resid = self._y[:n] - self._m0_field()[rows, cols]
        self._z[:n] = solve_triangular(self._chol[:n, :n], resid, lower=True, check_finite=False)
        self._mean = self._exact_mean()
        if self._var is not None:
            self._var = None
            self.variance()

    # --- fields -------------------------------------------------------------------------------------------
    @_one_thread
    def weights(self) -> np.ndarray:
        n = self.n
        if n == 0:
            return np.zeros(0)
        return _backward(self._chol, self._z[:n].copy(), n)

    def mean(self) -> np.ndarray:
        """The posterior mean on every cell (0 on land); a cached array, do not write to it.

        Exact after a refit and every ``exact_every`` samples, rank-one updated in between (module docstring);
        kept eagerly, so it is a function of the ordered observations only, not of when it is asked for.
        """
        if self._mean is None:
            self._mean = self._exact_mean()
        return self._mean

    @_one_thread
    def _exact_mean(self) -> np.ndarray:
        out = self._sum(self.rows, self.cols, self.weights() * self.sf2) if self.n else np.zeros(self.shape)
        out += self._m0_field()
        out[~self.nav] = 0.0
        return out

    @_one_thread
    def variance(self) -> np.ndarray:
        """The posterior variance σ²(x) of f on every cell (truncated kernel; kept up to date once asked for)."""
        if self._var is None:
            n = self.n
            var = np.full(self.shape, self.sf2)
            cells = var.size
            side = 2 * self.radius + 1
            pair_cost = n * n * min(1.0, (2 * side) ** 2 / cells) * side * side
            if n and pair_cost <= n * n * cells / 10:  # local kernels: pairs of overlapping patches
                ainv = cho_solve((self._chol[:n, :n], True), np.eye(n), check_finite=False)
                _pair_variance(var, self.rows, self.cols, ainv, self._table, self.radius, self.sf2)
            elif n:  # kernels as wide as the map: dense triangular solves (BLAS), a block of cells at a time
                flat = var.reshape(-1)
                h, w = self.shape
                allr, allc = np.divmod(np.arange(cells), w)
                block = max(1, 4_000_000 // n)
                for lo in range(0, cells, block):
                    dr = allr[None, lo:lo + block] - self.rows[:, None]
                    dc = allc[None, lo:lo + block] - self.cols[:, None]
                    ks = self.sf2 * np.exp(-0.5 * (dr * dr + dc * dc) / (self.length * self.length))
                    v = solve_triangular(self._chol[:n, :n], ks, lower=True, check_finite=False)
                    flat[lo:lo + block] -= np.einsum("ij,ij->j", v, v)
            np.maximum(var, 0.0, out=var)
            self._var = var
        return self._var

    def std(self) -> np.ndarray:
        return np.sqrt(self.variance())

    def summary(self) -> dict:
        """What a report says of the posterior: data count, hyperparameters, registration."""
        reg = self.registration
        return {"observations": self.n, "fits": self.fits, **self.hyper, "registration": reg.kind,
                "shift_cells": list(reg.shift), "gain": reg.gain, "offset": reg.offset}


def _affine(p: np.ndarray, y: np.ndarray, shift: tuple[int, int], kind: str) -> Registration:
    """Least-squares ``y ≈ g p + b`` with g clipped to [0, 10]."""
    pc = p - p.mean()
    var = float(pc @ pc)
    g = float(np.clip((pc @ (y - y.mean())) / var, 0.0, 10.0)) if var > 0 else 0.0
    return Registration(shift=shift, gain=g, offset=float(y.mean() - g * p.mean()), kind=kind)
