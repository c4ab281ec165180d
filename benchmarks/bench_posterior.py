"""Posterior belief speed (issue 19): a sample's update and a decision at 256² with 1,000 measurements.

Targets: a sample's posterior update (absorb one measurement, write the new field into the belief) <= 20 ms and
a decision <= 50 ms, medians, at 256 x 256 cells with 1,000 measurements. Implementations compared on the same
data (the choice in core/posterior.py rests on this):

- ``ours``: core.posterior (incremental Cholesky row, truncated-kernel mean in numba, belief refill) through
  ``AdaptiveBrain.measure`` (sync per sample: the most frequent schedule);
- ``scipy dense``: the textbook GP with fixed hyperparameters, refactored per sample (``cho_factor`` of the
  n x n covariance) and the mean on every cell from the dense 65,536 x n cross-covariance;
- ``sklearn``: scikit-learn's GaussianProcessRegressor with the same fixed kernel (``optimizer=None``): fit on the
  n measurements, predict every cell (skipped when scikit-learn is not installed: it is not a dependency).

Also: the refits of the geometric schedule (how long the rare slow updates take) and, on a 48² adaptive
scenario, what the refresh tolerance and the sync period cost in reward.

Run: ``python benchmarks/bench_posterior.py [--quick]``. Prints figures, ratios and the machine load.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _walk(shape: tuple[int, int], n: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """A lawnmower-ish boat path: runs of straight moves with turns (as the planners make)."""
    h, w = shape
    r, c, d = h // 2, w // 2, 0
    moves = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    out = []
    for _ in range(n):
        if rng.random() < 0.15:
            d = (d + int(rng.choice([1, 3]))) % 4
        dr, dc = moves[d]
        if not (0 <= r + dr < h and 0 <= c + dc < w):
            d = (d + 2) % 4
            dr, dc = moves[d]
        r, c = r + dr, c + dc
        out.append((r, c))
    return out


def _median_ms(xs: list[float]) -> float:
    return float(np.median(xs)) * 1e3


def bench_update(side: int, n: int, reps: int, spec: str) -> dict[str, float]:
    from asv_sampling.core.adaptive import AdaptiveBrain
    from asv_sampling.core.brains import make_brain
    from asv_sampling.core.coordination import Roster
    from asv_sampling.core.fields import make_field
    from asv_sampling.core.policy import load_theta
    from asv_sampling.core.truth import truth_field

    grid = make_field("gauss_a", (side, side), 90210, resolution=2.5)
    truth = truth_field(grid, spec, seed=4)
    rng = np.random.default_rng(1)
    path = _walk(grid.shape, n + reps, rng)
    values = [float(truth.scores[c] + 0.02 * rng.standard_normal()) for c in path]
    pol = load_theta(None)
    roster = Roster(((side // 2, side // 2),), 0)
    brain = make_brain("adaptive:coordinated", grid, 0, roster, pol)
    assert isinstance(brain, AdaptiveBrain)
    t0 = time.perf_counter()
    refits = []
    for cell, v in zip(path[:n], values[:n], strict=True):
        fits = brain.posterior.fits
        s = time.perf_counter()
        brain.measure(cell, v)
        if brain.posterior.fits != fits:
            refits.append(time.perf_counter() - s)
    build = time.perf_counter() - t0
    times, decide = [], []
    for cell, v in zip(path[n:], values[n:], strict=True):
        brain.sample(cell, 0)
        s = time.perf_counter()
        brain.measure(cell, v)
        times.append(time.perf_counter() - s)
        s = time.perf_counter()
        brain.propose()
        decide.append(time.perf_counter() - s)
    post = brain.posterior
    return {"n": post.n, "update_ms": _median_ms(times), "update_p90_ms": float(np.percentile(times, 90)) * 1e3,
            "decision_ms": _median_ms(decide), "refits": len(refits), "refit_max_ms": max(refits) * 1e3,
            "refit_mean_ms": float(np.mean(refits)) * 1e3, "build_s": build, "length_cells": post.length,
            "registration": post.registration.kind, "shift": post.registration.shift, "_post": post}


def bench_dense(post, reps: int) -> dict[str, float]:
    """The same GP with the same hyperparameters, refactored and predicted densely per sample."""
    from scipy.linalg import cho_factor, cho_solve
    from threadpoolctl import threadpool_limits

    h, w = post.shape
    cells = np.argwhere(np.ones((h, w), dtype=bool)).astype(np.float64)
    x = np.stack([post.rows, post.cols], axis=1).astype(np.float64)
    m0 = post._m0_field()
    r = post.values - m0[post.rows, post.cols]
    out = {}
    for threads in (1, None):
        times = []
        with threadpool_limits(threads):
            for _ in range(reps):
                s = time.perf_counter()
                d = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
                k = post.sf2 * np.exp(-0.5 * d / post.length**2) + post.sn2 * np.eye(len(x))
                alpha = cho_solve(cho_factor(k, lower=True), r)
                mean = np.empty(h * w)
                for lo in range(0, h * w, 8192):
                    c = cells[lo : lo + 8192]
                    dc = (c[:, None, 0] - x[None, :, 0]) ** 2 + (c[:, None, 1] - x[None, :, 1]) ** 2
                    mean[lo : lo + 8192] = (post.sf2 * np.exp(-0.5 * dc / post.length**2)) @ alpha
                times.append(time.perf_counter() - s)
        out[f"dense_ms_threads_{threads or 'all'}"] = _median_ms(times)
        out["dense_max_abs_diff"] = float(np.abs(mean.reshape(h, w) + m0 - post.mean() - 0).max())
    return out


def bench_sklearn(post, reps: int) -> dict[str, float] | None:
    try:
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel
    except ImportError:
        return None
    h, w = post.shape
    cells = np.argwhere(np.ones((h, w), dtype=bool)).astype(np.float64)
    x = np.stack([post.rows, post.cols], axis=1).astype(np.float64)
    m0 = post._m0_field()
    r = post.values - m0[post.rows, post.cols]
    kern = ConstantKernel(post.sf2, "fixed") * RBF(post.length, "fixed")
    times = []
    for _ in range(reps):
        s = time.perf_counter()
        gp = GaussianProcessRegressor(kern, alpha=post.sn2, optimizer=None, normalize_y=False).fit(x, r)
        mean = gp.predict(cells)
        times.append(time.perf_counter() - s)
    return {"sklearn_ms": _median_ms(times),
            "sklearn_max_abs_diff": float(np.abs(mean.reshape(h, w) + m0 - post.mean()).max())}


def bench_reward(quick: bool) -> list[dict]:
    """What the refresh tolerance and the sync period cost in reward (and buy in time), 48², 2 boats."""
    from asv_sampling.core.adaptive import AdaptiveSettings
    from asv_sampling.core.fields import make_field
    from asv_sampling.core.policy import load_theta
    from asv_sampling.core.team import simulate_team
    from asv_sampling.core.truth import truth_field

    pol = load_theta(None)
    variants = [("tol 1e-3, every sample (default)", AdaptiveSettings()),
                ("tol 0 (every change)", AdaptiveSettings(tol=0.0)),
                ("tol 1e-2", AdaptiveSettings(tol=1e-2)),
                ("tol 5e-2", AdaptiveSettings(tol=5e-2))]
    if not quick:
        variants.append(("at broadcast instants only", AdaptiveSettings(sync="instant")))
    fields = [(d, s) for d in ("gauss_a", "reef") for s in range(2 if quick else 4)]
    rows = []
    for label, settings in variants:
        rew, secs = [], 0.0
        for dist, fs in fields:
            grid = make_field(dist, (48, 48), 77000 + fs, resolution=2.5)
            truth = truth_field(grid, "shifted:15,-9")
            s = time.perf_counter()
            res = simulate_team(grid, "adaptive:policy", 1, 150, "0,24", seed=fs, policy=pol, truth=truth,
                                noise_std=0.02, adaptive=settings)
            secs += time.perf_counter() - s
            rew.append(res.truth_metrics["discounted_reward"])
        rows.append({"variant": label, "truth_reward": float(np.mean(rew)),
                     "sem": float(np.std(rew, ddof=1) / np.sqrt(len(rew))), "seconds": secs})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="128² and 300 measurements, fewer repetitions")
    args = ap.parse_args()
    side, n, reps = (128, 300, 10) if args.quick else (256, 1000, 30)
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} "
          f"on {os.cpu_count()} cores")
    for spec in ("perturbed:0.3", "shifted:30,20"):  # a smooth residual (long ℓ: the costly case), a shift
        ours = bench_update(side, n, reps, spec)
        post = ours.pop("_post")
        print(f"ours @ {side}x{side}, truth {spec}, {ours['n']} measurements: update median {ours['update_ms']:.2f} "
              f"ms (p90 {ours['update_p90_ms']:.2f} ms; target <= 20), decision (adaptive:coordinated, 1 boat) "
              f"median {ours['decision_ms']:.2f} ms (target <= 50)")
        print(f"  refits on the way: {ours['refits']} (mean {ours['refit_mean_ms']:.0f} ms, max "
              f"{ours['refit_max_ms']:.0f} ms); building {n} took {ours['build_s']:.1f} s; ℓ = "
              f"{ours['length_cells']:.1f} cells, registration {ours['registration']} {ours['shift']}")
    dense = bench_dense(post, max(3, reps // 10))
    print(f"scipy dense refactor + dense mean: {dense['dense_ms_threads_1']:.0f} ms on 1 BLAS thread, "
          f"{dense['dense_ms_threads_all']:.0f} ms on all ({dense['dense_ms_threads_1'] / ours['update_ms']:.0f}x "
          f"ours); max |mean difference| {dense['dense_max_abs_diff']:.1e}")
    sk = bench_sklearn(post, max(3, reps // 10))
    if sk is None:
        print("sklearn: not installed (not a dependency), skipped")
    else:
        print(f"sklearn GaussianProcessRegressor fit + predict: {sk['sklearn_ms']:.0f} ms "
              f"({sk['sklearn_ms'] / ours['update_ms']:.0f}x ours); max |mean difference| "
              f"{sk['sklearn_max_abs_diff']:.1e}")
    print("reward cost of the refresh rules (adaptive:policy, 1 boat, 48², H 150, shifted 17.5 m, noise 0.02):")
    for row in bench_reward(args.quick):
        print(f"  {row['variant']:34s} truth reward {row['truth_reward']:7.2f} ± {row['sem']:.2f}   "
              f"{row['seconds']:.1f} s")


if __name__ == "__main__":
    main()
