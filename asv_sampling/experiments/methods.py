"""The methods an experiment can run, wired to the core modules through their public APIs only."""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from ..core.baselines.bound import upper_bound
from ..core.baselines.darp import plan_darp
from ..core.baselines.lawnmower import plan_lawnmower
from ..core.brains import MEASURING, NEEDS_THETA, REFERENCES
from ..core.brains import METHODS as CORE_METHODS
from ..core.grid import Cell, Grid
from ..core.metrics import evaluate_paths
from ..core.policy import Policy, default_theta_path, load_theta
from ..core.team import resolve_starts, simulate_team, team_map
from .trial import Trial

ONLINE_METHODS = CORE_METHODS  # core.brains: the paper's, the coordinated ones and the full-information references
OFFLINE_METHODS = ("darp", "lawnmower")
ORACLE = "oracle:"  # oracle:METHOD: METHOD planning on the truth as its prior (needs a truth; the upper reference)
ORACLE_METHODS = tuple(ORACLE + m for m in CORE_METHODS if m not in MEASURING and m not in REFERENCES)
ALL_METHODS = ONLINE_METHODS + OFFLINE_METHODS + ORACLE_METHODS
DEFAULT_METHODS = ("policy", "darp", "maxima", "lawnmower", "random", "shaping")  # compare without --methods


def clear_caches() -> None:
    """Forget loaded θ files and bounds (a worker receiving new grids)."""
    _policy.cache_clear()
    _BOUNDS.clear()


# ---- starts -----------------------------------------------------------------------------------------------
def resolve(grid: Grid, spec: str, n_boats: int, rng: np.random.Generator) -> list[Cell]:
    """Start cells for a start spec, via team.resolve_starts (the one definition shared with the ROS fleet)."""
    return [(int(r), int(c)) for r, c in resolve_starts(grid, spec, n_boats, rng)]


# ---- policy θ ---------------------------------------------------------------------------------------------
@lru_cache(maxsize=8)
def _policy(theta: str | None) -> Policy:
    return load_theta(theta if theta is not None else str(default_theta_path()))


def load_policy(theta: str | None) -> Policy:
    """The Policy of a θ file (the shipped default when None); ThetaError names a bad file."""
    return _policy(theta)


# ---- running ----------------------------------------------------------------------------------------------
def run_method(grid: Grid, trial: Trial, starts: list[Cell], truth: Grid | None = None) -> dict[str, Any]:
    """Paths (and message counts) of one method on one trial; with a ``truth`` (the field the boats measure)
    also ``row``: the truth-score reward and the map RMSE of the team's final map against the truth."""
    opts = dict(trial.options)
    opts.pop("truth", None)
    oracle = trial.method.startswith(ORACLE)
    method = trial.method[len(ORACLE):] if oracle else trial.method
    if oracle and truth is None:
        raise ValueError(f"method {trial.method!r} needs a truth field (--truth)")
    if oracle:  # the same method with the truth as its prior: it plans on what it will measure
        grid = truth  # type: ignore[assignment]
    if truth is not None and method in ONLINE_METHODS:
        opts["truth"] = truth
    out = _run(grid, trial, method, starts, opts)
    if truth is not None:
        tm = evaluate_paths(truth, out["paths"], gamma=trial.gamma)
        final = out.pop("final_map", None)
        if final is None:
            final = team_map(grid, method, [])
        out["row"] = {"truth_discounted_reward": float(tm["discounted_reward"]),
                      "truth_total_reward": float(tm["total_reward"]), "map_rmse": map_rmse(final, truth)}
    out.pop("final_map", None)
    return out


def map_rmse(estimate: np.ndarray, truth: Grid) -> float:
    """RMSE over the water of a final map against the truth (core.adaptive.map_rmse)."""
    from ..core.adaptive import map_rmse as rmse

    return rmse(estimate, truth)


def _run(grid: Grid, trial: Trial, method: str, starts: list[Cell], opts: dict[str, Any]) -> dict[str, Any]:
    if method in ONLINE_METHODS:
        kwargs: dict[str, Any] = {
            "seed": trial.seed,
            "comm_range": trial.comm_range,
            "comm_period": trial.comm_period,
            "gamma": trial.gamma,
        }
        if method in NEEDS_THETA:
            kwargs["policy"] = load_policy(trial.theta)
        if trial.fail_boat is not None and trial.inject_failure:
            kwargs["failures"] = {int(trial.fail_boat): int(trial.fail_step)}
        kwargs.update(opts)
        res = simulate_team(grid, method, trial.n_boats, trial.horizon, starts, **kwargs)
        return {"paths": [np.asarray(p, dtype=int) for p in res.paths], "messages": int(res.messages.sum()),
                "bytes": int(res.bytes.sum()), "messages_received": int(res.messages_received.sum()),
                "final_map": res.final_map}
    opts.pop("noise_std", None)
    if method == "darp":
        paths = plan_darp(grid, starts, trial.horizon, seed=trial.seed, **opts)
    elif method == "lawnmower":
        paths = plan_lawnmower(grid, starts, trial.horizon, **opts)
    else:
        raise ValueError(f"unknown method {trial.method!r}; expected one of {', '.join(ALL_METHODS)}")
    paths = [np.asarray(p, dtype=int) for p in paths]
    if trial.fail_boat is not None and trial.inject_failure:
        paths = _fail_offline(paths, int(trial.fail_boat), int(trial.fail_step))
    return {"paths": paths, "messages": 0, "bytes": 0, "messages_received": 0}


def _fail_offline(paths: list[np.ndarray], boat: int, step: int) -> list[np.ndarray]:
    """An offline plan whose boat ``boat`` stops at index ``step``: it stays where it is (samples nothing)."""
    out = [p.copy() for p in paths]
    p = out[boat]
    p[step + 1 :] = p[step]
    return out


# ---- metrics and bound ------------------------------------------------------------------------------------
def evaluate(grid: Grid, paths: list[np.ndarray], gamma: float) -> dict[str, Any]:
    """First-visit team reward of the paths on the true field (core.metrics.evaluate_paths)."""
    return evaluate_paths(grid, paths, gamma=gamma)


_BOUNDS: dict[tuple, float] = {}


def bound(grid: Grid, starts: list[Cell], horizon: int, gamma: float) -> float:
    """The relaxation bound on discounted reward (cached: it depends only on the grid, starts and horizon)."""
    key = (id(grid), tuple(starts), int(horizon), float(gamma))
    if key not in _BOUNDS:
        _BOUNDS[key] = float(upper_bound(grid, list(starts), int(horizon), gamma=float(gamma)))
    return _BOUNDS[key]


def failure_metrics(grid: Grid, paths: list[np.ndarray], trial: Trial, metrics: dict) -> dict[str, float]:
    """What the survivors collect after the failure step, and how much hotspot mass the team gets.

    Computed for failure runs and for their no-failure controls alike, so "do the survivors take over the
    failed boat's hotspots?" is a comparison of the same numbers.
    """
    step = int(trial.fail_step)
    fb = int(trial.fail_boat)
    head = evaluate(grid, [p[: step + 1] for p in paths], trial.gamma)  # first-visit rewards are prefix-stable
    surv = [k for k in range(len(paths)) if k != fb]
    disc_after = sum(metrics["per_boat_discounted"][k] - head["per_boat_discounted"][k] for k in surv)
    tot_after = sum(metrics["per_boat_total"][k] - head["per_boat_total"][k] for k in surv)
    hot = hotspot_mask(grid)
    visited = np.zeros(grid.shape, dtype=bool)
    for p in paths:
        visited[p[:, 0], p[:, 1]] = True
    hot_mass = float(grid.scores[hot].sum())
    return {
        "survivors_discounted_after_failure": float(disc_after),
        "survivors_total_after_failure": float(tot_after),
        "hotspot_mass_collected": float(grid.scores[visited & hot].sum() / hot_mass) if hot_mass > 0 else 0.0,
    }


def hotspot_mask(grid: Grid, quantile: float = 0.9) -> np.ndarray:
    """Hotspot cells: navigable cells at or above the field's 90th percentile of positive scores."""
    s = grid.scores
    pos = s[grid.navigable & (s > 0)]
    if pos.size == 0:
        return np.zeros(s.shape, dtype=bool)
    return grid.navigable & (s >= np.quantile(pos, quantile))
