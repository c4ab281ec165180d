"""Mission report: rewards with the core's conventions, plus the two figures and the GIS exports.

One builder for every way a mission is reported: ``fleet_mission`` (from what its recorder heard,
``fleet/recorder.py``) and ``fleet_report`` (from the boats' own records, ``fleet/merge.py``) both call
:func:`build_report` and :func:`write_outputs`.

Why through ``core.metrics``: a ROS mission must be scored exactly like ``run_experiments compare`` and
``simulate_team``. Two credit rules are reported (docs/REPORTS.md):
- the headline, ``discounted_reward`` (team, boat, truth): a cell is credited to the boat that sampled it first in
  *mission time* (``evaluate_paths_by_time``: each boat's ``fleet_time``, seconds since the fleet's common start;
  near-ties within ``clock_tolerance`` seconds go by the index rule), discounted by that boat's own sample index;
- ``discounted_reward_index_rule``: the simulator's rule (``evaluate_paths``: sample index t pays gamma**t x score,
  the lowest index takes a cell, lower boat index first on a tie), whatever the wall-clock order was: the figure to
  compare with ``simulate_team``.
In lock-step (the simulator, a one-clock rehearsal of equal boats) the two agree; otherwise the headline is never
above the index rule. ``total_reward``, ``overlap`` and ``repeat_visits`` do not depend on the rule.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.grid import Grid
from ..core.metrics import evaluate_paths, evaluate_paths_by_time

CLOCK_TOLERANCE = 3.0  # seconds: boats' clocks closer than this cannot say who sampled a cell first

Times = Sequence[Sequence[float]]


def _evaluate(grid: Grid, visited: Sequence[Sequence[Sequence[int]]], gamma: float, times: Times | None = None,
              tolerance: float = CLOCK_TOLERANCE) -> tuple[dict[str, Any] | None, list[int]]:
    """The reward of the boats that sampled anything, and their indices (a boat may have no sample yet):
    ``evaluate_paths`` (the index rule), or with ``times`` (per boat, per sample) ``evaluate_paths_by_time``."""
    nonempty = [i for i, v in enumerate(visited) if len(v)]
    if not nonempty:
        return None, nonempty
    paths = [np.asarray(visited[i], dtype=np.int64).reshape(-1, 2) for i in nonempty]
    if times is None:
        return evaluate_paths(grid, paths, gamma), nonempty
    return evaluate_paths_by_time(grid, paths, [times[i] for i in nonempty], gamma, tolerance=tolerance), nonempty


def _by_boat(m: dict[str, Any] | None, nonempty: list[int], n: int, key: str, empty: Any = 0.0) -> list[Any]:
    """``m[key]`` (one entry per boat that sampled, from :func:`_evaluate`) spread over all ``n`` boats."""
    out = [empty] * n
    if m is not None:
        for k, i in enumerate(nonempty):
            out[i] = m[key][k]
    return out


def sample_credits(grid: Grid, visited: Sequence[Sequence[Sequence[int]]], gamma: float, times: Times | None = None,
                   tolerance: float = CLOCK_TOLERANCE) -> list[np.ndarray]:
    """Discounted score each sample earned, per boat, per sample index: by the index rule, or with ``times``
    (each boat's ``fleet_time``) by the mission-time rule. Used to draw reward against index and time."""
    m, nonempty = _evaluate(grid, visited, gamma, times, tolerance)
    return _by_boat(m, nonempty, len(visited), "per_sample_discounted", np.zeros(0))


def fleet_times(boats: Sequence[Mapping[str, Any]]) -> list[list[float]]:
    """Each boat's credit clock, one entry per visited cell: its ``fleet_time`` (seconds since the fleet's common
    start, from the boats' own clocks: ``fleet_report``) when given, else ``sampled_at`` shifted by its ``start_s``
    (default 0: the boats started together, as under ``fleet_mission``'s one clock)."""
    out = []
    for i, b in enumerate(boats):
        n = len(b.get("visited", []))
        given = b.get("fleet_time")
        if given is None:
            start = float(b.get("start_s", 0.0) or 0.0)
            given = [start + float(t) for t in b.get("sampled_at", [])]
        if len(given) != n:
            raise ValueError(f"report: boats[{i}] has {len(given)} sample times for {n} visited cells")
        out.append([float(t) for t in given])
    return out


def build_report(
    grid: Grid,
    gamma: float,
    boats: Sequence[Mapping[str, Any]],
    comms: Mapping[str, Any] | None,
    extra: Mapping[str, Any] | None = None,
    truth: Grid | None = None,
    truth_info: Mapping[str, Any] | None = None,
    *,
    clock_tolerance: float = CLOCK_TOLERANCE,
    clock: str = "sampled_at",
) -> dict[str, Any]:
    """report.json content. ``boats``: per boat (index order) name, visited, sampled_at, values (the sensor
    reading of each sample, optional), optionally ``fleet_time`` or ``start_s`` (:func:`fleet_times`), ``missing``
    (no records of it) and any status fields.

    ``truth`` (a rehearsal's truth field, same geometry as ``grid``): the same visited cells are scored on it too,
    with the same conventions, so ``team.discounted_reward`` (the prior score, what the planners optimised) sits
    beside ``truth.discounted_reward`` (what the boats really found); ``truth_info`` (spec, noise) is kept with it.
    ``clock``: where the credit times came from (``credit.clock``): ``sampled_at`` (each boat's own mission time,
    the boats started together), ``wall`` or ``ros_time`` (the boats' journals, ``fleet/merge.py``).
    """
    visited = [[list(map(int, c)) for c in b.get("visited", [])] for b in boats]
    times = fleet_times(boats)
    n = len(boats)
    team: dict[str, Any] = {"discounted_reward": 0.0, "discounted_reward_index_rule": 0.0, "total_reward": 0.0,
                            "overlap": 0.0, "repeat_visits": 0, "near_ties": 0, "reward_curve": [],
                            "reward_curve_index_rule": []}
    m, nonempty = _evaluate(grid, visited, gamma, times, clock_tolerance)
    mi, _ = _evaluate(grid, visited, gamma)
    per_disc = _by_boat(m, nonempty, n, "per_boat_discounted")
    per_disc_index = _by_boat(mi, nonempty, n, "per_boat_discounted")
    per_total = _by_boat(m, nonempty, n, "per_boat_total")
    if m is not None and mi is not None:
        team = {
            "discounted_reward": m["discounted_reward"],
            "discounted_reward_index_rule": mi["discounted_reward"],
            "total_reward": mi["total_reward"],
            "overlap": m["overlap"],
            "repeat_visits": m["repeat_visits"],
            "near_ties": m["near_ties"],
            "reward_curve": [float(v) for v in m["reward_curve"]],
            "reward_curve_index_rule": [float(v) for v in mi["reward_curve"]],
        }
    comms = comms or {}
    totals = comms.get("totals", {})
    per_comms = comms.get("boats", {})
    out_boats = []
    for i, b in enumerate(boats):
        name = str(b.get("name", f"boat{i}"))
        c = per_comms.get(name, {})
        entry = {
            "name": name,
            "index": i,
            "state": b.get("state"),
            "reason": b.get("reason"),
            "failed": bool(b.get("failed", False)),
            "visited": visited[i],
            "sampled_at": [float(t) for t in b.get("sampled_at", [])],
            # the credit clock: seconds since the fleet's common start at each sample (docs/REPORTS.md)
            "fleet_time": times[i],
            # the boat's sensor reading recorded with each sample (null: none); exports read it
            "values": [None if v is None else float(v) for v in b.get("values", [])],
            "discounted_reward": per_disc[i],
            "discounted_reward_index_rule": per_disc_index[i],
            "total_reward": per_total[i],
            "messages": int(c.get("sent_messages", 0)),
            "bytes": int(c.get("sent_bytes", 0)),
            "received_messages": int(c.get("received_messages", 0)),
            "decisions": int(b.get("decisions", 0)),
            # lookahead decisions the planner's wall-clock budget cut short (their waypoint went out early; 0
            # for the other methods), and those of them whose full table moved elsewhere: re-targeted
            "decisions_cut": int(b.get("decisions_cut", 0)),
            "retargets": int(b.get("retargets", 0)),
        }
        if b.get("missing"):
            entry["missing"] = True  # no records of this boat were given (fleet_report)
        out_boats.append(entry)
    report: dict[str, Any] = {
        "gamma": float(gamma),
        "grid_shape": [int(grid.shape[0]), int(grid.shape[1])],
        "credit": {"headline": "mission_time", "clock": clock, "clock_tolerance_s": float(clock_tolerance),
                   "index_rule": "discounted_reward_index_rule"},
        "boats": out_boats,
        "team": {
            **team,
            "messages": int(totals.get("sent_messages", 0)),
            "bytes": int(totals.get("sent_bytes", 0)),
            "deliveries": int(totals.get("received_messages", 0)),
            "lost": int(totals.get("lost", 0)),
            "out_of_range": int(totals.get("out_of_range", 0)),
        },
    }
    if truth is not None:
        mt, _ = _evaluate(truth, visited, gamma, times, clock_tolerance)
        mti, _ = _evaluate(truth, visited, gamma)
        t_disc = _by_boat(mt, nonempty, n, "per_boat_discounted")
        t_disc_index = _by_boat(mti, nonempty, n, "per_boat_discounted")
        for i in nonempty:
            out_boats[i]["truth_discounted_reward"] = t_disc[i]
            out_boats[i]["truth_discounted_reward_index_rule"] = t_disc_index[i]
        report["truth"] = {
            **dict(truth_info or {}),
            "discounted_reward": mt["discounted_reward"] if mt is not None else 0.0,
            "discounted_reward_index_rule": mti["discounted_reward"] if mti is not None else 0.0,
            "total_reward": mti["total_reward"] if mti is not None else 0.0,
            "prior_discounted_reward": report["team"]["discounted_reward"],
            "prior_total_reward": report["team"]["total_reward"],
            "per_boat_discounted": t_disc,
            "per_boat_discounted_index_rule": t_disc_index,
        }
    if extra:
        report.update(extra)
    return report


def write_outputs(report: Mapping[str, Any], grid: Grid, out_dir: str | Path,
                  log: Callable[[str], None] = print, fleet_map: Any = None) -> None:
    """The fleet's posterior maps (``fleet_map``, from ``posterior_outputs.fleet_posterior``; their file names go
    into the report), report.json, then the two plots and, on a georeferenced grid, the GIS exports
    (samples.geojson/.csv, paths.geojson/.kml); a map, plotting or export failure must not lose the report (a
    warning line instead)."""
    if fleet_map is not None and isinstance(report, dict):
        from .posterior_outputs import write_maps

        try:
            write_maps(fleet_map, grid, report, out_dir)
        except Exception as exc:  # noqa: BLE001 - the report comes first
            log(f"warning: posterior maps not written: {exc}")
    write_report(report, out_dir)
    try:
        plot_report(grid, report, out_dir)
    except Exception as exc:  # noqa: BLE001 - the report is already on disk
        log(f"warning: plots not written: {exc}")
    if grid.geo_origin is not None:
        from ..core.exports import ExportError, write_exports

        try:
            write_exports(report, grid, out_dir)
        except (ExportError, OSError) as exc:
            log(f"warning: GIS exports not written: {exc}")


def write_report(report: Mapping[str, Any], out_dir: str | Path) -> Path:
    """report.json, written to a temporary file then renamed (never half-written)."""
    out = Path(out_dir) / "report.json"
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(report, indent=1, sort_keys=False, default=_json_default))
    tmp.replace(out)
    return out


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def plot_report(grid: Grid, report: Mapping[str, Any], out_dir: str | Path) -> list[Path]:
    """paths.png (the raster + each boat's path, scale bar, north arrow) and rewards.png (cumulative discounted
    reward, credited by mission time, vs sample index and vs the fleet's mission time; the index rule's team curve
    dashed where it differs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    boats = report["boats"]
    gamma = float(report["gamma"])
    colours = plt.get_cmap("tab10")
    # --- paths, on the raster in map metres (scale bar, north arrow): the one path figure of the package
    from ..core.exports import cell_centres
    from ..experiments.plots import map_figure, save_map

    lines = [(f"{b['name']} ({max(0, len(b['visited']) - 1)} steps)", cell_centres(grid, b["visited"]))
             for b in boats]
    title = f"fleet paths: prior-score reward {report['team']['discounted_reward']:.2f}"
    if report.get("truth"):
        title += f", truth-score {report['truth']['discounted_reward']:.2f}"
    p1 = save_map(map_figure(grid, lines, title), out_dir / "paths.png")
    # --- rewards: the headline (mission-time credit) per boat and team, the index rule's team curve beside it
    visited = [b["visited"] for b in boats]
    times = [b.get("fleet_time", b["sampled_at"]) for b in boats]
    tol = float(report.get("credit", {}).get("clock_tolerance_s", CLOCK_TOLERANCE))
    credits = sample_credits(grid, visited, gamma, times, tol)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    curve = report["team"].get("reward_curve") or []
    if curve:
        a1.plot(np.arange(len(curve)), curve, "k-", lw=2, label="team")
    index_curve = report["team"].get("reward_curve_index_rule") or []
    if index_curve and index_curve != curve:
        a1.plot(np.arange(len(index_curve)), index_curve, "k--", lw=1, label="team, index rule")
    for i, (b, cr) in enumerate(zip(boats, credits, strict=True)):
        if len(cr):
            a1.plot(np.arange(len(cr)), np.cumsum(cr), "-", color=colours(i % 10), lw=1, label=b["name"])
    a1.set_xlabel("sample index t")
    a1.set_ylabel("cumulative discounted reward")
    if a1.get_legend_handles_labels()[0]:
        a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    events = sorted((float(t), float(c)) for ts, cr in zip(times, credits, strict=True)
                    for t, c in zip(ts, cr, strict=False))
    if events:
        tt = np.array([t for t, _ in events])
        a2.step(tt, np.cumsum([c for _, c in events]), "k-", where="post", lw=2, label="team")
    for i, (b, ts, cr) in enumerate(zip(boats, times, credits, strict=True)):
        ts = np.asarray(ts[: len(cr)], dtype=float)
        if len(ts):
            a2.step(ts, np.cumsum(cr[: len(ts)]), "-", where="post", color=colours(i % 10), lw=1, label=b["name"])
    a2.set_xlabel("mission time since the fleet's start (s)")
    a2.set_ylabel("cumulative discounted reward")
    a2.grid(alpha=0.3)
    if a2.get_legend_handles_labels()[0]:
        a2.legend(fontsize=8)
    fig.tight_layout()
    p2 = out_dir / "rewards.png"
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    return [p1, p2]


def summary_line(report: Mapping[str, Any], prog: str = "fleet_mission") -> str:
    """One human line for the terminal."""
    team = report["team"]
    steps = [max(0, len(b["visited"]) - 1) for b in report["boats"]]
    state = "complete" if report.get("complete") else "PARTIAL"
    wall = report.get("wall_time_s")
    wall_s = f", wall {wall:.1f} s" if isinstance(wall, int | float) and math.isfinite(wall) else ""
    truth = report.get("truth")
    truth_s = (f", truth-score reward {truth['discounted_reward']:.3f} (total {truth['total_reward']:.3f})"
               if truth else "")
    prior = "prior-score" if truth else "team discounted"
    index = team.get("discounted_reward_index_rule")
    index_s = (f", index rule {index:.3f}" if isinstance(index, float) and index != team["discounted_reward"]
               else "")
    return (
        f"{prog} {state}: {len(steps)} boats, steps {steps}, {prior} reward "
        f"{team['discounted_reward']:.3f} (total {team['total_reward']:.3f}{index_s}){truth_s}, "
        f"overlap {team['overlap']:.3f}, "
        f"{team['messages']} messages / {team['bytes']} bytes{wall_s}"
    )
