"""compare (paper Fig. 9, and a user's own field): the policy against the baselines."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...core.baselines import BaselineError
from ...core.brains import NEEDS_THETA
from ...core.grid import Grid
from ...core.scoremaps import load_scoremap
from .. import methods as M
from .. import plots
from ..runner import ExperimentError, curve_stats, mean_sem, write_csv, write_json
from .common import (
    check_methods,
    check_policy,
    common_summary,
    fail_spec,
    loss_options,
    make_grids,
    make_out,
    path_panel,
    run,
    scenario_trial,
)
from .options import Options
from .starts import check_start

TRUTH_METRICS = ("truth_discounted_reward", "truth_total_reward", "map_rmse")


def truth_grids(opts: Options, grids: dict[str, Grid]) -> dict[str, Grid]:
    """``--truth``: the truth of each field (seeded from the run seed and the field), keyed ``<field>@truth``."""
    from ...core.truth import TruthError, truth_field
    from ..runner import derive_seed

    if opts.truth is None:
        return {}
    try:
        return {f"{k}@truth": truth_field(g, opts.truth, seed=derive_seed(opts.seed, "truth", k))
                for k, g in grids.items()}
    except TruthError as exc:
        raise ExperimentError(f"--truth: {exc}") from None


def truth_options(opts: Options, key: str) -> tuple[tuple[str, Any], ...]:
    """Trial options that make the boats measure the truth of field ``key`` (nothing without --truth)."""
    if opts.truth is None:
        return ()
    return (("truth", f"{key}@truth"), ("noise_std", float(opts.noise_std)))


def _method_entry(rows: list[dict]) -> dict[str, Any]:
    """The per-method block of compare's summary.json (docs/EXPERIMENTS.md)."""
    first = min(rows, key=lambda r: r["trial"])
    e: dict[str, Any] = {"n": len(rows)}
    for m in ("discounted_reward", "total_reward", "overlap", "repeat_visits", "messages", "messages_received",
              "bytes", "fraction_of_bound", "fraction_of_optimum"):
        if all(m in r for r in rows):
            e[f"{m}_mean"], e[f"{m}_sem"] = mean_sem(r[m] for r in rows)
    for m in TRUTH_METRICS:  # with --truth: the score on the field the boats measured, the final map's error
        if m in first:
            e[f"{m}_mean"], e[f"{m}_sem"] = mean_sem(r[m] for r in rows)
    e["first_trial_discounted_reward"] = first["discounted_reward"]
    e["first_trial_paths"] = first.get("_paths")
    e["first_trial_starts"] = first["starts"]
    return e


def compare(opts: Options) -> dict[str, Any]:
    """Policy against the baselines: discounted-reward curves over time and path pictures (Fig. 9).

    With ``opts.scoremap`` the comparison runs on the user's field exactly as loaded.
    """
    t0 = time.perf_counter()
    methods = tuple(opts.methods) if opts.methods else M.DEFAULT_METHODS
    start = (opts.starts or ["random"])[0]
    if opts.scoremap is not None:
        grids = {"scoremap": load_user_grid(opts.scoremap)}
    else:
        grids = make_grids(opts, opts.dists)
    for g in grids.values():
        check_start(g, start, opts.robots)
    check_methods(methods)
    check_bound_options(opts)
    if any(m.removeprefix(M.ORACLE) in NEEDS_THETA for m in methods):
        check_policy(opts.theta)
    if opts.truth is None and any(m.startswith(M.ORACLE) for m in methods):
        raise ExperimentError("oracle:METHOD needs --truth (the field it plans on)")
    truths = truth_grids(opts, grids)
    fail = fail_spec(opts)
    out = make_out(opts)
    trials = []
    for key in grids:
        for t in range(opts.n_trials):
            for m in methods:
                trials.append(scenario_trial(
                    opts, {"distribution": key}, ("compare", key, start, opts.robots), t, grid_key=key, method=m,
                    n_boats=opts.robots, start=start, keep_paths=(t == 0), keep_curve=True, **fail,
                    options=loss_options(opts, m) + truth_options(opts, key),
                ))
    rows = run(opts, trials, {**grids, **truths}, "compare")
    instances = tighten(opts, grids, rows)
    write_csv(out / "trials.csv", rows)
    curves = []
    per = {}
    figs: dict[str, str] = {}
    for key, grid in grids.items():
        entries = {}
        series = []
        panels = []
        for m in methods:
            mrows = [r for r in rows if r["distribution"] == key and r["method"] == m]
            entries[m] = _method_entry(mrows)
            mean, sem = curve_stats(mrows)
            for t_, (mu, se) in enumerate(zip(mean, sem, strict=True)):
                curves.append({"distribution": key, "method": m, "t": t_, "mean": float(mu), "sem": float(se)})
            series.append({"label": m, "x": np.arange(len(mean)), "mean": mean, "sem": sem})
            panels.append(path_panel(grid, entries[m]["first_trial_paths"], f"{key}: {m}"))
        bounds = [r["bound"] for r in rows if r["distribution"] == key and r["method"] == methods[0]]
        per[key] = {
            "methods": entries,
            "bound": float(np.mean(bounds)),
            "bound_first_trial": float(bounds[0]),
            **instance_summary(opts, [i for i in instances if i["distribution"] == key], entries),
            "grid_shape": list(grid.shape),
            "ranking_by_discounted_reward": sorted(methods, key=lambda m: -entries[m]["discounted_reward_mean"]),
        }
        figs[f"{key}_curves"] = str(plots.band_plot(
            out / f"compare_{key}_curves.png", series, "time step", "cumulative discounted reward", key))
        figs[f"{key}_paths"] = str(plots.path_pictures(out / f"compare_{key}_paths.png", panels, ncols=len(panels)))
    write_csv(out / "curves.csv", curves)
    if len(grids) > 1:
        panels = []
        for key in grids:
            ser = []
            for m in methods:
                sub = sorted([c for c in curves if c["distribution"] == key and c["method"] == m], key=lambda c: c["t"])
                ser.append({"label": m, "x": [c["t"] for c in sub], "mean": [c["mean"] for c in sub],
                            "sem": [c["sem"] for c in sub]})
            panels.append({"title": key, "series": ser})
        figs["curves"] = str(plots.grid_of_band_plots(out / "compare_curves.png", panels, "time step",
                                                      "cumulative discounted reward"))
    summary = common_summary(opts, "compare", time.perf_counter() - t0, len(rows))
    summary.update({"start": start, "methods": list(methods), "scoremap": opts.scoremap, "figures": figs,
                    "truth": opts.truth, "noise_std": opts.noise_std})
    if opts.scoremap is not None:
        block = per["scoremap"]
        summary.update({k: v for k, v in block.items() if k != "methods"})
        summary["method_results"] = block["methods"]
        for m, e in block["methods"].items():
            summary[m] = e  # each method block also at the top level of summary.json
        summary["map_size"] = block["grid_shape"]
    else:
        summary["distributions"] = per
        summary["claims"] = compare_claims(per, methods)
    write_json(out / "summary.json", summary)
    return summary


# --- the bound and the optimum of each instance --------------------------------------------------------------
def instance_bounds(task: tuple) -> dict[str, Any]:
    """The bounds (and optimum) of one (field, starts) instance: what every method of its trials is measured by."""
    from ...core.baselines.lagrangian import lagrangian_bound
    from ...core.baselines.optimum import exact_optimum

    grid, starts, horizon, gamma, kind, optimum, limit, max_vars = task
    out: dict[str, Any] = {}
    if kind == "lagrangian":
        lag = lagrangian_bound(grid, starts, horizon, gamma)
        out.update(bound_lagrangian=lag.lagrangian, bound_lagrangian_s=lag.wall_s, bound=lag.bound)
    if optimum:
        try:
            opt = exact_optimum(grid, starts, horizon, gamma, time_limit=limit, max_variables=max_vars)
        except BaselineError as exc:
            out.update(optimum_status="skipped", optimum_reason=str(exc))
        else:
            out.update(optimum=opt.value, optimum_dual_bound=opt.dual_bound, optimum_gap=opt.mip_gap,
                       optimum_status=opt.status, optimum_s=opt.wall_s)
    return out


def check_bound_options(opts: Options) -> None:
    if opts.bound not in ("relaxation", "lagrangian"):
        raise ExperimentError(f"--bound must be relaxation or lagrangian, got {opts.bound!r}")
    if opts.optimum and not opts.optimum_time_limit > 0:
        raise ExperimentError(f"--optimum-time-limit must be > 0, got {opts.optimum_time_limit!r}")


def tighten(opts: Options, grids: dict[str, Grid], rows: list[dict]) -> list[dict[str, Any]]:
    """``--bound lagrangian`` / ``--optimum``: compute them once per (field, starts) and put them in every row.

    Each row keeps the assignment bound as ``bound_relaxation``; ``bound`` becomes the tightest bound computed
    (never above the relaxation; with the optimum, also HiGHS's dual bound) and ``fraction_of_bound`` is taken of it; with the optimum, a row also gets
    ``optimum`` (the best team HiGHS found), its ``optimum_dual_bound``, ``optimum_gap`` and
    ``fraction_of_optimum``. A bound below a team found would be a bug: it raises, it is never reported.
    """
    for r in rows:
        r["bound_relaxation"] = r["bound"]
    if opts.bound == "relaxation" and not opts.optimum:
        return []
    keys = list(dict.fromkeys((r["distribution"], r["starts"]) for r in rows))
    tasks = [(grids[d], [tuple(int(x) for x in c.split(",")) for c in s.split(";")], opts.n_horizon, opts.gamma,
              opts.bound, opts.optimum, float(opts.optimum_time_limit), int(opts.optimum_max_variables))
             for d, s in keys]
    workers = max(1, min(int(opts.workers or 1), len(tasks)))
    if workers == 1:
        found = [instance_bounds(t) for t in tasks]
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            found = list(pool.map(instance_bounds, tasks))
    instances = []
    for (d, s), res in zip(keys, found, strict=True):
        mine = [r for r in rows if r["distribution"] == d and r["starts"] == s]
        res["bound"] = min(res.get("bound", math.inf), mine[0]["bound_relaxation"])
        if np.isfinite(res.get("optimum_dual_bound", math.nan)):  # HiGHS's proven bound (its tolerances: 1e-6)
            res["bound"] = min(res["bound"], res["optimum_dual_bound"] * (1 + 1e-6))
        best = max(r["discounted_reward"] for r in mine)
        if "optimum" in res and math.isfinite(res["optimum"]):
            best = max(best, res["optimum"])
        if best > res["bound"] * (1 + 1e-9) + 1e-9:
            raise ExperimentError(f"{d}, starts {s}: a team collects {best} above the bound {res['bound']} (a bug)")
        for r in mine:
            r.update({k: v for k, v in res.items() if k not in ("optimum_reason",)})
            r["fraction_of_bound"] = r["discounted_reward"] / res["bound"] if res["bound"] > 0 else 0.0
            if isinstance(res.get("optimum"), float) and res["optimum"] > 0:
                r["fraction_of_optimum"] = r["discounted_reward"] / res["optimum"]
        instances.append({"distribution": d, "starts": s, "best_team": best, **res})
    return instances


def instance_summary(opts: Options, instances: list[dict], entries: dict[str, dict]) -> dict[str, Any]:
    """A field's bound and optimum block of summary.json: which bound, its mean, and the teams against it."""
    out: dict[str, Any] = {"bound_kind": opts.bound}
    best = max((e["discounted_reward_mean"] for e in entries.values()), default=math.nan)
    out["best_method_reward_mean"] = best
    if not instances:
        return out
    bounds = [i["bound"] for i in instances]
    out["bound_over_best_method"] = float(np.mean(bounds)) / best if best > 0 else None
    if opts.bound == "lagrangian":
        out["bound_lagrangian"] = float(np.mean([i["bound_lagrangian"] for i in instances]))
        out["bound_lagrangian_s_mean"] = float(np.mean([i["bound_lagrangian_s"] for i in instances]))
    if opts.optimum:
        solved = [i for i in instances if i.get("optimum_status") in ("optimal", "time_limit")]
        out["optimum"] = {
            "instances": len(instances),
            "solved": sum(i["optimum_status"] == "optimal" for i in solved),
            "stopped_early": sum(i["optimum_status"] == "time_limit" for i in solved),
            "skipped": [i.get("optimum_reason") for i in instances if i.get("optimum_status") == "skipped"],
            "value_mean": float(np.mean([i["optimum"] for i in solved])) if solved else None,
            "dual_bound_mean": float(np.mean([i["optimum_dual_bound"] for i in solved])) if solved else None,
            "mip_gap_max": float(max(i["optimum_gap"] for i in solved)) if solved else None,
            "wall_s_mean": float(np.mean([i["optimum_s"] for i in solved])) if solved else None,
        }
    return out


def compare_claims(per: dict[str, dict], methods: Sequence[str]) -> dict[str, Any]:
    """Policy vs DARP / maxima on uneven-hotspot fields, policy vs coverage on the uniform diffusion field."""
    res: dict[str, Any] = {}
    for d, block in per.items():
        e = block["methods"]
        if "policy" not in e:
            continue
        p = e["policy"]
        row: dict[str, Any] = {}
        for other in methods:
            if other == "policy":
                continue
            o = e[other]
            diff = p["discounted_reward_mean"] - o["discounted_reward_mean"]
            se = float(np.hypot(p["discounted_reward_sem"], o["discounted_reward_sem"]))
            row[f"policy_over_{other}"] = p["discounted_reward_mean"] / o["discounted_reward_mean"] if o[
                "discounted_reward_mean"] else None
            row[f"policy_minus_{other}_in_sem"] = diff / se if se > 0 else None
        res[d] = row
    return res


def load_user_grid(path: str) -> Grid:
    """The user's scoremap through core.scoremaps, scores exactly as loaded; any failure is an ExperimentError."""
    try:
        return load_scoremap(path)
    except (OSError, ValueError, KeyError) as exc:
        msg = str(exc) if str(path) in str(exc) else f"{path}: {exc}"
        raise ExperimentError(f"--scoremap: {msg}") from None

