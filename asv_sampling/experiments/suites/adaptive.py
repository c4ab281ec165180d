"""adaptive (issue 19): boats that learn from what they measure, on priors that are wrong in known ways.

Scenarios (the truth the boats measure, ``core.truth`` specs, on a prior field of 2.5 m cells):
``correct`` (truth = prior, only sensor noise), ``shifted15`` / ``shifted30`` (the prior misplaced by 15 / 30 m
in a seeded direction), ``missing`` (a hotspot the prior lacks: ``missing:1,10``), ``phantom`` (the prior's
highest hotspot is not in the water: ``phantom:10``), ``contrast`` (the truth's contrast differs:
``contrast:2``). Sensor noise std 0.02 and 0.1 (fields peak at 1); teams of 1, 2 and 3 boats from one dock (the
middle of the south edge); fields ``gauss_a`` (a mixture of Gaussians, "MoG") and ``reef``, one per trial, seeded
from ``--seed`` under their own tag (apart from training's fields and from the tuning fields of
``benchmarks/bench_posterior.py``).

Methods: ``coordinated`` and ``lookahead`` (planning on the prior), ``adaptive:`` of both (the posterior),
``oracle:`` of both (the truth as prior: the upper reference) and ``gp_ucb`` (no prior). Methods that never read
a measurement do not depend on the noise: they run once per scenario and their rows serve both noise levels
(``oracle:`` on ``correct`` is the method itself and is not run again). Every row is scored on the truth
(``truth_discounted_reward``) beside the prior score, and carries the RMSE of the team's final map.

summary.json: per scenario, noise, team size and method the truth reward mean ± SEM (``results``) and the
targets of issue 19 (``targets``): the share of the METHOD → oracle:METHOD gap that adaptive:METHOD recovers
(shifted and missing scenarios, 2 and 3 boats, both fields), the loss against METHOD when the prior is right,
and adaptive:coordinated over gp_ucb.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...core.brains import MEASURING
from ...core.fields import make_field
from ...core.grid import Grid
from ...core.truth import truth_field
from ..runner import ExperimentError, aggregate, derive_seed, mean_sem, write_csv, write_json
from .common import check_methods, check_policy, common_summary, make_out, run, scenario_trial
from .options import Options

SCENARIOS = {
    "correct": "prior",
    "shifted15": "shifted:15",
    "shifted30": "shifted:30",
    "missing": "missing:1,10",
    "phantom": "phantom:10",
    "contrast": "contrast:2",
}
DISTRIBUTIONS = ("gauss_a", "reef")
METHODS = ("coordinated", "adaptive:coordinated", "oracle:coordinated", "lookahead", "adaptive:lookahead",
           "oracle:lookahead", "gp_ucb")
NOISE = (0.02, 0.1)
TEAM_SIZES = (1, 2, 3)
RESOLUTION = 2.5  # metres per cell: 15 m = 6 cells
SIZE, HORIZON, TRIALS = (40, 40), 150, 2
QUICK = {"size": (24, 24), "horizon": 40, "trials": 1, "scenarios": ("correct", "shifted15"), "noise": (0.02,),
         "sizes": (2,)}
GAP_SCENARIOS = ("shifted15", "shifted30", "missing")


def scenario_spec(name: str, rng: np.random.Generator) -> str:
    """The truth spec of a scenario; shifts get a seeded direction."""
    spec = SCENARIOS[name]
    if spec.startswith("shifted:"):
        dist = float(spec.split(":")[1])
        ang = rng.uniform(0, 2 * math.pi)
        return f"shifted:{dist * math.cos(ang):.3f},{dist * math.sin(ang):.3f}"
    return spec


def dock(grid: Grid) -> str:
    """One shared start for the whole team: the navigable cell nearest the middle of the south edge."""
    from ...core.team import nearest_navigable

    r, c = nearest_navigable(grid, (0.0, (grid.shape[1] - 1) / 2))
    return f"{r},{c}"


def _choices(given: Sequence[str] | None, default: Sequence[Any], name: str, valid: Sequence[Any] | None = None):
    out = tuple(given) if given else tuple(default)
    for v in out:
        if valid is not None and v not in valid:
            raise ExperimentError(f"--{name}: {v!r} is not one of {', '.join(map(str, valid))}")
    return out


def adaptive(opts: Options) -> dict[str, Any]:
    """Every method of ``METHODS`` on every scenario, noise and team size (module docstring)."""
    t0 = time.perf_counter()
    methods = _choices(opts.methods, METHODS, "methods")
    check_methods(methods)
    check_policy(opts.theta)
    scen = _choices(opts.scenarios, QUICK["scenarios"] if opts.quick else tuple(SCENARIOS), "scenarios",
                    tuple(SCENARIOS))
    try:
        noises = tuple(float(v) for v in (opts.noise_levels or (QUICK["noise"] if opts.quick else NOISE)))
    except ValueError:
        raise ExperimentError(f"--noise: {opts.noise_levels!r} must be numbers") from None
    if any(not (v >= 0 and math.isfinite(v)) for v in noises):
        raise ExperimentError(f"--noise: values must be >= 0, got {noises}")
    sizes = tuple(opts.team_sizes) if opts.team_sizes else (QUICK["sizes"] if opts.quick else TEAM_SIZES)
    dists = tuple(opts.distributions) if opts.distributions else DISTRIBUTIONS
    shape = opts.size if opts.size is not None else (QUICK["size"] if opts.quick else SIZE)
    horizon = opts.horizon if opts.horizon is not None else (QUICK["horizon"] if opts.quick else HORIZON)
    n_trials = opts.trials if opts.trials is not None else (QUICK["trials"] if opts.quick else TRIALS)
    out = make_out(opts)
    grids: dict[str, Grid] = {}
    trials = []
    for dist in dists:
        for t in range(n_trials):
            fkey = f"{dist}#{t}"
            try:
                grids[fkey] = make_field(dist, shape, derive_seed(opts.seed, "adaptive-field", dist, t),
                                         resolution=RESOLUTION)
            except ValueError as exc:
                raise ExperimentError(f"--distributions: {exc}") from None
            start = dock(grids[fkey])
            for sc in scen:
                rng = np.random.default_rng(derive_seed(opts.seed, "adaptive-truth", dist, t, sc))
                spec = scenario_spec(sc, rng)
                tkey = f"{fkey}@{sc}"
                grids[tkey] = truth_field(grids[fkey], spec, seed=derive_seed(opts.seed, "truth", dist, t, sc))
                for k in sizes:
                    for m in methods:
                        measuring = m in MEASURING
                        if m.startswith("oracle:") and sc == "correct":
                            continue  # planning on the truth = planning on the prior: the method's own rows
                        for noise in (noises if measuring else noises[:1]):
                            group = {"distribution": dist, "scenario": sc, "truth_spec": spec,
                                     "noise_std": noise if measuring else None}
                            trials.append(scenario_trial(
                                opts, group, ("adaptive", dist, sc, k), t, grid_key=fkey, method=m, n_boats=int(k),
                                start=start, horizon=int(horizon), keep_paths=False, with_bound=False,
                                options=(("truth", tkey), ("noise_std", float(noise))),
                            ))
    rows = run(opts, trials, grids, "adaptive")
    rows = _expand(rows, noises, methods)
    write_csv(out / "trials.csv", rows)
    keys = ["scenario", "noise_std", "n_boats", "method"]
    metrics = ("truth_discounted_reward", "discounted_reward", "map_rmse", "bytes")
    by_config = aggregate(rows, keys, metrics=metrics)
    write_csv(out / "by_config.csv", by_config)
    by_dist = aggregate(rows, ["distribution", *keys], metrics=metrics)
    write_csv(out / "by_distribution.csv", by_dist)
    results: dict[str, Any] = {}
    for a in by_config:
        name = f"{a['scenario']}|noise={a['noise_std']:g}|K={a['n_boats']}"
        results.setdefault(name, {})[a["method"]] = {
            "truth_mean": a["truth_discounted_reward_mean"], "truth_sem": a["truth_discounted_reward_sem"],
            "prior_score_mean": a["discounted_reward_mean"], "map_rmse_mean": a["map_rmse_mean"],
            "map_rmse_sem": a["map_rmse_sem"], "bytes_mean": a["bytes_mean"], "n": a["n"]}
    summary = common_summary(opts, "adaptive", time.perf_counter() - t0, len(trials))
    summary.update({
        "methods": list(methods), "scenarios": {s: SCENARIOS[s] for s in scen}, "noise": list(noises),
        "team_sizes": list(sizes), "distributions": list(dists), "map_size": list(shape), "horizon": horizon,
        "trials": n_trials, "resolution_m": RESOLUTION, "results": results, "targets": targets(rows),
    })
    write_json(out / "summary.json", summary)
    return summary


def _expand(rows: list[dict], noises: Sequence[float], methods: Sequence[str]) -> list[dict]:
    """Rows of noise-free methods serve every noise level; oracle rows of ``correct`` are the method's own."""
    out = []
    for r in rows:
        if r["noise_std"] is None:
            for nz in noises:
                out.append({**r, "noise_std": nz})
        else:
            out.append(r)
    for r in [r for r in out if r["scenario"] == "correct"]:
        oracle = f"oracle:{r['method']}"
        if oracle in methods:
            out.append({**r, "method": oracle, "map_rmse": 0.0})
    return out


def _paired(rows: list[dict], a: str, b: str, where) -> tuple[np.ndarray, np.ndarray]:
    """Truth rewards of methods a and b on the same scenario trials (matched on everything but the method)."""
    def key(r: dict) -> tuple:
        return (r["distribution"], r["scenario"], r["noise_std"], r["n_boats"], r["trial"])

    ra = {key(r): r["truth_discounted_reward"] for r in rows if r["method"] == a and where(r)}
    rb = {key(r): r["truth_discounted_reward"] for r in rows if r["method"] == b and where(r)}
    common = sorted(set(ra) & set(rb))
    return np.array([ra[k] for k in common]), np.array([rb[k] for k in common])


def targets(rows: list[dict]) -> dict[str, Any]:
    """Issue 19's targets from the rows (each a figure with its SE where it has one)."""
    out: dict[str, Any] = {}
    for base in ("coordinated", "lookahead"):
        ada, orc = f"adaptive:{base}", f"oracle:{base}"

        def gap_rows(r: dict) -> bool:
            return r["scenario"] in GAP_SCENARIOS and r["n_boats"] in (2, 3)

        m, o = _paired(rows, base, orc, gap_rows)
        a, _ = _paired(rows, ada, orc, gap_rows)
        if len(m) and len(a) == len(m):
            gap = float(np.mean(o - m))
            rec = float(np.mean(a - m))
            se = float(np.std(a - m, ddof=1) / math.sqrt(len(a))) if len(a) > 1 else 0.0
            per = {}
            for sc in GAP_SCENARIOS:
                ms, os_ = _paired(rows, base, orc, lambda r, sc=sc: gap_rows(r) and r["scenario"] == sc)
                as_, _ = _paired(rows, ada, orc, lambda r, sc=sc: gap_rows(r) and r["scenario"] == sc)
                if len(ms) and len(as_) == len(ms):
                    g = float(np.mean(os_ - ms))
                    per[sc] = {"fraction": float(np.mean(as_ - ms)) / g if g > 0 else None, "gap_mean": g,
                               "recovered_mean": float(np.mean(as_ - ms)), "n": len(ms)}
            out[f"{base}_gap_recovered"] = {
                "fraction": rec / gap if gap > 0 else None, "recovered_mean": rec, "recovered_sem": se,
                "gap_mean": gap, "n": len(m), "target": 0.6, "per_scenario": per}
        m, a = _paired(rows, base, ada, lambda r: r["scenario"] == "correct")
        if len(m):
            mm, ms = mean_sem(m)
            am, as_ = mean_sem(a)
            out[f"{base}_correct_prior_loss"] = {
                "fraction": 1.0 - am / mm if mm else None, "method_mean": mm, "method_sem": ms,
                "adaptive_mean": am, "adaptive_sem": as_, "n": len(m), "target_at_most": 0.01}
    per: dict[str, Any] = {}
    scenarios = sorted({r["scenario"] for r in rows})
    for sc in scenarios:
        a, g = _paired(rows, "adaptive:coordinated", "gp_ucb", lambda r, sc=sc: r["scenario"] == sc)
        if len(a):
            am, as_ = mean_sem(a)
            gm, gs = mean_sem(g)
            per[sc] = {"adaptive_coordinated_mean": am, "adaptive_coordinated_sem": as_, "gp_ucb_mean": gm,
                       "gp_ucb_sem": gs, "ratio": am / gm if gm else None,
                       "difference_in_se": (am - gm) / math.hypot(as_, gs) if math.hypot(as_, gs) > 0 else None}
    if per:
        out["adaptive_coordinated_over_gp_ucb"] = {
            "per_scenario": per, "target_ratio_informative": 1.2, "informative": ["correct", "shifted15"]}
    return out
