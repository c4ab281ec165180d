"""Is our maxima search honest? An independent reference against ``maxima`` / ``sequential_maxima`` (issue 20).

The reference below is written from the one-sentence description of multi-robot maxima search, not from
``core.online``: *each robot selects the current maximum of the field and goes there by a shortest path;
collected cells drop to 0*. The details a straightforward implementation has to choose:

- **claims**: a robot never selects a cell another robot is heading for (robots choose in index order, each
  seeing the others' current targets: full communication);
- **value ties**: the nearest cell (fewest moves), then the lowest (row, col);
- **path**: ``--reference-path bfs`` (default) takes scipy's breadth-first predecessor tree from the robot, i.e.
  *some* shortest path; ``best`` takes, among all shortest paths, one that collects the most discounted value
  (a dynamic programme over the shortest-path layers, written here independently of ``core.online``);
- **re-target** when the target is reached or collected by anybody; a robot with nothing left waits.

Information: full communication with period 1, robots moving in index order, so a robot sees every cell
collected before its move (the sequential full-information team, the setting of ``sequential_maxima`` and of
``maxima`` at full range). Every path is scored by ``core.metrics.evaluate_paths`` (γ = 0.99), the same as ours.

Fields (held out: ``HELD_OUT_SEED`` of ``benchmarks/eval_coordination.py``, streams 1 and 2): a mixture of
Gaussians (``mog``, no value ties) and the reef survey of the bathymetry loader's rule with its soundings
quantised to 0.5 m (``bathy``: scores in steps of 1/30, many value ties, as in charted or gridded survey data).
Starts: ``--starts`` navigable cells per field drawn from ``default_rng([HELD_OUT_SEED, 20, field])``, every boat
of a team on the same one (a shared launch). Ours runs with full range at period 1 and at the default period 10.

    .venv/bin/python benchmarks/eval_maxima.py [--fields 0] [--starts 8] [--boats 1,2] [--horizon 400]
        [--reference-path bfs|best] [--workers 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

sys.path.insert(0, str(Path(__file__).resolve().parent))
from eval_coordination import HELD_OUT_SEED, bathy_field, mog_field  # noqa: E402

from asv_sampling.core.grid import Grid  # noqa: E402
from asv_sampling.core.metrics import evaluate_paths  # noqa: E402
from asv_sampling.core.team import simulate_team  # noqa: E402

GAMMA = 0.99
SOUNDING_STEPS = 30  # 0.5 m soundings over the 15 m survey band
OURS = (("maxima", 1), ("maxima", 10), ("sequential_maxima", None), ("maxima_paper", 1))


# --- fields ---------------------------------------------------------------------------------------------------
@lru_cache(maxsize=16)
def field(family: str, f: int) -> Grid:
    if family == "mog":
        return mog_field(f)
    g = bathy_field(f)
    return Grid(np.round(g.scores * SOUNDING_STEPS) / SOUNDING_STEPS, g.navigable, g.resolution)


def start_cells(grid: Grid, f: int, n: int) -> list[tuple[int, int]]:
    nav = np.argwhere(grid.navigable)
    pick = np.random.default_rng([HELD_OUT_SEED, 20, f]).choice(len(nav), size=n, replace=False)
    return [(int(nav[i, 0]), int(nav[i, 1])) for i in pick]


# --- the reference --------------------------------------------------------------------------------------------
class Reference:
    """K robots of maxima search on one field (module docstring), shortest paths from scipy's BFS."""

    def __init__(self, scores: np.ndarray, navigable: np.ndarray, path_rule: str = "bfs") -> None:
        self.h, self.w = scores.shape
        self.values = np.where(navigable, scores, 0.0).astype(np.float64).ravel()
        self.nav = navigable.ravel()
        self.path_rule = path_rule
        ids = np.arange(self.h * self.w).reshape(self.h, self.w)
        a = np.concatenate([ids[:, :-1][navigable[:, :-1] & navigable[:, 1:]],
                            ids[:-1, :][navigable[:-1, :] & navigable[1:, :]]])
        b = np.concatenate([ids[:, 1:][navigable[:, :-1] & navigable[:, 1:]],
                            ids[1:, :][navigable[:-1, :] & navigable[1:, :]]])
        n = self.h * self.w
        self.graph = csr_matrix((np.ones(2 * a.size), (np.r_[a, b], np.r_[b, a])), shape=(n, n))
        self.nbrs = [[] for _ in range(n)]
        for u, v in zip(np.r_[a, b].tolist(), np.r_[b, a].tolist(), strict=True):
            self.nbrs[u].append(v)

    def bfs(self, src: int) -> tuple[np.ndarray, np.ndarray]:
        d, pred = dijkstra(self.graph, directed=False, indices=src, unweighted=True, return_predecessors=True)
        return d, pred

    def pick_target(self, here: int, taken: set[int]) -> tuple[int | None, np.ndarray, np.ndarray]:
        d, pred = self.bfs(here)
        cand = np.where(np.isfinite(d) & (self.values > 0), self.values, -1.0)
        for c in taken:
            cand[c] = -1.0
        best = cand.max()
        if best <= 0:
            return None, d, pred
        ties = np.flatnonzero(cand == best)
        near = ties[d[ties] == d[ties].min()]
        return int(near.min()), d, pred  # flat index order = (row, col) order

    def route(self, here: int, goal: int, d: np.ndarray, pred: np.ndarray) -> list[int]:
        """Cells after ``here`` up to ``goal`` along a shortest path."""
        if self.path_rule == "bfs":
            out = [goal]
            while pred[out[-1]] != here:
                out.append(int(pred[out[-1]]))
            return out[::-1]
        # best: layers of the shortest-path DAG, backwards from the goal, then forwards greedily
        dg, _ = self.bfs(goal)
        total = int(d[goal])
        on = np.flatnonzero(np.isfinite(d) & np.isfinite(dg) & (d + dg == total))
        layer: dict[int, list[int]] = {}
        for c in on.tolist():
            layer.setdefault(int(d[c]), []).append(c)
        worth = {goal: GAMMA**total * self.values[goal]}
        for k in range(total - 1, -1, -1):
            for c in layer[k]:
                nxt = [worth[v] for v in self.nbrs[c] if v in worth and d[v] == k + 1]
                worth[c] = GAMMA**k * self.values[c] + max(nxt)
        out, c = [], here
        for k in range(1, total + 1):
            c = max((v for v in self.nbrs[c] if v in worth and d[v] == k), key=lambda v: (worth[v], -v))
            out.append(c)
        return out

    def run(self, starts: list[int], horizon: int) -> list[list[int]]:
        k = len(starts)
        pos = list(starts)
        paths = [[s] for s in starts]
        for s in starts:
            self.values[s] = 0.0
        target: list[int | None] = [None] * k
        plan: list[list[int]] = [[] for _ in range(k)]
        for _t in range(1, horizon + 1):
            for i in range(k):
                g = target[i]
                if g is None or pos[i] == g or self.values[g] <= 0 or not plan[i]:
                    taken = {target[j] for j in range(k) if j != i and target[j] is not None}
                    g, d, pred = self.pick_target(pos[i], taken)  # type: ignore[arg-type]
                    target[i] = g
                    plan[i] = self.route(pos[i], g, d, pred) if g is not None else []
                if plan[i]:
                    pos[i] = plan[i].pop(0)
                    self.values[pos[i]] = 0.0
                paths[i].append(pos[i])
        return paths


def reference_reward(grid: Grid, start: tuple[int, int], k: int, horizon: int, path_rule: str) -> float:
    ref = Reference(grid.scores, grid.navigable, path_rule)
    flat = start[0] * grid.shape[1] + start[1]
    paths = ref.run([flat] * k, horizon)
    cells = [np.stack(np.divmod(np.asarray(p), grid.shape[1]), axis=1) for p in paths]
    return float(evaluate_paths(grid, cells, GAMMA)["discounted_reward"])


# --- the runs -------------------------------------------------------------------------------------------------
def run_task(task: tuple) -> tuple:
    family, f, s, k, horizon, who, period, path_rule = task
    grid = field(family, f)
    start = start_cells(grid, f, s + 1)[s]
    t0 = time.process_time()
    if who == "reference":
        val = reference_reward(grid, start, k, horizon, path_rule)
    else:
        kw = {} if period is None else {"comm_period": period}
        val = float(simulate_team(grid, who, k, horizon, [start], seed=s, comm_range=None, **kw)
                    .metrics["discounted_reward"])
    return task, val, time.process_time() - t0


def ratio(a: list[float], b: list[float]) -> tuple[float, float]:
    """Ratio of means of paired samples and its delta-method SE."""
    x, y = np.asarray(a, float), np.asarray(b, float)
    r = x.mean() / y.mean()
    d = (x - r * y) / y.mean()
    return float(r), float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else 0.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fields", default="0", help="comma list of held-out field numbers (per family)")
    ap.add_argument("--families", default="mog,bathy")
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--boats", default="1,2")
    ap.add_argument("--horizon", type=int, default=400)
    ap.add_argument("--reference-path", choices=("bfs", "best"), default="bfs")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    fields = [int(x) for x in args.fields.split(",")]
    boats = [int(x) for x in args.boats.split(",")]
    tasks = []
    for fam in args.families.split(","):
        for f in fields:
            for k in boats:
                for s in range(args.starts):
                    tasks.append((fam, f, s, k, args.horizon, "reference", None, args.reference_path))
                    for who, period in OURS:
                        if who == "sequential_maxima" and k < 2:
                            continue  # a reference of the simulator needs a team; with one boat = maxima
                        tasks.append((fam, f, s, k, args.horizon, who, period, None))
    t0 = time.time()
    res: dict = {}
    cpu: dict = {}
    with ProcessPoolExecutor(args.workers) as ex:
        for task, val, sec in ex.map(run_task, tasks, chunksize=1):
            fam, f, s, k, _, who, period, _ = task
            key = (fam, f, k, who if period is None else f"{who} p{period}")
            res.setdefault(key, {})[s] = val
            cpu[key] = cpu.get(key, 0.0) + sec
    print(f"{len(tasks)} runs in {time.time() - t0:.0f} s; H={args.horizon}, {args.starts} shared starts per field, "
          f"reference path rule {args.reference_path!r}; discounted team reward, mean over starts, and the paired "
          "ratio to the reference (± SE)")
    for fam in args.families.split(","):
        for f in fields:
            for k in boats:
                ref = [res[(fam, f, k, "reference")][s] for s in range(args.starts)]
                cells = [f"reference {np.mean(ref):.2f}"]
                for key in sorted(x for x in res if x[:3] == (fam, f, k) and x[3] != "reference"):
                    v = [res[key][s] for s in range(args.starts)]
                    r, se = ratio(v, ref)
                    cells.append(f"{key[3]} {np.mean(v):.2f} ({r:.3f} ± {se:.3f})")
                print(f"{fam} field {f}, {k} boat{'s' if k > 1 else ''}: " + "  ".join(cells), flush=True)
    print("cpu seconds per run (mean): " + ", ".join(
        f"{'/'.join(map(str, key))} {cpu[key] / len(res[key]):.2f}" for key in sorted(cpu)))
    if args.json:
        Path(args.json).write_text(json.dumps({"|".join(map(str, k)): v for k, v in res.items()}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
