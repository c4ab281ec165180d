"""The team model of a fleet launched together: the roster every boat knows, and the team it predicts.

Why: boats that stand on the same cell with the same belief make the same choice, step after step, until chance
splits them ("shadowing"); the paper's broadcasts of visited cells come too late to stop it. But a fleet launched
from one dock knows its :class:`Roster` before the mission: every boat's index, start cell, heading, the seed and
θ. So every boat can compute, without a single message, what the *sequential full-information team* would do —
boats in index order, each deciding after seeing the lower-index boats' move of that step, each from its own
random stream ``default_rng([seed, j])`` — and execute its own part of it. If every boat does this, each boat's
model predicts its teammates exactly and the fleet *is* that sequential team, with zero communication.

:class:`TeamModel` is that sequential team on one shared belief (cells a modelled teammate visits are zeroed
for everybody at once: its predicted visits are *claimed*), with the operations that keep it true when the world
stops following the prediction: facts, confirmations, claims given back, a teammate re-anchored at a reported
state. Who drives it and when is ``core.coordination`` (the brains); tie-breaking between boats that share a start
is the index order of the sequential team: deterministic and free of communication.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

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
        self.lookahead = self.lookahead.for_fleet(k)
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

    def step_of(self, index: int) -> int:
        return int(self.steps[index])

    # --- stepping --------------------------------------------------------------------------------------------
    def decide(self, j: int) -> tuple[Cell, int] | None:
        """Boat j's next move in the model (its brain's ``propose``; maxima boats see the others' targets)."""
        b = self.brains[j]
        if self.kind == "maxima":
            b.claims = {k: o.target for k, o in enumerate(self.brains)
                        if k != j and self.alive[k] and o.target is not None}
        self.decisions[j] += 1
        if self.memo is None or b.keeps_plan():  # following its plan costs less than a memo key
            return b.propose()
        key = self._memo_key(j)
        hit = self.memo.get(key)
        if hit is None:
            move = b.propose()
            self.memo[key] = hit = (move, list(b.plan), b.rng.bit_generator.state, dict(b._expect))
        move, plan, state, expect = hit
        b.plan, b._expect = list(plan), dict(expect)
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
