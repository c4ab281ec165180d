"""An upper bound on the discounted team reward of every feasible set of paths (the paper's "relaxation").

Relaxation: at step t a boat may take any cell within t moves (4-connected BFS over navigable cells) of its
start. Why it bounds every feasible team: in real paths the cell boat i occupies at index t is within t moves of
its start, and reward is paid only on first visits, so the paying visits are an assignment of *distinct* cells to
distinct slots (i, t), cell c eligible for slot (i, t) iff ``d_i(c) <= t``, worth ``gamma**t * v(c)``. Any such
assignment's value is at most the best assignment's value.

The best assignment is a bipartite matching problem; two relaxations of it are solved *exactly* by greedy and the
smaller of the two is returned (both bound the matching, so the minimum does too):

1. ``pooled``: forget which boat owns a slot: step t has K slots, each may take any cell with
   ``min_i d_i(c) <= t``. Greedy: for t = 0..H fill the K slots with the K highest remaining values eligible.
2. ``per_boat``: sum over boats of each boat's own optimum when cells may be shared between boats (1 slot per
   step, eligible iff ``d_i(c) <= t``), solved by the same greedy with one slot.

Why greedy is optimal for (1) and (2): eligibility is nested (a cell eligible at t is eligible at every later
step) and slot weights ``gamma**t`` decrease with t. Exchange argument: take an optimal assignment O that agrees
with greedy before step t and let a be greedy's pick at t that O does not put at t. O has at t either a free
slot (put a there; if O used a at a later t', that slot is simply freed: gain ``(gamma**t - gamma**t') v(a) >= 0``)
or a cell b not picked by greedy, so ``v(b) <= v(a)``. If O uses a later at t', swap a and b (b is eligible at t'
by nesting): gain ``(gamma**t - gamma**t') (v(a) - v(b)) >= 0``; if O does not use a, replace b by a: gain
``v(a) - v(b) >= 0``. So some optimum agrees with greedy at t too; by induction greedy is optimal.

Note: the seemingly natural per-boat greedy "boats in index order each take the best remaining cell within reach"
is *not* an upper bound: with two boats next to one cell worth 10 and boat 0 also next to a cell worth 9 that boat
1 cannot reach, it gives 10 at t = 1 while the feasible team gets 19. Hence the provable variants above.

Greedy decisions at step t do not depend on H, so the cumulative curve's entry T bounds every team's discounted
reward collected through index T (the bound for horizon T).
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence

import numpy as np

from ..grid import Cell, Grid
from . import check_gamma, geodesic_distances, validate_starts


def _nested_greedy(dist: np.ndarray, values: np.ndarray, slots: int, horizon: int, gamma: float) -> np.ndarray:
    """Cumulative discounted value of filling ``slots`` per step greedily from the nested sets {dist <= t}."""
    curve = np.zeros(horizon + 1)
    keep = np.isfinite(dist) & (dist <= horizon) & (values > 0)
    d = dist[keep].astype(np.int64)
    v = values[keep]
    order = np.argsort(d, kind="stable")
    d, v = d[order], v[order]
    bounds = np.searchsorted(d, np.arange(horizon + 2))
    heap: list[float] = []
    total = 0.0
    for t in range(horizon + 1):
        ring = v[bounds[t] : bounds[t + 1]]
        # Only (H + 1 - t) * slots cells of this ring can ever be picked: slots left from step t on.
        cap = (horizon + 1 - t) * slots
        if ring.size > cap:
            ring = np.partition(ring, ring.size - cap)[ring.size - cap :]
        for val in ring:
            heapq.heappush(heap, -float(val))
        for _ in range(slots):
            if not heap:
                break
            total += gamma**t * -heapq.heappop(heap)
        curve[t] = total
    return curve


def bound_curves(grid: Grid, starts: Sequence[Cell], horizon: int, gamma: float = 0.99) -> dict[str, np.ndarray]:
    """The two exact relaxation curves (``pooled``, ``per_boat``) and their pointwise minimum (``bound``)."""
    starts = validate_starts(grid, starts, horizon, "upper_bound")
    gamma = check_gamma(gamma, "upper_bound")
    dist = geodesic_distances(grid.navigable, starts)
    values = grid.scores
    pooled = _nested_greedy(dist.min(axis=0), values, len(starts), horizon, gamma)
    per_boat = np.zeros(horizon + 1)
    for i in range(len(starts)):
        per_boat += _nested_greedy(dist[i], values, 1, horizon, gamma)
    return {"pooled": pooled, "per_boat": per_boat, "bound": np.minimum(pooled, per_boat)}


def bound_curve(grid: Grid, starts: Sequence[Cell], horizon: int, gamma: float = 0.99) -> np.ndarray:
    """(H + 1,) cumulative bound: entry T bounds any team's discounted reward through path index T."""
    return bound_curves(grid, starts, horizon, gamma)["bound"]


def upper_bound(grid: Grid, starts: Sequence[Cell], horizon: int, gamma: float = 0.99) -> float:
    """Upper bound on the discounted team reward of any feasible paths from ``starts`` over ``horizon`` steps."""
    return float(bound_curve(grid, starts, horizon, gamma)[-1])
