"""team-size (paper Figs. 8b, 8c): total reward against team size, and path pictures for 2, 4, 5, 10 boats."""

from __future__ import annotations

import time
from typing import Any

from .. import plots
from ..runner import aggregate, write_csv, write_json
from .common import (
    band_series,
    common_summary,
    first_row,
    make_grids,
    path_panel,
    run,
    scenario_trial,
    start_policy_suite,
)
from .options import Options

TEAM_SIZES = (2, 4, 5, 10, 15, 20)
QUICK_TEAM_SIZES = (2, 4)


def team_size(opts: Options) -> dict[str, Any]:
    """Total reward against team size (and path pictures for 2, 4, 5, 10 boats)."""
    t0, out = start_policy_suite(opts)
    sizes = tuple(opts.team_sizes) if opts.team_sizes else (QUICK_TEAM_SIZES if opts.quick else TEAM_SIZES)
    start = (opts.starts or ["random"])[0]
    grids = make_grids(opts, opts.dists)
    trials = []
    for dist in opts.dists:
        for k in sizes:
            for t in range(opts.n_trials):
                trials.append(scenario_trial(
                    opts, {"distribution": dist}, ("team-size", dist, start, k), t, grid_key=dist, method="policy",
                    n_boats=int(k), start=start, keep_paths=(t == 0),
                ))
    rows = run(opts, trials, grids, "team-size")
    write_csv(out / "trials.csv", rows)
    per_d = aggregate(rows, ["distribution", "n_boats"])
    write_csv(out / "by_distribution.csv", per_d)
    # average over distributions of the reward normalised by each field's total mass
    mass = {d: float(grids[d].scores.sum()) for d in opts.dists}
    for r in rows:
        r["total_reward_fraction_of_field"] = r["total_reward"] / mass[r["distribution"]] if mass[r["distribution"]] else 0
    avg = aggregate(rows, ["n_boats"], metrics=("total_reward_fraction_of_field", "discounted_reward", "overlap",
                                                "fraction_of_bound", "messages"))
    write_csv(out / "average.csv", avg)
    figs = {
        "total_reward": str(plots.band_plot(
            out / "team_size_total_reward.png",
            [band_series([a for a in per_d if a["distribution"] == d], "n_boats", "total_reward", d) for d in opts.dists],
            "number of boats", "total reward", f"total reward vs team size (H={opts.n_horizon})")),
        "fraction_of_field": str(plots.band_plot(
            out / "team_size_fraction.png",
            [band_series(avg, "n_boats", "total_reward_fraction_of_field", "all distributions")],
            "number of boats", "total reward / field mass")),
    }
    ex = opts.dists[0]
    panels = []
    for k in sizes:
        if k in (2, 4, 5, 10) or len(sizes) <= 4:
            r = first_row(rows, distribution=ex, n_boats=int(k), trial=0)
            if r is not None:
                panels.append(path_panel(grids[ex], r["_paths"], f"{k} boats"))
    if panels:  # none when no listed size is pictured (e.g. --team-sizes 3,6,7,8,9)
        figs["paths"] = str(plots.path_pictures(out / "team_size_paths.png", panels, ncols=4))
    fr = sorted(avg, key=lambda a: a["n_boats"])
    fr_vals = [a["total_reward_fraction_of_field_mean"] for a in fr]
    increments = [fr_vals[i + 1] - fr_vals[i] for i in range(len(fr_vals) - 1)]
    per_boat_incr = [(fr_vals[i + 1] - fr_vals[i]) / (fr[i + 1]["n_boats"] - fr[i]["n_boats"])
                     for i in range(len(fr_vals) - 1)]
    claims = {
        "fraction_of_field_by_team_size": {str(a["n_boats"]): a["total_reward_fraction_of_field_mean"] for a in fr},
        "increments": increments,
        "increment_per_added_boat": per_boat_incr,
        "plateaus": bool(len(per_boat_incr) >= 2 and per_boat_incr[-1] < 0.5 * per_boat_incr[0]),
    }
    summary = common_summary(opts, "team-size", time.perf_counter() - t0, len(rows))
    summary.update({"team_sizes": list(sizes), "start_config": start, "distributions": list(opts.dists),
                    "by_distribution": per_d, "average": avg, "claims": claims, "figures": figs})
    write_json(out / "summary.json", summary)
    return summary

