"""Upper bounds and the exact optimum (issue 20): how tight, how long, how much memory.

Four parts, each printing figures and ratios:

- ``tight``: held-out fields of ``benchmarks/eval_coordination.py`` (``mog`` mixtures of Gaussians, ``bathy`` the
  reef survey with land; HELD_OUT_SEED), every boat from one shared start (the cell nearest the centre), H = 400:
  the assignment bound (``baselines.bound``), the Lagrangian bound (``baselines.lagrangian``) and the teams the
  project has (``lookahead``, ``sequential``, ``coordinated``, ``maxima``; the best is "the best team found"), with
  bound / best team, and the team searched offline from their plans (``baselines.plan_search``: a feasible team,
  so the optimum lies between it and the bound), with bound / searched, its iterations and CPU time;
- ``scale``: the Lagrangian bound's wall time, process CPU and peak memory (tracemalloc: the numpy tables) at
  64², 128² with 2 and 3 boats;
- ``exact``: the MILP (``baselines.optimum``, HiGHS) on small mixtures of Gaussians: its status, value, gap, wall
  time and peak memory, against both bounds (which must be >= it) and the searched team (searched / optimum);
- ``gap``: where the MoG bound / searched gap sits, per field: one boat against ``--boats`` (one boat has no
  coupling: all the bound's slack there is the walk collecting a cell again), the share of the relaxed walks' value collected
  again and on how many cells (``lagrangian.relaxed_walks``), the search from other seed teams (each boat first
  straight to a different peak, then ``lookahead``: does the search land elsewhere?) and one boat on the field
  coarsened 2x and 4x (block means, H / b, gamma**b).

    .venv/bin/python benchmarks/bench_bound.py [--parts tight,scale,exact,gap] [--fields 5,6] [--boats 2]
        [--families mog,bathy] [--sizes 64,128] [--scale-boats 2,3] [--exact-limit 120] [--exact-sizes 4] [--exact-seeds 2]
        [--search-iterations 40000] [--search-temperature 0] [--gap-iterations 20000] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
from scipy import ndimage

sys.path.insert(0, str(Path(__file__).resolve().parent))
from eval_coordination import HELD_OUT_SEED, bathy_field, mog_field, theta  # noqa: E402

from asv_sampling.core.baselines.bound import upper_bound  # noqa: E402
from asv_sampling.core.baselines.lagrangian import lagrangian_bound, relaxed_walks  # noqa: E402
from asv_sampling.core.baselines.optimum import exact_optimum, model_size  # noqa: E402
from asv_sampling.core.baselines.plan_search import SearchedTeam, search_team  # noqa: E402
from asv_sampling.core.fields import mixture_of_gaussians  # noqa: E402
from asv_sampling.core.grid import Grid  # noqa: E402
from asv_sampling.core.metrics import evaluate_paths  # noqa: E402
from asv_sampling.core.team import TeamResult, resolve_starts, simulate_team  # noqa: E402

HORIZON = 400
TEAMS = ("lookahead", "sequential", "coordinated", "maxima")
SEARCH_SEEDS = ("lookahead", "sequential", "coordinated")  # the plans the offline search starts from
SEARCH_ITERATIONS = 40_000  # about 2-4 minutes of CPU at 64² x 400 with 2 boats
SEARCH_TEMPERATURE = 0.0  # a hill climb (plan_search's docstring: annealing did not help on fields 2, 3)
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


def team_runs(grid: Grid, boats: int, horizon: int) -> dict[str, TeamResult]:
    """The project's teams from the shared start (shipped θ, 20 % range, period 10, seed 0)."""
    return {m: simulate_team(grid, m, boats, horizon, "same", seed=0, policy=theta(), comm_range=0.2, comm_period=10)
            for m in TEAMS}


def rewards_of(runs: dict[str, TeamResult]) -> dict[str, float]:
    return {m: float(r.metrics["discounted_reward"]) for m, r in runs.items()}


def searched(grid: Grid, runs: dict[str, TeamResult], args) -> SearchedTeam:
    """The best team found offline (baselines.plan_search) from the teams' plans, seed 0."""
    return search_team(grid, [runs[m].paths for m in SEARCH_SEEDS], iterations=args.search_iterations, seed=0,
                       temperature=args.search_temperature)


def search_note(found: SearchedTeam, best: float) -> str:
    return (f"searched {found.reward:.2f} ({found.reward / best - 1:+.2%} over the best team; from "
            f"{SEARCH_SEEDS[found.best_seed]}, {found.iterations} iterations, {found.accepted} accepted, "
            f"{found.cpu_s:.1f} s CPU)")


def tight(args, record: dict) -> None:
    print(f"\n== tight: held-out fields, {args.boats} boats from one shared start, H={HORIZON} ==", flush=True)
    ratios: dict[str, list[float]] = {}
    for fam in args.families.split(","):
        for f in (int(x) for x in args.fields.split(",")):
            grid = mog_field(f) if fam == "mog" else bathy_field(f)
            starts = resolve_starts(grid, "same", args.boats)
            runs = team_runs(grid, args.boats, HORIZON)
            teams = rewards_of(runs)
            best_m = max(teams, key=teams.get)
            best = teams[best_m]
            found = searched(grid, runs, args)
            relax = upper_bound(grid, starts, HORIZON)
            lag, wall, cpu, peak = measured(lagrangian_bound, grid, starts, HORIZON)
            ratios.setdefault(fam, []).append(lag.bound / best)
            ratios.setdefault(fam + " searched", []).append(lag.bound / found.reward)
            print(f"{fam} field {f}: teams " + ", ".join(f"{m} {v:.2f}" for m, v in teams.items())
                  + f", {search_note(found, best)}"
                  + f" | assignment bound {relax:.2f} ({relax / best:.3f} x best), plain LP {lag.plain:.2f} "
                  f"({lag.plain / best:.3f} x), Lagrangian {lag.lagrangian:.2f} "
                  f"({lag.lagrangian / best:.3f} x best {best_m}, {lag.bound / found.reward:.3f} x searched), "
                  f"{lag.evaluations} evaluations, {wall:.1f} s wall, {cpu:.1f} s CPU, {peak:.0f} MiB", flush=True)
            record.setdefault("tight", []).append(dict(family=fam, field=f, teams=teams, relaxation=relax,
                                                       plain=lag.plain, lagrangian=lag.lagrangian,
                                                       history=lag.history, wall_s=wall,
                                                       cpu_s=cpu, peak_mib=peak, searched=found.reward,
                                                       search_iterations=found.iterations,
                                                       search_cpu_s=found.cpu_s))
    for fam, r in ratios.items():
        who = "the searched team" if fam.endswith(" searched") else "best team found"
        print(f"{fam.split()[0]}: bound / {who}, mean {np.mean(r):.3f} (max {np.max(r):.3f}; target <= 1.05)")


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
            runs = team_runs(grid, k, horizon)
            teams = rewards_of(runs)
            best_m = max(teams, key=teams.get)
            found = searched(grid, runs, args)
            opt, wall, cpu, peak = measured(exact_optimum, grid, starts, horizon, time_limit=args.exact_limit)
            ok = lag.bound >= max(opt.value, found.reward) - 1e-9 and relax >= opt.value - 1e-9
            print(f"{n}x{n}, H={horizon}, {k} boats, seed {seed}: {model_size(grid, starts, horizon)} variables, "
                  f"{opt.status}, optimum {opt.value:.4f} (dual {opt.dual_bound:.4f}, gap {opt.mip_gap:.2%}), "
                  f"{wall:.1f} s wall, {peak:.0f} MiB | Lagrangian {lag.lagrangian:.4f} "
                  f"({lag.lagrangian / opt.value:.3f} x; plain LP {lag.plain / opt.value:.3f} x), "
                  f"assignment {relax:.4f} ({relax / opt.value:.3f} x), "
                  f"best team {best_m} {teams[best_m]:.4f} ({teams[best_m] / opt.value:.3f} x), searched "
                  f"{found.reward:.4f} ({found.reward / opt.value:.3f} x; {found.iterations} iterations, "
                  f"{found.cpu_s:.1f} s CPU) [{'valid' if ok else 'BOUND BELOW A TEAM'}]", flush=True)
            record.setdefault("exact", []).append(dict(size=n, horizon=horizon, boats=k, seed=seed,
                                                       status=opt.status, value=opt.value, dual=opt.dual_bound,
                                                       gap=opt.mip_gap, wall_s=wall, peak_mib=peak,
                                                       lagrangian=lag.lagrangian, plain=lag.plain, relaxation=relax,
                                                       teams=teams, searched=found.reward))


def peak_first_team(grid: Grid, start: tuple[int, int], peaks: list[tuple[int, int]], horizon: int) -> list:
    """A seed team unlike the online ones: boat i goes straight (rows, then columns) to ``peaks[i]``, then plans
    alone with ``lookahead`` on the field less what its leg entered (open water: the ``mog`` fields have no land)."""
    paths = []
    for peak in peaks:
        leg = [start]
        r, c = start
        while r != peak[0]:
            r += 1 if peak[0] > r else -1
            leg.append((r, c))
        while c != peak[1]:
            c += 1 if peak[1] > c else -1
            leg.append((r, c))
        scores = grid.scores.copy()
        scores[tuple(np.array(leg).T)] = 0.0
        rest = simulate_team(Grid(scores), "lookahead", 1, horizon - len(leg) + 1, [peak], seed=0, policy=theta())
        paths.append(np.vstack([np.array(leg[:-1]), rest.paths[0]]))
    return paths


def gap(args, record: dict) -> None:
    print(f"\n== gap: where the bound / searched gap sits, MoG fields, one shared start, H={HORIZON} ==", flush=True)
    for f in (int(x) for x in args.fields.split(",")):
        grid = mog_field(f)
        row: dict = dict(field=f)
        for k in sorted({1, args.boats}):
            starts = resolve_starts(grid, "same", k)
            runs = team_runs(grid, k, HORIZON)
            found = search_team(grid, [runs[m].paths for m in SEARCH_SEEDS], iterations=args.gap_iterations, seed=0)
            lag = lagrangian_bound(grid, starts, HORIZON)
            walks = relaxed_walks(grid, starts, HORIZON, lag.multipliers)
            value = sum(w.boats * w.value for w in walks)
            again = sum(w.boats * w.again for w in walks)
            per_cell: dict = {}
            for w in walks:
                for _, cell, gain, again_here in w.collections:
                    if again_here:
                        per_cell[cell] = per_cell.get(cell, 0.0) + w.boats * gain
            shares = np.cumsum(sorted(per_cell.values(), reverse=True)) / max(again, 1e-300)
            cells80 = int(np.searchsorted(shares, 0.8) + 1) if per_cell else 0
            print(f"field {f}, {k} boat(s): searched {found.reward:.2f} ({args.gap_iterations} windows), bound "
                  f"{lag.bound:.2f}, bound / searched {lag.bound / found.reward:.3f}; relaxed walks: {again / value:.0%} "
                  f"of their value collected again, on {len(per_cell)} cells (80 % on {cells80})", flush=True)
            row[f"boats{k}"] = dict(searched=found.reward, bound=lag.bound, again_share=again / value,
                                    again_cells=len(per_cell), cells80=cells80)
        start = resolve_starts(grid, "same", 1)[0]
        peaks = hotspot_peaks(grid.scores)[:4]
        candidates = {(p, q): peak_first_team(grid, start, [p, q], HORIZON) for i, p in enumerate(peaks)
                      for q in peaks[i + 1:]}
        seeds = sorted(candidates, key=lambda pq: -first_reward(grid, candidates[pq]))[:3]
        other = []
        for pq in seeds:
            team = search_team(grid, [candidates[pq]], iterations=args.gap_iterations, seed=0)
            other.append(team.reward)
            print(f"  searched from peaks {list(pq)} first: {team.reward:.2f}", flush=True)
        row["peak_seeds"] = other
        for b in (2, 4):
            n = grid.scores.shape[0] // b
            coarse = Grid(grid.scores[: n * b, : n * b].reshape(n, b, n, b).mean(axis=(1, 3)))
            h, gam = HORIZON // b, 0.99 ** b
            cs = resolve_starts(coarse, "same", 1)
            teams = [simulate_team(coarse, m, 1, h, "same", seed=0, policy=theta(), gamma=gam).paths
                     for m in SEARCH_SEEDS]
            found = search_team(coarse, teams, gam, iterations=args.gap_iterations, seed=0)
            bound = lagrangian_bound(coarse, cs, h, gam).bound
            print(f"  coarsened {b}x ({n}x{n}, H {h}), one boat: bound / searched {bound / found.reward:.3f}", flush=True)
            row[f"coarse{b}"] = bound / found.reward
        record.setdefault("gap", []).append(row)


def hotspot_peaks(scores: np.ndarray) -> list[tuple[int, int]]:
    """Cells that are the largest within 3 cells and above 5 % of the top value, highest first."""
    top = (scores == ndimage.maximum_filter(scores, size=7)) & (scores > 0.05 * scores.max())
    return sorted((tuple(int(x) for x in rc) for rc in np.argwhere(top)), key=lambda rc: -scores[rc])


def first_reward(grid: Grid, paths: list) -> float:
    return float(evaluate_paths(grid, paths)["discounted_reward"])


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
    ap.add_argument("--search-iterations", type=int, default=SEARCH_ITERATIONS,
                    help="neighbourhoods of the offline team search (baselines.plan_search) per instance")
    ap.add_argument("--search-temperature", type=float, default=SEARCH_TEMPERATURE,
                    help="its starting annealing temperature, relative to the seed team's reward")
    ap.add_argument("--gap-iterations", type=int, default=20_000, help="windows of each search of the gap part")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    record: dict = {}
    for part in args.parts.split(","):
        {"tight": tight, "scale": scale, "exact": exact, "gap": gap}[part](args, record)
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
