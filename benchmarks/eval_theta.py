"""Quality of a θ: the policy vs a random walk and a one-step greedy policy on 20 held-out fields.

Held-out fields: ``mixture_of_gaussians`` drawn from the distribution the shipped θ is trained on (see its
metadata ``training.fields``): 2..24 hotspots per field, widths log-uniform in [0.005, 0.18] of the map side
(narrow spots and broad blobs alike), weights in [0.3, 1]; square maps of random side in [48, 128] (larger
than training's 32..96: generalisation in size), no islands. ``--paper-fields`` gives the generator's own
default instead (2..8 broad hotspots, widths uniform in [0.04, 0.18]), where one-step greedy is close to the
best local strategy. The fields come from a seed the trainer never uses (training seeds the generator with
``--seed``, validation with training.VALIDATION_SEED). One boat, horizon 400, γ = 0.99, random navigable start per field (the same
for every policy), ``--episodes`` seeded episodes per field averaged into one figure per field; the table gives
mean ± standard error over the 20 fields. Episodes run through Policy.act / step / Belief.zero, the deployed
code path.

    .venv/bin/python benchmarks/eval_theta.py [--theta FILE] [--fields 20] [--episodes 5] [--paper-fields]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from asv_sampling.core.features import Belief
from asv_sampling.core.fields import mixture_of_gaussians
from asv_sampling.core.grid import Grid
from asv_sampling.core.policy import GreedyPolicy, RandomWalkPolicy, load_theta
from asv_sampling.core.training import episode_return

HELD_OUT_SEED = 777_000_2
COMPONENTS = (2, 24)  # the shipped θ's training distribution (train_policy --min/--max-components)
WIDTHS = (0.005, 0.18)  # train_policy --width-range ... --width-dist log
SIZES = (48, 128)


def held_out_field(n: int, rng: np.random.Generator, paper: bool) -> np.ndarray:
    """One held-out field: the training distribution, or the generator's default (``paper``)."""
    if paper:
        return mixture_of_gaussians((n, n), rng)
    k = int(rng.integers(COMPONENTS[0], COMPONENTS[1] + 1))
    return mixture_of_gaussians((n, n), rng, n_components=k, width_range=WIDTHS, log_widths=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--theta", default=None, help="θ file (default: the shipped config/theta_default.yaml)")
    ap.add_argument("--fields", type=int, default=20)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--horizon", type=int, default=400)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--paper-fields", action="store_true",
                    help="the generator's default fields (2..8 broad hotspots) instead of the training distribution")
    args = ap.parse_args()
    theta = load_theta(args.theta)
    rng = np.random.default_rng(HELD_OUT_SEED)
    problems = []
    for _ in range(args.fields):
        n = int(rng.integers(SIZES[0], SIZES[1] + 1))
        grid = Grid(held_out_field(n, rng, args.paper_fields))
        start = (int(rng.integers(n)), int(rng.integers(n)))
        problems.append((grid, start, int(rng.integers(8))))
    policies = {
        "theta (stochastic)": (theta, False),
        "theta (greedy argmax)": (theta, True),
        "random walk": (RandomWalkPolicy(theta.action_set), False),
        "one-step greedy": (GreedyPolicy(theta.action_set), False),
    }
    table = {}
    for name, (pol, greedy) in policies.items():
        per_field = []
        for f, (grid, start, heading) in enumerate(problems):
            rets = [
                episode_return(pol, lambda g=grid: Belief(g, theta.layout), start, heading, args.horizon,
                               args.gamma, np.random.default_rng([HELD_OUT_SEED, f, e]), greedy)
                for e in range(args.episodes)
            ]
            per_field.append(np.mean(rets))
        per_field = np.array(per_field)
        table[name] = per_field
    print(f"theta: {getattr(theta, 'source', args.theta)}  layout={theta.layout.to_dict()} "
          f"action_set={theta.action_set} parametrization={theta.parametrization}")
    dist = ("generator default: 2..8 hotspots, widths U[0.04, 0.18]" if args.paper_fields else
            f"training distribution: {COMPONENTS[0]}..{COMPONENTS[1]} hotspots, widths log-U[{WIDTHS[0]}, {WIDTHS[1]}]")
    print(f"{args.fields} held-out mixture-of-Gaussians fields ({SIZES[0]}..{SIZES[1]} cells square; {dist}), "
          f"one boat, horizon "
          f"{args.horizon}, gamma {args.gamma}, {args.episodes} episodes/field")
    print(f"{'policy':24s} {'discounted reward':>20s}")
    for name, v in table.items():
        print(f"{name:24s} {v.mean():10.3f} ± {v.std(ddof=1) / np.sqrt(v.size):6.3f}")
    best = table["theta (stochastic)"]
    ok = all(best.mean() > table[b].mean() for b in ("random walk", "one-step greedy"))
    for b in ("one-step greedy", "random walk"):
        diff = best - table[b]
        print(f"paired difference theta (stochastic) - {b}: {diff.mean():+.3f} ± "
              f"{diff.std(ddof=1) / np.sqrt(diff.size):.3f} (SE), theta better on {int((diff > 0).sum())}/"
              f"{args.fields} fields")
    print(f"theta (stochastic) beats both baselines on the mean: {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
