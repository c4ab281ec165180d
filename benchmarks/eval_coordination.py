"""Team planning quality (issue 8): coordinated, lookahead and honest baselines on held-out fields.

Fields (generated here from seeds the trainer never uses; the shipped θ trains with seed 0 and validates with
``training.VALIDATION_SEED``):

- ``mog``: mixtures of Gaussians of the θ's training distribution (2..24 hotspots, widths log-uniform in
  [0.005, 0.18] of the side, weights in [0.3, 1]) on 64 x 64 cells;
- ``bathy``: a real-data-like reef survey built with the bathymetry loader's rule
  (``core.scoremaps.bathymetry.bathymetry_scores``): depths from a shore on the west sloping offshore, low-frequency noise
  and a few shoals; land (depth <= 0) and the 0.5 m draft margin are not navigable, water deeper than 15 m
  scores 0, shallower water scores higher; 64 x 64 cells at 5 m, lakes cut off from the main water removed;
- ``plumes``, ``fronts``, ``gp``, ``sparse``, ``islands`` (``--families``): the families of
  ``asv_sampling/experiments/families.py`` that no generator of ``core.fields`` makes and no lookahead setting
  was tuned on (elongated plumes, a meandering front, a smooth random field, many tiny hotspots, islands);
  after the run a markdown table gives per family and team size policy, lookahead, greedy and the paired ratios.

Trial t of a family uses field ``offset + t % fields`` and run seed ``t``; every method runs on the same (field, seed)
pairs, so ratios are paired. H = 400, γ = 0.99, shared start (the navigable cell nearest the centre) unless a
scenario says otherwise, 20 % range and period 10 unless it says otherwise. Scenarios:

- ``shared``: 1, 2, 3 boats — policy, coordinated, lookahead, sequential (full-information team of the same θ),
  greedy (full-information one-step greedy team), and ``bound``: the relaxation upper bound of
  ``core.baselines.bound`` (no team of any planner collects more), so a ratio target can be read against the
  ceiling: ``bound / greedy`` is the most any planner could reach;
- ``corners``: 2, 3 boats from opposite corners — policy, coordinated, lookahead, sequential;
- ``loss``: 2, 3 boats, 20 % message loss — policy, coordinated, lookahead;
- ``failure``: 2, 3 boats, boat 0 fails at t = 100 — policy, coordinated, lookahead, sequential;
- ``maxima``: 2, 3 boats, full range, period 1 — maxima_paper, maxima, sequential_maxima.

Prints mean ± SE (over trials) per method and every target of the issue with its paired ratio (ratio of means,
SE by the delta method over the paired trials) or difference in SE. Decision times: ``--timing`` runs a
3-boat lookahead team on a 256 x 256 field and reports the median per decision (``CoordinatedBrain.propose``,
which decides the modelled teammates of lower index too) and per sample (the higher-index teammates).

    .venv/bin/python benchmarks/eval_coordination.py [--trials 10] [--fields 5] [--workers 2]
        [--scenarios shared,corners,loss,failure,maxima] [--families mog,bathy] [--boats 1,2,3] [--timing]
        [--depth D --rollouts R --branches B] [--field-offset N] [--json FILE] [--ray ADDRESS]

``--ray auto|ray://HOST:10001|HOST:PORT|local`` runs the trials as Ray tasks (``runner.map_on_ray``, as
``run_experiments --ray``) instead of the local process pool, which stays the default: the 40-field evaluation
(692 s on 2 workers) spread over a cluster. The figures are those of the pool for the same arguments
(``test/test_experiments_ray.py``); every node needs this package at the same version. Ray is the optional extra
``requirements-ray.txt``; without it, or with no cluster at the address, ``--ray`` is a one-line error (exit 2).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from asv_sampling.core.baselines.bound import upper_bound
from asv_sampling.core.fields import mixture_of_gaussians
from asv_sampling.core.grid import Grid
from asv_sampling.core.lookahead import LookaheadConfig
from asv_sampling.core.policy import load_theta
from asv_sampling.core.team import resolve_starts, simulate_team
from asv_sampling.experiments.families import FAMILIES as ALL_FAMILIES
from asv_sampling.experiments.families import HELD_OUT, HELD_OUT_SEED, family_field
from asv_sampling.experiments.runner import ExperimentError, map_on_ray

SIZE = 64
HORIZON = 400
SCENARIOS = {
    "shared": (("policy", "coordinated", "lookahead", "sequential", "greedy", "bound"), dict(starts="same")),
    "corners": (("policy", "coordinated", "lookahead", "sequential"), dict(starts="corners")),
    "loss": (("policy", "coordinated", "lookahead"), dict(starts="same", loss=0.2)),
    "failure": (("policy", "coordinated", "lookahead", "sequential"), dict(starts="same", failures={0: 100})),
    "maxima": (("maxima_paper", "maxima", "sequential_maxima"), dict(starts="same", comm_range=None, comm_period=1)),
}


def mog_field(f: int) -> Grid:
    return family_field("mog", SIZE, f)


def bathy_field(f: int) -> Grid:
    return family_field("bathy", SIZE, f)


FAMILIES = tuple(ALL_FAMILIES)  # experiments/families.py: mog, bathy and the held-out plumes, fronts, gp, ...


# Per-process caches as plain dicts, not functools.lru_cache: run as a script, run_trial is a function of __main__
# that Ray pickles by value with what it calls, and an lru_cache wrapper would go by name, which no Ray worker finds.
_FIELDS: dict[tuple[str, int], Grid] = {}
_THETA: list = []


def field(family: str, f: int) -> Grid:
    if (family, f) not in _FIELDS:
        _FIELDS[family, f] = family_field(family, SIZE, f)
    return _FIELDS[family, f]


def theta():
    if not _THETA:
        _THETA.append(load_theta(None))
    return _THETA[0]


def run_trial(task: tuple) -> tuple:
    family, f, seed, scenario, k, method, la = task
    grid = field(family, f)
    kw = dict(comm_range=0.2, comm_period=10)
    kw.update(SCENARIOS[scenario][1])
    starts = kw.pop("starts")
    if "failures" in kw and k < 2:
        kw.pop("failures")
    t0 = time.process_time()
    if method == "bound":
        return task, upper_bound(grid, resolve_starts(grid, starts, k), HORIZON), time.process_time() - t0, 0
    res = simulate_team(grid, method, k, HORIZON, starts, seed=seed, policy=theta(),
                        lookahead=LookaheadConfig(**la), **kw)
    return task, float(res.metrics["discounted_reward"]), time.process_time() - t0, int(res.total_bytes)


def run_all(tasks: list[tuple], workers: int, ray_address: str | None, progress) -> list[tuple]:
    """Every task's :func:`run_trial`, in task order, on the local pool or on Ray (the same figures: a task's seed
    is in the task, never the worker's)."""
    if ray_address is not None:
        return map_on_ray(run_trial, tasks, ray_address, workers, on_done=progress)
    out = []
    with ProcessPoolExecutor(workers) as ex:
        for r in ex.map(run_trial, tasks, chunksize=1):
            out.append(r)
            progress()
    return out


def mean_se(x: list[float]) -> tuple[float, float]:
    a = np.asarray(x, dtype=float)
    return float(a.mean()), float(a.std(ddof=1) / math.sqrt(len(a))) if len(a) > 1 else 0.0


def ratio(a: list[float], b: list[float]) -> tuple[float, float]:
    """Ratio of means of paired samples and its delta-method SE."""
    x, y = np.asarray(a, float), np.asarray(b, float)
    mx, my = x.mean(), y.mean()
    r = mx / my
    d = (x - r * y) / my  # linearisation of mean(x)/mean(y)
    return float(r), float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else 0.0


def diff_se(a: list[float], b: list[float]) -> tuple[float, float]:
    d = np.asarray(a, float) - np.asarray(b, float)
    return float(d.mean()), float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else 0.0


def targets(res: dict, families: list[str], boats: list[int]) -> list[tuple[str, str, bool]]:
    out = []

    def get(fam, sc, k, m):
        return res.get((fam, sc, k, m))

    def line(name, val, ok):
        out.append((name, val, ok))

    for fam in families:
        for k in boats:
            pol, la, gr = get(fam, "shared", k, "policy"), get(fam, "shared", k, "lookahead"), get(fam, "shared", k, "greedy")
            co, sq = get(fam, "shared", k, "coordinated"), get(fam, "shared", k, "sequential")
            if k >= 2 and co and sq:
                r, se = ratio(co, sq)
                line(f"{fam} K={k} shared: coordinated / sequential >= 0.95", f"{r:.3f} ± {se:.3f}", r >= 0.95)
            if k >= 2 and co and gr:
                r, se = ratio(co, gr)
                line(f"{fam} K={k} shared: coordinated / greedy >= 1.10", f"{r:.3f} ± {se:.3f}", r >= 1.10)
            if la and pol:
                r, se = ratio(la, pol)
                line(f"{fam} K={k} shared: lookahead / policy >= 1.10", f"{r:.3f} ± {se:.3f}", r >= 1.10)
            if la and gr:
                r, se = ratio(la, gr)
                line(f"{fam} K={k} shared: lookahead / greedy >= 1.25", f"{r:.3f} ± {se:.3f}", r >= 1.25)
            ub = get(fam, "shared", k, "bound")
            if ub and gr:  # context, not a target: the ceiling any planner has against greedy
                r, se = ratio(ub, gr)
                short = sum(1.25 * g > b for g, b in zip(gr, ub, strict=True))
                line(f"{fam} K={k} shared: bound / greedy (the most any team could reach; 1.25 x greedy is above "
                     f"the bound in {short} of {len(gr)} trials)", f"{r:.3f} ± {se:.3f}", True)
            if ub and la:
                r, se = ratio(la, ub)
                line(f"{fam} K={k} shared: lookahead / bound (for reference)", f"{r:.3f} ± {se:.3f}", True)
            for sc, what in (("corners", "no loss (>= -1 SE)"), ("loss", "never below"), ("failure", "never below")):
                p = get(fam, sc, k, "policy")
                for m in ("coordinated", "lookahead"):
                    x = get(fam, sc, k, m)
                    if p and x:
                        d, se = diff_se(x, p)
                        ok = d >= -se if sc == "corners" else d >= 0
                        line(f"{fam} K={k} {sc}: {m} - policy {what}", f"{d:+.2f} ± {se:.2f}", ok)
            mx, ms = get(fam, "maxima", k, "maxima"), get(fam, "maxima", k, "sequential_maxima")
            if mx and ms:
                r, se = ratio(mx, ms)
                line(f"{fam} K={k} full range, period 1: maxima / sequential_maxima >= 0.95", f"{r:.3f} ± {se:.3f}",
                     r >= 0.95)
            mp = get(fam, "maxima", k, "maxima_paper")
            if mp and ms:
                r, se = ratio(mp, ms)
                line(f"{fam} K={k} full range, period 1: maxima_paper / sequential_maxima (the paper's, for reference)",
                     f"{r:.3f} ± {se:.3f}", True)
    return out


def table(res: dict, families: list[str], boats: list[int]) -> None:
    """Per family and team size (shared start): mean ± SE of each method and lookahead's paired ratios (markdown)."""
    rows = []
    names = ("policy", "coordinated", "lookahead", "greedy")
    for fam in families:
        for k in boats:
            got = {m: res.get((fam, "shared", k, m)) for m in names}
            if not got["lookahead"]:
                continue
            cells = [f"{mean_se(v)[0]:.2f} ± {mean_se(v)[1]:.2f}" if v else "–" for v in got.values()]
            ratios = ["{:.3f} ± {:.3f}".format(*ratio(got["lookahead"], got[m])) if got[m] else "–"
                      for m in ("policy", "coordinated", "greedy")]
            rows.append(f"| {fam}{' (held out)' if fam in HELD_OUT else ''} | {k} | {' | '.join(cells)} | "
                        f"{' | '.join(ratios)} |")
    if rows:
        print("\n| family | boats | policy | coordinated | lookahead | greedy | lookahead / policy | "
              "lookahead / coordinated | lookahead / greedy |")
        print("|---|---|---|---|---|---|---|---|---|")
        print("\n".join(rows))


def timing(la: dict, steps: int, boats: int) -> None:
    """Median decision time of a lookahead team on 256 x 256 (the node's cost per decision)."""
    from asv_sampling.core.brains import MethodOptions, make_brain
    from asv_sampling.core.coordination import CoordinationSettings, Roster
    from asv_sampling.core.mission import BoatMission
    from asv_sampling.core.policy import Policy

    rng = np.random.default_rng([HELD_OUT_SEED, 3])
    grid = Grid(mixture_of_gaussians((256, 256), rng, n_components=12, width_range=(0.005, 0.18), log_widths=True))
    pol: Policy = theta()
    roster = Roster(((128, 128),) * boats, 1)
    opts = MethodOptions(horizon=HORIZON, lookahead=LookaheadConfig(**la),
                         coordination=CoordinationSettings(0.2 * grid.d_max_cells, 10))
    for method in ("policy", "lookahead"):
        missions = [BoatMission(grid, make_brain(method, grid, i, roster, pol, opts), keep_heard=False)
                    for i in range(boats)]
        for m in missions:
            m.start((128, 128))
        dec, smp, cpu = [], [], []
        for _ in range(steps):
            for m in missions:
                c0, t0 = time.thread_time(), time.perf_counter()
                target = m.decide()
                t1 = time.perf_counter()
                c1 = time.thread_time()
                if target is not None:
                    m.sample()
                dec.append(t1 - t0)
                smp.append(time.perf_counter() - t1)
                cpu.append(c1 - c0)
        skip = boats * 5  # warm-up
        unit, scale = ("us", 1e6) if method == "policy" else ("ms", 1e3)
        print(f"timing 256x256, {boats} boats, {method}: median decide {np.median(dec[skip:]) * scale:.2f} {unit} "
              f"wall ({np.median(cpu[skip:]) * scale:.2f} {unit} thread CPU), median sample (modelled higher-index "
              f"teammates) {np.median(smp[skip:]) * scale:.2f} {unit}, decide+sample "
              f"{np.median(np.add(dec, smp)[skip:]) * scale:.2f} {unit}  (targets: lookahead decide <= 50 ms, "
              "policy <= 100 us)", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--fields", type=int, default=5)
    ap.add_argument("--field-offset", type=int, default=0,
                    help="use fields OFFSET.. (a fresh set: the lookahead settings were chosen on fields 0-4)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--ray", default=None, metavar="ADDRESS",
                    help="run the trials on a Ray cluster instead of the local pool: auto, ray://HOST:10001, "
                         "HOST:PORT, or local (a fresh local instance of --workers CPUs); needs the optional ray "
                         "extra (requirements-ray.txt); the figures are those of the local pool")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--families", default="mog,bathy",
                    help=f"comma list from {','.join(FAMILIES)} (held out of all tuning: {','.join(HELD_OUT)})")
    ap.add_argument("--lookahead", default="", metavar="K=V,...",
                    help="lookahead settings beyond --depth/--rollouts/--branches, e.g. terminal=0.2,targets=12")
    ap.add_argument("--boats", default="1,2,3")
    ap.add_argument("--methods", default=None, help="restrict to these methods")
    ap.add_argument("--depth", type=int, default=None)
    ap.add_argument("--rollouts", type=int, default=None)
    ap.add_argument("--branches", type=int, default=None)
    ap.add_argument("--timing", action="store_true", help="also time decisions on 256x256")
    ap.add_argument("--timing-only", action="store_true")
    ap.add_argument("--json", default=None, help="write every trial's figure here")
    args = ap.parse_args()
    la = {k: v for k, v in (("depth", args.depth), ("rollouts", args.rollouts), ("branches", args.branches))
          if v is not None}
    for item in filter(None, args.lookahead.split(",")):
        key, _, val = item.partition("=")
        la[key.strip()] = (val.strip().lower() == "true") if val.strip().lower() in ("true", "false") else (
            float(val) if "." in val else int(val))
    print(f"lookahead: {LookaheadConfig(**la)}", flush=True)
    if args.timing or args.timing_only:
        timing(la, 60, 3)
        if args.timing_only:
            return 0
    if args.trials < args.fields:
        print(f"note: {args.trials} trials use only fields {args.field_offset}-{args.field_offset + args.trials - 1} "
              f"of the {args.fields} asked (trial t runs on field offset + t % fields)", file=sys.stderr, flush=True)
    families = args.families.split(",")
    boats = [int(x) for x in args.boats.split(",")]
    only = set(args.methods.split(",")) if args.methods else None
    tasks = []
    for fam in families:
        for sc in args.scenarios.split(","):
            methods, _ = SCENARIOS[sc]
            for k in boats:
                if sc != "shared" and k < 2:
                    continue
                for m in methods:
                    if only and m not in only:
                        continue
                    for t in range(args.trials):
                        tasks.append((fam, args.field_offset + t % args.fields, t, sc, k, m, la))
    tasks.sort(key=lambda x: -(x[4] ** 2) * (10 if x[5] == "lookahead" else 1))  # long ones first
    res: dict = {}
    cpu: dict = {}
    t0 = time.time()
    done = [0]

    def progress() -> None:
        done[0] += 1
        if done[0] % 50 == 0:
            print(f"  {done[0]}/{len(tasks)} trials, {time.time() - t0:.0f} s", file=sys.stderr, flush=True)

    try:
        for task, val, sec, _ in run_all(tasks, args.workers, args.ray, progress):
            key = task[0], task[3], task[4], task[5]
            res.setdefault(key, {})[task[2]] = val
            cpu[key] = cpu.get(key, 0.0) + sec
    except ExperimentError as exc:
        print(f"eval_coordination: error: {exc}", file=sys.stderr)
        return 2
    res = {k: [v[t] for t in sorted(v)] for k, v in res.items()}
    used = min(args.trials, args.fields)  # trial t runs on field offset + t % fields: fewer trials, fewer fields
    print(f"\n{len(tasks)} runs in {time.time() - t0:.0f} s; H={HORIZON}, {args.trials} trials over {used} fields "
          f"({args.field_offset}-{args.field_offset + used - 1}) per family; mean ± SE of the discounted team reward")
    for fam in families:
        for sc in args.scenarios.split(","):
            for k in boats:
                row = [(m, res[(fam, sc, k, m)]) for m in SCENARIOS[sc][0] if (fam, sc, k, m) in res]
                if row:
                    cells = "  ".join(f"{m} {mean_se(v)[0]:.2f} ± {mean_se(v)[1]:.2f}" for m, v in row)
                    print(f"{fam:6s} {sc:8s} K={k}: {cells}")
    table(res, families, boats)
    print("\ntargets:")
    for name, val, ok in targets(res, families, boats):
        print(f"  [{'met' if ok else 'NOT met'}] {name}: {val}")
    print("\ncpu seconds per trial (mean):")
    for key in sorted(cpu):
        print(f"  {key}: {cpu[key] / len(res[key]):.2f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"|".join(map(str, k)): v for k, v in res.items()}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
