"""Coordination of a fleet launched together: every boat runs a model of the whole team.

Why: boats that stand on the same cell with the same belief make the same choice, step after step, until chance
splits them ("shadowing"); the paper's broadcasts of visited cells come too late to stop it. But a fleet launched
from one dock knows its roster before the mission: every boat's index, start cell, heading, the seed and θ. So
every boat can compute, without a single message, what the *sequential full-information team* would do — boats
in index order, each deciding after seeing the lower-index boats' move of that step, each from its own random
stream ``default_rng([seed, j])`` — and execute its own part of it. If every boat does this, each boat's model
predicts its teammates exactly and the fleet *is* that sequential team, with zero communication.

:class:`TeamModel` is that sequential team on one shared belief (cells a modelled teammate visits are zeroed
for everybody at once: its predicted visits are *claimed*). It serves two ways:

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

Tie-breaking between boats that share a start is the index order of the sequential team: deterministic and
free of communication.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .comms import VisitMessage, in_range
from .features import Belief, FeatureLayout
from .grid import Cell, Grid
from .lookahead import LookaheadBrain, LookaheadConfig
from .online import MaximaBrain, PolicyBrain, components
from .policy import GreedyPolicy, Policy

KINDS = ("policy", "greedy", "lookahead", "maxima")


class CoordinationError(ValueError):
    """An invalid roster or coordination setting; the message names the field and value."""


@dataclass(frozen=True)
class Roster:
    """What every boat of a fleet launched together knows before the mission: starts, headings, seed."""

    starts: tuple[Cell, ...]
    seed: int
    headings: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        try:
            starts = tuple((int(r), int(c)) for r, c in self.starts)
        except (TypeError, ValueError):
            raise CoordinationError(f"roster starts must be (row, col) cells, got {self.starts!r}") from None
        if not starts:
            raise CoordinationError("roster starts: at least one boat")
        heads = tuple(int(h) for h in self.headings) if self.headings else (0,) * len(starts)
        if len(heads) != len(starts):
            raise CoordinationError(f"roster headings: {len(heads)} given for {len(starts)} boats")
        if int(self.seed) != self.seed or self.seed < 0:
            raise CoordinationError(f"roster seed must be a non-negative integer, got {self.seed!r}")
        object.__setattr__(self, "starts", starts)
        object.__setattr__(self, "headings", heads)
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def n(self) -> int:
        return len(self.starts)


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


class TeamModel:
    """The sequential full-information team of a roster on one shared belief (see the module docstring).

    Bookkeeping beside the belief: ``paths[j]`` (cell at each path index; None where unknown), ``pending[j]``
    (step -> cell of boat j's predicted, unconfirmed visits: its claims), ``claims`` (claims per cell),
    ``cleared`` (cells known visited). A cell is zero in the belief iff it is cleared or claimed (or was zero).
    """

    def __init__(
        self,
        grid: Grid,
        roster: Roster,
        kind: str,
        policies: list[Policy] | None = None,
        *,
        greedy: bool = False,
        lookahead: LookaheadConfig | None = None,
        horizon: int | None = None,
        rngs: list[np.random.Generator] | None = None,
        own: int | None = None,
        memo: dict | None = None,
    ) -> None:
        if kind not in KINDS:
            raise CoordinationError(f"model kind {kind!r} is not one of {KINDS}")
        k = roster.n
        if kind in ("policy", "lookahead") and (policies is None or len(policies) != k):
            raise CoordinationError(f"a {kind!r} team model needs one policy per boat ({k})")
        self.grid, self.roster, self.kind = grid, roster, kind
        self.memo = memo if kind == "lookahead" else None
        layout = policies[0].layout if policies else FeatureLayout()
        self.belief = Belief(grid, layout)
        self.prior = np.array(self.belief.values, copy=True)
        self.cleared = np.zeros(grid.shape, dtype=bool)
        self.claims = np.zeros(grid.shape, dtype=np.int32)
        self.steps = np.full(k, -1, dtype=np.int64)
        self.alive = np.ones(k, dtype=bool)
        self.cells = np.array(roster.starts, dtype=np.int64).reshape(k, 2)
        self.heads = np.array(roster.headings, dtype=np.int64)
        self.decisions = np.zeros(k, dtype=np.int64)
        self.paths: list[list[Cell | None]] = [[] for _ in range(k)]
        self.pending: list[dict[int, Cell]] = [{} for _ in range(k)]
        self._visited: list[set[Cell]] = [set() for _ in range(k)]
        self._zobrist = _zobrist(grid.shape) if self.memo is not None else None
        self.zkey = 0  # hash of the set of cells zeroed since the prior (with a memo only)
        self.lookahead = lookahead if lookahead is not None else LookaheadConfig()
        # the wall-clock cap is the executing boat's own: modelled teammates always run the full count
        exact = dataclasses.replace(self.lookahead, budget_ms=None)
        rngs = rngs if rngs is not None else [self.stream(j) for j in range(k)]
        labels = components(grid) if kind == "maxima" else None
        self.brains: list = []
        for j, start in enumerate(roster.starts):
            h = roster.headings[j]
            if kind == "policy":
                b = PolicyBrain(grid, j, start, rngs[j], policies[j], self.belief, h, greedy)  # type: ignore[index]
            elif kind == "greedy":
                action_set = policies[j].action_set if policies else "four"
                b = PolicyBrain(grid, j, start, rngs[j], GreedyPolicy(action_set), self.belief, h)
            elif kind == "lookahead":
                cfg = self.lookahead if j == own else exact
                b = LookaheadBrain(grid, j, start, rngs[j], policies[j], self.belief, h,  # type: ignore[index]
                                   config=cfg, team=self, horizon=horizon)
            else:
                assert labels is not None
                b = MaximaBrain(grid, j, start, labels == labels[start], values=self.belief._values)
            self.brains.append(b)

    @property
    def n(self) -> int:
        return self.roster.n

    def stream(self, j: int, decisions: int = 0) -> np.random.Generator:
        """Boat j's random stream after ``decisions`` decisions (PCG64 advances exactly one step per draw)."""
        rng = np.random.default_rng([self.roster.seed, int(j)])
        if decisions > 0 and self.draws_per_decision(j) > 0:
            rng.bit_generator.advance(decisions * self.draws_per_decision(j))
        return rng

    def draws_per_decision(self, j: int) -> int:
        if self.kind == "maxima":
            return 0
        if self.kind == "lookahead":
            return int(self.brains[j].draws_per_decision())
        return 1  # Policy.act / GreedyPolicy.act: one draw per call

    # --- the lookahead boats' view of their team ---------------------------------------------------------
    def team_state(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        active = self.alive & (self.steps >= 0)
        plans = [list(getattr(self.brains[j], "plan", [])) if j != index else [] for j in range(self.n)]
        width = max((len(p) for p in plans), default=0)
        arr = np.zeros((self.n, width, 2), dtype=np.int64)
        lens = np.zeros(self.n, dtype=np.int64)
        for j, p in enumerate(plans):
            if p:
                arr[j, : len(p)] = p
                lens[j] = len(p)
        return self.cells.copy(), self.heads.copy(), active, arr, lens, int(self.steps[index])

    # --- stepping --------------------------------------------------------------------------------------------
    def decide(self, j: int) -> tuple[Cell, int] | None:
        """Boat j's next move in the model (its brain's ``propose``; maxima boats see the others' targets)."""
        b = self.brains[j]
        if self.kind == "maxima":
            b.claims = {k: o.target for k, o in enumerate(self.brains)
                        if k != j and self.alive[k] and o.target is not None}
        self.decisions[j] += 1
        if self.memo is None:
            return b.propose()
        key = self._memo_key(j)
        hit = self.memo.get(key)
        if hit is None:
            move = b.propose()
            self.memo[key] = hit = (move, list(b.plan), b.rng.bit_generator.state)
        move, plan, state = hit
        b.plan = list(plan)
        b.rng.bit_generator.state = state
        return move

    def _memo_key(self, j: int) -> tuple:
        """Everything a lookahead decision of boat j depends on (the simulator's boats model each other, so
        the same decision comes up once per boat: computed once, replayed exactly)."""
        plans = tuple(tuple(getattr(b, "plan", ())) for b in self.brains)
        st = self.brains[j].rng.bit_generator.state["state"]
        return (j, self.zkey, self.cells.tobytes(), self.heads.tobytes(), (self.alive & (self.steps >= 0)).tobytes(),
                plans, st["state"], st["inc"], int(self.steps[j]), self.brains[j].cell)

    def _toggle(self, cells: list[Cell] | np.ndarray) -> None:
        if self._zobrist is not None:
            for r, c in cells:
                self.zkey ^= int(self._zobrist[r, c])

    def commit(self, j: int, cell: Cell, heading: int, *, predicted: bool) -> float:
        """Boat j is in ``cell`` at its next path index: a claim (``predicted``) or a fact. Returns the gain."""
        cell = (int(cell[0]), int(cell[1]))
        gained = self.belief.zero(cell)
        if gained > 0:
            self._toggle([cell])
        self.brains[j].sample(cell, heading)
        self.steps[j] += 1
        self.paths[j].append(cell)
        self._visited[j].add(cell)
        self.cells[j] = cell
        self.heads[j] = heading
        if not predicted:
            self.cleared[cell] = True
        elif not self.cleared[cell] and self.prior[cell] > 0:
            self.claims[cell] += 1
            self.pending[j][int(self.steps[j])] = cell
        return gained

    def stay(self, j: int) -> None:
        """Boat j had no valid move (or is held): one more path index in the same cell, nothing sampled."""
        self.steps[j] += 1
        self.paths[j].append((int(self.cells[j, 0]), int(self.cells[j, 1])))

    # --- corrections ---------------------------------------------------------------------------------------
    def fact(self, cell: Cell) -> None:
        """Somebody visited ``cell``: it stays zero whatever happens to the claims on it."""
        if self.grid.in_bounds(cell):
            self.cleared[cell] = True
            if self.belief.zero(cell) > 0:
                self._toggle([cell])

    def confirm(self, j: int, upto: int) -> None:
        """Boat j's predicted visits up to path index ``upto`` happened."""
        for s in [s for s in self.pending[j] if s <= upto]:
            cell = self.pending[j].pop(s)
            self.claims[cell] -= 1
            self.cleared[cell] = True

    def give_back(self, j: int) -> None:
        """Drop every unconfirmed claim of boat j; cells nobody else claims or visited get their value back."""
        back = []
        for cell in self.pending[j].values():
            self.claims[cell] -= 1
            if self.claims[cell] == 0 and not self.cleared[cell]:
                back.append(cell)
        self.pending[j].clear()
        if back:
            arr = np.array(back, dtype=np.int64)
            self.belief.restore(arr, self.prior[arr[:, 0], arr[:, 1]])
            self._toggle(arr.tolist())

    def reanchor(
        self, j: int, step: int, cell: Cell, heading: int, decisions: int | None, intents: tuple[Cell, ...] = (),
    ) -> None:
        """Boat j is at ``cell`` at path index ``step`` with ``decisions`` made: predict it from there.

        ``intents``: the cells it said it means to take next (a lookahead boat's plan), its incumbent from now.
        """
        cell = (int(cell[0]), int(cell[1]))
        b = self.brains[j]
        b.cell, b.heading = cell, int(heading)
        if decisions is not None and self.kind != "maxima":
            b.rng = self.stream(j, int(decisions))
            self.decisions[j] = int(decisions)
        if isinstance(b, MaximaBrain):
            b.target, b.plan = None, []
        if isinstance(b, LookaheadBrain):
            b.plan, b.samples = [(int(r), int(c)) for r, c in intents], step + 1
        path = self.paths[j][:step]
        path += [None] * (step - len(path))
        self.paths[j] = [*path, cell]
        self._visited[j] = {c for c in self.paths[j] if c is not None}
        self.steps[j] = step
        self.cells[j] = cell
        self.heads[j] = heading

    def visited(self, j: int) -> set[Cell]:
        """Cells on boat j's path in the model (predicted or reported)."""
        return self._visited[j]

    def rebase(self, grid: Grid, cleared: np.ndarray) -> None:
        """A new prior of the same geometry: keep what is known visited and what is claimed zero."""
        self.grid = grid
        self.belief = Belief(grid, self.belief.layout)
        self.prior = np.array(self.belief.values, copy=True)
        if len(cleared):
            self.cleared[cleared[:, 0], cleared[:, 1]] = True
        zero = np.argwhere(self.cleared | (self.claims > 0))
        self.belief.zero_many(zero)
        self.zkey = 0
        self._toggle(np.argwhere((self.belief.values == 0) & (self.prior > 0)).tolist())
        for b in self.brains:
            b.grid = grid
            if isinstance(b, MaximaBrain):
                b.values, b.target, b.plan = self.belief._values, None, []
            else:
                b.belief = self.belief
                if isinstance(b, LookaheadBrain):
                    b.plan = []


def _zobrist(shape: tuple[int, int]) -> np.ndarray:
    """Fixed random 64-bit codes per cell: the XOR over zeroed cells identifies a belief state."""
    return np.random.default_rng(0x20B2157).integers(0, 2**63, size=shape, dtype=np.int64)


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
