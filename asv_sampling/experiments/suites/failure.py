"""failure (paper Fig. 10b): one boat stops after ``fail_step`` steps; do the survivors take over its hotspots?"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..runner import ExperimentError, aggregate, curve_stats, write_csv, write_json
from .common import (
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


def failure(opts: Options) -> dict[str, Any]:
    """One boat stops after ``fail_step`` steps; do the survivors take over its hotspots?"""
    t0, out = start_policy_suite(opts)
    step = int(opts.fail_step) if opts.fail_step is not None else (20 if opts.quick else 75)
    if not 0 <= step < opts.n_horizon:
        raise ExperimentError(f"--fail-step {step} must be in [0, horizon={opts.n_horizon})")
    start = (opts.starts or ["same"])[0]
    fb = opts.robots - 1  # the highest-index boat fails
    grids = make_grids(opts, opts.dists)
    trials = []
    for dist in opts.dists:
        for t in range(opts.n_trials):
            for failed in (False, True):
                trials.append(scenario_trial(
                    opts, {"distribution": dist, "failed": failed}, ("failure", dist, start, opts.robots), t,
                    grid_key=dist, method="policy", n_boats=opts.robots, start=start, fail_boat=fb,
                    fail_step=step, inject_failure=failed, keep_paths=(t == 0), keep_curve=True,
                ))
    rows = run(opts, trials, grids, "failure")
    write_csv(out / "trials.csv", rows)
    fm = ("discounted_reward", "total_reward", "overlap", "survivors_discounted_after_failure",
          "survivors_total_after_failure", "hotspot_mass_collected")
    per_d = aggregate(rows, ["distribution", "failed"], metrics=fm)
    write_csv(out / "by_distribution.csv", per_d)
    panels, curve_panels = [], []
    for dist in opts.dists:
        ser = []
        for failed in (False, True):
            sub = [r for r in rows if r["distribution"] == dist and r["failed"] == failed]
            mean, sem = curve_stats(sub)
            ser.append({"label": f"boat {fb} fails at t={step}" if failed else "no failure",
                        "x": np.arange(len(mean)), "mean": mean, "sem": sem})
            r0 = first_row(sub, trial=0)
            panels.append(path_panel(grids[dist], r0["_paths"], f"{dist}: " + ("failure" if failed else "no failure"),
                                 (fb, step) if failed else None))
        curve_panels.append({"title": dist, "series": ser})
    figs = paths_and_curves(out, "failure", panels, curve_panels)
    claims = {}
    for dist in opts.dists:
        a = next(x for x in per_d if x["distribution"] == dist and not x["failed"])
        b = next(x for x in per_d if x["distribution"] == dist and x["failed"])
        claims[dist] = {
            "team_reward_ratio_failed_vs_not": b["discounted_reward_mean"] / a["discounted_reward_mean"],
            "survivors_after_failure_ratio": (b["survivors_total_after_failure_mean"]
                                              / a["survivors_total_after_failure_mean"])
            if a["survivors_total_after_failure_mean"] else None,
            "hotspot_mass_no_failure": a["hotspot_mass_collected_mean"],
            "hotspot_mass_with_failure": b["hotspot_mass_collected_mean"],
        }
    summary = common_summary(opts, "failure", time.perf_counter() - t0, len(rows))
    summary.update({"fail_step": step, "fail_boat": fb, "start_config": start, "distributions": list(opts.dists),
                    "by_distribution": per_d, "claims": claims, "figures": figs})
    write_json(out / "summary.json", summary)
    return summary

