"""Upper bounds and the exact optimum (issue 20): how tight, how long, how much memory.

Three parts, each printing figures and ratios:

- ``tight``: held-out fields of ``benchmarks/eval_coordination.py`` (``mog`` mixtures of Gaussians, ``bathy`` the
  reef survey with land; HELD_OUT_SEED), every boat from one shared start (the cell nearest the centre), H = 400:
  the assignment bound (``baselines.bound``), the Lagrangian bound (``baselines.lagrangian``) and the teams the
  project has (``lookahead``, ``sequential``, ``coordinated``, ``maxima``; the best is "the best team found"), with
  bound / best team;
- ``scale``: the Lagrangian bound's wall time, process CPU and peak memory (tracemalloc: the numpy tables) at
  64², 128² with 2 and 3 boats;
- ``exact``: the MILP (``baselines.optimum``, HiGHS) on small mixtures of Gaussians: its status, value, gap, wall
  time and peak memory, against both bounds (which must be >= it).

    .venv/bin/python benchmarks/bench_bound.py [--parts tight,scale,exact] [--fields 5,6] [--boats 2]
        [--families mog,bathy] [--sizes 64,128] [--scale-boats 2,3] [--exact-limit 120] [--exact-sizes 4] [--exact-seeds 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from eval_coordination import HELD_OUT_SEED, bathy_field, mog_field, theta  # noqa: E402

from asv_sampling.core.baselines.bound import upper_bound  # noqa: E402
from asv_sampling.core.baselines.lagrangian import lagrangian_bound  # noqa: E402
from asv_sampling.core.baselines.optimum import exact_optimum, model_size  # noqa: E402
from asv_sampling.core.fields import mixture_of_gaussians  # noqa: E402
from asv_sampling.core.grid import Grid  # noqa: E402
from asv_sampling.core.team import resolve_starts, simulate_team  # noqa: E402

HORIZON = 400
TEAMS = ("lookahead", "sequential", "coordinated", "maxima")
EXACT_SIZES = ((6, 10, 2), (8, 16, 2), (8, 24, 3), (10, 30, 2))  # (side, H, boats)


def measured(fn, *args, **kw):
    """(result, wall s, process CPU s, peak traced MiB) of one call."""
    tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn(*args, **kw)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return out, wall, cpu, peak


def team_rewards(grid: Grid, boats: int, horizon: int) -> dict[str, float]:
    """The project's teams from the shared start (shipped θ, 20 % range, period 10, seed 0)."""
    return {m: float(simulate_team(grid, m, boats, horizon, "same", seed=0, policy=theta(), comm_range=0.2,
                                   comm_period=10).metrics["discounted_reward"]) for m in TEAMS}


def tight(args, record: dict) -> None:
    print(f"\n== tight: held-out fields, {args.boats} boats from one shared start, H={HORIZON} ==", flush=True)
    ratios: dict[str, list[float]] = {}
    for fam in args.families.split(","):
        for f in (int(x) for x in args.fields.split(",")):
            grid = mog_field(f) if fam == "mog" else bathy_field(f)
            starts = resolve_starts(grid, "same", args.boats)
            teams = team_rewards(grid, args.boats, HORIZON)
            best_m = max(teams, key=teams.get)
            relax = upper_bound(grid, starts, HORIZON)
            lag, wall, cpu, peak = measured(lagrangian_bound, grid, starts, HORIZON)
            best = teams[best_m]
            ratios.setdefault(fam, []).append(lag.bound / best)
            print(f"{fam} field {f}: teams " + ", ".join(f"{m} {v:.2f}" for m, v in teams.items())
                  + f" | assignment bound {relax:.2f} ({relax / best:.3f} x best), plain LP {lag.plain:.2f} "
                  f"({lag.plain / best:.3f} x), Lagrangian {lag.lagrangian:.2f} "
                  f"({lag.lagrangian / best:.3f} x best {best_m}), {lag.evaluations} evaluations, {wall:.1f} s wall, "
                  f"{cpu:.1f} s CPU, {peak:.0f} MiB", flush=True)
            record.setdefault("tight", []).append(dict(family=fam, field=f, teams=teams, relaxation=relax,
                                                       plain=lag.plain, lagrangian=lag.lagrangian,
                                                       history=lag.history, wall_s=wall,
                                                       cpu_s=cpu, peak_mib=peak))
    for fam, r in ratios.items():
        print(f"{fam}: bound / best team found, mean {np.mean(r):.3f} (max {np.max(r):.3f}; target <= 1.05)")


def scale(args, record: dict) -> None:
    print(f"\n== scale: the Lagrangian bound, mixture of Gaussians, shared start, H={HORIZON} ==", flush=True)
    for n in (int(x) for x in args.sizes.split(",")):
        rng = np.random.default_rng([HELD_OUT_SEED, 20, n])
        grid = Grid(mixture_of_gaussians((n, n), rng, n_components=12, width_range=(0.005, 0.18), log_widths=True))
        for k in (int(x) for x in args.scale_boats.split(",")):
            starts = resolve_starts(grid, "same", k)
            lag, wall, cpu, peak = measured(lagrangian_bound, grid, starts, HORIZON)
            print(f"{n}x{n}, {k} boats: Lagrangian {lag.lagrangian:.2f} (plain LP {lag.plain:.2f}) "
                  f"vs assignment {lag.relaxation:.2f} "
                  f"({lag.lagrangian / lag.relaxation:.3f}), {lag.evaluations} evaluations, {wall:.1f} s wall, "
                  f"{cpu:.1f} s CPU, peak {peak:.0f} MiB traced", flush=True)
            record.setdefault("scale", []).append(dict(size=n, boats=k, lagrangian=lag.lagrangian, plain=lag.plain,
                                                       relaxation=lag.relaxation, wall_s=wall, cpu_s=cpu,
                                                       peak_mib=peak, evaluations=lag.evaluations))


def exact(args, record: dict) -> None:
    print(f"\n== exact: the MILP (HiGHS, {args.exact_limit:.0f} s limit) on small mixtures of Gaussians ==",
          flush=True)
    for n, horizon, k in EXACT_SIZES[: args.exact_sizes]:
        for seed in range(args.exact_seeds):
            rng = np.random.default_rng([HELD_OUT_SEED, 21, n, seed])
            grid = Grid(mixture_of_gaussians((n, n), rng, n_components=3, width_range=(0.05, 0.3)))
            starts = resolve_starts(grid, "same", k)
            relax = upper_bound(grid, starts, horizon)
            lag = lagrangian_bound(grid, starts, horizon)
            teams = team_rewards(grid, k, horizon)
            best_m = max(teams, key=teams.get)
            opt, wall, cpu, peak = measured(exact_optimum, grid, starts, horizon, time_limit=args.exact_limit)
            ok = lag.bound >= opt.value - 1e-9 and relax >= opt.value - 1e-9
            print(f"{n}x{n}, H={horizon}, {k} boats, seed {seed}: {model_size(grid, starts, horizon)} variables, "
                  f"{opt.status}, optimum {opt.value:.4f} (dual {opt.dual_bound:.4f}, gap {opt.mip_gap:.2%}), "
                  f"{wall:.1f} s wall, {peak:.0f} MiB | Lagrangian {lag.lagrangian:.4f} "
                  f"({lag.lagrangian / opt.value:.3f} x; plain LP {lag.plain / opt.value:.3f} x), "
                  f"assignment {relax:.4f} ({relax / opt.value:.3f} x), "
                  f"best team {best_m} {teams[best_m]:.4f} ({teams[best_m] / opt.value:.3f} x) "
                  f"[{'valid' if ok else 'BOUND BELOW A TEAM'}]", flush=True)
            record.setdefault("exact", []).append(dict(size=n, horizon=horizon, boats=k, seed=seed,
                                                       status=opt.status, value=opt.value, dual=opt.dual_bound,
                                                       gap=opt.mip_gap, wall_s=wall, peak_mib=peak,
                                                       lagrangian=lag.lagrangian, plain=lag.plain, relaxation=relax,
                                                       teams=teams))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", default="tight,scale,exact")
    ap.add_argument("--fields", default="5,6")
    ap.add_argument("--families", default="mog,bathy")
    ap.add_argument("--boats", type=int, default=2)
    ap.add_argument("--sizes", default="64,128")
    ap.add_argument("--scale-boats", default="2,3")
    ap.add_argument("--exact-limit", type=float, default=120.0, help="HiGHS wall-clock limit per instance (s)")
    ap.add_argument("--exact-sizes", type=int, default=len(EXACT_SIZES), help="the first N sizes of EXACT_SIZES")
    ap.add_argument("--exact-seeds", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    record: dict = {}
    for part in args.parts.split(","):
        {"tight": tight, "scale": scale, "exact": exact}[part](args, record)
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
