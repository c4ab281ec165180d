"""fleet-size (issue 20, the paper's "learn the number of robots needed"): team reward against the number of boats.

For one field (a user's scoremap, or each of the paper's fields), one dock (every boat from the same start cell)
and one endurance (a horizon in steps, or hours at cruise speed: ``horizon = hours * 3600 * speed / cell size``),
the team reward of K = 1..12 boats (mean ± SE over trials that differ in the boats' random streams; the same
seeds for every K, so the differences between K are paired), the reward per boat, and the *knee*.

The knee rule (``knee``): the smallest K in the sweep whose next boat adds less than ``share`` (default 10 %) of
what the K boats collect, i.e. ``(R(K') - R(K)) / (K' - K) < share * R(K)`` for the next size K' of the sweep,
with R the mean ``metric`` (total reward by default: what the endurance can collect; the discounted reward is
reported beside it). No such K: the knee is the largest size tried and ``knee_reached`` is False. Each marginal
gain is reported with its paired SE, and ``knee_confident`` says whether the gain after the knee stays below the
share by two SE.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from ...core.brains import NEEDS_THETA
from ...core.grid import Grid
from .. import plots
from ..runner import ExperimentError, mean_sem, write_csv, write_json
from .common import check_methods, check_policy, common_summary, make_grids, make_out, run, scenario_trial
from .options import Options
from .starts import check_start

FLEET_SIZES = tuple(range(1, 13))
QUICK_FLEET_SIZES = (1, 2, 3, 4)
METRICS = ("total_reward", "discounted_reward")


def parse_sizes(text: str) -> list[int]:
    """Fleet sizes from ``"1-12"``, ``"1,2,4,8"`` or both (``"1-4,6,8"``); ValueError naming the bad part."""
    sizes: set[int] = set()
    for part in (p.strip() for p in str(text).split(",")):
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            a, b = (int(lo), int(hi)) if sep else (int(part), int(part))
        except ValueError:
            raise ValueError(f"--fleet-sizes: {part!r} in {text!r} is not N or N-M") from None
        if a < 1 or b < a:
            raise ValueError(f"--fleet-sizes: {part!r} in {text!r} must be N >= 1 or N-M with 1 <= N <= M")
        sizes.update(range(a, b + 1))
    if not sizes:
        raise ValueError(f"--fleet-sizes: {text!r} holds no size")
    return sorted(sizes)


def endurance_horizon(grid: Grid, hours: float, cruise_speed: float) -> int:
    """Steps a boat makes in ``hours`` at ``cruise_speed`` m/s (one step = one cell of ``grid.resolution`` m)."""
    if not hours > 0 or not cruise_speed > 0:
        raise ExperimentError(f"--endurance-h {hours} and --cruise-speed {cruise_speed} must both be > 0")
    steps = int(hours * 3600.0 * cruise_speed / float(grid.resolution))
    if steps < 1:
        raise ExperimentError(f"--endurance-h {hours} h at {cruise_speed} m/s is less than one {grid.resolution} m "
                              "cell")
    return steps


def knee(sizes: list[int], means: list[float], share: float) -> tuple[int, bool]:
    """(knee, reached): the smallest size whose next boat adds less than ``share`` of its team reward (module
    docstring); (the largest size, False) when every step adds more."""
    for i in range(len(sizes) - 1):
        gain = (means[i + 1] - means[i]) / (sizes[i + 1] - sizes[i])
        if gain < share * means[i]:
            return sizes[i], True
    return sizes[-1], False


def fleet_size(opts: Options) -> dict[str, Any]:
    """The sweep on ``opts.scoremap`` (as loaded) or on each of the paper's fields; summary.json and figures."""
    from .compare import load_user_grid

    if opts.scoremap is not None:
        grids = {"scoremap": load_user_grid(opts.scoremap)}
    else:
        grids = make_grids(opts, opts.dists)
    return fleet_size_on(opts, grids)


def fleet_size_on(opts: Options, grids: dict[str, Grid]) -> dict[str, Any]:
    """The sweep on given fields (``plan_survey --fleet-sizes`` passes its own, fence and keep-outs applied)."""
    t0 = time.perf_counter()
    method = (opts.methods or ["coordinated"])[0]
    check_methods([method])
    if method in NEEDS_THETA:
        check_policy(opts.theta)
    sizes = sorted(set(int(k) for k in (opts.fleet_sizes or (QUICK_FLEET_SIZES if opts.quick else FLEET_SIZES))))
    if not sizes or sizes[0] < 1:
        raise ExperimentError(f"--fleet-sizes must be integers >= 1, got {sizes}")
    share = float(opts.knee_share)
    if not 0.0 < share < 1.0:
        raise ExperimentError(f"--knee-share must be in (0, 1), got {share}")
    start = (opts.starts or ["same"])[0]
    horizons = {}
    for key, g in grids.items():
        check_start(g, start, max(sizes))
        horizons[key] = (endurance_horizon(g, opts.endurance_h, opts.cruise_speed) if opts.endurance_h is not None
                         else opts.n_horizon)
    out = make_out(opts)
    trials = []
    for key in grids:
        for k in sizes:
            for t in range(opts.n_trials):  # the scenario leaves K out: the same seeds for every fleet size
                trials.append(scenario_trial(
                    opts, {"distribution": key}, ("fleet-size", key, start), t, grid_key=key, method=method,
                    n_boats=k, start=start, horizon=horizons[key], with_bound=False,
                ))
    rows = run(opts, trials, grids, "fleet-size")
    write_csv(out / "trials.csv", rows)
    per: dict[str, Any] = {}
    figs: dict[str, str] = {}
    for key in grids:
        per[key] = block = _field_block(rows, key, sizes, share, opts.knee_metric)
        block["horizon"] = horizons[key]
        figs[key] = str(_figure(out / f"fleet_size_{key}.png", key, block, opts.knee_metric, method, horizons[key]))
    summary = common_summary(opts, "fleet-size", time.perf_counter() - t0, len(rows))
    summary.update({
        "method": method, "start": start, "fleet_sizes": sizes, "knee_share": share, "knee_metric": opts.knee_metric,
        "knee_rule": (f"the smallest K whose next boat adds less than {share:.0%} of the K boats' mean "
                      f"{opts.knee_metric}: (R(K') - R(K)) / (K' - K) < {share} R(K)"),
        "endurance_h": opts.endurance_h, "cruise_speed": opts.cruise_speed, "fields": per, "figures": figs,
    })
    if len(grids) == 1:
        summary.update({k: v for k, v in next(iter(per.values())).items() if k in ("knee", "knee_reached")})
    write_json(out / "summary.json", summary)
    write_json(out / "fleet_size.json", summary)
    return summary


def _field_block(rows: list[dict], key: str, sizes: list[int], share: float, metric: str) -> dict[str, Any]:
    """Per fleet size: team and per-boat reward (mean, SE) for both metrics, marginal gains (paired SE), knee."""
    by_k = {k: sorted((r for r in rows if r["distribution"] == key and r["n_boats"] == k), key=lambda r: r["trial"])
            for k in sizes}
    table = []
    for i, k in enumerate(sizes):
        entry: dict[str, Any] = {"n_boats": k, "n": len(by_k[k])}
        for m in METRICS:
            vals = np.array([r[m] for r in by_k[k]], dtype=float)
            entry[f"{m}_mean"], entry[f"{m}_sem"] = mean_sem(vals)
            entry[f"{m}_per_boat_mean"], entry[f"{m}_per_boat_sem"] = mean_sem(vals / k)
            if i + 1 < len(sizes):
                nxt = np.array([r[m] for r in by_k[sizes[i + 1]]], dtype=float)
                gain = (nxt - vals) / (sizes[i + 1] - k)  # paired: trial t has the same seed at every K
                entry[f"{m}_next_boat_gain_mean"], entry[f"{m}_next_boat_gain_sem"] = mean_sem(gain)
                base = float(vals.mean())
                entry[f"{m}_next_boat_share"] = float(gain.mean() / base) if base > 0 else math.nan
        table.append(entry)
    means = [e[f"{metric}_mean"] for e in table]
    at, reached = knee(sizes, means, share)
    i = sizes.index(at)
    confident = False
    if reached:
        e = table[i]
        confident = bool(e[f"{metric}_next_boat_gain_mean"] + 2 * e[f"{metric}_next_boat_gain_sem"]
                         < share * e[f"{metric}_mean"])
    return {"by_fleet_size": table, "knee": at, "knee_reached": reached, "knee_confident": confident}


def _figure(path: Any, key: str, block: dict, metric: str, method: str, horizon: int) -> Any:
    tab = block["by_fleet_size"]
    x = [e["n_boats"] for e in tab]
    panels = [
        {"title": f"{key}: team {metric.replace('_', ' ')} (knee K = {block['knee']})",
         "series": [{"label": method, "x": x, "mean": [e[f"{metric}_mean"] for e in tab],
                     "sem": [e[f"{metric}_sem"] for e in tab]}]},
        {"title": f"per boat (H = {horizon})",
         "series": [{"label": method, "x": x, "mean": [e[f"{metric}_per_boat_mean"] for e in tab],
                     "sem": [e[f"{metric}_per_boat_sem"] for e in tab]}]},
    ]
    return plots.grid_of_band_plots(path, panels, "number of boats", metric.replace("_", " "), ncols=2)
