"""LookaheadBrain: a policy boat that spends its decision time on θ rollouts from each valid move.

Why: a decision of the linear policy costs microseconds and a boat decides about once a second, so there is time
to *try* each move: from the state after the move, roll the whole team forward with θ for ``depth`` steps on the
boat's belief and score the move by the discounted team reward collected. The candidate with the best score wins
(ties: the incumbent, then the lowest action index). Rolling out the teammates too (from their believed
positions: the coordination model's, ``core.coordination``) is what keeps a team from chasing one hotspot: a move
towards the cells a teammate is about to take scores only what is left after it.

Determinism: the rollout uniforms of one decision are one fixed-size block drawn from the boat's own generator
(``default_rng([seed, index])``), so a seed fixes every decision and a teammate that models this boat (knowing
its seed and decision count) reproduces it. Anytime: with ``budget_ms`` the kernel runs chunk by chunk (the
incumbent and one rollout per move first) and stops when the wall-clock budget is spent (always after at least
one chunk); the block drawn is the same, so the generator stays in step, but a cut decision may differ from the
one a teammate predicts. :meth:`LookaheadBrain.refine` scores the rest of the table afterwards (the planner sends
the cut decision's waypoint first and re-targets if the full answer differs), so a mission can still follow the
decisions every teammate's model predicts. Simulations and tests use the fixed count (``budget_ms=None``).

Fleets (``LookaheadConfig.replan`` / ``mates``, sized by ``for_fleet``): between full tables a boat follows its
incumbent plan (:meth:`LookaheadBrain.keeps_plan`, a pure function of its model state, so modelled teammates
take the same branch), and far teammates follow their plans in the rollouts without θ tails.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from ..grid import Cell, Grid
from ..online import PolicyBrain
from ..policy import Policy
from .candidates import CandidateTable
from .config import LookaheadConfig
from .kernels import adjacent_move, evaluate_candidates


class TeamView(Protocol):
    """What a lookahead boat knows of its team right now (the coordination model's belief of it)."""

    def team_state(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """(cells (K, 2), headings (K,), active (K,) bool, plans (K, L, 2), plan lengths (K,), path index of
        ``index``'s last cell). Plans hold each teammate's next cells from its current step on."""
        ...

    def step_of(self, index: int) -> int:
        """Path index of boat ``index``'s last cell."""
        ...


class LookaheadBrain(PolicyBrain):
    """A policy boat that picks its move by θ rollouts (module docstring); the same belief rules as PolicyBrain.

    The best candidate's first move is taken and its continuation becomes the incumbent plan — a "fortified"
    rollout: the plan can only be replaced by a better-scoring one, never silently dropped, and the branches
    search around it. ``team`` gives the teammates' believed positions and plans (None: the boat plans
    alone); ``horizon`` clips rollouts at the end of the mission.
    """

    def __init__(
        self,
        *seat: Any,
        config: LookaheadConfig | None = None,
        team: TeamView | None = None,
        horizon: int | None = None,
    ) -> None:
        """``seat``: PolicyBrain's (grid, index, start, rng, policy, belief, heading); θ sampling never enters."""
        super().__init__(*seat)
        grid, policy = self.grid, self.policy
        assert isinstance(policy, Policy), "a lookahead boat rolls θ out: it needs a Policy"
        self.config = cfg = config if config is not None else LookaheadConfig()
        self.team = team
        self.horizon = horizon
        self.samples = 0  # own samples (path index + 1) when planning alone
        self.plan: list[Cell] = []  # incumbent: the next cells from the current one on
        self.last_scores: np.ndarray | None = None  # per candidate, for inspection
        # decisions the wall-clock budget cut short: each may differ from what teammates predict of this boat,
        # so a mission that differs from the core's shows here why (status, /diagnostics, report)
        self.decisions_cut = 0
        self._table = CandidateTable(cfg, policy.n_actions, grid.shape)
        self._feats = np.empty(policy.layout.n_features())
        self._logs: tuple[np.ndarray, ...] = (np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0))
        self._expect: dict[Cell, float] = {}  # belief value of each planned cell when planned (replan > 1)
        self._pending: tuple | None = None  # a table the budget cut: (arrays, candidates scored), for refine()
        self.clock: Callable[[], float] = time.perf_counter  # seconds; injectable (a test forces cuts with it)

    def draws_per_decision(self) -> int:
        return self.config.draws(self.policy.n_actions)

    def sample(self, cell: Cell, heading: int) -> float:
        self._pending = None  # the belief changes: a cut table can no longer be finished
        self.samples += 1
        if self.plan and self.plan[0] == cell:
            self.plan = self.plan[1:]
        elif self.samples > 1:
            self.plan = []  # moved somewhere the plan did not say: plan afresh
        return super().sample(cell, heading)

    def rebase(self, grid: Grid, cleared: np.ndarray) -> None:
        super().rebase(grid, cleared)
        self.plan, self._pending = [], None

    def _team(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        if self.team is not None:
            return self.team.team_state(self.index)
        cells = np.array([self.cell], dtype=np.int64)
        heads = np.array([self.heading], dtype=np.int64)
        return (cells, heads, np.ones(1, np.bool_), np.zeros((1, 0, 2), np.int64), np.zeros(1, np.int64),
                self.samples - 1)

    def keeps_plan(self) -> bool:
        """True when this decision follows the incumbent plan instead of scoring a table (``config.replan``).

        A pure function of the boat's state in its team model (step, plan, belief), so a teammate modelling
        this boat takes the same branch.
        """
        period = int(self.config.replan or 1)
        if period <= 1 or not self.plan:
            return False
        step = int(self.team.step_of(self.index)) if self.team is not None else self.samples - 1
        if (step + 1 + self.index) % period == 0:
            return False
        values = self.belief._values
        for cell in self.plan[:period]:  # somebody took a cell this plan counted on: plan afresh
            if values[cell] < self._expect.get(cell, 0.0):
                return False
        first = self.plan[0]
        pol = self.policy
        return adjacent_move(pol.action_set_code, self.cell[0], self.cell[1], pol._heading(self.heading), first[0],
                             first[1], self.belief._nav) >= 0

    def propose(self) -> tuple[Cell, int] | None:
        pol = self.policy
        self._pending = None
        if self.keeps_plan():
            self.rng.bit_generator.advance(self.draws_per_decision())  # the block a full decision draws
            first = self.plan[0]
            d = adjacent_move(pol.action_set_code, self.cell[0], self.cell[1], pol._heading(self.heading), first[0],
                              first[1], self.belief._nav)
            return first, int(d)
        args = self._prepare()
        n, budget = self._table.n, self.config.budget_ms
        t0 = self.clock()
        done = 0
        while done < n:  # chunks: incumbent and one rollout per move first, then branches, targets, sampled
            nxt = n if budget is None else min(n, done + (self._table.o_branch if done == 0 else pol.n_actions))
            self._score(args, done, nxt)
            done = nxt
            if budget is not None and 1000.0 * (self.clock() - t0) >= budget:
                break
        if done < n:
            self.decisions_cut += 1
            self._pending = (args, done)
        return self._choose(args, done)

    def refine(self) -> tuple[Cell, int] | None:
        """Score the rest of a table the wall-clock budget cut; the full table's move (None: nothing was cut).

        Why: a cut decision may differ from the one teammates predict of this boat (they score the full
        table). A planner sends the cut decision's waypoint first, then calls this before anything else
        changes the belief, and re-targets when the full answer differs: the mission then follows the
        decision every model predicts, for the price of a late waypoint.
        """
        if self._pending is None:
            return None
        args, done = self._pending
        self._pending = None
        self._score(args, done, self._table.n)
        return self._choose(args, self._table.n)

    def _prepare(self) -> tuple:
        """This decision's arrays: team state, uniforms (the fixed block), candidate table, depth, tail."""
        cfg, pol, b, tab = self.config, self.policy, self.belief, self._table
        cells, heads, active, plans, plan_len, step = self._team()
        me = self.index if self.team is not None else 0
        active = active.astype(np.int8)  # 1: rolled out with θ after its plan
        if cfg.mates and int(np.count_nonzero(active)) > cfg.mates + 1:
            active[~_nearest(cells, active > 0, me, self.cell, int(cfg.mates)) & (active > 0)] = 2  # plan only
        na = pol.n_actions
        uni = self.rng.random((na * cfg.rollouts, cfg.depth + 1))
        pick = self.rng.random((cfg.branches, 2))
        depth = cfg.depth
        if self.horizon is not None:
            depth = max(0, min(depth, int(self.horizon) - (step + 1)))
        cells[me] = self.cell
        heads[me] = pol._heading(self.heading)
        own = np.array(self.plan[: depth + 1], dtype=np.int64).reshape(-1, 2)
        lens = plan_len.copy()
        lens[me] = 0
        tab.fill(own, pick, b, self.cell, pol.action_set_code == 1, depth, float(cfg.gamma))
        g = float(cfg.gamma)  # discounted number of mission steps after the rollout's end
        if self.horizon is None:
            steps_left = 1.0 / (1.0 - g) if g < 1.0 else 0.0
        else:
            left = max(0, int(self.horizon) - (step + 1) - depth)
            steps_left = (1.0 - g**left) / (1.0 - g) if g < 1.0 else float(left)
        return cells, heads, active, plans, lens, me, depth, uni, float(cfg.terminal) * steps_left

    def _score(self, args: tuple, lo: int, hi: int) -> None:
        """Score candidates ``lo:hi`` of the table into ``table.scores`` (and their own cells into ``traj``)."""
        cells, heads, active, plans, lens, me, depth, uni, tail = args
        pol, b, tab = self.policy, self.belief, self._table
        evaluate_candidates(
            b._prior_sat, b._nav_sat, b._fen, b._values, b._nav, pol.layout.levels, pol.layout.groups, b.scale,
            pol._theta2d, pol.perm, pol.action_set_code, pol.shared, cells, heads, active, plans, lens, me,
            depth, tab.plans[lo:hi], tab.plan_len[lo:hi], tab.prefix[lo:hi], tab.action[lo:hi],
            tab.row[lo:hi], uni, float(self.config.gamma), self._feats,
            *self._undo_log((depth + 1) * len(cells) + 1, b._fen.shape),
            tail, tab.window, tab.traj[lo:hi], tab.scores[lo:hi],
        )

    def _choose(self, args: tuple, done: int) -> tuple[Cell, int] | None:
        """The best of the first ``done`` candidates: its first move, and its continuation as the plan."""
        depth, heads, me = args[6], args[1], args[5]
        pol, b, tab = self.policy, self.belief, self._table
        scores = tab.scores[:done]
        self.last_scores = scores.copy()
        if not np.isfinite(scores).any():
            self.plan = []
            return None
        best = int(np.argmax(scores))  # first maximum: the incumbent, then the lowest action, wins ties
        self.plan = [(int(r), int(c)) for r, c in tab.traj[best, : depth + 1]]  # sample() pops the first
        if int(self.config.replan or 1) > 1:
            self._expect = {cell: float(b._values[cell]) for cell in self.plan}
        first = self.plan[0]
        d = int(adjacent_move(pol.action_set_code, self.cell[0], self.cell[1], int(heads[me]), first[0], first[1],
                              b._nav))
        return first, d

    def _undo_log(self, cap: int, fen_shape: tuple[int, ...]) -> tuple[np.ndarray, ...]:
        """Undo logs of one rollout: the cells it zeroes (at most one per boat and step) and the Fenwick
        entries they change (at most log2(H+1) * log2(W+1) each)."""
        if len(self._logs[2]) < cap:
            per = int(fen_shape[0]).bit_length() * int(fen_shape[1]).bit_length()
            self._logs = (np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap),
                          np.empty(cap * per, np.int64), np.empty(cap * per, np.int64), np.empty(cap * per))
        return self._logs


def _nearest(cells: np.ndarray, active: np.ndarray, me: int, here: Cell, mates: int) -> np.ndarray:
    """``active`` with only boat ``me`` and its ``mates`` nearest active teammates (Chebyshev cells; ties: lower
    index) left on (the others follow their plans, then hold: far away, their θ tails matter least)."""
    d = np.maximum(np.abs(cells[:, 0] - here[0]), np.abs(cells[:, 1] - here[1]))
    order = [j for j in np.lexsort((np.arange(len(d)), d)) if active[j] and j != me]
    out = np.zeros_like(active)
    out[me] = active[me]
    out[np.array(order[:mates], dtype=np.int64)] = True
    return out
