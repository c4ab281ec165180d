"""What an adaptive boat on a real radio must do that a simulated one gets for free: its own reading before it
goes on, and its teammates' messages before it syncs.

Why: the simulator (``core.team.simulate_team``) is synchronous. A boat's sample comes with its value, and at a
broadcast instant every boat has every teammate's message of that instant before any boat syncs its posterior
(``core.adaptive``): boats in contact then hold bit-identical posteriors and every team model predicts its
teammates exactly. A ROS boat's reading comes on its own topic after the pose that completed the sample, and its
teammates reach the same instant earlier or later than it does. :class:`Rendezvous` (used by
``core.boat_planner.BoatPlanner`` for boats whose brain learns from measurements) restores the simulator's order:

1. **The sample's value.** Each sample takes the first reading stamped at or after the pose that completed it
   and within ``sensor_timeout`` s (``sensor_sim`` stamps each reading with its pose, so normally the reading of
   that very pose; the keyed noise of ``core.truth.TruthSensor`` gives it the simulator's value). The boat does
   nothing more (no broadcast, no sync, no decision) until that reading is in; when poses say ``sensor_timeout``
   s of mission time passed without one, the sample goes on without a value (``readings_missed`` in the status).
   A reading that still comes later is kept (journaled, absorbed at the next sync, sent with the next broadcast).
2. **The broadcast instant** (path index t > 0 with t % comm_period == 0, the simulator's). After its own
   broadcast the boat waits for the message of that instant from every teammate its team model expects: alive,
   not declared down, trusted, and predicted within the radio's range at t (``expected_senders``); boats without
   a team model (``policy``, ``gp_ucb``) wait for nobody. Then it calls ``BoatMission.at_broadcast_instant``
   (the sync: its own measurements since the last instant and the values heard, as one sorted batch) and
   decides. The wait ends after ``sync_wait`` s of mission time at most (``instants_cut`` in the status): a lost
   message, or a teammate that failed and is not declared down yet, costs that long once per instant.
3. **A teammate's message** belongs to the instant of its step (``message_instant``: the step rounded down to a
   multiple of comm_period; version-1 messages carry no step and are heard at once). It is heard on arrival
   unless its instant lies beyond the boat's next sync (a teammate a period ahead), then it is held in memory
   until that sync is done. Its values join the batch of the boat's next sync: the batch of their own instant
   when they are on time; when they arrive after the boat synced that instant (*late*: past ``sync_wait``), the
   batch of the boat's next instant. So a late message is handled the same way by every receiver and the
   journal replays it in place, but the receiver's posterior differs from the sender's from then on (the same
   values in another order), its team model mispredicts that teammate, and the model's corrections
   (``core.coordination``) take over as for any other surprise.

Resume: a planner restarted from its journal hears its teammates' messages again and replays its posterior, in
the order they came (``BoatMission.resume``, ``AdaptiveBrain.replay``), and re-enters the step where it was cut: a
reading still awaited, a broadcast not yet sent, an instant not yet synced (the messages of that instant heard
before the crash count as heard). What it misses while it is down, and a message held in memory (rule 3) when
it died, is lost: the rendezvous then ends at ``sync_wait`` and the message counts as never heard.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .adaptive import ADAPTIVE_BASES, PREFIX
from .comms import VisitMessage, in_range
from .mission import BoatMission, DecisionTimes, MissionError

DEFAULT_SYNC_WAIT = 30.0  # s of mission time: ~12 samples of a 2 m/s boat on 5 m cells, longer than one period


def planner_method(method: str, adaptive: bool) -> str:
    """The brain a planner runs (``core.brains``): ``adaptive:METHOD`` when ``adaptive``; MissionError when METHOD
    cannot learn (only ``core.adaptive.ADAPTIVE_BASES`` can; ``gp_ucb`` learns from measurements alone)."""
    if not adaptive:
        return method
    if method.startswith(PREFIX):
        return method
    if method not in ADAPTIVE_BASES:
        raise MissionError(f"adaptive: true needs method {' | '.join(ADAPTIVE_BASES)}, got method {method!r}"
                           + (" (gp_ucb always learns from measurements: leave adaptive false)"
                              if method == "gp_ucb" else ""))
    return PREFIX + method


def message_instant(msg: VisitMessage, comm_period: int) -> int | None:
    """The broadcast instant a message belongs to: its sender's step rounded down to a multiple of comm_period
    (a boat that broadcast late, after a restart, still speaks for the instant it missed); None without a step."""
    if msg.step is None or comm_period <= 0:
        return None
    return int(msg.step) // int(comm_period) * int(comm_period)


def expected_senders(brain: Any, t: int) -> set[int]:
    """Teammates whose message of instant ``t`` the boat's team model expects (module docstring, rule 2): alive,
    not declared down, trusted at t, and predicted within range of the boat at t. Empty without a team model."""
    inner = getattr(brain, "inner", brain)
    model, mates = getattr(inner, "model", None), getattr(inner, "mates", None)
    if model is None or mates is None:
        return set()
    i, rc = int(inner.index), float(inner.settings.comm_range_cells)
    mine = model.paths[i]
    me = mine[t] if t < len(mine) else None
    out: set[int] = set()
    for j in range(model.n):
        if j == i or not model.alive[j] or j in inner.down or t > mates[j].trust_until:
            continue
        path = model.paths[j]
        there = path[t] if t < len(path) else None
        if me is not None and there is not None and in_range(me, there, rc):
            out.add(j)
    return out


class Rendezvous:
    """An adaptive boat's state between a sample and its next decision (module docstring); ``BoatPlanner`` owns it.

    ``awaiting``: stamp of the sample whose reading is awaited (None: none). ``instant``: the broadcast instant
    being met (None: none) since stamp ``since``. ``held``: messages of instants beyond the next sync.
    """

    def __init__(self, mission: BoatMission, sensor_timeout: float, sync_wait: float) -> None:
        self.mission = mission
        self.sensor_timeout = float(sensor_timeout)
        self.sync_wait = float(sync_wait)
        self.awaiting: float | None = None
        self.instant: int | None = None
        self.since: float | None = None  # None: from the next pose (a resumed instant)
        self.heard_at: dict[int, set[int]] = {}  # instant -> senders heard for it (this run)
        self.held: list[VisitMessage] = []
        self.readings_missed = 0
        self.instants_cut = 0
        self.sample_ms = DecisionTimes()  # a sample's posterior update (own value absorbed, belief refreshed)
        self.instant_ms = DecisionTimes()  # an instant's sync (the batch absorbed, belief refreshed)

    @property
    def pending(self) -> bool:
        return self.awaiting is not None or self.instant is not None

    @property
    def period(self) -> int:
        return int(self.mission.comm_period)

    def next_sync(self) -> int:
        """The instant the boat syncs next: the one being met, else the first instant at or after its last sample
        that it has not synced (before the start: the first instant)."""
        if self.instant is not None:
            return self.instant
        k = self.period
        if k <= 0:
            return 0
        lo = max(self.mission.step_index, 1, self.mission.last_instant + 1)
        return -(-lo // k) * k

    # --- teammates' messages ----------------------------------------------------------------------------------
    def admit(self, msg: VisitMessage) -> bool:
        """True: hear ``msg`` now; False: it is held until the boat's next sync is done (rule 3)."""
        u = message_instant(msg, self.period)
        if u is not None and u > self.next_sync():
            self.held.append(msg)
            return False
        return True

    def heard(self, msg: VisitMessage) -> None:
        u = message_instant(msg, self.period)
        if u is not None:
            self.heard_at.setdefault(u, set()).add(int(msg.sender))

    def release(self) -> list[VisitMessage]:
        """Held messages that may be heard now (after a sync), in arrival order."""
        nxt = self.next_sync()
        out = [m for m in self.held if (message_instant(m, self.period) or 0) <= nxt]
        self.held = [m for m in self.held if (message_instant(m, self.period) or 0) > nxt]
        return out

    # --- the instant ------------------------------------------------------------------------------------------
    def missing(self) -> set[int]:
        """Teammates whose message of the instant being met has not come yet."""
        if self.instant is None:
            return set()
        return expected_senders(self.mission.brain, self.instant) - self.heard_at.get(self.instant, set())

    def reading_overdue(self, now: float | None) -> bool:
        return self.awaiting is not None and now is not None and now - self.awaiting > self.sensor_timeout

    def instant_overdue(self, now: float | None) -> bool:
        return now is not None and self.since is not None and now - self.since > self.sync_wait

    def synced(self) -> None:
        """The instant being met is done: forget what was heard for it and before."""
        t = self.instant
        self.instant = None
        if t is not None:
            for u in [u for u in self.heard_at if u <= t]:
                del self.heard_at[u]

    def timed(self, times: DecisionTimes, call: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        out = call(*args, **kwargs)
        times.add(1000.0 * (time.perf_counter() - t0))
        return out

    # --- resume -----------------------------------------------------------------------------------------------
    def resumed(self) -> str:
        """After ``BoatMission.resume``: what the step that was cut still needs ('value', 'broadcast', 'instant'
        or '' when the boat may decide)."""
        m = self.mission
        for msg in m.resumed_messages:  # the instants' messages heard before the crash need no wait again
            u = message_instant(msg, self.period)
            if u is not None and u > m.last_instant:
                self.heard_at.setdefault(u, set()).add(int(msg.sender))
        if m.values and m.values[-1] is None:
            self.awaiting = m.stamps[-1]
            return "value"
        t = m.step_index
        if m.broadcast_due(t):
            return "broadcast"
        k = self.period
        last_due = t // k * k if k > 0 else 0
        if last_due > 0 and m.last_instant < last_due:
            self.instant, self.since = last_due, None
            return "instant"
        return ""

    # --- status -----------------------------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """The ``posterior`` entry of the planner's status (docs/ARCHITECTURE.md)."""
        brain = self.mission.brain
        post = brain.posterior
        return {
            **post.summary(),
            "digest": f"{post.digest:016x}",
            "value_exponent": int(brain.exponent),
            "waiting": "reading" if self.awaiting is not None else ("instant" if self.instant is not None else ""),
            "waiting_for": sorted(self.missing()),
            "held": len(self.held),
            "readings_missed": self.readings_missed,
            "instants_cut": self.instants_cut,
            "sample_ms": self.sample_ms.summary(),
            "instant_ms": self.instant_ms.summary(),
        }


def posterior_path(journal_path: str) -> Path:
    """Where a planner leaves its final posterior: beside its journal, ``<journal stem>.posterior.npz``."""
    p = Path(journal_path)
    return p.with_name(p.stem + ".posterior.npz")


def write_posterior(path: Path, brain: Any) -> Path:
    """The posterior a boat last planned on (mean, std, its observations, digest) as .npz, written atomically."""
    post = brain.posterior
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, mean=post.mean(), std=post.std(), rows=post.rows, cols=post.cols, values=post.values,
             digest=np.uint64(post.digest), navigable=post.nav)
    tmp.replace(path)
    return path
