"""Training throughput in environment steps per second (target >= 100k on the 2-core dev machine).

Times the batched rollout kernel plus the G(PO)MDP gradient (what one training update costs, field generation
excluded) and, separately, whole ``train()`` iterations including field generation and the optimiser step.
Numba compilation is excluded by a warm-up batch.

    .venv/bin/python benchmarks/bench_training.py [--iterations 30] [--parametrization rotation_shared]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from numba import get_num_threads

from asv_sampling.core.policy import Policy
from asv_sampling.core.training import (
    TrainConfig,
    batch_gradient,
    discount_weights,
    random_starts,
    random_training_fields,
    run_batch,
    train,
)


def main() -> None:
    d = TrainConfig()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--parametrization", default=d.parametrization)
    ap.add_argument("--action-set", default=d.action_set)
    ap.add_argument("--contrast", action=argparse.BooleanOptionalAction, default=d.contrast)
    args = ap.parse_args()
    cfg = TrainConfig(iterations=args.iterations, parametrization=args.parametrization,
                      action_set=args.action_set, contrast=args.contrast, eval_every=10**9)
    rng = np.random.default_rng(0)
    pol = Policy(cfg.layout(), cfg.action_set, cfg.parametrization)
    pol.theta = rng.normal(0, 0.3, pol.n_parameters)
    disc = discount_weights(cfg.discount, cfg.horizon, cfg.gamma, cfg.kappa)
    m = cfg.fields_per_batch * cfg.rollouts_per_field
    batches = []
    for _ in range(args.iterations + 1):
        fields, navs = random_training_fields(cfg, rng, cfg.fields_per_batch)
        starts, heads = random_starts(navs, rng)
        batches.append((fields, navs, starts, heads, rng.random((m, cfg.horizon))))
    b = run_batch(pol, *batches[0][:4], cfg.rollouts_per_field, batches[0][4], disc)  # compile / load cache
    batch_gradient(pol, b)
    t0 = time.perf_counter()
    for fields, navs, starts, heads, u in batches[1:]:
        b = run_batch(pol, fields, navs, starts, heads, cfg.rollouts_per_field, u, disc)
        batch_gradient(pol, b)
    dt = time.perf_counter() - t0
    steps = args.iterations * m * cfg.horizon
    print(f"machine: {os.cpu_count()} CPUs, numba threads {get_num_threads()}; load average "
          f"{os.getloadavg()[0]:.1f}")
    print(f"config: layout={cfg.layout().to_dict()} action_set={cfg.action_set} "
          f"parametrization={cfg.parametrization} m={m} horizon={cfg.horizon} maps {cfg.min_size}..{cfg.max_size}")
    print(f"rollouts + gradient: {steps / dt:12,.0f} env steps/s  ({steps} steps in {dt:.2f} s)")
    t0 = time.perf_counter()
    res = train(cfg, progress=False)
    dt = time.perf_counter() - t0
    print(f"train() end to end : {res.env_steps / dt:12,.0f} env steps/s  (incl. field generation, optimiser, "
          f"one validation)")
    ok = res.env_steps / dt >= 1e5
    print(f"target >= 100,000 env steps/s (end to end): {'PASS' if ok else 'FAIL'}")


if __name__ == "__main__":
    main()
