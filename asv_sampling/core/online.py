"""Online "boat brains": each decides a boat's next move from its own belief only.

A brain owns one boat's belief and position; :class:`asv_sampling.core.mission.BoatMission` drives it (in the
team simulator and in the ROS planner alike) through a small interface, split so that a real boat can take
its time between choosing a move and arriving:

- ``propose() -> (cell, heading) | None`` — choose the next move (the policy's one random draw happens here);
  None when the boat stays (no valid move or nothing to do);
- ``sample(cell, heading) -> float`` — the boat is now in ``cell``: zero it in the belief, return the value
  removed (0 when it was already zero);
- ``hear_all(cells, msgs)`` — teammates' broadcasts arrived (one instant, sender order): zero ``cells`` (the
  mission has already dropped duplicates and invalid cells) in one batch, and note positions/claims;
- ``extras() -> dict`` — optional fields of this boat's next broadcast (``position`` / ``target``);
- ``at_broadcast_instant()`` — hook called at every broadcast instant after messages are delivered;
- ``rebase(grid, cleared)`` — a new prior scoremap of the same geometry: start from it, with ``cleared``
  (sampled or heard) zeroed.

Methods: ``policy`` (the paper's learnt policy), ``random`` (uniform random walk over the valid 4-connected
moves), ``maxima`` (multi-robot maxima search; ``maxima_paper``: its literal variant), ``shaping`` (the policy on an Eq.-6 reweighted belief).
Offline planners are not brains: they produce whole paths, and both end up in ``metrics.evaluate_paths``.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .astar import astar, best_shortest_path, distances
from .comms import VisitMessage
from .features import Belief
from .grid import Cell, Grid
from .policy import Policy, RandomWalkPolicy

PATH_GAMMA = 0.99  # the reward's discount (metrics): what a maxima leg's path is chosen by


class PolicyBrain:
    """The paper's boat: ``Policy.act`` on its own belief; heard visits are zeroed in that belief.

    Exactly one draw from the boat's own ``rng`` per decision (``Policy.act``), so the ROS planner, which
    makes the same calls with ``default_rng([seed, boat_index])``, replays the simulation.
    """

    def __init__(
        self,
        grid: Grid,
        index: int,
        start: Cell,
        rng: np.random.Generator,
        policy: Policy | RandomWalkPolicy,
        belief: Belief,
        heading: int = 0,
        greedy: bool = False,
    ) -> None:
        self.grid = grid
        self.index = index
        self.cell: Cell = (int(start[0]), int(start[1]))
        self.heading = int(heading)
        self.rng = rng
        self.policy = policy
        self.belief = belief
        self.greedy = greedy

    def propose(self) -> tuple[Cell, int] | None:
        a = self.policy.act(self.belief, self.cell, self.heading, self.rng, self.greedy)
        if a is None:
            return None
        return self.policy.step(self.cell, self.heading, a)

    def sample(self, cell: Cell, heading: int) -> float:
        self.cell, self.heading = cell, heading
        return self.belief.zero(cell)

    def hear_all(self, cells: np.ndarray, msgs: list[VisitMessage]) -> None:
        if len(cells):
            self.belief.zero_many(cells)

    def extras(self) -> dict:
        return {}

    def at_broadcast_instant(self) -> None:
        return None

    def rebase(self, grid: Grid, cleared: np.ndarray) -> None:
        self.grid = grid
        self.belief = Belief(grid, self.belief.layout)
        self.belief.zero_many(cleared)


class ShapingBrain(PolicyBrain):
    """The reward-shaping alternative of the paper's Eq. 6, which the paper argues against.

    The boat keeps its ordinary belief ``b`` (prior minus own and heard visits) and acts with the same policy
    on a *shaped* belief ``b * w``, where for boat k and cell i::

        w_i = sum_{j != k} d(p_j, i) / max(d(p_k, i), 1)

    with d the Euclidean distance in cells, ``p_k`` the boat's own position and ``p_j`` the last position it
    heard from teammate j (their start cells until then: the start configuration is known to all). The ``max(.,
    1)`` keeps the boat's own cell finite. ``w`` is rescaled so that ``sum(b * w) == sum(b)`` (feature means are
    normalised per belief anyway). The weight map is recomputed at every broadcast instant (own position
    then, positions just heard) — or every ``refresh`` steps when there is no communication — and the shaped
    belief rebuilt from the current ``b``; between refreshes own samples and heard visits zero both.
    Broadcasts carry the boat's position beside its visits. With one boat ``w = 1``.
    """

    def __init__(
        self,
        grid: Grid,
        index: int,
        start: Cell,
        rng: np.random.Generator,
        policy: Policy,
        belief: Belief,
        others: dict[int, Cell],
        heading: int = 0,
        greedy: bool = False,
        refresh: int = 0,
    ) -> None:
        self.base = belief
        super().__init__(grid, index, start, rng, policy, belief, heading, greedy)
        self.others = dict(others)
        self.refresh = int(refresh)
        self._steps = 0
        h, w = grid.shape
        self._rows = np.arange(h, dtype=np.float64)[:, None]
        self._cols = np.arange(w, dtype=np.float64)[None, :]
        self.belief = self._shaped()

    def weights(self) -> np.ndarray:
        """The Eq. 6 weight map for the current own position and the known teammate positions."""
        r, c = self.cell
        if not self.others:
            return np.ones(self.grid.shape)
        num = np.zeros(self.grid.shape)
        for rj, cj in self.others.values():
            num += np.hypot(self._rows - rj, self._cols - cj)
        return num / np.maximum(np.hypot(self._rows - r, self._cols - c), 1.0)

    def _shaped(self) -> Belief:
        b = self.base.values
        shaped = b * self.weights()
        tot = shaped.sum()
        if tot > 0:
            shaped *= b.sum() / tot
        return Belief(self.grid, self.base.layout, values=shaped)

    def propose(self) -> tuple[Cell, int] | None:
        self._steps += 1
        move = super().propose()
        if move is None:
            self._maybe_refresh()  # no sample follows this decision
        return move

    def sample(self, cell: Cell, heading: int) -> float:
        self.cell, self.heading = cell, heading
        gained = self.base.zero(cell)
        self.belief.zero(cell)
        if self._steps:  # not the start cell
            self._maybe_refresh()
        return gained

    def _maybe_refresh(self) -> None:
        if self.refresh > 0 and self._steps % self.refresh == 0:
            self.belief = self._shaped()

    def hear_all(self, cells: np.ndarray, msgs: list[VisitMessage]) -> None:
        if len(cells):
            self.base.zero_many(cells)
            self.belief.zero_many(cells)
        for msg in msgs:
            if msg.position is not None and msg.sender != self.index:
                self.others[msg.sender] = msg.position

    def extras(self) -> dict:
        return {"position": self.cell}

    def at_broadcast_instant(self) -> None:
        self.belief = self._shaped()

    def rebase(self, grid: Grid, cleared: np.ndarray) -> None:
        self.grid = grid
        self.base = Belief(grid, self.base.layout)
        self.base.zero_many(cleared)
        self.belief = self._shaped()


class MaximaBrain:
    """Multi-robot maxima search (Meghjani et al. 2016), the paper's baseline, as good as it honestly can be.

    The boat heads for the highest-value cell of its own belief that no teammate claims; among value ties the
    nearest (fewest moves), then the lowest row-major cell. It goes there along the shortest path that collects
    the most (``astar.best_shortest_path``: a dynamic programme over all shortest paths on the navigable
    4-connected grid, discounted by γ = ``gamma``), sampling (zeroing) every cell on the way, and plans that leg
    again when a cell on it is zeroed by somebody else (a heard visit). It re-targets as soon as the target is
    sampled by anybody (reached, or a heard visit), or when it hears that a lower-index teammate claims the same
    cell (the deterministic tie rule). Maxima search has no heading: its moves are the four-connected ones.

    Claims travel only in broadcasts (the ``target`` field), so at limited range boats may chase the same
    maximum; inside a team model (``core.coordination``: the ``maxima`` method) the claims are the modelled
    teammates' targets. The claims a boat respects are those heard at the latest broadcast instant: a teammate
    gone silent (out of range, failed) no longer blocks its target, so survivors take over a failed boat's
    maximum. Candidates are restricted to the boat's connected water body. When every positive cell left is
    claimed by others, or nothing positive is left, the boat waits where it is.
    """

    def __init__(
        self, grid: Grid, index: int, start: Cell, component: np.ndarray, values: np.ndarray | None = None,
        gamma: float = PATH_GAMMA,
    ) -> None:
        self.grid = grid
        self.index = index
        self.cell: Cell = (int(start[0]), int(start[1]))
        self.heading = 0
        # ``values``: a belief array shared with others (the coordination model's), else a private copy
        self.values = values if values is not None else np.array(grid.scores, dtype=np.float64, copy=True)
        self.reachable = component
        self.gamma = float(gamma)
        self.claims: dict[int, Cell] = {}
        self._incoming: dict[int, Cell] = {}
        self.target: Cell | None = None
        self.plan: list[Cell] = []
        self._planned: list[float] = []  # the belief's value of each plan cell when the leg was planned

    rng = None  # deterministic: no random draws to journal

    def sample(self, cell: Cell, heading: int = 0) -> float:
        self.cell = cell
        if self.plan and self.plan[0] == cell:
            self.plan.pop(0)
            if self._planned:
                self._planned.pop(0)
        gained = float(self.values[cell])
        self.values[cell] = 0.0
        return gained

    def _candidates(self) -> np.ndarray:
        """The belief on the boat's water body, -1 on other water and on cells teammates claim."""
        cand = np.where(self.reachable, self.values, -1.0)
        for j, c in self.claims.items():
            if j != self.index:
                cand[c] = -1.0
        return cand

    def _choose(self) -> None:
        cand = self._candidates()
        best = float(cand.max())
        if best <= 0.0:
            self.target, self.plan, self._planned = None, [], []
            return
        ties = np.flatnonzero(cand == best)
        if len(ties) > 1:  # the nearest of equal maxima, then row-major (flat order)
            d = distances(self.grid, self.cell).ravel()[ties]
            ties = ties[d == d[d >= 0].min()] if (d >= 0).any() else ties
        target = divmod(int(ties[0]), self.grid.shape[1])
        self.target = (int(target[0]), int(target[1]))
        self._plan_leg()

    def _plan_leg(self) -> None:
        assert self.target is not None
        path = best_shortest_path(self.grid, self.values, self.cell, self.target, self.gamma)
        if path is None:  # cannot happen within one component; guard against a bad component map
            self.reachable = self.reachable.copy()
            self.reachable[self.target] = False
            self.target, self.plan, self._planned = None, [], []
            return
        self.plan = path
        self._planned = [float(self.values[c]) for c in path]

    def _leg_changed(self) -> bool:
        """A cell of the planned leg changed value since it was planned (a teammate sampled it)."""
        return any(self.values[c] != v for c, v in zip(self.plan, self._planned, strict=False))

    def _needs_target(self) -> bool:
        t = self.target
        if t is None or not self.plan or self.cell == t or self.values[t] <= 0.0:
            return True
        return any(j < self.index and c == t for j, c in self.claims.items())

    def propose(self) -> tuple[Cell, int] | None:
        if self._needs_target():
            self._choose()
        elif self._leg_changed():
            self._plan_leg()
        if not self.plan:
            return None
        return self.plan[0], 0

    def hear_all(self, cells: np.ndarray, msgs: list[VisitMessage]) -> None:
        if len(cells):
            self.values[cells[:, 0], cells[:, 1]] = 0.0
        for msg in msgs:
            if msg.sender != self.index and msg.target is not None:
                self._incoming[msg.sender] = msg.target

    def extras(self) -> dict:
        return {"target": self.target} if self.target is not None else {}

    def at_broadcast_instant(self) -> None:
        self.claims, self._incoming = self._incoming, {}

    def rebase(self, grid: Grid, cleared: np.ndarray) -> None:
        self.grid = grid
        self.values = np.array(grid.scores, dtype=np.float64, copy=True)
        if len(cleared):
            self.values[cleared[:, 0], cleared[:, 1]] = 0.0
        labels = components(grid)
        self.reachable = labels == labels[self.cell]
        self.target, self.plan, self._planned = None, [], []


class PaperMaximaBrain(MaximaBrain):
    """The literal variant (``maxima_paper``): the global maximum with ties to the lowest row-major cell, one A*
    path (ties by insertion order), no re-planning of a leg. Kept to reproduce the paper's baseline as published."""

    def _choose(self) -> None:
        cand = self._candidates()
        flat = int(np.argmax(cand))
        if cand.flat[flat] <= 0.0:
            self.target, self.plan = None, []
            return
        target = divmod(flat, self.grid.shape[1])
        path = astar(self.grid, self.cell, target)
        if path is None:
            self.reachable = self.reachable.copy()
            self.reachable[target] = False
            self.target, self.plan = None, []
            return
        self.target, self.plan = (int(target[0]), int(target[1])), path[1:]

    def _leg_changed(self) -> bool:
        return False


def components(grid: Grid) -> np.ndarray:
    """4-connected labels of the navigable cells (0 = land): maxima targets stay in the boat's water body."""
    labels, _ = ndimage.label(grid.navigable, structure=[[0, 1, 0], [1, 1, 1], [0, 1, 0]])
    return labels
