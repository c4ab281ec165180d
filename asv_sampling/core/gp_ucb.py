"""``gp_ucb``: the usual adaptive informative-path-planning baseline — no prior at all, only measurements.

Why: the GP-based planners users compare us with adapt to measurements but ignore any prior. To say what the
prior is worth, the baseline must be as strong as it honestly can be, with the same fleet and radio:

- belief: a Gaussian process of the boat's measurements and its teammates' (broadcast values, wire version 3),
  a constant mean fitted to them, hyperparameters by marginal likelihood (``core.posterior`` with
  ``register="offset"`` on a zero prior; the prior's scores are never read, only its geometry and the fleet's
  value quantum);
- target: the unvisited water cell maximising ``max(μ + β σ, 0) · γ_d^d``, d the shortest navigable path length
  from the boat (breadth-first search), so a target is worth what it pays when the boat gets there; the current
  target is kept while it scores within ``hysteresis`` of the best (no dithering between twin maxima);
- travel: one step along a shortest navigable path to the target per decision, sampling every cell on the way
  (each step re-plans on the updated GP: a receding horizon);
- team: teammates' targets (the ``target`` field of their broadcasts) and, before any is heard, the targets the
  lower-index teammates would pick from their last known cells (sequential greedy allocation, deterministic in
  the index order, the same tie rule as the team model's) are excluded with a disk of one length scale round
  each, so boats from one dock fan out instead of chasing one maximum; heard cells are visited.

``β`` = 2 and ``γ_d`` = 0.9 were the best of β ∈ {0, 0.5, 1, 2} × γ_d ∈ {0.9, 0.97, 0.99} on the tuning fields
(2 boats, 48², H 200; docs/EXPERIMENTS.md, adaptive suite): 123.7 against 117.5-120.2 for the other β at 0.9 and
86-111 at 0.97-0.99.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .adaptive import AdaptiveSettings, message_observations, quantise, value_exponent
from .comms import VisitMessage
from .grid import Cell, Grid
from .posterior import Posterior, PosteriorSettings

_DR = np.array([1, 0, -1, 0], dtype=np.int64)
_DC = np.array([0, 1, 0, -1], dtype=np.int64)


class GPUCBError(ValueError):
    """An invalid gp_ucb setting; the message names the field and value."""


@dataclass(frozen=True)
class GPUCBSettings:
    """``beta``: weight of σ; ``gamma``: per-step discount of a target's distance; ``hysteresis``: keep the
    current target while it scores at least (1 - hysteresis) of the best."""

    beta: float = 2.0
    gamma: float = 0.9
    hysteresis: float = 0.1
    posterior: PosteriorSettings = field(default_factory=lambda: PosteriorSettings(register="offset"))

    def __post_init__(self) -> None:
        if not (math.isfinite(float(self.beta)) and self.beta >= 0):
            raise GPUCBError(f"gp_ucb beta must be >= 0, got {self.beta!r}")
        if not 0 < float(self.gamma) <= 1:
            raise GPUCBError(f"gp_ucb gamma must be in (0, 1], got {self.gamma!r}")
        if not 0 <= float(self.hysteresis) < 1:
            raise GPUCBError(f"gp_ucb hysteresis must be in [0, 1), got {self.hysteresis!r}")


@njit(cache=True)
def bfs(nav: np.ndarray, r0: int, c0: int) -> np.ndarray:
    """4-connected path lengths from (r0, c0) over navigable cells (-1: unreachable)."""
    h, w = nav.shape
    dist = np.full((h, w), -1, dtype=np.int64)
    qr = np.empty(h * w, dtype=np.int64)
    qc = np.empty(h * w, dtype=np.int64)
    dist[r0, c0] = 0
    qr[0], qc[0] = r0, c0
    head, tail = 0, 1
    while head < tail:
        r, c = qr[head], qc[head]
        head += 1
        for k in range(4):
            rr, cc = r + _DR[k], c + _DC[k]
            if 0 <= rr < h and 0 <= cc < w and nav[rr, cc] and dist[rr, cc] < 0:
                dist[rr, cc] = dist[r, c] + 1
                qr[tail], qc[tail] = rr, cc
                tail += 1
    return dist


class GPUCBBrain:
    """One gp_ucb boat (module docstring); the brain interface of ``core.online``."""

    rng = None  # deterministic: no random draws

    def __init__(
        self, grid: Grid, index: int, starts: tuple[Cell, ...], settings: GPUCBSettings | None = None,
        *, adaptive: AdaptiveSettings | None = None,
    ) -> None:
        self.grid = grid
        self.index = int(index)
        self.settings = settings if settings is not None else GPUCBSettings()
        self.cell: Cell = (int(starts[index][0]), int(starts[index][1]))
        self.heading = 0
        self.exponent = value_exponent(grid, adaptive)
        self.posterior = Posterior(grid, self.settings.posterior, zero_prior=True)
        self.posterior.variance()  # tracked incrementally from now on
        self.nav = np.asarray(grid.navigable, dtype=bool)
        self.cleared = np.zeros(grid.shape, dtype=bool)
        self.positions: dict[int, Cell] = {j: (int(r), int(c)) for j, (r, c) in enumerate(starts) if j != index}
        self.claims: dict[int, Cell] = {}
        self._incoming: dict[int, Cell] = {}
        self._heard: list[tuple[int, int, float]] = []
        self._seen: set[tuple[int, int, float]] = set()
        self.target: Cell | None = None

    # --- measurements -----------------------------------------------------------------------------------
    def measure(self, cell: Cell, value: float | None) -> None:
        if value is None or not math.isfinite(float(value)):
            return
        self._absorb([(int(cell[0]), int(cell[1]), quantise(value, self.exponent))])

    def _absorb(self, obs: list[tuple[int, int, float]]) -> None:
        fresh = [o for o in obs if o not in self._seen and self.nav[o[0], o[1]]]
        self._seen.update(fresh)
        if fresh:
            self.posterior.add(fresh)

    def sample(self, cell: Cell, heading: int = 0) -> float:
        self.cell = (int(cell[0]), int(cell[1]))
        gained = 0.0 if self.cleared[self.cell] else max(float(self.posterior.mean()[self.cell]), 0.0)
        self.cleared[self.cell] = True
        return gained

    def hear_all(self, cells: np.ndarray, msgs: list[VisitMessage]) -> None:
        arr = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        if len(arr):
            self.cleared[arr[:, 0], arr[:, 1]] = True
        for msg in msgs:
            if msg.sender == self.index:
                continue
            self._heard.extend(message_observations(msg))
            if msg.position is not None:
                self.positions[msg.sender] = msg.position
            if msg.target is not None:
                self._incoming[msg.sender] = msg.target

    def replay(self, events) -> None:
        """Rebuild the GP from a journal's events in order (a resumed planner; ``AdaptiveBrain.replay``'s events).

        Teammates' targets and the hysteresis memory are not journaled: a resumed boat picks its target afresh
        and learns its teammates' claims at the next instant."""
        self.posterior = Posterior(self.grid, self.settings.posterior, zero_prior=True)
        self.posterior.variance()
        self._heard, self._seen, self.target = [], set(), None
        for ev in events:
            if ev[0] == "step":
                self.sample((int(ev[1][0]), int(ev[1][1])), int(ev[2]))
            elif ev[0] == "message":
                self.hear_all(ev[2], [ev[1]])
            elif ev[0] == "own":
                self.measure((int(ev[1][0]), int(ev[1][1])), ev[1][2])
            elif ev[0] == "heard":
                self._heard.extend((int(r), int(c), float(v)) for r, c, v in ev[1])
            elif ev[0] == "instant":
                self.at_broadcast_instant()

    def at_broadcast_instant(self) -> None:
        self._absorb(sorted(self._heard))
        self._heard = []
        self.claims, self._incoming = self._incoming, {}

    def extras(self) -> dict:
        out: dict = {"position": self.cell}
        if self.target is not None:
            out["target"] = self.target
        return out

    def rebase(self, grid: Grid, cleared: np.ndarray) -> None:
        """A new prior changes nothing for a boat that never reads one (the geometry is the same)."""
        self.grid = grid
        if len(cleared):
            self.cleared[cleared[:, 0], cleared[:, 1]] = True

    # --- deciding -----------------------------------------------------------------------------------------
    def ucb(self) -> np.ndarray:
        """max(μ + β σ, 0) on unvisited water, -1 elsewhere."""
        post = self.posterior
        u = np.maximum(post.mean() + self.settings.beta * post.std(), 0.0)
        return np.where(self.nav & ~self.cleared, u, -1.0)

    def _best(self, ucb: np.ndarray, at: Cell, blocked: np.ndarray) -> tuple[Cell | None, float, np.ndarray]:
        dist = bfs(self.nav, int(at[0]), int(at[1]))
        ok = (dist >= 0) & (ucb >= 0) & ~blocked
        if not ok.any():
            return None, 0.0, dist
        score = np.where(ok, ucb * self.settings.gamma ** np.maximum(dist, 0) + 1e-9 / (1 + dist), -1.0)
        flat = int(np.argmax(score))
        return divmod(flat, self.grid.shape[1]), float(score.flat[flat]), dist  # type: ignore[return-value]

    def _disk(self, blocked: np.ndarray, cell: Cell) -> None:
        rad = max(1.0, self.posterior.length)
        h, w = self.grid.shape
        r0, r1 = max(int(cell[0] - rad), 0), min(int(cell[0] + rad) + 1, h)
        c0, c1 = max(int(cell[1] - rad), 0), min(int(cell[1] + rad) + 1, w)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        blocked[r0:r1, c0:c1] |= (rr - cell[0]) ** 2 + (cc - cell[1]) ** 2 <= rad * rad

    def propose(self) -> tuple[Cell, int] | None:
        ucb = self.ucb()
        blocked = np.zeros(self.grid.shape, dtype=bool)
        for c in self.claims.values():
            self._disk(blocked, c)
        for j in sorted(self.positions):  # lower-index teammates whose claim is not heard: predict it
            if j < self.index and j not in self.claims:
                t, _, _ = self._best(ucb, self.positions[j], blocked)
                if t is not None:
                    self._disk(blocked, t)
        best, score, dist = self._best(ucb, self.cell, blocked)
        if best is None:
            self.target = None
            return None
        t = self.target
        if t is not None and t != self.cell and ucb[t] >= 0 and not blocked[t] and dist[t] > 0:
            keep = ucb[t] * self.settings.gamma ** dist[t]
            if keep >= (1.0 - self.settings.hysteresis) * score:
                best = t
        self.target = best
        if best == self.cell:  # the boat stands on its best cell already (visited: cannot happen; guard)
            return None
        back = bfs(self.nav, int(best[0]), int(best[1]))
        r, c = self.cell
        here = back[r, c]
        for k in range(4):
            rr, cc = r + int(_DR[k]), c + int(_DC[k])
            if 0 <= rr < self.grid.shape[0] and 0 <= cc < self.grid.shape[1] and back[rr, cc] == here - 1 >= 0:
                return (rr, cc), 0
        return None
