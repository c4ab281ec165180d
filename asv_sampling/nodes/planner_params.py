"""The planner's parameters: the table ``ros2 param describe`` and ``--help`` show, and their typed settings.

Why apart from the node: the table is the planner's interface (``fleet/processes.py`` and the shipped
``config/planner.yaml`` use its names; tests read it without a ROS graph), and turning it into
``core.boat_planner.PlannerSettings`` is the one place where a parameter's sentinel (-1 = unset, 0 = full rollout
count) becomes a setting.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from asv_sampling.core.adaptive import ADAPTIVE_BASES, SYNCS, AdaptiveSettings
from asv_sampling.core.adaptive_boat import DEFAULT_SYNC_WAIT
from asv_sampling.core.boat_planner import PlannerSettings
from asv_sampling.core.brains import ONLINE
from asv_sampling.core.gp_ucb import GPUCBSettings
from asv_sampling.core.posterior import REGISTRATIONS, PosteriorSettings
from asv_sampling.core.team import TeamError, parse_cells

from . import param_specs as check
from .param_specs import ParamSpec


def _roster_cells(text: object) -> list[tuple[int, int]]:
    """'' or 'R,C;R,C...': parse_cells with the parameter named in its error."""
    if not isinstance(text, str):
        raise ValueError(f"must be a string 'R,C;R,C...', got {text!r}")
    if not text.strip():
        return []
    try:
        return parse_cells(text)
    except TeamError as exc:
        raise ValueError(str(exc)) from None


def _fraction_or_unset(value: Any) -> str | None:
    return None if value == -1.0 else check.in_range(0.0, 1.0)(value)


def _metres_or_unset(value: Any) -> str | None:
    return None if value == -1.0 else check.non_negative(value)


METHODS = (*ONLINE, "gp_ucb")  # the planner's methods: the online ones and the no-prior GP-UCB baseline
_A, _P, _G = AdaptiveSettings(), PosteriorSettings(), GPUCBSettings()  # the core's defaults


@check.bounded(0.0, math.inf)
def _power_of_two_or_auto(value: Any) -> str | None:
    ok = isinstance(value, float) and math.isfinite(value) and (value == 0.0 or (value > 0 and math.frexp(value)[0] == 0.5))
    return None if ok else "must be 0 (auto) or a power of two (0.25, 1.0, 2.0 ...)"


@check.bounded(3, math.inf)
def _first_fit(value: Any) -> str | None:
    return None if isinstance(value, int) and not isinstance(value, bool) and value >= 3 else "must be an integer >= 3"


@check.bounded(1.0, math.inf)
def _growth(value: Any) -> str | None:
    return None if isinstance(value, float) and math.isfinite(value) and value > 1.0 else "must be a number > 1"


@check.bounded(0.0, 1.0)
def _discount(value: Any) -> str | None:
    return None if isinstance(value, float) and 0.0 < value <= 1.0 else "must be a number in (0, 1]"


SPECS = (
    ParamSpec("boat_index", 0, "this boat's index (RNG stream and tie-breaking)", check.non_negative_int,
              read_only=True),
    ParamSpec("theta_file", "", "policy parameters (θ YAML); '' = the shipped config/theta_default.yaml",
              read_only=True),
    ParamSpec("horizon", 100, "samples after the start cell (the path has horizon + 1 cells)", check.positive_int),
    ParamSpec("comm_period", 10, "broadcast own visits every k samples (0 = never)", check.non_negative_int),
    ParamSpec("arrival_radius", 1.0, "metres from the target cell centre that count as arrived", check.positive),
    ParamSpec("time_budget", 0.0, "mission time limit in seconds of ROS time (0 = none)", check.non_negative),
    ParamSpec("journal_path", "", "crash-safe journal file (JSON lines); '' = no journal (no resume)",
              read_only=True),
    ParamSpec("seed", 0, "mission seed: this boat's RNG is default_rng([seed, boat_index])", check.non_negative_int,
              read_only=True),
    ParamSpec("greedy", False, "take the most probable action instead of sampling the softmax", read_only=True),
    ParamSpec("gamma", 0.99, "discount for the status's discounted collected score", check.in_range(0.0, 1.0)),
    ParamSpec("initial_heading", 0, "heading 0..7 at the start (heading3 action set only)", check.in_range(0, 7),
              read_only=True),
    ParamSpec("n_boats", 0, "fleet size; visits from boat indices >= n_boats are ignored (0 = accept any)",
              check.non_negative_int),
    ParamSpec("sensor_timeout", 5.0, "a sample records the first 'sensor' reading taken within this many seconds "
              "after it (none: no value)", check.positive),
    ParamSpec("method", "policy", "how the boat decides: " + ", ".join(METHODS) + " (core/brains.py; gp_ucb: "
              "no prior, GP-UCB targets of the measurements alone)", check.one_of(*METHODS), read_only=True),
    ParamSpec("fleet_starts", "", "every boat's start cell 'R,C;R,C;...' in boat order (the roster that "
              "coordinated, lookahead, maxima and shaping boats model); '' = unknown",
              check.parsed_by(_roster_cells), read_only=True),
    ParamSpec("comm_range", -1.0, "the fleet radio's range as a fraction of D_max (coordinated boats expect "
              "teammates' messages inside it); -1 = unset (comm_range_m, if set, wins)",
              _fraction_or_unset, read_only=True),
    ParamSpec("comm_range_m", -1.0, "the radio's range in metres (wins over comm_range); both -1 = unlimited",
              _metres_or_unset, read_only=True),
    ParamSpec("decision_budget_ms", 40.0, "wall-clock budget of one lookahead decision (0 = always the full "
              "rollout count, as in simulation)", check.non_negative, read_only=True),
    ParamSpec("cumulative", False, "every broadcast carries the boat's whole visited set and its position, so a "
              "lost message is repaired by the next (a fleet on a real radio, docs/DEPLOY.md)", read_only=True),
    ParamSpec("fleet_id", "", "the fleet file's identity (SHA-256 prefix), written in the journal header",
              read_only=True),
    ParamSpec("time_scale", 1.0, "mission seconds per wall second of this boat's clock (a rehearsal's sim_clock), "
              "written in the journal header", check.positive, read_only=True),
    ParamSpec("wall_clock_offset", 0.0, "seconds added to this computer's UTC clock for the journal's wall stamps "
              "(rehearsals of clock errors between boats)", read_only=True),
    # --- adaptive boats (core/adaptive.py, core/adaptive_boat.py): defaults are the core's
    ParamSpec("adaptive", False, "plan on the posterior belief: the prior corrected by this boat's and its teammates' "
              f"measurements on 'sensor' (methods {', '.join(ADAPTIVE_BASES)})", read_only=True),
    ParamSpec("adaptive_beta", _A.beta, "weight of the posterior's std in the belief (optimism; 0 = the mean)",
              check.non_negative, read_only=True),
    ParamSpec("adaptive_sync", _A.sync, f"when the posterior takes measurements in: {', '.join(SYNCS)} (auto: at "
              "broadcast instants for a team model of 2+ boats with a radio, else after each sample)",
              check.one_of(*SYNCS), read_only=True),
    ParamSpec("adaptive_every", _A.every, "own samples between syncs of a boat that syncs per sample",
              check.positive_int, read_only=True),
    ParamSpec("adaptive_tol", _A.tol, "belief refresh tolerance, a fraction of the prior's peak",
              check.non_negative, read_only=True),
    ParamSpec("adaptive_value_step", 0.0, "quantum of shared measured values, a power of two in the field's units "
              "(the same on every boat); 0 = 1/1024 of the prior's peak, rounded to a power of two",
              _power_of_two_or_auto, read_only=True),
    ParamSpec("adaptive_register", _P.register, f"re-registration of the prior: {', '.join(REGISTRATIONS)} (full: "
              "shift, gain and offset when the data support them)", check.one_of(*REGISTRATIONS), read_only=True),
    ParamSpec("adaptive_max_shift_m", -1.0, "largest prior shift tried, metres; -1 = a third of the map's shorter side",
              _metres_or_unset, read_only=True),
    ParamSpec("adaptive_first_fit", _P.first_fit, "measurements before the first hyperparameter fit",
              _first_fit, read_only=True),
    ParamSpec("adaptive_growth", _P.growth, "refit schedule: the next fit at this many times the data of the last",
              _growth, read_only=True),
    ParamSpec("adaptive_sync_wait", DEFAULT_SYNC_WAIT, "longest wait at a broadcast instant, seconds of ROS time, "
              "for the teammates' messages the team model expects (0 = none)", check.non_negative, read_only=True),
    ParamSpec("gp_ucb_beta", _G.beta, "gp_ucb: weight of the GP's std in a target's score", check.non_negative,
              read_only=True),
    ParamSpec("gp_ucb_gamma", _G.gamma, "gp_ucb: per-step discount of a target's distance", _discount,
              read_only=True),
)
ADAPTIVE_PARAMS = tuple(s.name for s in SPECS if s.name.startswith(("adaptive", "gp_ucb")))


def adaptive_settings(p: Mapping[str, Any]) -> AdaptiveSettings:
    """The adaptive settings of parameter values ``p`` (validated; missing names take the table's defaults)."""
    v = {s.name: s.default for s in SPECS if s.name in ADAPTIVE_PARAMS} | dict(p)
    step = float(v["adaptive_value_step"])
    shift = float(v["adaptive_max_shift_m"])
    posterior = PosteriorSettings(register=str(v["adaptive_register"]), max_shift_m=shift if shift >= 0 else None,
                                  first_fit=int(v["adaptive_first_fit"]), growth=float(v["adaptive_growth"]))
    return AdaptiveSettings(beta=float(v["adaptive_beta"]), tol=float(v["adaptive_tol"]),
                            every=int(v["adaptive_every"]), sync=str(v["adaptive_sync"]),
                            value_exponent=math.frexp(step)[1] - 1 if step > 0 else None, posterior=posterior)


def gp_ucb_settings(p: Mapping[str, Any]) -> GPUCBSettings:
    """The gp_ucb settings of parameter values ``p`` (missing names take the table's defaults)."""
    v = {s.name: s.default for s in SPECS if s.name in ADAPTIVE_PARAMS} | dict(p)
    return GPUCBSettings(beta=float(v["gp_ucb_beta"]), gamma=float(v["gp_ucb_gamma"]))


def planner_settings(p: dict[str, Any], name: str) -> PlannerSettings:
    """The settings of the parameter values ``p`` (already validated); ``name``: the boat's (its namespace)."""
    budget = float(p["decision_budget_ms"])
    return PlannerSettings(
        boat=int(p["boat_index"]), seed=int(p["seed"]), method=str(p["method"]), greedy=bool(p["greedy"]),
        heading=int(p["initial_heading"]), fleet_starts=tuple(_roster_cells(p["fleet_starts"])),
        horizon=int(p["horizon"]), comm_period=int(p["comm_period"]), n_boats=int(p["n_boats"]),
        arrival_radius=float(p["arrival_radius"]), time_budget=float(p["time_budget"]),
        sensor_timeout=float(p["sensor_timeout"]), gamma=float(p["gamma"]),
        comm_range=float(p["comm_range"]) if p["comm_range"] >= 0 else None,
        comm_range_m=float(p["comm_range_m"]) if p["comm_range_m"] >= 0 else None,
        decision_budget_ms=budget if budget > 0 else None, journal_path=str(p["journal_path"]), name=name,
        cumulative=bool(p["cumulative"]), fleet_id=str(p["fleet_id"]), time_scale=float(p["time_scale"]),
        wall_clock_offset=float(p["wall_clock_offset"]),
        adaptive=adaptive_settings(p) if p["adaptive"] else None,
        gp_ucb=gp_ucb_settings(p) if p["method"] == "gp_ucb" else None, sync_wait=float(p["adaptive_sync_wait"]),
    )
