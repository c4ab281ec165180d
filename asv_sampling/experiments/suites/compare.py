"""compare (paper Fig. 9, and a user's own field): the policy against the baselines."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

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
              "bytes", "fraction_of_bound"):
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
        summary.update({"bound": block["bound"], "bound_first_trial": block["bound_first_trial"],
                        "grid_shape": block["grid_shape"], "ranking_by_discounted_reward":
                        block["ranking_by_discounted_reward"]})
        summary["method_results"] = block["methods"]
        for m, e in block["methods"].items():
            summary[m] = e  # each method block also at the top level of summary.json
        summary["map_size"] = block["grid_shape"]
    else:
        summary["distributions"] = per
        summary["claims"] = compare_claims(per, methods)
    write_json(out / "summary.json", summary)
    return summary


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

