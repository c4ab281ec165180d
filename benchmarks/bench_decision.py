"""Median decision latency (features + policy + map update) on 64², 256², 1024² grids, 1000 cells zeroed.

One decision = ``Policy.act`` (features, softmax, draw) + ``Policy.step`` + ``Belief.zero`` of the new cell, the
same calls the team simulator and the ROS planner make. Targets (issue 2): <= 100 µs at 1024² and the 1024²
figure <= 2x the 64² figure.

    .venv/bin/python benchmarks/bench_decision.py [--theta FILE] [--steps N] [--levels L]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from asv_sampling.core.features import Belief, FeatureLayout
from asv_sampling.core.fields import mixture_of_gaussians
from asv_sampling.core.grid import Grid
from asv_sampling.core.policy import Policy, load_theta


def measure(policy: Policy, size: int, steps: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    grid = Grid(mixture_of_gaussians((size, size), rng))
    belief = Belief(grid, policy.layout)
    belief.zero_many(np.column_stack([rng.integers(0, size, 1000), rng.integers(0, size, 1000)]))
    cell, heading = (size // 2, size // 2), 0
    times = np.empty(steps)
    act, step, zero, clock = policy.act, policy.step, belief.zero, time.perf_counter_ns
    for _ in range(50):  # warm caches and the numba dispatchers
        act(belief, cell, heading, rng)
    for i in range(steps):
        t0 = clock()
        a = act(belief, cell, heading, rng)
        if a is not None:
            cell, heading = step(cell, heading, a)
            zero(cell)
        times[i] = clock() - t0
        if i % 200 == 199:  # keep the walk away from the edges of small maps: restart near the centre
            cell = (int(rng.integers(size // 4, 3 * size // 4)), int(rng.integers(size // 4, 3 * size // 4)))
    return float(np.median(times)) / 1000.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--theta", default=None, help="theta file (default: the shipped theta)")
    ap.add_argument("--levels", type=int, default=None, help="override: zero theta with this many multires rings")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=3, help="report the best median of this many runs")
    args = ap.parse_args()
    if args.levels is not None:
        policy = Policy(FeatureLayout("multires", args.levels))
        rng = np.random.default_rng(0)
        policy.theta = rng.normal(0, 0.1, policy.n_parameters)
    else:
        policy = load_theta(args.theta)
    print(f"policy: layout={policy.layout.to_dict()} action_set={policy.action_set} "
          f"parametrization={policy.parametrization}")
    res = {}
    for size in (64, 256, 1024):
        res[size] = min(measure(policy, size, args.steps, seed) for seed in range(args.repeats))
        print(f"{size:5d}^2: median decision latency {res[size]:7.2f} us")
    ratio = res[1024] / res[64]
    print(f"ratio 1024^2 / 64^2 = {ratio:.2f}  (target <= 2.0)   1024^2 target <= 100 us: "
          f"{'PASS' if res[1024] <= 100 and ratio <= 2 else 'FAIL'}")


if __name__ == "__main__":
    main()
