"""coordination (issue 8): boats from one dock vs opposite corners, over team size, range and period.

For each start (``same``: one shared start cell, ``corners``), team size (2, 3, 5), communication range (0, 10,
20, 100 % of D_max) and broadcast period (1, 10): the paper's ``policy``, ``coordinated`` (the same θ inside a
model of the whole team, core.coordination), ``lookahead`` (θ rollouts in that model), ``greedy`` (the
full-information one-step greedy team) and ``maxima`` (maxima search with the same roster and model). ``--loss``
and ``--fail-at`` apply to every run. Writes trials.csv, by_config.csv, summary.json (per start, size, range,
period and method: mean ± SEM, and each method's ratio to ``policy``) and one figure per period (reward against
range, a panel per start and team size).
"""

from __future__ import annotations

import time
from typing import Any

from ...core.brains import NEEDS_THETA
from .. import plots
from ..runner import aggregate, write_csv, write_json
from .common import (
    band_series,
    check_methods,
    check_policy,
    common_summary,
    fail_spec,
    loss_options,
    make_grids,
    make_out,
    run,
    scenario_trial,
)
from .options import Options

METHODS = ("policy", "coordinated", "lookahead", "greedy", "maxima")
TEAM_SIZES = (2, 3, 5)
RANGES = (0.0, 0.1, 0.2, 1.0)
PERIODS = (1, 10)
STARTS = ("same", "corners")
QUICK = {"sizes": (2, 3), "ranges": (0.0, 0.2), "periods": (10,)}


def coordination(opts: Options) -> dict[str, Any]:
    """Shared start vs corners over team size, range and period, for the coordination methods."""
    t0 = time.perf_counter()
    methods = tuple(opts.methods) if opts.methods else METHODS
    check_methods(methods)
    if any(m in NEEDS_THETA for m in methods):
        check_policy(opts.theta)
    sizes = tuple(opts.team_sizes) if opts.team_sizes else (QUICK["sizes"] if opts.quick else TEAM_SIZES)
    ranges = tuple(opts.ranges) if opts.ranges else (QUICK["ranges"] if opts.quick else RANGES)
    periods = tuple(opts.periods) if opts.periods else (QUICK["periods"] if opts.quick else PERIODS)
    starts = tuple(opts.starts) if opts.starts else STARTS
    fail = fail_spec(opts)
    out = make_out(opts)
    grids = make_grids(opts, opts.dists)
    trials = []
    for dist in opts.dists:
        for start in starts:
            for k in sizes:
                for t in range(opts.n_trials):
                    for period in periods:
                        for rng_ in ranges:
                            for m in methods:
                                group = {"distribution": dist, "start_config": start}
                                trials.append(scenario_trial(
                                    opts, group, ("coordination", dist, start, k), t, grid_key=dist, method=m,
                                    n_boats=int(k), start=start, comm_range=float(rng_), comm_period=int(period),
                                    keep_paths=False, with_bound=False, options=loss_options(opts, m), **fail,
                                ))
    rows = run(opts, trials, grids, "coordination")
    write_csv(out / "trials.csv", rows)
    keys = ["start_config", "n_boats", "comm_period", "comm_range", "method"]
    by_config = aggregate(rows, keys, metrics=("discounted_reward", "total_reward", "overlap", "messages", "bytes"))
    write_csv(out / "by_config.csv", by_config)
    per_dist = aggregate(rows, ["distribution", *keys], metrics=("discounted_reward", "overlap"))
    write_csv(out / "by_distribution.csv", per_dist)
    table: dict[str, Any] = {}
    for a in by_config:
        name = f"{a['start_config']}|K={a['n_boats']}|period={a['comm_period']}|range={a['comm_range']:g}"
        table.setdefault(name, {})[a["method"]] = {
            "mean": a["discounted_reward_mean"], "sem": a["discounted_reward_sem"], "bytes": a["bytes_mean"]}
    for entry in table.values():
        base = entry.get("policy", {}).get("mean")
        for e in entry.values():
            e["over_policy"] = e["mean"] / base if base else None
    figs = {}
    for period in periods:
        panels = []
        for start in starts:
            for k in sizes:
                sub = [a for a in by_config if a["start_config"] == start and a["n_boats"] == k
                       and a["comm_period"] == period]
                ser = [band_series([a for a in sub if a["method"] == m], "comm_range", "discounted_reward", m, 100.0)
                       for m in methods]
                panels.append({"title": f"{start}, {k} boats, period {period}", "series": ser})
        figs[f"period_{period}"] = str(plots.grid_of_band_plots(
            out / f"coordination_period{period}.png", panels, "communication range (% of D_max)",
            "discounted reward", ncols=len(sizes)))
    summary = common_summary(opts, "coordination", time.perf_counter() - t0, len(rows))
    summary.update({"methods": list(methods), "team_sizes": list(sizes), "ranges": list(ranges),
                    "periods": list(periods), "starts": list(starts), "loss": opts.loss, "fail_at": opts.fail_at,
                    "results": table, "figures": figs})
    write_json(out / "summary.json", summary)
    return summary
