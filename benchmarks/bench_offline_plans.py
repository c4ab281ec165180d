"""Planning cost of the offline baselines (DARP, lawnmower, bound, smoothing) on larger maps, CPU seconds."""
import time

import numpy as np

from asv_sampling.core.baselines.bound import upper_bound
from asv_sampling.core.baselines.darp import plan_darp_with_division
from asv_sampling.core.baselines.lawnmower import plan_lawnmower
from asv_sampling.core.baselines.smoothing import smooth_path
from asv_sampling.core.grid import Grid

rng = np.random.default_rng(0)
for n, K, H in ((128, 10, 400), (128, 30, 400), (512, 10, 1000)):
    g = Grid(rng.random((n, n)))
    cells = g.navigable_cells()
    starts = [tuple(x) for x in cells[rng.choice(len(cells), K, replace=False)]]
    t = time.process_time()
    paths, div = plan_darp_with_division(g, starts, H, seed=0)
    td = time.process_time() - t
    t = time.process_time()
    plan_lawnmower(g, starts, H)
    tl = time.process_time() - t
    t = time.process_time()
    b = upper_bound(g, starts, H)
    tb = time.process_time() - t
    t = time.process_time()
    smooth_path(g, paths[0], max_waypoints=100)
    ts = time.process_time() - t
    print(
        f"{n}x{n} K={K} H={H}: plan_darp {td:.2f}s (division {div.stats['cpu_s']:.2f}s, {div.stats['iterations']} it, {div.stats['method']}), "
        f"lawnmower {tl:.2f}s, upper_bound {tb:.2f}s, smooth_path {ts:.3f}s"
    )
