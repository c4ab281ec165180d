"""comm-sweep (paper Figs. 7, 8a): discounted reward and overlap against communication range."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...core.team import START_KINDS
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

SWEEP_RANGES = (0.0, 0.05, 0.10, 0.15, 0.20, 0.30, 0.40, 0.60, 0.80, 1.00)
QUICK_RANGES = (0.0, 0.3, 1.0)


def comm_sweep(opts: Options) -> dict[str, Any]:
    """Discounted reward and overlap against communication range, per distribution and averaged."""
    t0, out = start_policy_suite(opts)
    ranges = tuple(opts.ranges) if opts.ranges else (QUICK_RANGES if opts.quick else SWEEP_RANGES)
    starts = tuple(opts.starts) if opts.starts else START_KINDS
    grids = make_grids(opts, opts.dists)
    trials = []
    for dist in opts.dists:
        for start in starts:
            for t in range(opts.n_trials):
                for rng_ in ranges:
                    group = {"distribution": dist, "start_config": start}
                    trials.append(scenario_trial(
                        opts, group, ("comm-sweep", dist, start, opts.robots), t, grid_key=dist, method="policy",
                        n_boats=opts.robots, start=start, comm_range=float(rng_),
                        keep_paths=(t == 0 and start == starts[0]),
                    ))
    rows = run(opts, trials, grids, "comm-sweep")
    write_csv(out / "trials.csv", rows)
    per_ds = aggregate(rows, ["distribution", "start_config", "comm_range"])
    per_d = aggregate(rows, ["distribution", "comm_range"])
    avg = aggregate(rows, ["comm_range"])
    write_csv(out / "by_distribution_start.csv", per_ds)
    write_csv(out / "by_distribution.csv", per_d)
    write_csv(out / "average.csv", avg)

    figs = {}
    pct = 100.0
    for metric, ylabel, fname in (
        ("discounted_reward", "discounted reward", "comm_sweep_reward.png"),
        ("overlap", "path overlap (fraction of cells)", "comm_sweep_overlap.png"),
    ):
        panels = []
        for dist in opts.dists:
            series = [band_series([a for a in per_ds if a["distribution"] == dist and a["start_config"] == s],
                              "comm_range", metric, f"start {s}", pct) for s in starts]
            series.append(band_series([a for a in per_d if a["distribution"] == dist], "comm_range", metric, "all starts",
                                  pct))
            series[-1]["color"] = "black"
            panels.append({"title": dist, "series": series})
        figs[metric] = str(plots.grid_of_band_plots(out / fname, panels, "communication range (% of D_max)", ylabel))
    # Fig. 8a: averaged over distributions; reward normalised by the bound so that fields of different
    # total mass weigh alike.
    figs["average"] = str(plots.grid_of_band_plots(out / "comm_sweep_average.png", [
        {"title": "discounted reward / bound (all distributions)",
         "series": [band_series(avg, "comm_range", "fraction_of_bound", "fraction of bound", pct)]},
        {"title": "discounted reward (all distributions)",
         "series": [band_series(avg, "comm_range", "discounted_reward", "discounted reward", pct)]},
        {"title": "path overlap (all distributions)",
         "series": [band_series(avg, "comm_range", "overlap", "overlap", pct)]},
        {"title": "messages per run (all distributions)",
         "series": [band_series(avg, "comm_range", "messages", "sent", pct),
                    band_series(avg, "comm_range", "messages_received", "received", pct)]},
    ], "communication range (% of D_max)", "", ncols=4))
    panels = []
    for dist in opts.dists:
        for rr in (ranges[0], ranges[-1]):
            r = first_row(rows, distribution=dist, comm_range=float(rr), trial=0, start_config=starts[0])
            if r is not None and "_paths" in r:
                panels.append(path_panel(grids[dist], r["_paths"], f"{dist}, range {rr * 100:.0f}%"))
    if panels:
        figs["paths"] = str(plots.path_pictures(out / "comm_sweep_paths.png", panels, ncols=4))

    claims = sweep_claims(avg, per_d, opts.dists)
    summary = common_summary(opts, "comm-sweep", time.perf_counter() - t0, len(rows))
    summary.update({
        "ranges": list(ranges),
        "start_configs": list(starts),
        "distributions": list(opts.dists),
        "average": avg,
        "by_distribution": per_d,
        "by_distribution_start": per_ds,
        "claims": claims,
        "figures": figs,
    })
    write_json(out / "summary.json", summary)
    return summary


def _gain_at(aggs: list[dict], metric: str, at: float) -> float | None:
    """Fraction of the 0 -> 100% change of ``metric`` reached at range ``at`` (linear interpolation)."""
    a = sorted(aggs, key=lambda x: x["comm_range"])
    xs = np.array([x["comm_range"] for x in a])
    ys = np.array([x[f"{metric}_mean"] for x in a])
    if len(xs) < 2 or ys[-1] == ys[0]:
        return None
    return float((np.interp(at, xs, ys) - ys[0]) / (ys[-1] - ys[0]))


def sweep_claims(avg: list[dict], per_d: list[dict], dists: Sequence[str]) -> dict[str, Any]:
    """Numbers for the paper's comm-range claims: rise of reward, fall of overlap, where the gain is made."""
    a = sorted(avg, key=lambda x: x["comm_range"])
    res: dict[str, Any] = {
        "reward_at_0": a[0]["discounted_reward_mean"], "reward_at_100": a[-1]["discounted_reward_mean"],
        "overlap_at_0": a[0]["overlap_mean"], "overlap_at_100": a[-1]["overlap_mean"],
        "fraction_of_bound_at_0": a[0].get("fraction_of_bound_mean"),
        "fraction_of_bound_at_100": a[-1].get("fraction_of_bound_mean"),
        "reward_gain_reached_at_15pct": _gain_at(a, "discounted_reward", 0.15),
        "reward_gain_reached_at_30pct": _gain_at(a, "discounted_reward", 0.30),
        "overlap_drop_reached_at_15pct": _gain_at(a, "overlap", 0.15),
        "overlap_drop_reached_at_30pct": _gain_at(a, "overlap", 0.30),
    }
    res["reward_rises"] = bool(res["reward_at_100"] > res["reward_at_0"])
    res["overlap_falls"] = bool(res["overlap_at_100"] < res["overlap_at_0"])
    per = {}
    for d in dists:
        rows = sorted([x for x in per_d if x["distribution"] == d], key=lambda x: x["comm_range"])
        if rows:
            per[d] = {
                "reward_at_0": rows[0]["discounted_reward_mean"], "reward_at_100": rows[-1]["discounted_reward_mean"],
                "overlap_at_0": rows[0]["overlap_mean"], "overlap_at_100": rows[-1]["overlap_mean"],
                "reward_gain_reached_at_30pct": _gain_at(rows, "discounted_reward", 0.30),
            }
    res["per_distribution"] = per
    return res

