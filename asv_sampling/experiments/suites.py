"""The paper's experiments (Figs. 7-10) as functions writing CSV, summary.json and PNG figures to a folder.

Design choices (docs/EXPERIMENTS.md explains them):
- One field per distribution (seeded from ``--seed`` and the distribution name), as in the paper's Fig. 5;
  trials vary the start cells (random starts) and the boats' decisions.
- Common random numbers: the start cells and the method seed of trial i depend on the run seed and the
  *scenario* (distribution, start configuration, team size, trial index), not on the method or the range,
  so methods and ranges are compared on the same starts and the differences are less noisy. Everything is a
  deterministic function of ``--seed`` and the configuration, never of the worker count or order.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..core.grid import Grid
from . import methods as M
from . import plots
from .runner import (
    ExperimentError,
    Trial,
    aggregate,
    curve_stats,
    derive_seed,
    mean_sem,
    run_trials,
    write_csv,
    write_json,
)

PAPER_DISTRIBUTIONS = ("gauss_a", "gauss_b", "reef", "diffusion", "diffusion_trimmed")
UNEVEN_DISTRIBUTIONS = ("gauss_a", "gauss_b", "reef")  # the paper's "uneven hotspot" fields
UNIFORM_DISTRIBUTION = "diffusion"  # the paper's uniformly spread field (Fig. 9i-l)
SWEEP_RANGES = (0.0, 0.05, 0.10, 0.15, 0.20, 0.30, 0.40, 0.60, 0.80, 1.00)
QUICK_RANGES = (0.0, 0.3, 1.0)
TEAM_SIZES = (2, 4, 5, 10, 15, 20)
QUICK_TEAM_SIZES = (2, 4)
START_CONFIGS = ("same", "random", "corners")

# Full-run defaults (paper-like, sized so that the whole reproduction fits in 30 minutes on 2 cores).
DEFAULT_SIZE = (64, 64)
DEFAULT_HORIZON = 400
DEFAULT_TRIALS = 20
QUICK_SIZE = (24, 24)
QUICK_HORIZON = 60
QUICK_TRIALS = 3


@dataclass
class Options:
    """Everything a suite needs; filled from the CLI (or directly by tests)."""

    out: Path
    seed: int = 0
    workers: int | None = None
    quick: bool = False
    trials: int | None = None
    horizon: int | None = None
    robots: int = 2
    comm_range: float = 1.0
    comm_period: int = 10
    gamma: float = 0.99
    size: tuple[int, int] | None = None
    theta: str | None = None
    distributions: Sequence[str] | None = None
    starts: Sequence[str] | None = None
    methods: Sequence[str] | None = None
    scoremap: str | None = None
    fail_step: int | None = None
    ranges: Sequence[float] | None = None
    team_sizes: Sequence[int] | None = None
    progress: bool = True
    argv: dict[str, Any] = field(default_factory=dict)

    # resolved defaults
    @property
    def n_trials(self) -> int:
        return int(self.trials) if self.trials is not None else (QUICK_TRIALS if self.quick else DEFAULT_TRIALS)

    @property
    def n_horizon(self) -> int:
        return int(self.horizon) if self.horizon is not None else (QUICK_HORIZON if self.quick else DEFAULT_HORIZON)

    @property
    def shape(self) -> tuple[int, int]:
        if self.size is not None:
            return (int(self.size[0]), int(self.size[1]))
        return QUICK_SIZE if self.quick else DEFAULT_SIZE

    @property
    def dists(self) -> tuple[str, ...]:
        return tuple(self.distributions) if self.distributions else PAPER_DISTRIBUTIONS


# ---- shared helpers ---------------------------------------------------------------------------------------
def make_grids(opts: Options, names: Sequence[str]) -> dict[str, Grid]:
    """The paper's fields at ``opts.shape``, one per distribution, seeded from the run seed and the name."""
    try:
        from ..core import fields
    except ImportError as exc:
        raise ExperimentError(f"the paper's distributions are unavailable: asv_sampling.core.fields ({exc})") from None
    if not hasattr(fields, "make_field"):
        raise ExperimentError("the paper's distributions are unavailable: asv_sampling.core.fields has no make_field")
    known = tuple(getattr(fields, "PAPER_DISTRIBUTIONS", PAPER_DISTRIBUTIONS))
    grids = {}
    for name in names:
        if name not in known:
            raise ExperimentError(f"unknown distribution {name!r}; expected one of {', '.join(known)}")
        f = fields.make_field(name, opts.shape, derive_seed(opts.seed, "field", name))
        grids[name] = f if isinstance(f, Grid) else Grid(np.asarray(f, dtype=float), source=f"field:{name}")
    return grids


def _check_methods(methods: Sequence[str]) -> None:
    for m in methods:
        try:
            M.check_available(m)
        except M.MethodUnavailable as exc:
            raise ExperimentError(str(exc)) from None


def _check_policy(theta: str | None) -> None:
    try:
        M.load_policy(theta)
    except M.MethodUnavailable as exc:
        raise ExperimentError(str(exc)) from None
    except (OSError, ValueError) as exc:  # ThetaError is a ValueError
        what = "--theta" if theta is not None else "the default θ (pass --theta FILE)"
        raise ExperimentError(f"{what}: {exc}") from None


def scenario_trial(opts: Options, group: dict[str, Any], scenario: Sequence[Any], t: int, **kw: Any) -> Trial:
    """A Trial with seeds derived from (run seed, scenario, trial index): common random numbers."""
    seed = derive_seed(opts.seed, "method", *scenario, t)
    start_seed = derive_seed(opts.seed, "start", *scenario, t)
    base = dict(
        horizon=opts.n_horizon,
        comm_range=opts.comm_range,
        comm_period=opts.comm_period,
        gamma=opts.gamma,
        theta=opts.theta,
    )
    base.update(kw)
    return Trial(group=tuple(group.items()), trial=t, seed=seed, start_seed=start_seed, **base)


def _mkout(opts: Options) -> Path:
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def _start_policy_suite(opts: Options) -> tuple[float, Path]:
    """Start clock, output folder and the policy/θ checks shared by the policy-only suites."""
    t0 = time.perf_counter()
    out = _mkout(opts)
    _check_methods(["policy"])
    _check_policy(opts.theta)
    return t0, out


def _run(opts: Options, trials: list[Trial], grids: dict[str, Grid], desc: str) -> list[dict[str, Any]]:
    try:
        return run_trials(trials, grids, workers=opts.workers, progress=opts.progress, desc=desc)
    except M.MethodUnavailable as exc:
        raise ExperimentError(str(exc)) from None


def _common_summary(opts: Options, name: str, wall: float, n_trials_run: int) -> dict[str, Any]:
    return {
        "experiment": name,
        "seed": opts.seed,
        "trials": opts.n_trials,
        "horizon": opts.n_horizon,
        "robots": opts.robots,
        "comm_range": opts.comm_range,
        "comm_period": opts.comm_period,
        "gamma": opts.gamma,
        "map_size": list(opts.shape),
        "theta": opts.theta or _default_theta_str(),
        "quick": opts.quick,
        "workers": opts.workers,
        "trials_run": n_trials_run,
        "wall_time_s": round(wall, 3),
        "args": opts.argv,
    }


def _default_theta_str() -> str:
    try:
        from ..core.policy import default_theta_path

        return str(default_theta_path())
    except ImportError:
        return "<default>"


def _series(aggs: list[dict], xkey: str, metric: str, label: str, scale: float = 1.0) -> dict[str, Any]:
    aggs = sorted(aggs, key=lambda a: a[xkey])
    return {
        "label": label,
        "x": [a[xkey] * scale for a in aggs],
        "mean": [a[f"{metric}_mean"] for a in aggs],
        "sem": [a[f"{metric}_sem"] for a in aggs],
    }


def _panel(grid: Grid, paths: Sequence[Any], title: str, fail: tuple[int, int] | None = None) -> dict[str, Any]:
    return {"scores": grid.scores, "navigable": grid.navigable, "paths": paths, "title": title, "fail": fail}


def _first(rows: Sequence[dict], **match: Any) -> dict | None:
    for r in rows:
        if all(r.get(k) == v for k, v in match.items()):
            return r
    return None


# ---- comm-sweep (Figs. 7, 8a) -----------------------------------------------------------------------------
def comm_sweep(opts: Options) -> dict[str, Any]:
    """Discounted reward and overlap against communication range, per distribution and averaged."""
    t0, out = _start_policy_suite(opts)
    ranges = tuple(opts.ranges) if opts.ranges else (QUICK_RANGES if opts.quick else SWEEP_RANGES)
    starts = tuple(opts.starts) if opts.starts else START_CONFIGS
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
    rows = _run(opts, trials, grids, "comm-sweep")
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
            series = [_series([a for a in per_ds if a["distribution"] == dist and a["start_config"] == s],
                              "comm_range", metric, f"start {s}", pct) for s in starts]
            series.append(_series([a for a in per_d if a["distribution"] == dist], "comm_range", metric, "all starts",
                                  pct))
            series[-1]["color"] = "black"
            panels.append({"title": dist, "series": series})
        figs[metric] = str(plots.grid_of_band_plots(out / fname, panels, "communication range (% of D_max)", ylabel))
    # Fig. 8a: averaged over distributions; reward normalised by the bound so that fields of different
    # total mass weigh alike.
    figs["average"] = str(plots.grid_of_band_plots(out / "comm_sweep_average.png", [
        {"title": "discounted reward / bound (all distributions)",
         "series": [_series(avg, "comm_range", "fraction_of_bound", "fraction of bound", pct)]},
        {"title": "discounted reward (all distributions)",
         "series": [_series(avg, "comm_range", "discounted_reward", "discounted reward", pct)]},
        {"title": "path overlap (all distributions)",
         "series": [_series(avg, "comm_range", "overlap", "overlap", pct)]},
        {"title": "messages per run (all distributions)",
         "series": [_series(avg, "comm_range", "messages", "sent", pct),
                    _series(avg, "comm_range", "messages_received", "received", pct)]},
    ], "communication range (% of D_max)", "", ncols=4))
    panels = []
    for dist in opts.dists:
        for rr in (ranges[0], ranges[-1]):
            r = _first(rows, distribution=dist, comm_range=float(rr), trial=0, start_config=starts[0])
            if r is not None and "_paths" in r:
                panels.append(_panel(grids[dist], r["_paths"], f"{dist}, range {rr * 100:.0f}%"))
    if panels:
        figs["paths"] = str(plots.path_pictures(out / "comm_sweep_paths.png", panels, ncols=4))

    claims = sweep_claims(avg, per_d, opts.dists)
    summary = _common_summary(opts, "comm-sweep", time.perf_counter() - t0, len(rows))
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


# ---- team-size (Figs. 8b, 8c) -----------------------------------------------------------------------------
def team_size(opts: Options) -> dict[str, Any]:
    """Total reward against team size (and path pictures for 2, 4, 5, 10 boats)."""
    t0, out = _start_policy_suite(opts)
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
    rows = _run(opts, trials, grids, "team-size")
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
            [_series([a for a in per_d if a["distribution"] == d], "n_boats", "total_reward", d) for d in opts.dists],
            "number of boats", "total reward", f"total reward vs team size (H={opts.n_horizon})")),
        "fraction_of_field": str(plots.band_plot(
            out / "team_size_fraction.png",
            [_series(avg, "n_boats", "total_reward_fraction_of_field", "all distributions")],
            "number of boats", "total reward / field mass")),
    }
    ex = opts.dists[0]
    panels = []
    for k in sizes:
        if k in (2, 4, 5, 10) or len(sizes) <= 4:
            r = _first(rows, distribution=ex, n_boats=int(k), trial=0)
            if r is not None:
                panels.append(_panel(grids[ex], r["_paths"], f"{k} boats"))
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
    summary = _common_summary(opts, "team-size", time.perf_counter() - t0, len(rows))
    summary.update({"team_sizes": list(sizes), "start_config": start, "distributions": list(opts.dists),
                    "by_distribution": per_d, "average": avg, "claims": claims, "figures": figs})
    write_json(out / "summary.json", summary)
    return summary


# ---- compare (Fig. 9, and a user's own field) -------------------------------------------------------------
def _method_entry(rows: list[dict]) -> dict[str, Any]:
    """The per-method block of compare's summary.json (schema in issue 3)."""
    first = min(rows, key=lambda r: r["trial"])
    e: dict[str, Any] = {"n": len(rows)}
    for m in ("discounted_reward", "total_reward", "overlap", "repeat_visits", "messages", "messages_received",
              "bytes", "fraction_of_bound"):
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
    methods = tuple(opts.methods) if opts.methods else M.ALL_METHODS
    start = (opts.starts or ["random"])[0]
    if opts.scoremap is not None:
        grids = {"scoremap": load_user_grid(opts.scoremap)}
    else:
        grids = make_grids(opts, opts.dists)
    for g in grids.values():
        check_start(g, start, opts.robots)
    _check_methods(methods)
    if "policy" in methods or "shaping" in methods:
        _check_policy(opts.theta)
    out = _mkout(opts)
    trials = []
    for key in grids:
        for t in range(opts.n_trials):
            for m in methods:
                trials.append(scenario_trial(
                    opts, {"distribution": key}, ("compare", key, start, opts.robots), t, grid_key=key, method=m,
                    n_boats=opts.robots, start=start, keep_paths=(t == 0), keep_curve=True,
                ))
    rows = _run(opts, trials, grids, "compare")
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
            panels.append(_panel(grid, entries[m]["first_trial_paths"], f"{key}: {m}"))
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
    summary = _common_summary(opts, "compare", time.perf_counter() - t0, len(rows))
    summary.update({"start": start, "methods": list(methods), "scoremap": opts.scoremap, "figures": figs})
    if opts.scoremap is not None:
        block = per["scoremap"]
        summary.update({"bound": block["bound"], "bound_first_trial": block["bound_first_trial"],
                        "grid_shape": block["grid_shape"], "ranking_by_discounted_reward":
                        block["ranking_by_discounted_reward"]})
        summary["method_results"] = block["methods"]
        for m, e in block["methods"].items():
            summary[m] = e  # issue 3: "for each method name ..." at the top of summary.json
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
        from ..core.scoremaps import load_scoremap
    except ImportError as exc:
        raise ExperimentError(f"--scoremap needs asv_sampling.core.scoremaps, which does not import ({exc})") from None
    try:
        return load_scoremap(path)
    except (OSError, ValueError, KeyError) as exc:
        msg = str(exc) if str(path) in str(exc) else f"{path}: {exc}"
        raise ExperimentError(f"--scoremap: {msg}") from None


def parse_cells(spec: str) -> list[tuple[int, int]] | None:
    """Explicit start cells ``R,C[;R,C...]`` or None for a named configuration; ExperimentError if malformed."""
    from ..core.team import TeamError
    from ..core.team import parse_cells as parse_team_cells

    if spec in START_CONFIGS:
        return None
    try:
        return parse_team_cells(spec)
    except TeamError as exc:
        raise ExperimentError(f"--start: {spec!r} is neither same|random|corners nor R,C[;R,C...]: {exc}") from None


def check_start(grid: Grid, spec: str, n_boats: int) -> None:
    """Validate explicit start cells against the grid before any trial runs."""
    cells = parse_cells(spec)
    if cells is None:
        return
    if len(cells) not in (1, n_boats):
        raise ExperimentError(f"--start: {len(cells)} cells given for {n_boats} robots (give 1 or {n_boats})")
    for c in cells:
        if not grid.in_bounds(c):
            raise ExperimentError(f"--start: cell {c[0]},{c[1]} is outside the {grid.shape[0]}x{grid.shape[1]} grid")
        if not grid.is_navigable(c):
            raise ExperimentError(f"--start: cell {c[0]},{c[1]} is not navigable")


# ---- failure (Fig. 10b) -----------------------------------------------------------------------------------
def failure(opts: Options) -> dict[str, Any]:
    """One boat stops after ``fail_step`` steps; do the survivors take over its hotspots?"""
    t0, out = _start_policy_suite(opts)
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
    rows = _run(opts, trials, grids, "failure")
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
            r0 = _first(sub, trial=0)
            panels.append(_panel(grids[dist], r0["_paths"], f"{dist}: " + ("failure" if failed else "no failure"),
                                 (fb, step) if failed else None))
        curve_panels.append({"title": dist, "series": ser})
    figs = {
        "paths": str(plots.path_pictures(out / "failure_paths.png", panels, ncols=4)),
        "curves": str(plots.grid_of_band_plots(out / "failure_curves.png", curve_panels, "time step",
                                               "cumulative discounted reward")),
    }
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
    summary = _common_summary(opts, "failure", time.perf_counter() - t0, len(rows))
    summary.update({"fail_step": step, "fail_boat": fb, "start_config": start, "distributions": list(opts.dists),
                    "by_distribution": per_d, "claims": claims, "figures": figs})
    write_json(out / "summary.json", summary)
    return summary


# ---- constrained (Fig. 10c) -------------------------------------------------------------------------------
def constrained(opts: Options, theta_heading3: str) -> dict[str, Any]:
    """The heading-constrained action set (turn left 45 / straight / turn right 45) against the 4-connected one."""
    t0, out = _start_policy_suite(opts)
    _check_policy(theta_heading3)
    pol = M.load_policy(theta_heading3)
    if getattr(pol, "action_set", None) != "heading3":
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
    rows = _run(opts, trials, grids, "constrained")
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
            panels.append(_panel(grids[dist], _first(sub, trial=0)["_paths"], f"{dist}: {name}"))
        curve_panels.append({"title": dist, "series": ser})
    figs = {
        "paths": str(plots.path_pictures(out / "constrained_paths.png", panels, ncols=4)),
        "curves": str(plots.grid_of_band_plots(out / "constrained_curves.png", curve_panels, "time step",
                                               "cumulative discounted reward")),
    }
    claims = {}
    for dist in opts.dists:
        a = next(x for x in per_d if x["distribution"] == dist and x["action_set"] == "four")
        b = next(x for x in per_d if x["distribution"] == dist and x["action_set"] == "heading3")
        claims[dist] = {"heading3_over_four": b["discounted_reward_mean"] / a["discounted_reward_mean"]
                        if a["discounted_reward_mean"] else None,
                        "heading3_fraction_of_bound": b.get("fraction_of_bound_mean"),
                        "four_fraction_of_bound": a.get("fraction_of_bound_mean")}
    summary = _common_summary(opts, "constrained", time.perf_counter() - t0, len(rows))
    summary.update({"theta_heading3": theta_heading3, "start_config": start, "distributions": list(opts.dists),
                    "by_distribution": per_d, "claims": claims, "figures": figs})
    write_json(out / "summary.json", summary)
    return summary


def with_out(opts: Options, sub: str) -> Options:
    return replace(opts, out=Path(opts.out) / sub)
