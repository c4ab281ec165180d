"""DARP convergence: iterations / CPU time / method over random start configurations.

Usage: python benchmarks/bench_darp.py [TRIALS] [SIZES]   e.g. 5 32,64
"""

import sys
import time

import numpy as np

from asv_sampling.core.baselines.darp import darp_partition, darp_seeds
from asv_sampling.core.grid import Grid


def obstacles(n, rng):
    nav = np.ones((n, n), bool)
    for _ in range(8):
        r, c = rng.integers(0, n - 4, 2)
        h, w = rng.integers(2, max(3, n // 4), 2)
        nav[r : r + h, c : c + w] = False
    return nav


trials = int(sys.argv[1]) if len(sys.argv) > 1 else 5
sizes = [int(x) for x in sys.argv[2].split(",")] if len(sys.argv) > 2 else [32, 64]
print(
    f"{'n':>4} {'obs':>5} {'start':>6} {'K':>3} | {'conv':>5} {'iters med/max':>14} {'cpu med/max s':>15} {'imb max':>8} methods"
)
for n in sizes:
    for obs in (False, True):
        for start in ("random", "same"):
            for K in (2, 4, 6, 10):
                its, ts, imbs, meths, conv = [], [], [], {}, 0
                for tr in range(trials):
                    rng = np.random.default_rng([n, K, tr, obs])
                    nav = obstacles(n, rng) if obs else np.ones((n, n), bool)
                    g = Grid(np.ones((n, n)), nav)
                    cells = g.navigable_cells()
                    if start == "random":
                        starts = [tuple(x) for x in cells[rng.choice(len(cells), K, replace=False)]]
                    else:
                        starts = [tuple(cells[rng.integers(len(cells))])] * K
                    t = time.perf_counter()
                    res = darp_partition(g, darp_seeds(g, starts), seed=tr)
                    ts.append(res.stats["cpu_s"])
                    s = res.stats
                    its.append(s["iterations"])
                    imbs.append(s["imbalance"])
                    conv += s["converged"]
                    meths[s["method"]] = meths.get(s["method"], 0) + 1
                print(
                    f"{n:>4} {str(obs):>5} {start:>6} {K:>3} | {conv:>2}/{trials:<2} {int(np.median(its)):>6}/{max(its):<6} "
                    f"{np.median(ts):>7.3f}/{max(ts):<7.3f} {max(imbs):>8.3f} {meths}"
                )
