"""One boat's planner without ROS: a BoatMission driven by what a real boat sees, and what it must say.

Why here, in the pure core: the planner node (``nodes/planner.py``) only converts messages and parameters; the
rules of a mission on a real boat are this object's, so a test drives them without a ROS graph:

- The mission itself (deciding, sampling, merging heard visits, the broadcast schedule, journal and resume, the
  status) is ``core.mission.BoatMission``, the object the core simulation drives too, so with no communication a
  ROS mission reproduces ``simulate_team`` of the same seed step for step.
- A cell counts as sampled only when the boat's pose is really in it (``BoatMission.reached``: inside the cell and
  within ``arrival_radius``, or inside it with the autopilot's own arrival).
- The mission starts in the first navigable cell the boat's pose is in; a boat launched off the field (a ramp
  ashore, a pier, an autopilot's boot creep past the edge) is first sent to the nearest navigable cell.
- With ``journal_path`` every sample, heard message and broadcast is on disk before the mission acts on it, so a
  planner killed with SIGKILL and restarted with the same journal resumes the same mission.
- A map of another geometry is refused once the mission started (or has a journal); one of the same geometry is
  a new prior (sampled and heard cells stay zero; a target that became land is decided again).
- A held planner (``active`` False) decides, samples and sends nothing; maps, teammates' visits, poses and sensor
  readings are still taken in, so :meth:`BoatPlanner.activate` resumes the same mission.
- A sample's value is the first sensor reading stamped at or after the pose that completed it (within
  ``sensor_timeout``), from the last readings kept, so readings that overtake a pose still pair with their own.
- Every planner calls ``BoatMission.at_broadcast_instant`` at its broadcast instants (after its own broadcast).
  A boat whose brain learns from measurements (``adaptive``, ``gp_ucb``) first waits for its sample's reading
  and, with a team model, for its teammates' messages of the instant: ``core.adaptive_boat.Rendezvous``, which
  also says what happens to a reading or a message that comes late.

What it publishes goes through :class:`Outputs` (the node's publishers and logger).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from .adaptive import AdaptiveSettings
from .adaptive_boat import DEFAULT_SYNC_WAIT, Rendezvous, planner_method, posterior_path, write_posterior
from .brains import MODELLED, MethodOptions
from .comms import VisitMessage, comm_range_cells
from .coordination import CoordinationSettings
from .gp_ucb import GPUCBSettings
from .grid import Cell, Grid
from .lookahead import LookaheadConfig
from .mission import BoatMission, MissionError, idle_status
from .policy import Policy
from .team import nearest_navigable
from .team_model import Roster

ROSTER_METHODS = (*MODELLED, "shaping", "gp_ucb")  # the methods that model their teammates from the fleet roster
READINGS_KEPT = 64  # the latest sensor readings a sample's value is looked up in


class Outputs(Protocol):
    """What a planner says: the node's publishers and logger (or a test's recorder)."""

    def publish_waypoint(self, cell: Cell, came_from: Cell | None) -> None: ...

    def publish_visits(self, data: bytes) -> None: ...

    def publish_path(self, now: bool) -> None: ...

    def publish_status(self) -> None: ...

    def log(self, level: str, text: str) -> None: ...


@dataclass(frozen=True)
class PlannerSettings:
    """A planner's settings: the node's parameters, typed (their defaults are the parameter table's,
    ``nodes/planner_params.py``). ``comm_range`` is a fraction of D_max and ``comm_range_m`` metres (metres win;
    neither: unlimited); ``decision_budget_ms`` None runs every lookahead decision to the full rollout count;
    ``name``: the boat's (its namespace), for the journal. ``adaptive``: settings of a boat planning on the
    posterior (None: on the prior); ``gp_ucb``: of the gp_ucb method; ``sync_wait``: the longest wait, in seconds
    of mission time, for teammates' messages at a broadcast instant (``core.adaptive_boat``)."""

    boat: int
    seed: int
    method: str
    greedy: bool
    heading: int
    fleet_starts: tuple[Cell, ...]
    horizon: int
    comm_period: int
    n_boats: int
    arrival_radius: float
    time_budget: float
    sensor_timeout: float
    gamma: float
    comm_range: float | None
    comm_range_m: float | None
    decision_budget_ms: float | None
    journal_path: str
    name: str
    retarget: bool = True  # finish a cut decision after its waypoint went out (False: keep it, as before issue 20)
    cumulative: bool = False
    fleet_id: str = ""
    time_scale: float = 1.0
    wall_clock_offset: float = 0.0

    def wall_clock(self) -> float:
        """This boat's UTC clock (seconds), as its journal stamps samples."""
        return time.time() + self.wall_clock_offset
    adaptive: AdaptiveSettings | None = None
    gp_ucb: GPUCBSettings | None = None
    sync_wait: float = DEFAULT_SYNC_WAIT

    @property
    def brain_method(self) -> str:
        """The brain the boat runs: ``adaptive:METHOD`` when adaptive (``core.adaptive_boat.planner_method``)."""
        return planner_method(self.method, self.adaptive is not None)

    def check_roster(self) -> None:
        """The roster checks that need no map: a teammate-modelling method needs fleet_starts listing this boat
        (and an adaptive boat a method that can learn)."""
        self.brain_method  # noqa: B018 - MissionError when adaptive is asked of a method that cannot learn
        if not self.fleet_starts and self.method in ROSTER_METHODS:
            raise MissionError(f"method {self.method!r} needs fleet_starts (every boat's start cell)")
        if self.fleet_starts and self.boat >= len(self.fleet_starts):
            raise MissionError(f"fleet_starts lists {len(self.fleet_starts)} boats but boat_index is {self.boat}")

    def roster(self, grid: Grid) -> Roster:
        """The fleet as this boat knows it before the mission; unknown teammates only for methods that ignore them.

        Own start: the first pose brings the real one (``BoatMission.start``); the roster's entry is the plan.
        """
        starts = list(self.fleet_starts) or [(0, 0)] * (self.boat + 1)  # no roster: the policy never looks
        if any(not grid.is_navigable(c) for c in starts) and self.method in ROSTER_METHODS:
            bad = next(c for c in starts if not grid.is_navigable(c))
            raise MissionError(f"fleet_starts cell {bad} is not navigable in this scoremap")
        headings = [self.heading if j == self.boat else 0 for j in range(len(starts))]
        return Roster(tuple(starts), self.seed, tuple(headings))

    def method_options(self, grid: Grid) -> MethodOptions:
        fraction = self.comm_range if self.comm_range_m is None else None  # metres first, as the emulator reads them
        range_cells = comm_range_cells(grid, fraction, self.comm_range_m)
        extra = {"adaptive": self.adaptive} if self.adaptive is not None else {}
        if self.gp_ucb is not None:
            extra["gp_ucb"] = self.gp_ucb
        return MethodOptions(
            greedy=self.greedy, horizon=self.horizon, lookahead=LookaheadConfig(budget_ms=self.decision_budget_ms),
            coordination=CoordinationSettings(comm_range_cells=range_cells, comm_period=self.comm_period), **extra,
        )

    def mission_options(self) -> dict[str, Any]:
        """The settings a running mission may change (``BoatMission.configure``)."""
        return {"comm_period": self.comm_period, "horizon": self.horizon, "n_boats": self.n_boats,
                "arrival_radius": self.arrival_radius, "cumulative": self.cumulative}


def same_geometry(a: Grid, b: Grid) -> bool:
    """True when cells map to the same places (shape, resolution, origin): beliefs can carry over."""
    return a.shape == b.shape and a.resolution == b.resolution and a.origin == b.origin


class BoatPlanner:
    """One boat's planner (module docstring): events in (maps, poses, arrivals, readings, visits), outputs out.

    Raises MissionError when the settings cannot make a mission (the roster, at construction and with the map)
    and when a journal or map refuses the mission; JournalError / OSError when the journal cannot be written.
    """

    def __init__(self, settings: PlannerSettings, policy: Policy, out: Outputs) -> None:
        settings.check_roster()
        self.settings, self.policy, self.out = settings, policy, out
        self.active = False  # planning allowed (the node's lifecycle is active)
        self.mission: BoatMission | None = None
        self.map_version = -1
        self.pending: list[VisitMessage] = []  # heard before the first map
        self.failure = ""  # why the planner failed (before a mission existed, too)
        self.last_stamp: float | None = None
        self.last_xy: tuple[float, float] | None = None
        self.arrived: tuple[float, float] | None = None  # the waypoint the autopilot last said it reached
        self.readings: deque[tuple[float, float]] = deque(maxlen=READINGS_KEPT)  # (stamp, value), latest last
        self.rendezvous: Rendezvous | None = None  # a measuring boat's wait for readings and teammates
        self._odd_quanta: set[int] = set()  # teammates' value quanta that differ from this boat's (warned once)
        self.refused = {"scoremap": 0, "visits": 0, "cells": 0, "poses": 0}
        self._entry: Cell | None = None  # the cell a boat off the field was sent to (its way onto the field)
        self.retargets = 0  # cut decisions whose full table moved elsewhere: the waypoint was sent again

    @property
    def running(self) -> bool:
        return self.mission is not None and self.mission.state == "running" and not self.failure

    @property
    def planning(self) -> bool:
        """Running and active: decisions, samples and waypoints happen only then."""
        return self.running and self.active

    def configure(self, settings: PlannerSettings) -> None:
        """New run-time settings (the node's parameters changed); a mission may end on them at once."""
        self.settings = settings
        if self.mission is not None:
            self.mission.configure(**settings.mission_options())
            if self.planning and self.mission.started:
                self._check_end()

    def fail(self, reason: str) -> None:
        """The mission cannot go on (a journal that cannot be written, a map that cannot make a mission)."""
        if self.mission is not None:
            self.mission.finish(reason, "failed")
        self.failure = reason

    def close(self) -> None:
        if self.mission is not None and self.mission.journal is not None:
            self.mission.journal.close()

    # --- lifecycle -------------------------------------------------------------------------------------------
    def activate(self) -> None:
        """Plan: a started mission without a target (resumed while held, or its target became non-navigable)
        decides now; one whose boat reached its target while held samples it."""
        self.active = True
        m = self.mission
        if m is not None and self.running and m.started and not self._check_end():
            if self.rendezvous is not None and self.rendezvous.pending:
                self._progress()  # a sample's reading or an instant's messages are still awaited
            elif m.target is None or not m.grid.is_navigable(m.target):
                self._decide()
            elif self.last_xy is not None and self.last_stamp is not None:
                self._advance_at(self.last_xy, self.last_stamp)

    # --- maps ------------------------------------------------------------------------------------------------
    def map_refusal(self, grid: Grid) -> str:
        """Why ``grid`` cannot be this mission's map ('' when it can): another geometry mid-mission."""
        m = self.mission
        if m is not None and (m.started or m.journal is not None) and not same_geometry(m.grid, grid):
            return (f"geometry {grid.shape} @ {grid.resolution} m origin {grid.origin} differs from the mission's "
                    f"{m.grid.shape} @ {m.grid.resolution} m origin {m.grid.origin}")
        return ""

    def take_map(self, grid: Grid, version: int) -> None:
        """An accepted map (see :meth:`map_refusal`): a new prior of the mission, or a new mission."""
        self.map_version = version
        m = self.mission
        if m is not None and same_geometry(m.grid, grid):
            m.rebase(grid)
            if self.planning and m.target is not None and not grid.is_navigable(m.target):
                self.out.log("warning", f"target {m.target} is not navigable in the new map: deciding again")
                self._decide()
        else:
            self._new_mission(grid)

    def _new_mission(self, grid: Grid) -> None:
        s = self.settings
        self.mission = m = BoatMission.with_method(
            s.brain_method, grid, s.boat, s.roster(grid), self.policy, s.method_options(grid), **s.mission_options(),
            wall_clock=s.wall_clock,
        )
        self.rendezvous = Rendezvous(m, s.sensor_timeout, s.sync_wait) if m.shares_values else None
        for visit in self.pending:
            self.hear(visit)
        self.pending.clear()
        path = s.journal_path
        if path and Path(path).exists() and m.resume_journal(path, self.journal_header()):
            self.out.log("info", f"resumed journal {path}: {len(m.visited)} samples, {len(m.heard)} heard cells, "
                                 f"{m.decisions} decisions")
            self.out.publish_path(True)
            step = self.rendezvous.resumed() if self.rendezvous is not None else ""
            if step:
                self.out.log("info", f"resumed at sample {m.step_index}: its {step} first (core/adaptive_boat.py)")
            if not self._check_end() and self.active:  # held: activate decides
                self._resume_step(step)

    def journal_header(self) -> dict[str, Any]:
        """The mission's identity (``BoatMission.journal_header``) and, for a merge of the boats' own records, the
        fleet's identity, this boat's start on its UTC clock and its time scale (``core/journal.py``)."""
        assert self.mission is not None
        s = self.settings
        return {**self.mission.journal_header(s.seed, self.policy, s.greedy, s.name), "fleet_id": s.fleet_id,
                "start_wall": s.wall_clock(), "time_scale": s.time_scale}

    # --- the boat ---------------------------------------------------------------------------------------------
    def pose(self, xy: tuple[float, float], stamp: float) -> None:
        """A pose (map metres) at ``stamp``: starts the mission, completes a target; held: only remembered.
        Poses are a measuring boat's clock too: they end its waits (``core.adaptive_boat``)."""
        self.last_stamp, self.last_xy = stamp, xy
        if self.active and self.mission is not None:
            if self.rendezvous is not None and self.rendezvous.pending:
                return self._progress()
            self._advance(self.mission, xy, stamp)

    def autopilot_arrived(self, xy: tuple[float, float]) -> None:
        """The autopilot says it arrived at a waypoint: the sample counts once the boat is in the target cell."""
        self.arrived = xy
        m = self.mission
        if m is not None and self.planning and m.started and self.last_xy is not None and self.last_stamp is not None:
            self._advance_at(self.last_xy, self.last_stamp)

    def reading(self, stamp: float, value: float) -> bool:
        """A sensor reading; True when it became the value of the last sample (``BoatMission.measure``)."""
        self.readings.append((stamp, value))
        m, r = self.mission, self.rendezvous
        if m is None:
            return False
        if r is None:
            return m.measure(stamp, value, self.settings.sensor_timeout)
        t0 = time.perf_counter()
        if not m.measure(stamp, value, self.settings.sensor_timeout):
            return False
        r.sample_ms.add(1000.0 * (time.perf_counter() - t0))  # the late value's posterior update
        if r.awaiting is not None:
            self._progress()
        return True

    def _value_at(self, stamp: float) -> float | None:
        """The first reading taken at or after the pose ``stamp`` that completes a sample (within sensor_timeout)
        among those kept, else None: the sample then takes the first later reading (``BoatMission.measure``)."""
        timeout = self.settings.sensor_timeout
        fits = [(t, v) for t, v in self.readings if 0.0 <= t - stamp <= timeout]
        return min(fits)[1] if fits else None

    def _autopilot_at_target(self, m: BoatMission) -> bool:
        if self.arrived is None or m.target is None:
            return False
        return m.grid.cell_at(*self.arrived) == m.target

    def _advance_at(self, xy: tuple[float, float], stamp: float) -> None:
        m = self.mission
        assert m is not None
        if self._check_end() or not m.reached(*xy, self._autopilot_at_target(m)):
            return
        self._sample_and_continue(m, stamp)

    def _advance(self, m: BoatMission, xy: tuple[float, float], stamp: float) -> None:
        if not m.started:
            cell = m.grid.cell_at(*xy) if math.isfinite(xy[0]) and math.isfinite(xy[1]) else None
            if cell is None or not m.grid.is_navigable(cell):
                return self._head_for_the_field(m, xy, cell)
            if self.settings.journal_path:  # also takes over heard cells of a run killed before its first sample
                m.open_journal(self.settings.journal_path, self.journal_header())
            self._sampled(m, lambda: m.start(cell, stamp, self._value_at(stamp)), stamp)
        elif not self._check_end() and m.reached(*xy, self._autopilot_at_target(m)):
            self._sample_and_continue(m, stamp)

    def _head_for_the_field(self, m: BoatMission, xy: tuple[float, float], cell: Cell | None) -> None:
        """A boat launched off the navigable field (a ramp on the shore, a pier, boot creep past the edge) is sent
        to the nearest navigable cell; its mission starts at the first navigable cell it enters.

        Why: the first sample is where the boat is, so the planner has nothing to plan until it is on the field;
        without a waypoint an autopilot would loiter where it booted for good.
        """
        res, (ox, oy) = m.grid.resolution, m.grid.origin
        entry = nearest_navigable(m.grid, ((xy[1] - oy) / res - 0.5, (xy[0] - ox) / res - 0.5))
        if entry != self._entry:
            self._entry = entry
            where = "outside the field" if cell is None else f"in non-navigable cell {cell}"
            self.out.log("info", f"first pose ({xy[0]:.1f}, {xy[1]:.1f}) is {where}: heading for the nearest "
                                 f"navigable cell {entry}; the mission starts in the first navigable cell entered")
            self.out.publish_waypoint(entry, None)

    def _sample_and_continue(self, m: BoatMission, stamp: float) -> None:
        self._sampled(m, lambda: m.sample(None, stamp, value=self._value_at(stamp)), stamp)

    def _sampled(self, m: BoatMission, sample: Any, stamp: float) -> None:
        """Take a sample (``sample()``), then finish its step: a measuring boat first waits for its reading."""
        r = self.rendezvous
        if r is None:
            sample()
            return self._step_done(m)
        r.timed(r.sample_ms, sample)
        if m.values[-1] is None:
            r.awaiting = stamp
            self.out.publish_status()  # the sample is in; the status says the boat waits for its reading
            return self._progress()
        self._step_done(m)

    def _step_done(self, m: BoatMission) -> None:
        """The sample is complete: broadcast; at a broadcast instant, sync (a measuring boat: once its teammates'
        messages are in, ``core.adaptive_boat``); then decide."""
        t, k, r = m.step_index, m.comm_period, self.rendezvous
        due = m.broadcast_due(t)
        data = m.broadcast()
        if data is not None:
            self.out.publish_visits(data)
        if due and r is not None and t // k * k > m.last_instant:
            r.instant, r.since = t // k * k, self.last_stamp if self.last_stamp is not None else m.stamps[-1]
            return self._progress()
        if due:
            m.at_broadcast_instant()
        self._continue()

    def _progress(self) -> None:
        """A measuring boat's step goes on as far as its inputs allow: its reading in (or overdue), then its
        instant's messages in (or overdue), then the sync and the next decision (``core.adaptive_boat``)."""
        m, r, now = self.mission, self.rendezvous, self.last_stamp
        if m is None or r is None or not self.planning:
            return
        if r.instant is not None and r.since is None:
            r.since = now  # a resumed instant: the wait starts with the first pose after the restart
        if r.awaiting is not None:
            if m.values[-1] is None and not r.reading_overdue(now):
                return
            if m.values[-1] is None:
                r.readings_missed += 1
                self.out.log("warning", f"no sensor reading for sample {m.step_index} at {m.cell} within "
                                        f"sensor_timeout {self.settings.sensor_timeout:g} s: it goes on without a value")
            r.awaiting = None
            return self._step_done(m)
        if r.instant is None:
            return
        missing = r.missing()
        if missing and not r.instant_overdue(now):
            return
        if missing:
            r.instants_cut += 1
            self.out.log("warning", f"broadcast instant {r.instant}: no message from boat(s) {sorted(missing)} within "
                                    f"adaptive_sync_wait {r.sync_wait:g} s; syncing without (theirs count as late)")
        r.timed(r.instant_ms, m.at_broadcast_instant)
        r.synced()
        for msg in r.release():
            self._hear_now(msg)
        self._continue()

    def _resume_step(self, step: str) -> None:
        """A resumed mission goes on where it was cut (``Rendezvous.resumed``): else it decides."""
        if step == "broadcast":
            return self._step_done(self.mission)
        if step:
            return self._progress()
        self._decide()

    def _continue(self) -> None:
        self.out.publish_path(False)
        if not self._check_end():
            self._decide()

    def _check_end(self) -> bool:
        """Horizon or time budget reached: status done, the last waypoint stays published."""
        assert self.mission is not None
        if not self.running:
            return True
        reason = self.mission.end_reason(self.last_stamp, self.settings.time_budget)
        if reason:
            self._finish(reason)
        return bool(reason)

    def _finish(self, reason: str) -> None:
        assert self.mission is not None
        self.mission.finish(reason)
        self.out.log("info", f"mission done ({reason}): {len(self.mission.visited)} samples")
        self._leave_posterior()
        self.out.publish_path(True)
        self.out.publish_status()

    def _decide(self) -> None:
        m = self.mission
        assert m is not None
        here = m.cell
        target = m.decide()
        if target is None:
            return self._finish(f"no valid move from {here}")
        self.out.publish_waypoint(target, here)
        self.out.publish_status()
        refine = getattr(m.brain, "refine", None)
        if self.settings.retarget and refine is not None:
            self._retarget(m, refine(), here)

    def _retarget(self, m: BoatMission, move: tuple[Cell, int] | None, here: Cell) -> None:
        """The full table of a decision the budget cut (its waypoint is out): re-target when it differs.

        Why: teammates predict this boat from the full table; a boat that kept the cut answer would leave
        their models, which then give back its claims and re-anchor it (a correction costs reward). The
        boat has not sampled yet, so the only cost is the late waypoint.
        """
        if move is None or move[0] == m.target:
            return
        self.retargets += 1
        self.out.log("info", f"decision {m.decisions} was cut by the {self.settings.decision_budget_ms} ms budget; "
                             f"the full table moves to {move[0]}, not {m.target}: re-targeting")
        m.target, m.target_heading = move
        self.out.publish_waypoint(move[0], here)
        self.out.publish_status()

    def _leave_posterior(self) -> None:
        """A measuring boat with a journal leaves the posterior it last planned on beside it (fleet outputs)."""
        m, path = self.mission, self.settings.journal_path
        if self.rendezvous is None or m is None or not path:
            return
        try:
            write_posterior(posterior_path(path), m.brain)
        except OSError as exc:
            self.out.log("warning", f"final posterior not written to {posterior_path(path)}: {exc.strerror or exc}")

    # --- teammates --------------------------------------------------------------------------------------------
    def hear(self, visit: VisitMessage) -> bool:
        """A teammate's message: heard (True), or kept until the first map makes a mission (False). A measuring
        boat holds a message of an instant beyond its next sync until that sync (``core.adaptive_boat``)."""
        if self.mission is None:
            self.pending.append(visit)
            return False
        r = self.rendezvous
        if r is not None and not r.admit(visit):
            return True
        self._hear_now(visit)
        if r is not None and r.instant is not None:
            self._progress()
        return True

    def _hear_now(self, visit: VisitMessage) -> None:
        assert self.mission is not None
        heard = self.mission.hear(visit)
        if self.rendezvous is not None and not heard.ignored:
            self.rendezvous.heard(visit)
            if visit.value_exponent not in (None, self.mission.brain.exponent, *self._odd_quanta):
                self._odd_quanta.add(visit.value_exponent)  # said once per quantum
                self.out.log("warning", f"visits_in: boat {visit.sender} quantises values to 2^{visit.value_exponent}, "
                                        f"this boat to 2^{self.mission.brain.exponent}: the fleet's posteriors differ")
        where = f"visits_in: boat {visit.sender} seq {visit.seq}"
        if heard.ignored == "unknown sender":
            self.refused["visits"] += 1
            self.out.log("warning", f"{where}: message from unknown boat {visit.sender} (fleet of "
                                    f"{self.settings.n_boats}) ignored")
        elif heard.ignored:
            self.out.log("debug" if heard.ignored == "own" else "info", f"{where}: {heard.ignored} message ignored")
        if heard.bad:
            self.refused["cells"] += len(heard.bad)
            self.out.log("warning", f"{where}: {len(heard.bad)} cell(s) outside the map or not navigable ignored, "
                                    f"first {heard.bad[0]}")

    # --- status -----------------------------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """The status message; ``state`` is ``paused`` for a running mission while the planner is held."""
        m, s = self.mission, self.settings
        st = m.status(s.gamma, self.last_stamp) if m is not None else idle_status(s.boat, self.failure)
        if st["state"] == "running" and not self.active:
            st["state"] = "paused"
        st.update(name=s.name, horizon=s.horizon, map_version=self.map_version, refused=dict(self.refused),
                  lifecycle="active" if self.active else "inactive", retargets=self.retargets)
        if self.rendezvous is not None:
            st["posterior"] = self.rendezvous.status()
        return st

    def health(self, pose_topic: str) -> tuple[str, str, dict[str, Any]]:
        """(level ok|warn|error, message, values) for /diagnostics: waiting is a warning, failing an error."""
        st = self.status()
        values = {"state": st["state"], "samples": st["samples"], "horizon": st["horizon"],
                  "map_version": st["map_version"], "heard": st["heard"], "messages_sent": st["messages_sent"],
                  "decisions": st["decisions"], "decisions_cut": st["decisions_cut"], "retargets": st["retargets"],
                  **{f"refused_{k}": v for k, v in st["refused"].items()},
                  **{f"decision_ms_{k}": "" if v is None else v for k, v in st["decision_ms"].items()}}
        post = st.get("posterior")
        if post is not None:  # the posterior's update cost next to the decision's (core/adaptive_boat.py)
            values.update(posterior_observations=post["observations"], posterior_waiting=post["waiting"],
                          **{f"posterior_{kind}_ms_{k}": "" if v is None else v
                             for kind in ("sample", "instant") for k, v in post[f"{kind}_ms"].items()})
        m = self.mission
        if st["state"] == "failed":
            return "error", f"failed: {st['reason']}", values
        if m is None:
            return "warn", "waiting for /scoremap", values
        if m.state == "running" and not m.started:
            return "warn", f"scoremap v{st['map_version']} accepted; waiting for {pose_topic}", values
        if m.state == "done":
            return "ok", f"mission done ({st['reason']}): {st['samples']} samples", values
        return "ok", f"{st['state']}: {st['samples']} of {self.settings.horizon + 1} samples", values
