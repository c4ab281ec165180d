"""The posterior belief (core.posterior): the GP it claims to be, re-registration, determinism, settings."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.core.fields import make_field
from asv_sampling.core.grid import Grid
from asv_sampling.core.posterior import Posterior, PosteriorError, PosteriorSettings
from asv_sampling.core.truth import truth_field


def _walk(truth: Grid, n: int, seed: int, noise: float = 0.02) -> list[tuple[int, int, float]]:
    """A seeded random walk's measurements of ``truth`` (what a boat reads)."""
    rng = np.random.default_rng(seed)
    h, w = truth.shape
    r, c = h // 2, w // 2
    out = []
    for _ in range(n):
        r = int(np.clip(r + rng.integers(-1, 2), 0, h - 1))
        c = int(np.clip(c + rng.integers(-1, 2), 0, w - 1))
        out.append((r, c, float(truth.scores[r, c] + noise * rng.standard_normal())))
    return out


def _dense(post: Posterior) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of the same GP by the textbook dense formulas (no truncation, no increments)."""
    x = np.stack([post.rows, post.cols], axis=1).astype(float)
    h, w = post.shape
    cells = np.argwhere(np.ones((h, w), dtype=bool)).astype(float)

    def k(a, b):
        d = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
        return post.sf2 * np.exp(-0.5 * d / post.length**2)

    kxx = k(x, x) + post.sn2 * np.eye(len(x))
    ks = k(cells, x)
    m0 = post._m0_field()
    mean = m0.ravel() + ks @ np.linalg.solve(kxx, post.values - m0[post.rows, post.cols])
    var = post.sf2 - np.einsum("ij,ij->i", ks, np.linalg.solve(kxx, ks.T).T)
    return mean.reshape(h, w), var.reshape(h, w)


def test_mean_and_variance_are_the_gaussian_process():
    prior = make_field("gauss_a", (20, 20), 3)
    post = Posterior(prior, PosteriorSettings(register="none", first_fit=10))
    post.add(_walk(truth_field(prior, "perturbed:0.3", seed=1), 60, 0))
    assert post.fits >= 1  # the hyperparameters were fitted, then the dense formulas use the same ones
    mean, var = _dense(post)
    assert np.abs(post.mean() - mean).max() < 2e-3 * post.peak  # truncated at 4 length scales: 3e-4 relative
    assert np.abs(post.variance() - var).max() < 2e-3 * post.sf2
    # kept up to date sample by sample once asked for, equal to computing it afresh
    post.add([(2, 3, 0.4), (2, 4, 0.41)])
    tracked = post.variance().copy()
    post._var = None
    assert np.abs(post.variance() - tracked).max() < 1e-4 * post.sf2  # (a fresh one may use the exact kernel)


def test_a_shifted_prior_is_re_registered():
    prior = make_field("gauss_a", (40, 40), 7, resolution=2.5)
    truth = truth_field(prior, "shifted:15,-10")  # 6 cells east, 4 south
    post = Posterior(prior)
    post.add(_walk(truth, 200, 2))
    assert post.registration.kind == "shifted"
    assert post.registration.shift == (-4, 6)
    rmse_prior = np.sqrt(np.mean((prior.scores - truth.scores) ** 2))
    rmse_post = np.sqrt(np.mean((post.mean() - truth.scores) ** 2))
    assert rmse_post < 0.2 * rmse_prior


def test_a_right_prior_is_left_alone():
    prior = make_field("reef", (40, 40), 4)
    post = Posterior(prior)
    post.add(_walk(prior, 200, 3, noise=0.1))
    assert post.registration.kind == "identity"  # noise alone never buys a shift
    assert np.sqrt(np.mean((post.mean() - prior.scores) ** 2)) < 0.03


def test_the_state_is_a_function_of_the_ordered_observations():
    prior = make_field("gauss_a", (24, 24), 1)
    obs = _walk(truth_field(prior, "shifted:4,3"), 90, 5)
    one = Posterior(prior)
    for o in obs:
        one.add([o])
    batched = Posterior(prior)
    for lo in range(0, len(obs), 17):
        batched.add(obs[lo : lo + 17])
    shared: dict = {}
    memo_a, memo_b = Posterior(prior, memo=shared), Posterior(prior, memo=shared)
    memo_a.add(obs)
    memo_b.add(obs)
    for p in (batched, memo_a, memo_b):
        assert p.digest == one.digest and p.fits == one.fits
        assert np.array_equal(p.mean(), one.mean())  # bit for bit: the refits happen at the same counts
    other = Posterior(prior)
    other.add(obs[::-1])
    assert other.digest != one.digest


def test_no_prior_fits_a_constant_mean():
    prior = make_field("gauss_a", (16, 16), 2)
    post = Posterior(prior, PosteriorSettings(register="offset"), zero_prior=True)
    assert np.all(post.mean() == 0)
    post.add([(r, c, 0.5) for r in range(0, 16, 3) for c in range(0, 16, 3)])
    assert post.registration.kind == "offset"
    assert np.allclose(post.mean(), 0.5, atol=0.02)


def test_bad_settings_and_observations_name_the_field():
    for kwargs, word in (({"register": "sideways"}, "register"), ({"length_m": (3.0, 1.0)}, "length_m"),
                         ({"growth": 1.0}, "growth"), ({"first_fit": 1}, "first_fit"),
                         ({"penalty": -1}, "penalty"), ({"truncate": 0.5}, "truncate")):
        with pytest.raises(PosteriorError, match=word):
            PosteriorSettings(**kwargs)
    post = Posterior(make_field("gauss_a", (8, 8), 0))
    with pytest.raises(PosteriorError, match="outside"):
        post.add([(9, 0, 1.0)])
    with pytest.raises(PosteriorError, match="finite"):
        post.add([(1, 1, float("nan"))])
