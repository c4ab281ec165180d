"""One boat's mission: start, decide, sample, hear, broadcast, resume, status — the one copy of that logic.

Why here, in the pure core: the team simulator (``core.team.simulate_team``) and the ROS planner node drive the
*same* :class:`BoatMission`, so a ROS mission reproduces the simulation by construction. The driver owns time and
transport only:

- the simulator calls ``start`` at t = 0, then each step ``decide`` and ``sample``; at broadcast instants it gates
  every boat's ``broadcast(t)`` through its channel and hands each boat its inbox with ``hear_all``;
- the planner node calls ``start`` at the first pose in a navigable cell, ``decide`` to get the next waypoint,
  ``sample`` when a pose satisfies ``reached``, ``broadcast`` after each sample and ``hear`` for each message
  from ``visits_in``; with a journal attached every sample, heard message and broadcast is on disk (fsync)
  before the mission acts on it, and ``resume`` rebuilds the mission from it after a crash.

Broadcast schedule: instants are the steps t > 0 with t % k == 0 (k = ``comm_period``); a boat with new cells (or
extras) says one message there, the next ``seq``; one stopped between a sample and its broadcast (a crash) says
it at its next chance (the rule: "an instant passed since the last broadcast").

What a broadcast carries: by default the cells sampled since the last one (an *increment*: the paper's scheme).
With ``cumulative`` (a real radio, ``docs/DEPLOY.md`` section 4) all of the boat's own distinct cells (``max_cells``:
beyond, the newest half and a round-robin page of the older) and its position, so a lost message is repaired by the
next; receivers keep only new cells. Without loss the decisions are an incremental team's (``test_mission``).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .adaptive import message_observations
from .brains import MethodOptions, make_brain
from .comms import VisitMessage, encode_visits
from .features import Belief
from .grid import Cell, Grid
from .journal import Journal, JournalState, journal_events, message_bytes, read_journal
from .online import PolicyBrain
from .policy import Policy
from .team_model import Roster

MAX_CELLS = 800  # cells per cumulative broadcast: ~1-1.4 bytes each, so a message stays one 1400-byte datagram


class MissionError(ValueError):
    """A mission cannot go on as asked (a journal of another map, a cell outside the map); names the cause."""


class Brain(Protocol):
    """What decides a boat's moves (``core.online``); see that module for the contract."""

    index: int
    cell: Cell
    heading: int
    rng: np.random.Generator | None

    def propose(self) -> tuple[Cell, int] | None: ...

    def sample(self, cell: Cell, heading: int) -> float: ...

    def hear_all(self, cells: np.ndarray, msgs: list[VisitMessage]) -> None: ...

    def extras(self) -> dict: ...

    def at_broadcast_instant(self) -> None: ...

    def rebase(self, grid: Grid, cleared: np.ndarray) -> None: ...


@dataclass
class Heard:
    """What one received message did: its fresh cells (new to this boat) or why it was ignored."""

    fresh: list[Cell] = field(default_factory=list)
    ignored: str = ""  # "own", "duplicate", "unknown sender": the whole message was dropped
    bad: list[Cell] = field(default_factory=list)  # cells outside the map or not navigable (dropped)


class BoatMission:
    """One boat's mission state around its brain; see the module docstring for who drives it how.

    ``keep_heard``: remember which cells were heard (journal, status, a new prior that must not resurrect them).
    The simulator switches it off: its beliefs are the same without the bookkeeping, which for 100-boat teams
    costs more than the decisions. ``n_boats`` > 0 refuses messages from boat indices outside the fleet.
    ``cumulative`` / ``max_cells``: what a broadcast carries (module docstring). ``wall_clock``: the boat's
    UTC clock, stamped on every journaled sample (``wall``) for a merge of the boats' own records.
    """

    def __init__(self, grid: Grid, brain: Brain, *, comm_period: int = 10, horizon: int | None = None,
                 n_boats: int = 0, gossip: bool = False, keep_heard: bool = True, arrival_radius: float = 1.0,
                 cumulative: bool = False, max_cells: int = MAX_CELLS,
                 wall_clock: Callable[[], float] = time.time) -> None:
        self.grid = grid
        self.brain = brain
        self.index = int(brain.index)
        self.comm_period = int(comm_period)
        self.horizon = horizon
        self.n_boats = int(n_boats)
        self.gossip = gossip
        self.keep_heard = keep_heard
        self.arrival_radius = float(arrival_radius)
        self.cumulative = bool(cumulative)
        if int(max_cells) < 2:
            raise MissionError(f"max_cells must be >= 2, got {max_cells!r}")
        self.max_cells = int(max_cells)
        self.wall_clock = wall_clock  # UTC epoch seconds of this boat's clock (the journal's ``wall``)
        self.journal: Journal | None = None
        self.visited: list[Cell] = []
        self.stamps: list[float] = []  # time of each sample (ROS seconds in the node, the step in the simulator)
        self.gains: list[float] = []  # what each sample collected from the belief
        self.values: list[float | None] = []  # the boat's measurement current at each sample (None: no sensor)
        self.heard: list[Cell] = []  # in the order first heard (keep_heard)
        self._heard_set: set[Cell] = set()
        self._heard_msgs: set[tuple[int, int]] = set()
        self._unjournaled: list[tuple[int, int, list[Cell], list, bytes]] = []  # heard before a journal existed
        self._replayed: set[Cell] = set()  # heard cells a resume heard again with their message (not as facts)
        self.resumed_messages: list[VisitMessage] = []  # the teammates' messages a resume heard again
        self.outbox: list[Cell] = []
        self._outvals: dict[Cell, float] = {}  # values of outbox (and forwarded) cells, for brains that share them
        self._forward: list[Cell] = []  # gossip: heard cells to pass on
        self._sent: set[Cell] = set()  # gossip: cells already passed on
        self.seq = 0
        self.last_broadcast_t = 0  # step index of the last broadcast instant used (0: none yet)
        self.last_instant = 0  # step index of the last broadcast instant synced (at_broadcast_instant; 0: none)
        self.decisions = 0
        self.decision_ms = DecisionTimes()
        self.target: Cell | None = None
        self.target_heading = int(brain.heading)
        self.state = "running"
        self.reason = ""

    @classmethod
    def with_policy(
        cls, grid: Grid, index: int, policy: Policy, seed: int, *, heading: int = 0, greedy: bool = False,
        **options: Any,
    ) -> BoatMission:
        """The paper's boat: ``policy`` on its own belief, drawing from ``default_rng([seed, index])``.

        The start cell comes with :meth:`start`.
        """
        rng = np.random.default_rng([int(seed), int(index)])
        brain = PolicyBrain(grid, index, (0, 0), rng, policy, Belief(grid, policy.layout), heading, greedy)
        return cls(grid, brain, **options)

    @classmethod
    def with_method(
        cls, method: str, grid: Grid, index: int, roster: Roster, policy: Policy | None,
        method_options: MethodOptions | None = None, **options: Any,
    ) -> BoatMission:
        """Boat ``index`` of a fleet running ``method`` (``core.brains``): the same factory as the simulator.

        ``roster``: every boat's start cell and heading and the fleet seed (coordinated methods model the whole
        team from it; the others only use their own entry). The start cell still comes with :meth:`start`.
        """
        return cls(grid, make_brain(method, grid, index, roster, policy, method_options), **options)

    def configure(self, *, comm_period: int, horizon: int | None, n_boats: int, arrival_radius: float,
                  cumulative: bool | None = None) -> None:
        """Settings a running mission may change (the planner's run-time parameters)."""
        self.comm_period, self.horizon = int(comm_period), horizon
        self.n_boats, self.arrival_radius = int(n_boats), float(arrival_radius)
        if cumulative is not None:
            self.cumulative = bool(cumulative)

    # --- the boat's own samples ------------------------------------------------------------------------
    @property
    def cell(self) -> Cell:
        return self.brain.cell

    @property
    def heading(self) -> int:
        return self.brain.heading

    @property
    def started(self) -> bool:
        return bool(self.visited)

    @property
    def step_index(self) -> int:
        """Path index of the last sample (the start cell is 0)."""
        return len(self.visited) - 1

    def start(self, cell: Cell, t: float = 0.0, value: float | None = None) -> float:
        """Sample the start cell (path index 0)."""
        cell = (int(cell[0]), int(cell[1]))
        if not self.grid.is_navigable(cell):
            raise MissionError(f"start cell {cell} is not navigable")
        return self.sample(cell, t, self.brain.heading, value)

    def decide(self) -> Cell | None:
        """Choose the next cell (it becomes ``target``); None when the boat has no valid move and stays."""
        t0 = time.perf_counter()
        move = self.brain.propose()
        self.decision_ms.add(1000.0 * (time.perf_counter() - t0))
        self.decisions += 1
        if move is None:
            self.target = None
            return None
        self.target, self.target_heading = move
        return self.target

    def reached(self, x: float, y: float, autopilot_arrived: bool = False) -> bool:
        """A pose at (x, y) map metres completes the target: inside its cell, and either within
        ``arrival_radius`` of its centre or the autopilot said it arrived at it.

        Why both: an autopilot declares arrival within its own WP_RADIUS (or once past the finish line) and then
        loiters, possibly farther from the centre than the planner's radius; a sample must not wait for a pose
        the autopilot will never reach.
        """
        if self.target is None or self.grid.cell_at(x, y) != self.target:
            return False
        tx, ty = self.grid.cell_center(self.target)
        return autopilot_arrived or math.hypot(x - tx, y - ty) <= self.arrival_radius

    def sample(
        self, cell: Cell | None = None, t: float = 0.0, heading: int | None = None, value: float | None = None
    ) -> float:
        """The boat is in ``cell`` (default: the target): collect it, queue it for broadcast, journal it.

        ``value``: what the boat's sensor measured there: recorded with the sample, and given to a brain that
        learns from measurements (``core.adaptive``: its ``measure``), which also puts it in the broadcasts.
        """
        if cell is None:
            if self.target is None:
                raise MissionError("sample() without a cell needs a target")
            cell, heading = self.target, self.target_heading
        cell = (int(cell[0]), int(cell[1]))
        gained = self.brain.sample(cell, self.target_heading if heading is None else int(heading))
        self.target = None
        self.visited.append(cell)
        self.stamps.append(float(t))
        self.gains.append(gained)
        self.values.append(None if value is None else float(value))
        self.outbox.append(cell)
        if value is not None:
            self._measured(cell, float(value))
        if self.journal is not None:
            rng = self.brain.rng
            self.journal.record_sample(
                cell, t, t - self.stamps[0], self.decisions, self.brain.heading,
                rng.bit_generator.state if rng is not None else None, gained, value, self.wall_clock(),
            )
        return gained

    def measure(self, t: float, value: float, timeout: float) -> bool:
        """A sensor reading at time ``t``: it is the last sample's value if that sample has none yet and the
        reading is its first one (taken at or after the sample, within ``timeout`` s). Journaled."""
        if not self.values or self.values[-1] is not None or not 0.0 <= t - self.stamps[-1] <= timeout:
            return False
        self.values[-1] = float(value)
        if self.journal is not None:
            self.journal.record_value(len(self.values) - 1, value)
        cell = self.visited[-1]
        if cell not in self.outbox:  # already broadcast without its value: the value goes out with the next one
            self.outbox.append(cell)
        self._measured(cell, float(value))
        return True

    @property
    def shares_values(self) -> bool:
        """Whether the brain learns from measurements (its broadcasts then carry values: wire version 3)."""
        return hasattr(self.brain, "measure")

    def _measured(self, cell: Cell, value: float) -> None:
        if self.shares_values:
            self._outvals[cell] = value
            self.brain.measure(cell, value)

    def end_reason(self, now: float | None = None, time_budget: float = 0.0) -> str:
        """Why the mission is over ('' while it is not): the horizon, or the time budget since the start."""
        if self.horizon is not None and len(self.visited) >= self.horizon + 1:
            return "horizon reached"
        if time_budget > 0 and now is not None and self.stamps and now - self.stamps[0] >= time_budget:
            return f"time budget {time_budget:g} s reached"
        return ""

    def finish(self, reason: str, state: str = "done") -> None:
        self.state, self.reason, self.target = state, reason, None

    # --- communication ----------------------------------------------------------------------------------
    def broadcast_due(self, t: int) -> bool:
        """A broadcast instant passed since the last one this boat used (see the module docstring)."""
        k = self.comm_period
        return k > 0 and t > 0 and t // k > self.last_broadcast_t // k

    def broadcast(self, t: int | None = None) -> bytes | None:
        """This boat's message for the instant at step ``t`` (default: its last sample), or None.

        None when no instant is due or the boat has nothing to say. The message is journaled as sent, so call
        this only when it will be published.
        """
        t = self.step_index if t is None else int(t)
        if not self.broadcast_due(t):
            return None
        self.last_broadcast_t = t
        own = self._own_cells() if self.cumulative else []
        cells = own or list(dict.fromkeys(self.outbox))
        if self.gossip:  # heard cells passed on once each (cumulative: after the boat's own, which always go)
            passed = [c for c in dict.fromkeys((self.outbox if not own else []) + self._forward) if c not in self._sent]
            cells = list(dict.fromkeys(own + passed))
            self._sent.update(passed)
            self._forward.clear()
        self.outbox.clear()
        extra = self.brain.extras()
        if self.cumulative and self.visited:
            extra.setdefault("position", self.cell)  # a rehearsal's range gate reads it (nodes/boat_radio.py)
        if not cells and not extra:
            return None
        if self.shares_values:
            mine = {c: v for c, v in zip(self.visited, self.values, strict=True) if v is not None} if own else {}
            extra = {**extra, "values": [mine.get(c, self._outvals.get(c)) for c in cells],
                     "value_exponent": self.brain.exponent}
            self._outvals.clear()
        data = encode_visits(self.index, self.seq, cells, **extra)
        if self.journal is not None:
            self.journal.record_broadcast(self.seq, t)
        self.seq += 1
        return data

    def _own_cells(self) -> list[Cell]:
        """A cumulative broadcast's cells: every own cell, or the newest half and page ``seq % pages`` of the rest."""
        own = list(dict.fromkeys(self.visited))
        if len(own) <= self.max_cells:
            return own
        recent = self.max_cells // 2
        older, size = own[:-recent], self.max_cells - recent
        page = self.seq % -(-len(older) // size)
        return older[page * size:(page + 1) * size] + own[-recent:]

    def drop_outbox(self) -> int:
        """The boat failed: its unsent visits are lost. Returns how many distinct cells were dropped."""
        n = len(dict.fromkeys(self.outbox + self._forward))
        self.outbox.clear()
        self._forward.clear()
        self._outvals.clear()
        return n

    def hear(self, msg: VisitMessage) -> Heard:
        """One teammate message (ROS: as it arrives)."""
        result = self._screen(msg)
        if not result.ignored:
            cells = np.array(result.fresh, dtype=np.int64).reshape(-1, 2)
            self.brain.hear_all(cells, [msg])
            if self.gossip:
                self._pass_on(msg)
        return result

    def hear_all(self, msgs: Sequence[VisitMessage]) -> None:
        """Every message of one broadcast instant (the simulator): one belief update for all of them."""
        kept = [m for m in msgs if self._accept(m)]
        if not kept:
            return
        if self.keep_heard:
            cells = [c for m in kept for c in self._take(m).fresh]
            arr = np.array(cells, dtype=np.int64).reshape(-1, 2)
        else:
            arr = kept[0].cells_array if len(kept) == 1 else np.concatenate([m.cells_array for m in kept])
        self.brain.hear_all(arr, kept)
        if self.gossip:
            for m in kept:
                self._pass_on(m)

    def _pass_on(self, msg: VisitMessage) -> None:
        """Gossip: the message's cells (and their values) go out again with this boat's next broadcast."""
        self._forward.extend(msg.cells)
        if self.shares_values:
            for r, c, v in message_observations(msg):
                self._outvals.setdefault((r, c), v)

    def at_broadcast_instant(self) -> None:
        """After the messages of a broadcast instant: adaptive brains sync their posterior now (journaled)."""
        self.brain.at_broadcast_instant()
        self.last_instant = max(self.step_index, 0)
        if self.journal is not None and self.shares_values:
            self.journal.record_instant(self.step_index)

    def _accept(self, msg: VisitMessage) -> bool:
        return self._why_ignored(msg) == ""

    def _why_ignored(self, msg: VisitMessage) -> str:
        if msg.sender == self.index:
            return "own"
        if self.n_boats > 0 and msg.sender >= self.n_boats:
            return "unknown sender"
        key = (msg.sender, msg.seq)
        if key in self._heard_msgs:
            return "duplicate"
        self._heard_msgs.add(key)
        return ""

    def _screen(self, msg: VisitMessage) -> Heard:
        why = self._why_ignored(msg)
        return Heard(ignored=why) if why else self._take(msg)

    def _take(self, msg: VisitMessage) -> Heard:
        """Keep the message's valid cells new to this boat; journal them."""
        out = Heard()
        obs = [o for o in message_observations(msg) if self.grid.is_navigable((o[0], o[1]))]
        for cell in msg.cells:
            if not self.grid.is_navigable(cell):
                out.bad.append(cell)
            elif cell not in self._heard_set:
                self._heard_set.add(cell)
                self.heard.append(cell)
                out.fresh.append(cell)
        if out.fresh or obs or msg.step is not None:  # a report (v2+) is news to a team model even without cells
            if self.journal is not None:
                self.journal.record_heard(msg.sender, msg.seq, out.fresh, obs, message_bytes(msg))
            else:
                self._unjournaled.append((msg.sender, msg.seq, out.fresh, obs, message_bytes(msg)))
        return out

    # --- journal and resume ---------------------------------------------------------------------------
    def resume_journal(self, path: str, header: dict[str, Any]) -> bool:
        """Resume the journal at ``path`` if it holds samples (True); else leave it for :meth:`open_journal`.

        Raises JournalError (another mission's journal, corrupt) or MissionError (cells not in this map).
        """
        state, _ = read_journal(path)
        if state is None or not state.samples:
            return False  # nothing committed yet: the mission starts normally
        journal, state = Journal.open(path, header)
        self.resume(journal, state)
        return True

    def open_journal(self, path: str, header: dict[str, Any]) -> None:
        """Create the journal (or take over one holding only heard cells) and write to it from now on."""
        journal, state = Journal.open(path, header)
        self.attach_journal(journal, state)

    def attach_journal(self, journal: Journal, state: JournalState | None = None) -> None:
        """Write to ``journal`` from now on: first what was heard before it existed (and restore what it held)."""
        self.journal = journal
        if state is not None:
            self._restore_heard(state)
        for sender, seq, cells, obs, data in self._unjournaled:
            journal.record_heard(sender, seq, cells, obs, data)
        self._unjournaled.clear()

    def resume(self, journal: Journal, state: JournalState) -> None:
        """Continue the journaled mission: same visited list, heard cells, decisions and RNG state."""
        for rec in state.samples:
            if not self.grid.is_navigable(rec.cell):
                raise MissionError(f"{journal.path}: journaled cell {rec.cell} is not navigable in this scoremap")
        last = state.samples[-1]
        rng = self.brain.rng
        if rng is not None and last.rng is None:
            raise MissionError(f"{journal.path}: last sample record has no RNG state")
        first_seen: set[Cell] = set()
        # the brain takes its samples and hears its teammates' messages again in the order they happened (an adaptive
        # brain with its measurements and instants in between), so that a team model predicts its teammates from the
        # same reports and on the same belief as it did then (journal_events)
        events = journal_events(state, self.grid)
        replays = hasattr(self.brain, "replay")
        if replays:
            self.brain.replay(events)
        else:
            for ev in events:
                if ev[0] == "step":
                    self.brain.sample(ev[1], ev[2])
                elif ev[0] == "message":
                    self.brain.hear_all(ev[2], [ev[1]])
        self._replayed = {(int(r), int(c)) for ev in events if ev[0] == "message" for r, c in ev[2]}
        self.resumed_messages = [ev[1] for ev in events if ev[0] == "message"]  # what was heard, in order
        for rec in state.samples:
            # what each sample collected (heard cells paid 0); older journals lack it
            gained = rec.gained if rec.gained is not None else (
                float(self.grid.scores[rec.cell]) if rec.cell not in first_seen else 0.0)
            first_seen.add(rec.cell)
            self.visited.append(rec.cell)
            self.stamps.append(rec.t)
            self.gains.append(gained)
            self.values.append(rec.value)
        self.decisions = last.decisions
        if hasattr(self.brain, "decisions"):  # brains that count their own (coordinated: teammates replay it)
            self.brain.decisions = last.decisions
        self.target, self.target_heading = None, last.heading
        if rng is not None:
            rng.bit_generator.state = last.rng
        # visits not yet published go out with the next broadcast; receivers drop a (sender, seq) they have
        self.seq = state.broadcasts
        self.last_broadcast_t = state.last_broadcast_t(self.comm_period)
        self.outbox = list(self.visited[self.last_broadcast_t + 1 if self.seq > 0 else 0:])
        self.attach_journal(journal, state)
        self.last_instant = max((int(ev[1]) for ev in state.events if ev[0] == "instant"), default=0)
        if replays:  # an adaptive brain: the values of visits not yet sent go out with them
            for i in range(self.last_broadcast_t + 1 if self.seq > 0 else 0, len(self.visited)):
                if self.values[i] is not None:
                    self._outvals[self.visited[i]] = float(self.values[i])  # type: ignore[arg-type]

    def _restore_heard(self, state: JournalState) -> None:
        """Take the journal's heard cells and message keys back (zeroed in the belief): never forget a teammate."""
        new = [c for c in state.heard if self.grid.in_bounds(c) and c not in self._heard_set]
        self._heard_set.update(new)
        self.heard.extend(new)
        facts = [c for c in new if c not in self._replayed]  # journals without the messages: the cells as facts
        if facts:
            self.brain.hear_all(np.array(facts, dtype=np.int64).reshape(-1, 2), [])
        self._heard_msgs |= state.heard_msgs

    def journal_header(self, seed: int, policy: Policy | None, greedy: bool, name: str) -> dict[str, Any]:
        """The identity a resumed journal must match (boat, seed, map shape, θ)."""
        return {
            "boat": self.index,
            "seed": int(seed),
            "grid_shape": list(self.grid.shape),
            "theta_hash": policy_hash(policy) if policy is not None else "",
            "greedy": bool(greedy),
            "name": name,
        }

    # --- a new prior ----------------------------------------------------------------------------------
    def rebase(self, grid: Grid) -> None:
        """A new prior of the same geometry: never resurrect what was sampled or heard."""
        self.grid = grid
        cleared = [c for c in (*self.visited, *self.heard) if grid.in_bounds(c)]
        self.brain.rebase(grid, np.array(cleared, dtype=np.int64).reshape(-1, 2))

    # --- status ---------------------------------------------------------------------------------------
    def status(self, gamma: float, now: float | None = None) -> dict[str, Any]:
        """The mission part of the planner's status message (docs/ARCHITECTURE.md lists the keys)."""
        t0 = self.stamps[0] if self.stamps else None
        waypoint = self.target if self.target is not None else (self.visited[-1] if self.visited else None)
        return {
            "boat": self.index,
            "state": self.state,
            "reason": self.reason,
            "samples": len(self.visited),
            "visited_count": len(set(self.visited)),
            "horizon": self.horizon,
            "waypoint": list(waypoint) if waypoint is not None else None,
            "mission_time": (now - t0) if (t0 is not None and now is not None) else 0.0,
            "visited": [list(c) for c in self.visited],
            "sampled_at": [s - t0 for s in self.stamps] if t0 is not None else [],
            "heard": len(self.heard),
            "decisions": self.decisions,
            "decisions_cut": int(getattr(self.brain, "decisions_cut", 0)),  # lookahead only: cut by the budget
            "corrections": int(getattr(self.brain, "corrections", 0)),  # coordinated: reports that broke the model
            "declared_down": len(getattr(self.brain, "declared", ())),  # coordinated: teammates declared failed
            "collected": float(sum(self.gains)),
            "discounted_collected": float(sum(v * gamma**i for i, v in enumerate(self.gains))),
            "values": list(self.values),
            "messages_sent": self.seq,
            "decision_ms": self.decision_ms.summary(),
        }


@dataclass
class DecisionTimes:
    """Running latency figures of a boat's decisions, in milliseconds (constant memory over long missions)."""

    last: float | None = None
    total: float = 0.0
    max: float | None = None
    count: int = 0

    def add(self, ms: float) -> None:
        self.last, self.total, self.count = ms, self.total + ms, self.count + 1
        self.max = ms if self.max is None else max(self.max, ms)

    def summary(self) -> dict[str, float | None]:
        return {"last": self.last, "mean": self.total / self.count if self.count else None, "max": self.max}


def policy_hash(policy: Policy) -> str:
    """Identity of a policy (layout, action set, parametrisation, exact θ) for the journal header."""
    h = hashlib.sha256()
    h.update(json.dumps(
        [policy.layout.to_dict(), policy.action_set, policy.parametrization], sort_keys=True
    ).encode())
    h.update(np.ascontiguousarray(policy.theta, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


def warm_up(policy: Policy) -> None:
    """Compile / load the numba kernels before a mission so that the first decision is not seconds late."""
    grid = Grid(np.ones((4, 4)))
    policy.act(Belief(grid, policy.layout), (1, 1), 0, np.random.default_rng(0))


def idle_status(boat: int, failure: str = "") -> dict[str, Any]:
    """The status of a boat with no mission yet: waiting for its scoremap (or failed before it had one)."""
    return {
        "boat": int(boat), "state": "failed" if failure else "waiting_scoremap", "reason": failure, "samples": 0,
        "visited_count": 0, "horizon": None, "waypoint": None, "mission_time": 0.0, "visited": [], "sampled_at": [],
        "heard": 0, "decisions": 0, "decisions_cut": 0, "corrections": 0, "declared_down": 0, "collected": 0.0, "discounted_collected": 0.0, "values": [], "messages_sent": 0,
        "decision_ms": DecisionTimes().summary(),
    }
