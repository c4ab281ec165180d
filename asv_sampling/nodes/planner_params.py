"""The planner's parameters: the table ``ros2 param describe`` and ``--help`` show, and their typed settings.

Why apart from the node: the table is the planner's interface (``fleet/processes.py`` and the shipped
``config/planner.yaml`` use its names; tests read it without a ROS graph), and turning it into
``core.boat_planner.PlannerSettings`` is the one place where a parameter's sentinel (-1 = unset, 0 = full rollout
count) becomes a setting.
"""

from __future__ import annotations

from typing import Any

from asv_sampling.core.boat_planner import PlannerSettings
from asv_sampling.core.brains import ONLINE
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
    ParamSpec("method", "policy", "how the boat decides: " + ", ".join(ONLINE) + " (core/brains.py)",
              check.one_of(*ONLINE), read_only=True),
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
)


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
    )
