"""Mission report: rewards with the core's conventions, plus the two figures.

Why through ``core.metrics.evaluate_paths``: a ROS mission must be scored exactly like ``run_experiments compare``
and ``simulate_team`` (sample index t pays gamma**t x TRUE score; the first boat to sample a cell takes it, lower
boat index first on a tie), so the visited lists are passed as paths, whatever the wall-clock order was.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.grid import Grid
from ..core.metrics import evaluate_paths


def _evaluate(grid: Grid, visited: Sequence[Sequence[Sequence[int]]], gamma: float) -> tuple[dict[str, Any] | None, list[int]]:
    """``evaluate_paths`` of the boats that sampled anything, and their indices (a boat may have no sample yet)."""
    nonempty = [i for i, v in enumerate(visited) if len(v)]
    if not nonempty:
        return None, nonempty
    paths = [np.asarray(visited[i], dtype=np.int64).reshape(-1, 2) for i in nonempty]
    return evaluate_paths(grid, paths, gamma), nonempty


def _by_boat(m: dict[str, Any] | None, nonempty: list[int], n: int, key: str, empty: Any = 0.0) -> list[Any]:
    """``m[key]`` (one entry per boat that sampled, from :func:`_evaluate`) spread over all ``n`` boats."""
    out = [empty] * n
    if m is not None:
        for k, i in enumerate(nonempty):
            out[i] = m[key][k]
    return out


def sample_credits(grid: Grid, visited: Sequence[Sequence[Sequence[int]]], gamma: float) -> list[np.ndarray]:
    """Discounted score each sample earned (``evaluate_paths``' per-sample gains), per boat, per sample index.

    Used only to draw reward against mission time.
    """
    m, nonempty = _evaluate(grid, visited, gamma)
    return _by_boat(m, nonempty, len(visited), "per_sample_discounted", np.zeros(0))


def build_report(
    grid: Grid,
    gamma: float,
    boats: Sequence[Mapping[str, Any]],
    comms: Mapping[str, Any] | None,
    extra: Mapping[str, Any] | None = None,
    truth: Grid | None = None,
    truth_info: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """report.json content. ``boats``: per boat (index order) name, visited, sampled_at, values (the sensor
    reading of each sample, optional) and any status fields.

    ``truth`` (a rehearsal's truth field, same geometry as ``grid``): the same visited cells are scored on it too,
    with the same conventions, so ``team.discounted_reward`` (the prior score, what the planners optimised) sits
    beside ``truth.discounted_reward`` (what the boats really found); ``truth_info`` (spec, noise) is kept with it.
    """
    visited = [[list(map(int, c)) for c in b.get("visited", [])] for b in boats]
    team = {"discounted_reward": 0.0, "total_reward": 0.0, "overlap": 0.0, "repeat_visits": 0, "reward_curve": []}
    m, nonempty = _evaluate(grid, visited, gamma)
    per_disc = _by_boat(m, nonempty, len(boats), "per_boat_discounted")
    per_total = _by_boat(m, nonempty, len(boats), "per_boat_total")
    if m is not None:
        team = {
            "discounted_reward": m["discounted_reward"],
            "total_reward": m["total_reward"],
            "overlap": m["overlap"],
            "repeat_visits": m["repeat_visits"],
            "reward_curve": [float(v) for v in m["reward_curve"]],
        }
    comms = comms or {}
    totals = comms.get("totals", {})
    per_comms = comms.get("boats", {})
    out_boats = []
    for i, b in enumerate(boats):
        name = str(b.get("name", f"boat{i}"))
        c = per_comms.get(name, {})
        out_boats.append(
            {
                "name": name,
                "index": i,
                "state": b.get("state"),
                "reason": b.get("reason"),
                "failed": bool(b.get("failed", False)),
                "visited": visited[i],
                "sampled_at": [float(t) for t in b.get("sampled_at", [])],
                # the boat's sensor reading recorded with each sample (null: none); exports read it
                "values": [None if v is None else float(v) for v in b.get("values", [])],
                "discounted_reward": per_disc[i],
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
        )
    report: dict[str, Any] = {
        "gamma": float(gamma),
        "grid_shape": [int(grid.shape[0]), int(grid.shape[1])],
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
        mt, _ = _evaluate(truth, visited, gamma)
        t_disc = _by_boat(mt, nonempty, len(boats), "per_boat_discounted")
        for i in nonempty:
            out_boats[i]["truth_discounted_reward"] = t_disc[i]
        report["truth"] = {
            **dict(truth_info or {}),
            "discounted_reward": mt["discounted_reward"] if mt is not None else 0.0,
            "total_reward": mt["total_reward"] if mt is not None else 0.0,
            "prior_discounted_reward": report["team"]["discounted_reward"],
            "prior_total_reward": report["team"]["total_reward"],
            "per_boat_discounted": t_disc,
        }
    if extra:
        report.update(extra)
    return report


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
    reward vs sample index and mission time)."""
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
    # --- rewards
    visited = [b["visited"] for b in boats]
    credits = sample_credits(grid, visited, gamma)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    curve = report["team"].get("reward_curve") or []
    if curve:
        a1.plot(np.arange(len(curve)), curve, "k-", lw=2, label="team")
    for i, (b, cr) in enumerate(zip(boats, credits, strict=True)):
        if len(cr):
            a1.plot(np.arange(len(cr)), np.cumsum(cr), "-", color=colours(i % 10), lw=1, label=b["name"])
    a1.set_xlabel("sample index t")
    a1.set_ylabel("cumulative discounted reward")
    if a1.get_legend_handles_labels()[0]:
        a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    times = [(float(t), float(c)) for b, cr in zip(boats, credits, strict=True)
             for t, c in zip(b["sampled_at"], cr, strict=False)]
    if times:
        times.sort()
        tt = np.array([t for t, _ in times])
        a2.step(tt, np.cumsum([c for _, c in times]), "k-", where="post", lw=2, label="team")
    for i, (b, cr) in enumerate(zip(boats, credits, strict=True)):
        ts = np.asarray(b["sampled_at"][: len(cr)], dtype=float)
        if len(ts):
            a2.step(ts, np.cumsum(cr[: len(ts)]), "-", where="post", color=colours(i % 10), lw=1, label=b["name"])
    a2.set_xlabel("mission time (s)")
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
    return (
        f"{prog} {state}: {len(steps)} boats, steps {steps}, {prior} reward "
        f"{team['discounted_reward']:.3f} (total {team['total_reward']:.3f}){truth_s}, overlap {team['overlap']:.3f}, "
        f"{team['messages']} messages / {team['bytes']} bytes{wall_s}"
    )
