"""constrained (paper Fig. 10c): the heading-constrained action set against the 4-connected one."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .. import methods as M
from ..runner import ExperimentError, aggregate, curve_stats, write_csv, write_json
from .common import (
    check_policy,
    common_summary,
    first_row,
    make_grids,
    path_panel,
    paths_and_curves,
    run,
    scenario_trial,
    start_policy_suite,
)
from .options import Options


def constrained(opts: Options, theta_heading3: str) -> dict[str, Any]:
    """The heading-constrained action set (turn left 45 / straight / turn right 45) against the 4-connected one."""
    t0, out = start_policy_suite(opts)
    check_policy(theta_heading3)
    pol = M.load_policy(theta_heading3)
    if pol.action_set != "heading3":
        raise ExperimentError(f"--theta-heading3 {theta_heading3}: action_set is {pol.action_set!r}, not 'heading3'")
    start = (opts.starts or ["random"])[0]
    grids = make_grids(opts, opts.dists)
    variants = {"four": opts.theta, "heading3": theta_heading3}
    trials = []
    for dist in opts.dists:
        for t in range(opts.n_trials):
            for name, th in variants.items():
                trials.append(scenario_trial(
                    opts, {"distribution": dist, "action_set": name}, ("constrained", dist, start, opts.robots), t,
                    grid_key=dist, method="policy", n_boats=opts.robots, start=start, theta=th,
                    keep_paths=(t == 0), keep_curve=True,
                ))
    rows = run(opts, trials, grids, "constrained")
    write_csv(out / "trials.csv", rows)
    per_d = aggregate(rows, ["distribution", "action_set"])
    write_csv(out / "by_distribution.csv", per_d)
    panels, curve_panels = [], []
    for dist in opts.dists:
        ser = []
        for name in variants:
            sub = [r for r in rows if r["distribution"] == dist and r["action_set"] == name]
            mean, sem = curve_stats(sub)
            ser.append({"label": name, "x": np.arange(len(mean)), "mean": mean, "sem": sem})
            panels.append(path_panel(grids[dist], first_row(sub, trial=0)["_paths"], f"{dist}: {name}"))
        curve_panels.append({"title": dist, "series": ser})
    figs = paths_and_curves(out, "constrained", panels, curve_panels)
    claims = {}
    for dist in opts.dists:
        a = next(x for x in per_d if x["distribution"] == dist and x["action_set"] == "four")
        b = next(x for x in per_d if x["distribution"] == dist and x["action_set"] == "heading3")
        claims[dist] = {"heading3_over_four": b["discounted_reward_mean"] / a["discounted_reward_mean"]
                        if a["discounted_reward_mean"] else None,
                        "heading3_fraction_of_bound": b.get("fraction_of_bound_mean"),
                        "four_fraction_of_bound": a.get("fraction_of_bound_mean")}
    summary = common_summary(opts, "constrained", time.perf_counter() - t0, len(rows))
    summary.update({"theta_heading3": theta_heading3, "start_config": start, "distributions": list(opts.dists),
                    "by_distribution": per_d, "claims": claims, "figures": figs})
    write_json(out / "summary.json", summary)
    return summary

