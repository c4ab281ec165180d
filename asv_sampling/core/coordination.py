"""Coordination of a fleet launched together: boats that run a model of the whole team and correct it by radio.

Every boat knows the fleet's roster and predicts the sequential full-information team from it
(``core.team_model``: :class:`TeamModel`). That model serves two ways:

- the simulator's full-information references (``sequential``, ``greedy``, ...): ONE model driven by all boats
  (:class:`SharedBrain`), the oracle the targets are measured against;
- ``coordinated`` / ``lookahead`` / ``maxima`` boats: each boat owns a private model (:class:`CoordinatedBrain`)
  and executes its own part. With exact predictions this equals the oracle step for step.

The world stops following the prediction when a boat fails, is stuck, starts elsewhere, rebased its map or cut
a decision short (a wall-clock budget). Broadcasts (wire format v2, ``core.comms``: the sender's cell, step,
heading, decision count and the boats it believes down, beside its visited cells) confirm or correct the model:

- a report that matches the model (the predicted cell at the reported step, every reported cell predicted)
  confirms the teammate's claims up to that step; nothing else changes, so exact models stay exact whatever
  the loss, range or arrival order;
- a report that does not match is a *correction*: the reported cells are facts, every other cell predicted for
  that teammate is given back (its value restored in the belief, unless somebody else claims or visited it),
  and the teammate is re-anchored at its reported state (cell, heading, its random stream advanced by its
  decision count). From there it is predicted again from this boat's belief, which is now only approximately
  its own, so its predictions are trusted ``trust_steps`` past its report and then held (no more claims);
- silence where the model puts a teammate in range at a broadcast instant is evidence of failure: after
  ``misses`` such instants in a row the teammate is declared down, its unconfirmed claims are given back and
  the boat says so in its broadcasts (receivers that have not heard the boat lately adopt it). Hearing from a
  boat declared down revives it (re-anchored at its report).

The roster and the model's error are the team model's (``Roster``, ``CoordinationError``, ``TeamModel`` are
importable from here too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .comms import VisitMessage, in_range
from .grid import Cell, Grid
from .online import MaximaBrain, PolicyBrain
from .team_model import CoordinationError, Roster, TeamModel

__all__ = ["CoordinatedBrain", "CoordinationError", "CoordinationSettings", "Roster", "SharedBrain", "TeamModel"]


@dataclass(frozen=True)
class CoordinationSettings:
    """How a coordinated boat reads its radio: range and period (to expect messages), failure and trust rules.

    ``lag``: steps after a broadcast instant before its silence counts (default: one period, which leaves an
    asynchronous teammate that much slack; a ROS fleet whose boats drift apart in progress needs more: a
    teammate more than ``(misses - 1) * comm_period + lag`` steps behind looks silent). ``intents``: how many
    planned cells a lookahead boat adds to its broadcasts.
    """

    comm_range_cells: float = math.inf
    comm_period: int = 10
    misses: int = 3
    trust_steps: int = 20
    lag: int | None = None
    intents: int = 4

    def __post_init__(self) -> None:
        if int(self.misses) != self.misses or self.misses < 1:
            raise CoordinationError(f"misses must be an integer >= 1, got {self.misses!r}")
        if int(self.trust_steps) != self.trust_steps or self.trust_steps < 0:
            raise CoordinationError(f"trust_steps must be an integer >= 0, got {self.trust_steps!r}")
        if self.lag is not None and (int(self.lag) != self.lag or self.lag < 0):
            raise CoordinationError(f"lag must be an integer >= 0 (or None), got {self.lag!r}")
        if int(self.intents) != self.intents or self.intents < 0:
            raise CoordinationError(f"intents must be an integer >= 0, got {self.intents!r}")


class _ModelBoat:
    """A brain that is one boat of a team model: its position, heading and random stream are the model's."""

    own: PolicyBrain | MaximaBrain

    @property
    def cell(self) -> Cell:
        return self.own.cell

    @property
    def heading(self) -> int:
        return self.own.heading

    @property
    def rng(self) -> np.random.Generator | None:
        return getattr(self.own, "rng", None)


class SharedBrain(_ModelBoat):
    """Boat ``index``'s view of ONE team model shared by the whole simulated team: the full-information oracle.

    Boats decide in index order on one belief (each sees the lower-index boats' move of the step at once), so
    this is the sequential full-information team. Simulator only: it needs no messages, and ignores any.
    A boat behind the deciding boat in the step order has failed (the simulator stopped driving it): it leaves
    the lookahead rollouts and the maxima claims.
    """

    def __init__(self, model: TeamModel, index: int) -> None:
        self.model = model
        self.index = index
        self.own = model.brains[index]

    def propose(self) -> tuple[Cell, int] | None:
        m, i = self.model, self.index
        lower = np.arange(m.n) < i  # these have moved this step already
        m.alive &= m.steps >= m.steps[i] + lower
        move = m.decide(i)
        if move is None:
            m.stay(self.index)
        return move

    def sample(self, cell: Cell, heading: int) -> float:
        return self.model.commit(self.index, cell, heading, predicted=False)

    def hear_all(self, cells: np.ndarray, msgs: list[VisitMessage]) -> None:
        return None

    def extras(self) -> dict:
        return {}

    def at_broadcast_instant(self) -> None:
        return None

    def rebase(self, grid: Grid, cleared: np.ndarray) -> None:
        self.model.rebase(grid, cleared)


@dataclass
class _Teammate:
    """What a coordinated boat has heard from one teammate."""

    heard: set[int] = field(default_factory=set)  # reported steps
    last: int = -1  # latest reported step
    misses: int = 0  # broadcast instants in a row it was expected and silent
    trust_until: float = math.inf  # path index up to which its predictions claim cells
    queued: VisitMessage | None = None  # a report from ahead of the model, checked when the model gets there


class CoordinatedBrain(_ModelBoat):
    """A boat executing its own part of its private :class:`TeamModel` (module docstring).

    The model is stepped by this boat's own decisions: before deciding path index t, the lower-index teammates
    are advanced to t and the higher-index ones to t - 1; after sampling t, the higher-index ones to t. A
    teammate's real timing never enters (a ROS teammate ahead or behind is predicted the same), so arrivals in
    any order leave an exact model exact.
    """

    def __init__(self, model: TeamModel, index: int, settings: CoordinationSettings | None = None) -> None:
        self.model = model
        self.index = int(index)
        self.settings = settings if settings is not None else CoordinationSettings()
        self.own = model.brains[self.index]
        self.mates = [_Teammate() for _ in range(model.n)]
        self.down: set[int] = set()
        self.corrections = 0  # reports that did not match the model (for analysis)
        self.declared: list[tuple[int, int]] = []  # (teammate, own step) of every failure declared
        self._checked = 0  # last broadcast instant whose silence was judged
        self._stayed = False  # the last proposal was "no valid move": the boat stayed one step

    @property
    def decisions(self) -> int:
        return int(self.model.decisions[self.index])

    @decisions.setter
    def decisions(self, value: int) -> None:  # a resumed mission restores its count
        self.model.decisions[self.index] = int(value)

    # --- own moves --------------------------------------------------------------------------------------------
    def propose(self) -> tuple[Cell, int] | None:
        m, i = self.model, self.index
        if self._stayed:
            m.stay(i)
            self._stayed = False
            self._judge_silence()
        t = int(m.steps[i]) + 1
        self._advance(t, higher=t - 1)
        move = m.decide(i)
        self._stayed = move is None
        return move

    def sample(self, cell: Cell, heading: int) -> float:
        m, i = self.model, self.index
        self._stayed = False
        t = int(m.steps[i]) + 1
        self._advance(t, higher=t - 1)
        gained = m.commit(i, cell, heading, predicted=False)
        self._advance(t, higher=t)
        self._judge_silence()
        return gained

    def _advance(self, lower: int, higher: int) -> None:
        """Step the teammates in model order until those below this boat reach ``lower``, above it ``higher``."""
        m, i = self.model, self.index
        need = [lower if j < i else higher for j in range(m.n)]
        while True:
            behind = [int(m.steps[j]) for j in range(m.n) if j != i and m.alive[j] and m.steps[j] < need[j]]
            if not behind:
                return
            u = min(behind) + 1
            for j in range(m.n):
                if j != i and m.alive[j] and m.steps[j] == u - 1 and u <= need[j]:
                    self._step_teammate(j)

    def _step_teammate(self, j: int) -> None:
        m = self.model
        u = int(m.steps[j]) + 1
        if u == 0:  # its start cell, from the roster
            m.commit(j, m.roster.starts[j], m.roster.headings[j], predicted=True)
        elif u > self.mates[j].trust_until:
            m.stay(j)  # held: predicted no further
        else:
            move = m.decide(j)
            if move is None:
                m.stay(j)
            else:
                m.commit(j, move[0], move[1], predicted=True)
        q = self.mates[j].queued
        if q is not None and q.step is not None and q.step <= m.steps[j]:
            self.mates[j].queued = None
            self._check(j, q)

    # --- hearing ----------------------------------------------------------------------------------------------
    def hear_all(self, cells: np.ndarray, msgs: list[VisitMessage]) -> None:
        if not msgs:  # cells without messages (a journal's heard cells): facts
            for r, c in np.asarray(cells, dtype=np.int64).reshape(-1, 2):
                self.model.fact((int(r), int(c)))
            return
        for msg in msgs:
            self._hear(msg)

    def _hear(self, msg: VisitMessage) -> None:
        m, j = self.model, int(msg.sender)
        if j == self.index or not 0 <= j < m.n:
            return
        if msg.step is None or msg.position is None:  # a plain (v1) teammate: its cells are facts
            for cell in msg.cells:
                m.fact(cell)
            return
        mate, s = self.mates[j], int(msg.step)
        stale = s < mate.last  # older than a report already heard (arrivals out of order)
        mate.heard.add(s)
        mate.last = max(mate.last, s)
        mate.misses = 0
        lag = self._lag()
        for f in msg.down:
            if f != self.index and 0 <= f < m.n and m.alive[f] and self.mates[f].last < s - lag:
                self._declare_down(f)
        if stale:  # the newer report judged (or will judge) the model; only unknown visits are news
            if m.steps[j] >= s:
                for cell in msg.cells:
                    if cell not in m.visited(j):
                        m.fact(cell)
            return
        if not m.alive[j]:  # heard from a boat declared down: it lives
            m.alive[j] = True
            self.down.discard(j)
            self._correct(j, msg)
        elif m.steps[j] >= s:
            self._check(j, msg)
        else:
            mate.queued = msg  # from ahead of the model: judged when the model gets there

    def _check(self, j: int, msg: VisitMessage) -> None:
        m, s = self.model, int(msg.step)  # type: ignore[arg-type]
        path = m.paths[j]
        ok = s < len(path) and path[s] == msg.position and all(c in m.visited(j) for c in msg.cells)
        if ok:
            m.confirm(j, s)
            mate = self.mates[j]
            if mate.trust_until != math.inf:
                mate.trust_until = max(mate.trust_until, s + self.settings.trust_steps)
        else:
            self._correct(j, msg)

    def _correct(self, j: int, msg: VisitMessage) -> None:
        m, s = self.model, int(msg.step)  # type: ignore[arg-type]
        self.corrections += 1
        for cell in msg.cells:
            m.fact(cell)
        m.give_back(j)
        m.reanchor(j, s, msg.position, msg.heading if msg.heading is not None else 0,  # type: ignore[arg-type]
                   msg.decisions, msg.intents)
        mate = self.mates[j]
        mate.trust_until = s + self.settings.trust_steps
        mate.queued = None

    # --- silence ----------------------------------------------------------------------------------------------
    def _lag(self) -> int:
        return int(self.settings.lag) if self.settings.lag is not None else int(self.settings.comm_period)

    def _judge_silence(self) -> None:
        """Broadcast instants at least ``lag`` steps old: a live teammate predicted in range must have spoken."""
        k, rc = int(self.settings.comm_period), float(self.settings.comm_range_cells)
        if k <= 0 or rc <= 0:
            return
        m, i = self.model, self.index
        t = int(m.steps[i])
        while self._checked + k <= t - self._lag():
            u = self._checked = self._checked + k
            me = m.paths[i][u] if u < len(m.paths[i]) else None
            for j in range(m.n):
                if j == i or not m.alive[j] or u >= len(m.paths[j]):
                    continue
                mate = self.mates[j]
                there = m.paths[j][u]
                if u > mate.trust_until or me is None or there is None or not in_range(me, there, rc):
                    continue  # (a held teammate's position is a guess: its silence says nothing)
                if any(u - k < s < u + k for s in mate.heard):
                    mate.misses = 0
                    continue
                mate.misses += 1
                if mate.misses >= self.settings.misses:
                    self._declare_down(j)

    def _declare_down(self, j: int) -> None:
        m = self.model
        m.alive[j] = False
        m.give_back(j)
        self.down.add(j)
        self.mates[j].queued = None
        self.mates[j].misses = 0
        self.declared.append((j, int(m.steps[self.index])))

    # --- broadcast ---------------------------------------------------------------------------------------
    @property
    def decisions_cut(self) -> int:
        """Own lookahead decisions the wall-clock budget cut short (0 for other kinds)."""
        return int(getattr(self.own, "decisions_cut", 0))

    def refine(self) -> tuple[Cell, int] | None:
        """The full table's move of an own decision the wall-clock budget cut (None: nothing was cut, or the
        own brain decides in one go); see ``LookaheadBrain.refine``."""
        refine = getattr(self.own, "refine", None)
        return refine() if refine is not None else None

    def extras(self) -> dict:
        m, i = self.model, self.index
        step = int(m.steps[i]) + (1 if self._stayed else 0)
        out = {"position": self.cell, "step": max(step, 0), "heading": int(self.heading) % 8,
               "decisions": self.decisions, "down": sorted(self.down)}
        plan = getattr(self.own, "plan", None)
        if plan and not self._stayed:  # a lookahead boat's next cells: what a receiver off the model takes up
            out["intents"] = plan[: self.settings.intents]
        return out

    def at_broadcast_instant(self) -> None:
        return None

    def rebase(self, grid: Grid, cleared: np.ndarray) -> None:
        self.model.rebase(grid, cleared)
