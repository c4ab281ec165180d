"""Team simulation throughput: synchronous team steps per second (and boat-steps per second).

One "step" = every boat decides (``Policy.act`` on its own belief), moves and samples; broadcasts every
``--period`` steps at unlimited range (each receiver zeroes the heard cells). Set-up (beliefs, θ) is timed
separately and subtracted: steps/s = H / (t(H) - t(0)). Method ``policy``, mixture-of-Gaussians fields.
Both wall-clock and process-CPU rates are printed: on a shared, loaded machine the CPU figure is the stable one.

    .venv/bin/python benchmarks/bench_team.py [--theta FILE] [--budget SECONDS] [--sizes 128,512] [--boats 2,10,100]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from asv_sampling.core.features import FeatureLayout
from asv_sampling.core.fields import mixture_of_gaussians
from asv_sampling.core.grid import Grid
from asv_sampling.core.policy import Policy, ThetaError, default_theta_path, load_theta
from asv_sampling.core.team import simulate_team


def hand_policy() -> Policy:
    """Stand-in θ (prefers the direction with more mass) when no trained θ is shipped yet."""
    layout = FeatureLayout()
    k = layout.n_features()
    theta = np.zeros((4, k))
    for a, d in enumerate((2, 0, 6, 4)):
        for lev in range(layout.levels):
            theta[a, lev * 16 + d] = 8.0 / (lev + 1)
    return Policy(layout, "four", "per_action", theta.ravel())


def timed(grid: Grid, policy: Policy, boats: int, horizon: int, period: int) -> np.ndarray:
    """(wall, cpu) seconds of one run."""
    t0, c0 = time.perf_counter(), time.process_time()
    simulate_team(grid, "policy", boats, horizon, "random", seed=1, policy=policy, comm_period=period)
    return np.array([time.perf_counter() - t0, time.process_time() - c0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--theta", help="θ file (default: the shipped one, else a hand-set stand-in)")
    ap.add_argument("--budget", type=float, default=2.0, help="target seconds of stepping per configuration")
    ap.add_argument("--sizes", default="128,512")
    ap.add_argument("--boats", default="2,10,100")
    ap.add_argument("--period", type=int, default=10)
    args = ap.parse_args()
    try:
        policy = load_theta(args.theta) if args.theta or default_theta_path().exists() else hand_policy()
        which = args.theta or (str(default_theta_path()) if default_theta_path().exists() else "hand-set stand-in")
    except ThetaError as exc:
        raise SystemExit(f"bench_team: {exc}") from None
    print(f"theta: {which}; layout {policy.layout.to_dict()}; comm period {args.period}, unlimited range")
    warm = Grid(mixture_of_gaussians((32, 32), np.random.default_rng(0)))
    timed(warm, policy, 2, 20, args.period)  # numba caches / dispatchers
    print(f"{'grid':>6} {'boats':>5} {'H':>6} {'setup s':>8} {'steps/s wall':>12} {'steps/s cpu':>11} "
          f"{'boat-steps/s cpu':>16} {'us/boat-step cpu':>16}")
    for size in (int(s) for s in args.sizes.split(",")):
        grid = Grid(mixture_of_gaussians((size, size), np.random.default_rng(size)))
        for boats in (int(b) for b in args.boats.split(",")):
            setup = timed(grid, policy, boats, 0, args.period)
            probe_h = 30  # per-step estimate including set-up: never too optimistic, so H stays in budget
            probe = max(timed(grid, policy, boats, probe_h, args.period).max(), 1e-6)
            horizon = int(np.clip(args.budget / (probe / probe_h), 50, 20000))
            run = np.maximum(timed(grid, policy, boats, horizon, args.period) - setup, 1e-9)
            wall, cpu = horizon / run
            print(f"{size:>4}^2 {boats:>5} {horizon:>6} {setup[0]:>8.3f} {wall:>12.1f} {cpu:>11.1f} "
                  f"{cpu * boats:>16.0f} {1e6 / (cpu * boats):>16.1f}")

if __name__ == "__main__":
    main()
