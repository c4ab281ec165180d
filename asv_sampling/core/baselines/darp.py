"""DARP (Kapoutsis, Chatzichristofis & Kosmatopoulos 2017): divide the navigable cells into K connected, balanced
regions, one per robot, then cover each region with a spanning-tree coverage tour (coverage.py).

The division iterates ``E_i = m_i * D_i * C_i * R`` and assigns each cell to ``argmin_i E_i``:

- ``D_i``: evaluation matrix, an obstacle-aware near-Euclidean distance from robot i's seed cell (8-connected
  Dijkstra, diagonal steps sqrt(2), no corner cutting, tiny Euclidean tie-breaker), scaled to [0, 1]. The paper
  uses plain Euclidean distance; geodesic distance keeps regions sensible around obstacles, and 4-connected move
  counts are avoided on purpose: L1 bisectors contain 2-D tie areas, so a balance correction flips whole blocks
  of cells at once and balance can become unreachable (observed: stuck for thousands of iterations).
- ``m_i``: balance correction, the paper's gradient step on ``J_i = (k_i - f_i)^2 / 2`` taken on ``log m_i``:
  ``m_i <- m_i * exp(s_i * e_i)`` with ``e_i = (k_i - f_i) / f_i`` (``k_i`` cells assigned, ``f_i`` the fair
  share; relative error so the step is independent of map size). A robot with too many cells looks farther
  away. The step ``s_i`` starts at ``eta``, halves whenever ``e_i`` changes sign and grows back by 10 % per
  iteration otherwise: with multiplicative weights the region of a robot close to another changes violently
  with the weight ratio, and a fixed step oscillated forever in tests.
- ``C_i``: connectivity correction, accumulated multiplicatively while robot i's region is split: from the
  Euclidean distance to the part containing the seed (``d_own``) and to its other parts (``d_other``), each
  normalised to [0, 1], ``C = 1 + cv * (2 * (x - min) / (max - min) - 1)`` with ``x = d_own - d_other``; cells
  near the detached parts get dearer for i, cells near its own part cheaper.
- ``R``: a fresh small random influence in ``[1 - r, 1 + r]`` per robot and cell each iteration (seeded).

Termination: every region is one 4-connected component containing its seed and every ``|k_i - f_i|`` is within
``max(1, tol * f_i)`` (``tol`` starts at ``balance_tol``). When stuck (``patience`` iterations without success)
the thresholds are relaxed: ``tol`` doubles (capped at ``max_tol``; the paper's relaxation of the termination
threshold) and the connectivity variation ``cv`` doubles (capped at 0.1) to push harder on split regions.
Iterations are bounded by ``max_iter``. Fair shares are per navigable component: ``f_i`` = size of the component
holding seed i / number of seeds in it, so seeds in separate water bodies do not make the division infeasible;
cells reachable from no seed are left unassigned (-1).

Fallback (documented, never an endless loop): if no connected division was met within ``max_iter`` the best
connected assignment seen is returned (smallest imbalance); if none was connected at all, or region growing is
better balanced, a balanced multi-source region growing (each step the smallest region claims one more frontier
cell; connected by construction) is used. ``stats["method"]`` says which one produced the result.

Coincident starts (the paper's "all boats at one cell"): DARP needs distinct seeds, so a boat whose start
repeats an earlier boat's gets a virtual seed, the navigable cell reachable from its start that is farthest
(geodesically) from the seeds chosen so far. Each boat then goes from its start by A* to the nearest cell of its
own region and covers the region from there.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import distance_transform_edt, label
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from ..astar import astar
from ..grid import Cell, Grid
from . import BaselineError, fit_horizon, geodesic_distances, neighbour_pairs, validate_starts
from .coverage import coverage_tour

_FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]])
_MOVES = ((1, 0), (0, 1), (-1, 0), (0, -1))


@dataclass(frozen=True)
class DarpResult:
    """A division: ``assignment[r, c]`` = robot index, -1 for non-navigable or unreachable cells."""

    assignment: np.ndarray
    seeds: list[Cell]
    stats: dict = field(default_factory=dict)


def darp_seeds(grid: Grid, starts: Sequence[Cell]) -> list[Cell]:
    """Distinct seed cells: the starts, with repeated starts moved to farthest-point virtual seeds."""
    seeds: list[Cell] = []
    nav = grid.navigable
    min_dist: np.ndarray | None = None
    for start in starts:
        start = (int(start[0]), int(start[1]))
        if start not in seeds:
            cand = start
        else:
            assert min_dist is not None
            from_start = geodesic_distances(nav, [start])[0]
            score = np.where(np.isfinite(from_start), min_dist, -1.0)
            score[~np.isfinite(score)] = -1.0  # reachable from the start but from no seed yet: no preference
            flat = int(np.argmax(score))
            cand = (flat // grid.shape[1], flat % grid.shape[1])
            if score.flat[flat] <= 0:
                cand = start  # no free cell left in this component: the boat shares (its region stays empty)
        seeds.append(cand)
        d = geodesic_distances(nav, [cand])[0]
        min_dist = d if min_dist is None else np.minimum(min_dist, d)
    return seeds


def _region_growing(valid: np.ndarray, seeds: list[Cell], active: list[bool]) -> np.ndarray:
    """Balanced multi-source growth: the smallest region claims its next BFS frontier cell; always connected."""
    h, w = valid.shape
    assign = np.full((h, w), -1, dtype=np.int64)
    queues: list[list[Cell]] = [[] for _ in seeds]
    heads = [0] * len(seeds)
    sizes = [0] * len(seeds)
    heap: list[tuple[int, int]] = []
    for i, s in enumerate(seeds):
        if active[i] and assign[s] < 0:
            assign[s] = i
            sizes[i] = 1
            queues[i].append(s)
            heapq.heappush(heap, (1, i))
    while heap:
        _, i = heapq.heappop(heap)
        q = queues[i]
        claimed = False
        while heads[i] < len(q) and not claimed:
            r, c = q[heads[i]]
            for dr, dc in _MOVES:
                nr, nc = r + dr, c + dc
                if 0 <= nr < h and 0 <= nc < w and valid[nr, nc] and assign[nr, nc] < 0:
                    assign[nr, nc] = i
                    sizes[i] += 1
                    q.append((nr, nc))
                    claimed = True
                    break
            if not claimed:
                heads[i] += 1
        if claimed:
            heapq.heappush(heap, (sizes[i], i))
    return assign


def _octile_distances(navigable: np.ndarray, sources: Sequence[Cell]) -> np.ndarray:
    """Obstacle-aware near-Euclidean distances: 8-connected Dijkstra, diagonal steps cost sqrt(2) and never
    cut an obstacle corner, plus a 1e-3 Euclidean tie-breaker.

    Why not 4-connected move counts: L1 bisectors between two seeds contain whole 2-D tie areas, so the
    balance correction's smooth change of m_i flips large blocks at once and balance can be unreachable.
    """
    h, w = navigable.shape
    idx = np.arange(h * w).reshape(h, w)
    src: list[np.ndarray] = []
    dst: list[np.ndarray] = []
    wts: list[np.ndarray] = []
    pairs = (
        ((slice(None), slice(None, -1)), (slice(None), slice(1, None)), 1.0),
        ((slice(None, -1), slice(None)), (slice(1, None), slice(None)), 1.0),
    )
    for a, b, cost in pairs:
        both = navigable[a] & navigable[b]
        src.append(idx[a][both])
        dst.append(idx[b][both])
        wts.append(np.full(int(both.sum()), cost))
    for dc in (1, -1):
        ca = slice(None, -1) if dc == 1 else slice(1, None)
        cb = slice(1, None) if dc == 1 else slice(None, -1)
        both = (navigable[:-1, ca] & navigable[1:, cb] & navigable[1:, ca] & navigable[:-1, cb])
        src.append(idx[:-1, ca][both])
        dst.append(idx[1:, cb][both])
        wts.append(np.full(int(both.sum()), np.sqrt(2.0)))
    s_ = np.concatenate(src)
    d_ = np.concatenate(dst)
    w_ = np.concatenate(wts)
    graph = csr_matrix((w_, (s_, d_)), shape=(h * w, h * w))
    flat = [int(r) * w + int(c) for r, c in sources]
    dist = np.asarray(dijkstra(graph, directed=False, indices=flat), dtype=np.float64).reshape(len(flat), h, w)
    rows, cols = np.mgrid[0:h, 0:w]
    for k, (r, c) in enumerate(sources):
        dist[k] += 1e-3 * np.hypot(rows - r, cols - c)
    dist[:, ~navigable] = np.inf
    return dist


def _imbalance(counts: np.ndarray, fair: np.ndarray, active: np.ndarray) -> float:
    if not active.any():
        return 0.0
    return float(np.max(np.abs(counts[active] - fair[active]) / fair[active]))


def darp_partition(
    grid: Grid,
    seeds: Sequence[Cell],
    *,
    seed: int = 0,
    max_iter: int = 4000,
    balance_tol: float = 0.01,
    max_tol: float = 0.25,
    patience: int = 150,
    eta: float = 0.2,
    cc_variation: float = 0.01,
    random_level: float = 1e-4,
) -> DarpResult:
    """Divide the navigable cells among distinct ``seeds`` (see module docstring); deterministic given ``seed``."""
    t0, c0 = time.perf_counter(), time.process_time()
    seeds = validate_starts(grid, seeds, 0, "darp_partition")
    for name, value, lo in (("max_iter", max_iter, 1), ("patience", patience, 1)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
            raise BaselineError(f"darp_partition: {name} must be an integer >= {lo}, got {value!r}")
    for name, value in (("balance_tol", balance_tol), ("max_tol", max_tol), ("eta", eta), ("cc_variation", cc_variation),
                        ("random_level", random_level)):
        if not np.isfinite(value) or value < 0:
            raise BaselineError(f"darp_partition: {name} must be a finite number >= 0, got {value!r}")
    k = len(seeds)
    nav = grid.navigable
    first_of: dict[Cell, int] = {}
    active = np.ones(k, dtype=bool)
    for i, s in enumerate(seeds):
        if s in first_of:
            active[i] = False  # a duplicate seed (more boats than cells): it gets no region
        else:
            first_of[s] = i
    dist = _octile_distances(nav, seeds)
    dist[~active] = np.inf
    reach = np.isfinite(dist)
    valid = reach.any(axis=0)
    comp, _ = label(nav, structure=_FOUR)
    fair = np.ones(k)
    for i, s in enumerate(seeds):
        if active[i]:
            same = [j for j in range(k) if active[j] and comp[seeds[j]] == comp[s]]
            fair[i] = float((comp == comp[s]).sum()) / len(same)
    # Work on the flat list of assignable cells: (K, N) rows are contiguous and cheap to scan.
    h, w = grid.shape
    pos = -np.ones(h * w, dtype=np.int64)
    vflat = np.flatnonzero(valid.ravel())
    n_v = vflat.size
    pos[vflat] = np.arange(n_v)
    seed_pos = np.array([pos[r * w + c] for r, c in seeds])
    pa, pb = neighbour_pairs(valid)
    pairs = (pos[pa], pos[pb])  # 4-neighbour pairs of assignable cells, as indices into their flat list
    finite_max = max(float(dist[reach].max()), 1.0)
    base = dist.reshape(k, -1)[:, vflat] / finite_max  # inf where robot i cannot reach
    shaped = base.copy()  # base * accumulated connectivity correction
    rng = np.random.default_rng(seed)
    m = np.ones(k)
    step = np.full(k, float(eta))
    prev_err = np.zeros(k)
    tol = float(balance_tol)
    cv = max(float(cc_variation), 0.0)
    stuck = 0
    best: tuple[float, np.ndarray] | None = None
    converged = False
    owner = np.zeros(n_v, dtype=np.int64)
    counts = np.zeros(k)
    iterations = 0
    act = [i for i in range(k) if active[i]]
    while iterations < max_iter:
        iterations += 1
        low = np.full(n_v, np.inf)
        owner[:] = act[0]
        for i in act:
            # m_i * shaped_i * R with R uniform in [1 - r, 1 + r], in few passes over the cells
            noise = rng.random(n_v, dtype=np.float32)
            e = shaped[i] * (m[i] * (1.0 - random_level) + (2.0 * random_level * m[i]) * noise)
            better = e < low
            np.copyto(low, e, where=better)
            owner[better] = i
        owner[seed_pos[act]] = act
        counts = np.bincount(owner, minlength=k).astype(np.float64)
        same = owner[pairs[0]] == owner[pairs[1]]
        graph = coo_matrix((np.ones(int(same.sum())), (pairs[0][same], pairs[1][same])), shape=(n_v, n_v))
        n_comp, comp_lab = connected_components(graph, directed=False)
        all_connected = n_comp == len(act)
        if not all_connected:
            parts = np.bincount(np.unique(owner * n_comp + comp_lab) // n_comp, minlength=k)
            for i in np.flatnonzero(parts > 1):
                own_v = comp_lab == comp_lab[seed_pos[i]]
                other_v = (owner == i) & ~own_v
                own = np.zeros(h * w, dtype=bool)
                own[vflat[own_v]] = True
                other = np.zeros(h * w, dtype=bool)
                other[vflat[other_v]] = True
                d_own = distance_transform_edt(~own.reshape(h, w)).ravel()[vflat]
                d_other = distance_transform_edt(~other.reshape(h, w)).ravel()[vflat]
                x = d_own / max(float(d_own.max()), 1e-12) - d_other / max(float(d_other.max()), 1e-12)
                span = float(x.max() - x.min())
                if span > 0:
                    shaped[i] *= 1.0 + cv * (2.0 * (x - x.min()) / span - 1.0)
        within = np.abs(counts - fair) <= np.maximum(1.0, tol * fair)
        if all_connected:
            imb = _imbalance(counts, fair, active)
            if best is None or imb < best[0]:
                best = (imb, owner.copy())
            if within[active].all():
                converged = True
                break
        err = np.where(active, (counts - fair) / fair, 0.0)
        flipped = np.sign(err) * np.sign(prev_err) < 0
        step = np.where(flipped, step * 0.5, np.minimum(step * 1.1, eta))
        prev_err = err
        m = m * np.exp(step * np.clip(err, -1.0, 1.0))
        m = m / np.exp(np.log(m[active]).mean())
        stuck += 1
        if stuck >= patience:  # stuck: relax the balance threshold (doubling, capped at max_tol)
            tol = min(tol * 2.0 if tol > 0 else 0.01, max(max_tol, balance_tol))
            cv = min(cv * 2.0, 0.1) if cv > 0 else 0.0
            stuck = 0

    def to_grid(flat_owner: np.ndarray) -> np.ndarray:
        out = np.full(h * w, -1, dtype=np.int64)
        out[vflat] = flat_owner
        return out.reshape(h, w)

    assign = to_grid(owner)
    if best is not None:
        best = (best[0], to_grid(best[1]))
    method = "darp"
    if not converged:
        grown = _region_growing(valid, seeds, list(active))
        grown_counts = np.bincount(grown[grown >= 0], minlength=k).astype(np.float64)
        grown_imb = _imbalance(grown_counts, fair, active)
        if best is not None and best[0] <= grown_imb:
            method, assign = "darp-best-connected", best[1]
        else:
            method, assign = "region-growing", grown
        counts = np.bincount(assign[assign >= 0], minlength=k).astype(np.float64)
    stats = {
        "iterations": iterations,
        "converged": converged,
        "method": method,
        "imbalance": _imbalance(counts, fair, active),
        "threshold": tol,
        "region_sizes": [int(c) for c in counts],
        "fair_share": [float(f) for f in fair],
        "unassigned_navigable": int((nav & (assign < 0)).sum()),
        "time_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0,
    }
    return DarpResult(assignment=assign, seeds=list(seeds), stats=stats)


def plan_darp_with_division(
    grid: Grid, starts: Sequence[Cell], horizon: int, *, seed: int = 0, **darp_options: object
) -> tuple[list[np.ndarray], DarpResult]:
    """DARP division plus per-boat STC tours; also returns the division (assignment matrix and stats)."""
    starts = validate_starts(grid, starts, horizon, "plan_darp")
    seeds = darp_seeds(grid, starts)
    division = darp_partition(grid, seeds, seed=seed, **darp_options)  # type: ignore[arg-type]
    from_starts = geodesic_distances(grid.navigable, starts)
    paths = []
    for i, start in enumerate(starts):
        region = division.assignment == i
        reachable = region & np.isfinite(from_starts[i])
        if not reachable.any():
            paths.append(fit_horizon([start], horizon))
            continue
        score = np.where(reachable, from_starts[i], np.inf)
        flat = int(np.argmin(score))
        entry = (flat // grid.shape[1], flat % grid.shape[1])
        lead = astar(grid, start, entry)
        assert lead is not None  # entry is reachable by construction
        tour = coverage_tour(grid, region, entry)
        paths.append(fit_horizon(lead + tour[1:], horizon))
    return paths, division


def plan_darp(grid: Grid, starts: Sequence[Cell], horizon: int, *, seed: int = 0, **darp_options: object
              ) -> list[np.ndarray]:
    """DARP baseline: each boat covers its own DARP region along a spanning-tree tour, then waits."""
    return plan_darp_with_division(grid, starts, horizon, seed=seed, **darp_options)[0]
