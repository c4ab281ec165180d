"""A fleet of ROS planners without ROS: K ``BoatPlanner`` objects in lockstep, their decision times and cuts.

Why: each ROS planner runs its own model of the whole team (no decision memo shared between boats, unlike
``simulate_team``), so its cost per decision is what a boat's computer pays; and a decision the wall-clock budget
cuts is the planner's business (``BoatPlanner._retarget``). This drives the planners' own code (poses at the
waypoints, broadcasts through the core ``Channel`` with range and loss, the teammates' messages back) with
instantaneous moves, one process, so figures do not depend on DDS or on the machine's load except the times.

Two measurements:

- ``--boats 10,20 --size 256``: per planner, the median / p90 of ``decision_ms`` (``BoatMission.decide``: own
  decision and the teammates modelled before it, wall clock) and of the whole step (decide + sample, which
  models the teammates after it) in wall and CPU time (CPU: one core's work, what a boat's computer pays, read
  from ``time.thread_time`` so that a loaded machine does not inflate it), and the team reward against
  ``simulate_team`` of the same seed (equal when every planner predicts its teammates exactly);
- ``--cut-rate 0.05``: cuts forced deterministically (an injected clock makes the chosen decisions, drawn from
  the seed, overrun the budget after their first chunk), the planner re-targeting on the full table (the
  default) or keeping the cut answer (``retarget=False``, the behaviour before issue 20); the loss per cut
  decision = (reward without cuts - reward with them) / cuts, paired over the same fields and seeds;
- ``--reward-kept``: what the cheaper fleet model (``LookaheadConfig.for_fleet``: re-plan every ceil(K/2) steps,
  4 nearest teammates rolled out) keeps of the full one (a table every step, every teammate rolled out), in
  ``simulate_team`` from one dock, paired over the same fields and seeds, with CPU ms per boat-step of each.

    .venv/bin/python benchmarks/bench_planners.py --boats 10,20 --size 256 --horizon 200 --steps 24 --field-offset 5
    .venv/bin/python benchmarks/bench_planners.py --cut --cut-rate 0.2 --boats 2,3 --size 96 --horizon 80 --trials 4
    .venv/bin/python benchmarks/bench_planners.py --reward-kept --boats 10 --size 64 --horizon 100 --trials 3 \
        --field-offset 5

(the figures and their loads: docs/EXPERIMENTS.md, "Fleets of 10-20 boats"). The 64-cell MoG fields 0-4 are those
the lookahead settings were tuned on: measure from ``--field-offset 5``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from asv_sampling.core.boat_planner import BoatPlanner
from asv_sampling.core.comms import Channel, comm_range_cells
from asv_sampling.core.grid import Grid
from asv_sampling.core.lookahead import LookaheadConfig
from asv_sampling.core.metrics import evaluate_paths
from asv_sampling.core.policy import load_theta
from asv_sampling.core.team import resolve_starts, simulate_team
from asv_sampling.experiments.families import family_field
from asv_sampling.nodes.planner_params import SPECS, planner_settings

DEFAULTS = planner_settings({s.name: s.default for s in SPECS}, "boat0")


class Outbox:
    """What one planner publishes (``core.boat_planner.Outputs``): the latest waypoint and its broadcasts."""

    def __init__(self) -> None:
        self.target: tuple[int, int] | None = None
        self.sent: list[bytes] = []
        self.waypoints = 0

    def publish_waypoint(self, cell, came_from) -> None:
        self.target = cell
        self.waypoints += 1

    def publish_visits(self, data: bytes) -> None:
        self.sent.append(data)

    def publish_path(self, now: bool) -> None:
        return None

    def publish_status(self) -> None:
        return None

    def log(self, level: str, text: str) -> None:
        return None


class CutClock:
    """A clock for one boat's lookahead brain: while ``armed``, every reading is a second later (the decision
    overruns any budget after its first chunk); otherwise time stands still (no decision is cut)."""

    def __init__(self) -> None:
        self.t = 0.0
        self.armed = False

    def __call__(self) -> float:
        if self.armed:
            self.t += 1.0
        return self.t


def run_fleet(grid: Grid, k: int, horizon: int, seed: int, *, method: str = "lookahead", loss: float = 0.0,
              comm_range: float = 0.2, comm_period: int = 10, cut_rate: float = 0.0, retarget: bool = True,
              policy=None, steps: int | None = None) -> dict:
    """One mission of K planners in lockstep (module docstring); returns reward, times and counters.

    ``steps``: stop after that many steps of the ``horizon``-step mission (decision times at full depth for
    less CPU; the reward is then that of the partial paths)."""
    policy = policy if policy is not None else load_theta(None)
    starts = resolve_starts(grid, "same", k)
    base = dataclasses.replace(
        DEFAULTS, seed=seed, method=method, fleet_starts=tuple(starts), horizon=horizon, comm_period=comm_period,
        n_boats=k, comm_range=comm_range, comm_range_m=None, retarget=retarget,
        decision_budget_ms=DEFAULTS.decision_budget_ms if cut_rate > 0 else None,
    )
    outs = [Outbox() for _ in range(k)]
    planners = [BoatPlanner(dataclasses.replace(base, boat=j, name=f"boat{j}"), policy, outs[j]) for j in range(k)]
    clocks = [CutClock() for _ in range(k)]
    cuts = np.random.default_rng([seed, 0xC07]).random((k, horizon + 2)) < cut_rate
    channel = Channel(k, comm_range_cells(grid, comm_range), comm_period, loss=loss,
                      rng=np.random.default_rng([seed, 0xC0C0, 0]))
    step_ms: list[float] = []
    step_cpu: list[float] = []  # CPU ms of each boat-step (one core's work, whatever the machine's load)
    dec: list[float] = []  # decision_ms of every decision after the first (BoatMission.decide)
    for j, p in enumerate(planners):
        p.activate()
        p.take_map(grid, 1)
        own = getattr(p.mission.brain, "own", None)
        if own is not None and hasattr(own, "clock"):
            own.clock = clocks[j]
        clocks[j].armed = bool(cuts[j, 1])
        p.pose(grid.cell_center(starts[j]), 0.0)
        clocks[j].armed = False
    for t in range(1, min(horizon, steps or horizon) + 1):
        for j, p in enumerate(planners):
            if not p.running or outs[j].target is None:
                continue
            clocks[j].armed = bool(cuts[j, t + 1])  # the decision this pose triggers is the boat's (t+1)-th
            n_dec = p.mission.decisions
            t0, c0 = time.perf_counter(), time.thread_time()
            p.pose(grid.cell_center(outs[j].target), float(t))
            step_ms.append(1000.0 * (time.perf_counter() - t0))
            step_cpu.append(1000.0 * (time.thread_time() - c0))
            clocks[j].armed = False
            if p.mission.decisions > n_dec:
                dec.append(float(p.mission.decision_ms.last))
        if channel.due(t):
            sent = [outs[j].sent[-1] if outs[j].sent else None for j in range(k)]
            for o in outs:
                o.sent.clear()
            positions = np.array([p.mission.cell for p in planners])
            for j, inbox in enumerate(channel.deliver(sent, positions, np.ones(k, bool))):
                for msg in inbox:
                    planners[j].hear(msg)
    paths = [np.array(p.mission.visited, dtype=np.int64) for p in planners]
    status = [p.status() for p in planners]
    dec_ms = np.array(dec)
    return {
        "reward": float(evaluate_paths(grid, paths, 0.99)["discounted_reward"]),
        "steps": [len(pt) - 1 for pt in paths],
        "decision_ms_median": float(np.median(dec_ms)) if dec_ms.size else math.nan,
        "decision_ms_p90": float(np.percentile(dec_ms, 90)) if dec_ms.size else math.nan,
        "decision_ms_mean": float(np.mean([s["decision_ms"]["mean"] or 0.0 for s in status])),
        "step_ms_median": float(np.median(step_ms)), "step_ms_p90": float(np.percentile(step_ms, 90)),
        "step_cpu_median": float(np.median(step_cpu)), "step_cpu_p90": float(np.percentile(step_cpu, 90)),
        "step_cpu_max": float(np.max(step_cpu)), "step_cpu_mean": float(np.mean(step_cpu)),
        "decisions": int(sum(s["decisions"] for s in status)),
        "cut": int(sum(s["decisions_cut"] for s in status)), "retargets": int(sum(s["retargets"] for s in status)),
        "corrections": int(sum(getattr(p.mission.brain, "corrections", 0) for p in planners)),
    }


def _timing(task: tuple) -> tuple:
    k, size, horizon, f, method, steps = task
    grid = field(size, f)
    res = run_fleet(grid, k, horizon, f, method=method, steps=steps)
    if steps is not None and steps < horizon:
        return task, res, math.nan, math.nan
    t0 = time.process_time()
    sim = simulate_team(grid, method, k, horizon, "same", seed=f, policy=load_theta(None), comm_range=0.2)
    sim_ms = 1000.0 * (time.process_time() - t0) / (k * horizon)
    return task, res, float(sim.metrics["discounted_reward"]), sim_ms


def _cut(task: tuple) -> tuple:
    k, size, horizon, f, rate, loss = task
    grid = field(size, f)
    kw = dict(loss=loss, policy=load_theta(None))
    full = run_fleet(grid, k, horizon, f, **kw)
    before = run_fleet(grid, k, horizon, f, cut_rate=rate, retarget=False, **kw)
    after = run_fleet(grid, k, horizon, f, cut_rate=rate, retarget=True, **kw)
    return task, full, before, after


def _kept(task: tuple) -> tuple:
    k, size, horizon, f, full = task
    grid = field(size, f)
    cfg = LookaheadConfig(replan=1, mates=0) if full else LookaheadConfig()
    t0 = time.process_time()
    sim = simulate_team(grid, "lookahead", k, horizon, "same", seed=f, policy=load_theta(None), comm_range=0.2,
                        lookahead=cfg)
    return task, float(sim.metrics["discounted_reward"]), 1000.0 * (time.process_time() - t0) / (k * horizon)


def field(size: int, f: int) -> Grid:
    """Held-out field f of the MoG family (``experiments.families``) at ``size`` cells a side."""
    return family_field("mog", size, f)


def _se(x: np.ndarray) -> float:
    return float(x.std(ddof=1) / math.sqrt(len(x))) if len(x) > 1 else 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boats", default="10,20", help="fleet sizes (comma list)")
    ap.add_argument("--size", type=int, default=256, help="field side in cells (64: eval_coordination's fields)")
    ap.add_argument("--horizon", type=int, default=200)
    ap.add_argument("--trials", type=int, default=1, help="fields (and seeds) per fleet size")
    ap.add_argument("--field-offset", type=int, default=0, help="use fields OFFSET.. of the held-out MoG family")
    ap.add_argument("--steps", type=int, default=None,
                    help="time only the first N steps of the --horizon mission (no simulate_team comparison)")
    ap.add_argument("--method", default="lookahead")
    ap.add_argument("--cut", action="store_true", help="force cuts: loss per cut decision before / after re-target")
    ap.add_argument("--cut-rate", type=float, default=0.05, help="share of decisions cut with --cut")
    ap.add_argument("--loss", type=float, default=0.2, help="message loss with --cut")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--reward-kept", action="store_true",
                    help="simulate_team: the fleet model's reward against the full model's (paired)")
    args = ap.parse_args()
    sizes = [int(x) for x in args.boats.split(",")]
    print(f"bench_planners: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")
    fields = range(args.field_offset, args.field_offset + args.trials)  # 64-cell MoG fields 0-4 tuned lookahead
    if args.cut:
        tasks = [(k, args.size, args.horizon, f, args.cut_rate, args.loss) for k in sizes for f in fields]
        with ProcessPoolExecutor(args.workers) as ex:
            out = list(ex.map(_cut, tasks))
        for k in sizes:
            rows = [o for o in out if o[0][0] == k]
            full = np.array([r[1]["reward"] for r in rows])
            for name, col in (("keep the cut answer (before)", 2), ("re-target on the full table (after)", 3)):
                got = np.array([r[col]["reward"] for r in rows])
                ncut = np.array([r[col]["cut"] for r in rows], dtype=float)
                per = (full - got) / np.maximum(ncut, 1)
                print(f"{k} boats, {args.size}^2, H {args.horizon}, loss {args.loss}, {len(rows)} trials, "
                      f"{name}: {ncut.sum():.0f} cuts of {sum(r[col]['decisions'] for r in rows)} decisions, "
                      f"retargets {sum(r[col]['retargets'] for r in rows)}, corrections "
                      f"{sum(r[col]['corrections'] for r in rows)} (uncut {sum(r[1]['corrections'] for r in rows)}); "
                      f"team {got.mean():.2f} vs uncut {full.mean():.2f}: loss per cut decision "
                      f"{per.mean():.3f} ± {_se(per):.3f} ({100 * per.mean() / full.mean():.2f} % of the team "
                      f"reward), total {np.mean(full - got):+.2f} ± {_se(full - got):.2f}")
        return
    if args.reward_kept:
        tasks = [(k, args.size, args.horizon, f, full) for k in sizes for f in fields for full in (0, 1)]
        with ProcessPoolExecutor(args.workers) as ex:
            out = list(ex.map(_kept, tasks))
        for k in sizes:
            fleet = {t[3]: (r, ms) for t, r, ms in out if t[0] == k and not t[4]}
            full = {t[3]: (r, ms) for t, r, ms in out if t[0] == k and t[4]}
            a = np.array([fleet[f][0] for f in sorted(fleet)])
            b = np.array([full[f][0] for f in sorted(full)])
            kept = a / b
            print(f"lookahead, {k} boats from one dock, {args.size}^2, H {args.horizon}, {len(a)} fields: fleet model "
                  f"{a.mean():.2f} ± {_se(a):.2f} ({np.mean([v[1] for v in fleet.values()]):.1f} ms CPU per boat-step) "
                  f"vs full model {b.mean():.2f} ± {_se(b):.2f} ({np.mean([v[1] for v in full.values()]):.1f} ms): "
                  f"kept {a.mean() / b.mean():.3f} (per field {', '.join(f'{x:.3f}' for x in kept)})")
        return
    tasks = [(k, args.size, args.horizon, f, args.method, args.steps) for k in sizes for f in fields]
    with ProcessPoolExecutor(min(args.workers, len(tasks))) as ex:
        out = list(ex.map(_timing, tasks))
    for task, res, sim_reward, sim_ms in out:
        k = task[0]
        part = f" (first {args.steps} steps)" if args.steps is not None and args.steps < args.horizon else ""
        print(f"{args.method}, {k} planners, {args.size}^2, H {args.horizon}{part}, field {task[3]}: decision_ms median "
              f"{res['decision_ms_median']:.1f} (p90 {res['decision_ms_p90']:.1f}, mean {res['decision_ms_mean']:.1f}), "
              f"whole step median {res['step_ms_median']:.1f} ms wall (p90 {res['step_ms_p90']:.1f}), CPU median "
              f"{res['step_cpu_median']:.1f} ms (p90 {res['step_cpu_p90']:.1f}, mean {res['step_cpu_mean']:.1f}, max "
              f"{res['step_cpu_max']:.0f}); cut {res['cut']} of {res['decisions']}; team {res['reward']:.2f}"
              + ("" if math.isnan(sim_reward) else f" vs simulate_team {sim_reward:.2f} ({sim_ms:.2f} ms per boat-step)")
              + f"; corrections {res['corrections']}")


if __name__ == "__main__":
    main()
