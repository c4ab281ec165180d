"""The methods an experiment can run, wired to the core modules through their public APIs only.

Every core module is imported lazily, so a missing or broken module makes only the methods that need it
unavailable, with a clear :class:`MethodUnavailable` error, and never fakes a result.
"""

from __future__ import annotations

import importlib
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.grid import Grid

if TYPE_CHECKING:
    from .runner import Trial

ONLINE_METHODS = ("policy", "maxima", "random", "shaping")
OFFLINE_METHODS = ("darp", "lawnmower")
ALL_METHODS = ("policy", "darp", "maxima", "lawnmower", "random", "shaping")

# Where each method lives: the module that must import for it to be available.
_MODULE_OF = {
    "policy": "asv_sampling.core.team",
    "maxima": "asv_sampling.core.team",
    "random": "asv_sampling.core.team",
    "shaping": "asv_sampling.core.team",
    "darp": "asv_sampling.core.baselines.darp",
    "lawnmower": "asv_sampling.core.baselines.lawnmower",
}


class MethodUnavailable(RuntimeError):
    """A method's core module is missing or does not import; the message names both."""


def _module(name: str, why: str) -> Any:
    try:
        return importlib.import_module(name)
    except ImportError as exc:  # the module is not written yet, or one of its imports fails
        raise MethodUnavailable(f"{why} is unavailable: module {name} does not import ({exc})") from None


def check_available(method: str) -> None:
    """Raise MethodUnavailable unless ``method``'s module imports (called once by the driver, up front)."""
    if method not in _MODULE_OF:
        raise MethodUnavailable(f"unknown method {method!r}; expected one of {', '.join(ALL_METHODS)}")
    _module(_MODULE_OF[method], f"method {method!r}")


def clear_caches() -> None:
    _policy.cache_clear()
    _BOUNDS.clear()


# ---- starts -----------------------------------------------------------------------------------------------
def resolve(grid: Grid, spec: str, n_boats: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """Start cells for a start spec, via team.resolve_starts (the one definition shared with the ROS fleet)."""
    team = _module("asv_sampling.core.team", "start configuration")
    starts = team.resolve_starts(grid, spec, n_boats, rng)
    return [(int(r), int(c)) for r, c in starts]


# ---- policy θ ---------------------------------------------------------------------------------------------
@lru_cache(maxsize=8)
def _policy(theta: str | None) -> Any:
    policy = _module("asv_sampling.core.policy", "method 'policy'")
    path = theta if theta is not None else str(policy.default_theta_path())
    return policy.load_theta(path)


def load_policy(theta: str | None) -> Any:
    """The Policy of a θ file (the shipped default when None); ThetaError names a bad file."""
    return _policy(theta)


# ---- running ----------------------------------------------------------------------------------------------
def run_method(grid: Grid, trial: Trial, starts: list[tuple[int, int]]) -> dict[str, Any]:
    """Paths (and message counts) of one method on one trial."""
    opts = dict(trial.options)
    if trial.method in ONLINE_METHODS:
        team = _module("asv_sampling.core.team", f"method {trial.method!r}")
        kwargs: dict[str, Any] = {
            "seed": trial.seed,
            "comm_range": trial.comm_range,
            "comm_period": trial.comm_period,
            "gamma": trial.gamma,
        }
        if trial.method in ("policy", "shaping"):
            kwargs["policy"] = load_policy(trial.theta)
        if trial.fail_boat is not None and trial.inject_failure:
            kwargs["failures"] = {int(trial.fail_boat): int(trial.fail_step)}
        kwargs.update(opts)
        res = team.simulate_team(grid, trial.method, trial.n_boats, trial.horizon, starts, **kwargs)
        return {"paths": [np.asarray(p, dtype=int) for p in res.paths], "messages": _total(res, "messages"),
                "bytes": _total(res, "bytes"), "messages_received": _total(res, "messages_received")}
    if trial.method == "darp":
        darp = _module("asv_sampling.core.baselines.darp", "method 'darp'")
        paths = darp.plan_darp(grid, starts, trial.horizon, seed=trial.seed, **opts)
    elif trial.method == "lawnmower":
        lm = _module("asv_sampling.core.baselines.lawnmower", "method 'lawnmower'")
        paths = lm.plan_lawnmower(grid, starts, trial.horizon, **opts)
    else:
        raise MethodUnavailable(f"unknown method {trial.method!r}; expected one of {', '.join(ALL_METHODS)}")
    paths = [np.asarray(p, dtype=int) for p in paths]
    if trial.fail_boat is not None and trial.inject_failure:
        paths = _fail_offline(paths, int(trial.fail_boat), int(trial.fail_step))
    return {"paths": paths, "messages": 0, "bytes": 0, "messages_received": 0}


def _total(res: Any, name: str) -> int:
    val = getattr(res, name, 0)
    return int(np.sum(val)) if val is not None else 0


def _fail_offline(paths: list[np.ndarray], boat: int, step: int) -> list[np.ndarray]:
    """An offline plan whose boat ``boat`` stops at index ``step``: it stays where it is (samples nothing)."""
    out = [p.copy() for p in paths]
    p = out[boat]
    p[step + 1 :] = p[step]
    return out


# ---- metrics and bound ------------------------------------------------------------------------------------
def evaluate(grid: Grid, paths: list[np.ndarray], gamma: float) -> dict[str, Any]:
    metrics = _module("asv_sampling.core.metrics", "reward accounting")
    return metrics.evaluate_paths(grid, paths, gamma=gamma)


_BOUNDS: dict[tuple, float] = {}


def bound(grid: Grid, starts: list[tuple[int, int]], horizon: int, gamma: float) -> float:
    """The relaxation bound on discounted reward (cached: it depends only on the grid, starts and horizon)."""
    key = (id(grid), tuple(starts), int(horizon), float(gamma))
    if key not in _BOUNDS:
        b = _module("asv_sampling.core.baselines.bound", "the upper bound")
        _BOUNDS[key] = float(b.upper_bound(grid, list(starts), int(horizon), gamma=float(gamma)))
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
