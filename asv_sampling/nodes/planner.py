"""planner: one boat's online informed-sampling planner (the paper's policy), as a ROS 2 node.

Why it is built this way:
- The mission itself (deciding, sampling, merging heard visits, the broadcast schedule, journal and resume, the
  status) is ``core.mission.BoatMission``, the object the core simulation drives too, so with no communication a
  ROS mission reproduces ``simulate_team`` of the same seed step for step. This node only converts messages and
  parameters and calls it.
- A cell counts as sampled only when the boat's pose is really in it (``BoatMission.reached``: inside the cell and
  within ``arrival_radius``, or inside it with the autopilot's own arrival).
- The mission starts in the first navigable cell the boat's pose is in; a boat launched off the field (a ramp
  ashore, a pier, an autopilot's boot creep past the edge) is first sent to the nearest navigable cell.
- With ``journal_path`` every sample, heard message and broadcast is on disk before the mission acts on it, so a
  planner killed with SIGKILL and restarted with the same journal resumes the same mission.
- Bad input (a malformed /scoremap, junk visit bytes, out-of-range cells, poses in another frame) is refused with a
  log line; the node keeps its last good state and keeps planning.
- A lifecycle node (:class:`~asv_sampling.nodes.lifecycle.ManagedNode`), so an operator can pause one boat without
  killing its process: **configure** loads θ, checks the parameters that need no map, warms up the brain (numba)
  and subscribes (a bad θ or roster refuses the transition with its reason); **activate** starts planning (and
  decides at once when the mission had started and has no target); **deactivate** holds the mission: no decision,
  no sample, no waypoint, status ``state: paused``; scoremaps, teammates' visits, poses and sensor readings are
  still taken in, so the next **activate** resumes the same mission (a boat that reached its target meanwhile
  samples it then); **cleanup** closes the journal and forgets the mission (a later configure resumes it from
  the journal, if there is one). ``autostart`` (default true) configures and activates at start-up, as before.
  /diagnostics: lifecycle and mission state, samples, refused counts, decision latency.
"""

from __future__ import annotations

import functools
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from sensor_msgs.msg import Temperature
from std_msgs.msg import Float64MultiArray, String, UInt8MultiArray

from asv_sampling.core.brains import ONLINE, MethodOptions
from asv_sampling.core.comms import CommsError, VisitMessage, decode_visits
from asv_sampling.core.coordination import CoordinationSettings, Roster
from asv_sampling.core.grid import Cell, Grid
from asv_sampling.core.journal import JournalError
from asv_sampling.core.lookahead import LookaheadConfig
from asv_sampling.core.mission import BoatMission, MissionError, idle_status, warm_up
from asv_sampling.core.policy import ThetaError, default_theta_path, load_theta
from asv_sampling.core.team import TeamError, nearest_navigable, parse_cells
from asv_sampling.nodes import conversions as conv
from asv_sampling.nodes import topics
from asv_sampling.nodes.diagnostics import Health
from asv_sampling.nodes.lifecycle import ManagedNode
from asv_sampling.nodes.params import (
    ParamSpec,
    in_range,
    node_main,
    non_negative,
    non_negative_int,
    one_of,
    parsed_by,
    positive,
    positive_int,
)

PATH_PERIOD = 0.5
MODELS_TEAMMATES = ("coordinated", "lookahead", "maxima", "shaping")  # s, wall time between Path messages (always sent at the end)

def _roster_cells(text: object) -> list[tuple[int, int]]:
    """'' or 'R,C;R,C...': parse_cells with the parameter named in its error."""
    if not isinstance(text, str):
        raise ValueError(f"must be a string 'R,C;R,C...', got {text!r}")
    if not text.strip():
        return []
    try:
        return parse_cells(text)
    except TeamError as exc:
        raise ValueError(str(exc)) from None


def _fraction_or_unset(value: Any) -> str | None:
    return None if value == -1.0 else in_range(0.0, 1.0)(value)


def _metres_or_unset(value: Any) -> str | None:
    return None if value == -1.0 else non_negative(value)


SPECS = (
    ParamSpec("boat_index", 0, "this boat's index (RNG stream and tie-breaking)", non_negative_int, read_only=True),
    ParamSpec("theta_file", "", "policy parameters (θ YAML); '' = the shipped config/theta_default.yaml",
              read_only=True),
    ParamSpec("horizon", 100, "samples after the start cell (the path has horizon + 1 cells)", positive_int),
    ParamSpec("comm_period", 10, "broadcast own visits every k samples (0 = never)", non_negative_int),
    ParamSpec("arrival_radius", 1.0, "metres from the target cell centre that count as arrived", positive),
    ParamSpec("time_budget", 0.0, "mission time limit in seconds of ROS time (0 = none)", non_negative),
    ParamSpec("journal_path", "", "crash-safe journal file (JSON lines); '' = no journal (no resume)",
              read_only=True),
    ParamSpec("seed", 0, "mission seed: this boat's RNG is default_rng([seed, boat_index])", non_negative_int,
              read_only=True),
    ParamSpec("greedy", False, "take the most probable action instead of sampling the softmax", read_only=True),
    ParamSpec("gamma", 0.99, "discount for the status's discounted collected score", in_range(0.0, 1.0)),
    ParamSpec("initial_heading", 0, "heading 0..7 at the start (heading3 action set only)", in_range(0, 7),
              read_only=True),
    ParamSpec("n_boats", 0, "fleet size; visits from boat indices >= n_boats are ignored (0 = accept any)",
              non_negative_int),
    ParamSpec("sensor_timeout", 5.0, "a sample records the first 'sensor' reading taken within this many seconds "
              "after it (none: no value)", positive),
    ParamSpec("method", "policy", "how the boat decides: " + ", ".join(ONLINE) + " (core/brains.py)",
              one_of(*ONLINE), read_only=True),
    ParamSpec("fleet_starts", "", "every boat's start cell 'R,C;R,C;...' in boat order (the roster that "
              "coordinated, lookahead, maxima and shaping boats model); '' = unknown", parsed_by(_roster_cells),
              read_only=True),
    ParamSpec("comm_range", -1.0, "the fleet radio's range as a fraction of D_max (coordinated boats expect "
              "teammates' messages inside it); -1 = unset (comm_range_m, if set, wins)", _fraction_or_unset, read_only=True),
    ParamSpec("comm_range_m", -1.0, "the radio's range in metres (wins over comm_range); both -1 = unlimited",
              _metres_or_unset, read_only=True),
    ParamSpec("decision_budget_ms", 40.0, "wall-clock budget of one lookahead decision (0 = always the full "
              "rollout count, as in simulation)", non_negative, read_only=True),
)


def _fails_on_error(callback: Callable[..., None]) -> Callable[..., None]:
    """A journal that cannot be written or resumed, or a mission that cannot be built as asked, ends the mission
    (resuming would be unsafe): exit 2 with the reason."""

    @functools.wraps(callback)
    def run(self: Planner, *args: Any) -> None:
        try:
            callback(self, *args)
        except MissionError as exc:
            self._fatal(str(exc))
        except (JournalError, OSError) as exc:
            self._fatal(f"journal {self.p['journal_path']}: {getattr(exc, 'strerror', None) or exc}")

    return run


class Planner(ManagedNode):
    """Per-boat planner; see the module docstring."""

    def __init__(self) -> None:
        super().__init__("planner", SPECS, domain_errors=(ThetaError, MissionError))
        self.exit_code: int | None = None
        self.p = self.params
        self.boat = int(self.p["boat_index"])
        self.name_ = self.get_namespace().strip("/") or f"boat{self.boat}"
        self.pose_topic = f"{self.get_namespace().rstrip('/')}/{topics.POSE}"
        self.policy: Any = None
        self.wp_pub: Any = None
        self.path_pub: Any = None
        self.status_pub: Any = None
        self.visits_pub: Any = None
        self._io: list[tuple[str, Any]] = []  # ("subscription" | "timer", handle) made by configure
        # planning on (between activate and deactivate); our own flag, because during a transition callback the
        # lifecycle state is the transition's ("activating"), not the one being entered
        self._on = False
        self._forget()
        self.autostart()

    def _forget(self) -> None:
        """No mission: the state before configure and after cleanup."""
        self.mission: BoatMission | None = None
        self.map_version = -1
        self.pending: list[VisitMessage] = []  # heard before the first scoremap
        self.failure = ""  # why the node failed before a mission existed
        self.last_stamp: float | None = None
        self.last_xy: tuple[float, float] | None = None
        self._entry: Cell | None = None  # the cell a boat off the field was sent to (its way onto the field)
        self.arrived: tuple[float, float] | None = None  # the waypoint the autopilot last said it reached
        self.measured: tuple[float, float] | None = None  # (stamp, value) of the latest sensor message
        self.refused = {"scoremap": 0, "visits": 0, "cells": 0, "poses": 0}
        self._path: PathMsg | None = None
        self._path_dirty, self._path_sent = False, -1e9

    # --- lifecycle -----------------------------------------------------------------------------------------------
    def load(self) -> None:
        """configure: θ, the parameters that need no map (roster), numba warm-up; then the topics."""
        theta_file = str(self.p["theta_file"]) or str(default_theta_path())
        self.policy = load_theta(theta_file)  # ThetaError: configure refused with the reason (autostart: exit 2)
        self._check_roster()
        warm_up(self.policy)
        latched = topics.latched_qos()
        self.wp_pub = self.create_publisher(PoseStamped, topics.WAYPOINT, latched)
        self.path_pub = self.create_publisher(PathMsg, topics.PATH, latched)
        self.status_pub = self.create_publisher(String, topics.STATUS, latched)
        self.visits_pub = self.create_publisher(UInt8MultiArray, topics.VISITS_OUT, topics.visits_qos())
        subs = (
            (Float64MultiArray, topics.SCOREMAP, self._on_scoremap, latched),
            (PoseStamped, topics.POSE, self._on_pose, topics.pose_qos()),
            (UInt8MultiArray, topics.VISITS_IN, self._on_visits, topics.visits_qos()),
            (PoseStamped, topics.WAYPOINT_REACHED, self._on_reached, latched),
            (Temperature, topics.SENSOR, self._on_sensor, topics.sensor_qos()),
        )
        self._io = [("subscription", self.create_subscription(*sub)) for sub in subs]
        self._io.append(("timer", self.create_timer(PATH_PERIOD, self._flush_path)))
        self.get_logger().info(
            f"planner boat {self.boat} ({self.name_}): θ {theta_file} [{self.policy.action_set}, "
            f"{self.policy.parametrization}], horizon {self.p['horizon']}, seed {self.p['seed']}; waiting for /scoremap"
        )
        self.publish_status()

    @_fails_on_error
    def start(self) -> None:
        """activate: plan. A started mission without a target (resumed while inactive, or its target became
        non-navigable) decides now; one whose boat reached its target while held samples it."""
        self._on = True
        m = self.mission
        if m is not None and self.running and m.started and not self._check_end():
            if m.target is None or not m.grid.is_navigable(m.target):
                self._decide()
            elif self.last_xy is not None and self.last_stamp is not None:
                self._advance_at(m, self.last_xy, self.last_stamp)
        if m is not None and self.running:
            self.get_logger().info(f"active: planning, {len(m.visited)} samples so far" if m.started else
                                   f"active: scoremap v{self.map_version} in hand; waiting for {self.pose_topic}")
        elif m is None:
            self.get_logger().info("active: waiting for /scoremap")
        self.publish_status()

    def hold(self) -> None:
        """deactivate: no decision, sample or waypoint until activate; the mission and its inputs are kept."""
        self._on = False
        if not self.context.ok():  # a signal stopped us: nothing to tell, rosout is gone
            return
        m = self.mission
        self.get_logger().info(f"inactive: mission held at {len(m.visited) if m else 0} samples, no more waypoints "
                               "until activate")
        self.publish_status()

    def release(self) -> None:
        """cleanup / shutdown: close the journal, drop the topics and the mission."""
        if self.mission is not None and self.mission.journal is not None:
            self.mission.journal.close()
        for kind, handle in self._io:
            (self.destroy_timer if kind == "timer" else self.destroy_subscription)(handle)
        for pub in (self.wp_pub, self.path_pub, self.status_pub, self.visits_pub):
            if pub is not None:
                self.destroy_publisher(pub)
        self._io, self.policy = [], None
        self.wp_pub = self.path_pub = self.status_pub = self.visits_pub = None
        self._forget()

    def close(self) -> None:
        """node_main's stop (SIGINT, exit): release only. No "paused" status on the way out: a mission stopped by
        its end (time limit, abort) keeps its last real state for the recorder's report."""
        self._on = False
        if self.lifecycle_state in ("active", "inactive"):
            self.release()

    def health(self) -> Health:
        st = self.status()
        ms = st["decision_ms"]
        values = {"state": st["state"], "samples": st["samples"], "horizon": st["horizon"],
                  "map_version": st["map_version"], "heard": st["heard"], "messages_sent": st["messages_sent"],
                  "decisions": st["decisions"], "decisions_cut": st["decisions_cut"],
                  **{f"refused_{k}": v for k, v in self.refused.items()},
                  **{f"decision_ms_{k}": "" if v is None else v for k, v in ms.items()}}
        m = self.mission
        if st["state"] == "failed":
            return Health("error", f"failed: {st['reason']}", values)
        if m is None:
            return Health("warn", "waiting for /scoremap", values)
        if m.state == "running" and not m.started:
            return Health("warn", f"scoremap v{self.map_version} accepted; waiting for {self.pose_topic}", values)
        if m.state == "done":
            return Health("ok", f"mission done ({st['reason']}): {st['samples']} samples", values)
        return Health("ok", f"{st['state']}: {st['samples']} of {int(self.p['horizon']) + 1} samples", values)

    def _check_roster(self) -> None:
        """The roster checks that need no map: a teammate-modelling method needs fleet_starts listing this boat."""
        starts = _roster_cells(self.p["fleet_starts"])
        if not starts and str(self.p["method"]) in MODELS_TEAMMATES:
            raise MissionError(f"method {self.p['method']!r} needs fleet_starts (every boat's start cell)")
        if starts and self.boat >= len(starts):
            raise MissionError(f"fleet_starts lists {len(starts)} boats but boat_index is {self.boat}")

    @property
    def running(self) -> bool:
        return self.mission is not None and self.mission.state == "running" and self.exit_code is None

    @property
    def planning(self) -> bool:
        """Running and active: decisions, samples and waypoints happen only then."""
        return self.running and self._on

    def _options(self) -> dict[str, Any]:
        p = self.p
        return {"comm_period": int(p["comm_period"]), "horizon": int(p["horizon"]), "n_boats": int(p["n_boats"]),
                "arrival_radius": float(p["arrival_radius"])}

    def on_param(self, name: str, value: Any) -> None:
        super().on_param(name, value)
        if self.mission is not None:
            self.mission.configure(**self._options())
            if self.planning and self.mission.started:
                self._check_end()
        self.publish_status()

    # --- scoremap ------------------------------------------------------------------------------------------------
    @_fails_on_error
    def _on_scoremap(self, msg: Float64MultiArray) -> None:
        try:
            grid, version = conv.msg_to_grid(msg)
        except conv.ScoremapMessageError as exc:
            kept = f"keeping scoremap v{self.map_version}" if self.mission is not None else "still waiting"
            return self._refuse_map(f"/scoremap message refused ({kept}): {exc}")
        m = self.mission
        if m is not None and (m.started or m.journal is not None) and not conv.same_geometry(m.grid, grid):
            return self._refuse_map(
                f"/scoremap v{version} refused mid-mission: geometry {grid.shape} @ {grid.resolution} m origin "
                f"{grid.origin} differs from the mission's {m.grid.shape} @ {m.grid.resolution} m origin "
                f"{m.grid.origin}; keeping v{self.map_version}"
            )
        self.map_version = version
        waiting = "" if m is not None and m.started else (
            f"; waiting for {self.pose_topic}" if self._on else "; inactive: planning starts on activate")
        self.get_logger().info(f"scoremap v{version} {grid.shape[0]}x{grid.shape[1]} accepted{waiting}")
        if m is not None and conv.same_geometry(m.grid, grid):
            m.rebase(grid)
            if self.planning and m.target is not None and not grid.is_navigable(m.target):
                self.get_logger().warning(f"target {m.target} is not navigable in the new map: deciding again")
                self._decide()
        else:
            self._new_mission(grid)
        self.publish_status()

    def _refuse_map(self, text: str) -> None:
        self.refused["scoremap"] += 1
        self.get_logger().error(text)
        self.publish_status()

    def _new_mission(self, grid: Grid) -> None:
        self.mission = m = BoatMission.with_method(
            str(self.p["method"]), grid, self.boat, self._roster(grid), self.policy, self._method_options(grid),
            **self._options(),
        )
        for visit in self.pending:
            self._hear(visit)
        self.pending.clear()
        path = str(self.p["journal_path"])
        if path and Path(path).exists() and m.resume_journal(path, self._header()):
            self.get_logger().info(
                f"resumed journal {path}: {len(m.visited)} samples, {len(m.heard)} heard cells, {m.decisions} decisions"
            )
            self._publish_path(now=True)
            if not self._check_end() and self._on:  # inactive: activate decides
                self._decide()

    def _roster(self, grid: Grid) -> Roster:
        """The fleet as this boat knows it before the mission; unknown teammates only for methods that ignore them.

        Own start: the first pose brings the real one (``BoatMission.start``); the roster's entry is the plan.
        """
        # fleet_starts and method are read-only and were checked at configure (_check_roster); no roster:
        # placeholders, the policy never looks at them
        starts = _roster_cells(self.p["fleet_starts"]) or [(0, 0)] * (self.boat + 1)
        heading = int(self.p["initial_heading"])
        if any(not grid.is_navigable(c) for c in starts) and str(self.p["method"]) in MODELS_TEAMMATES:
            bad = next(c for c in starts if not grid.is_navigable(c))
            raise MissionError(f"fleet_starts cell {bad} is not navigable in this scoremap")
        headings = [heading if j == self.boat else 0 for j in range(len(starts))]
        return Roster(tuple(starts), int(self.p["seed"]), tuple(headings))

    def _method_options(self, grid: Grid) -> MethodOptions:
        p = self.p
        if p["comm_range_m"] >= 0:  # metres first, as the comms emulator reads them
            range_cells = float(p["comm_range_m"]) / grid.resolution
        elif p["comm_range"] >= 0:
            range_cells = float(p["comm_range"]) * grid.d_max_cells
        else:
            range_cells = float("inf")
        budget = float(p["decision_budget_ms"])
        return MethodOptions(
            greedy=bool(p["greedy"]), horizon=int(p["horizon"]),
            lookahead=LookaheadConfig(budget_ms=budget if budget > 0 else None),
            coordination=CoordinationSettings(comm_range_cells=range_cells, comm_period=int(p["comm_period"])),
        )

    def _header(self) -> dict[str, Any]:
        assert self.mission is not None
        return self.mission.journal_header(int(self.p["seed"]), self.policy, bool(self.p["greedy"]), self.name_)

    def _fatal(self, text: str) -> None:
        if self.mission is not None:
            self.mission.finish(text, "failed")
        self.failure = text
        self.get_logger().error(text)
        print(f"planner: error: {text}", file=sys.stderr, flush=True)
        self.publish_status()
        self.exit_code = 2

    # --- poses -----------------------------------------------------------------------------------------------
    @_fails_on_error
    def _on_pose(self, msg: PoseStamped) -> None:
        m = self.mission
        if m is None or not self.running:
            return
        if msg.header.frame_id not in ("map", ""):
            self.refused["poses"] += 1
            self.get_logger().warning(
                f"ignored pose in frame {msg.header.frame_id!r}: poses must be in 'map' (ENU metres)",
                throttle_duration_sec=5.0,
            )
            return self.publish_status()
        self.last_stamp = stamp = conv.stamp_to_sec(msg.header.stamp)
        self.last_xy = conv.pose_xy(msg)
        if self._on:  # inactive: only remembered (activate looks at the latest pose)
            self._advance(m, msg, stamp)

    def _on_reached(self, msg: PoseStamped) -> None:
        """The autopilot says it arrived at a waypoint: the sample counts once the boat is in the target cell."""
        self.arrived = conv.pose_xy(msg)
        m = self.mission
        if m is not None and self.planning and m.started and self.last_xy is not None and self.last_stamp is not None:
            self._advance_at(m, self.last_xy, self.last_stamp)

    @_fails_on_error
    def _on_sensor(self, msg: Temperature) -> None:
        self.measured = (conv.stamp_to_sec(msg.header.stamp), float(msg.temperature))
        if self.mission is not None and self.mission.measure(*self.measured, float(self.p["sensor_timeout"])):
            self.publish_status()

    def _value_at(self, stamp: float) -> float | None:
        """A reading taken at or after the pose ``stamp`` that completes a sample (within sensor_timeout), else
        None: the sample then takes the first later reading (``BoatMission.measure``)."""
        if self.measured is None or not 0.0 <= self.measured[0] - stamp <= float(self.p["sensor_timeout"]):
            return None
        return self.measured[1]

    def _autopilot_arrived(self, m: BoatMission) -> bool:
        if self.arrived is None or m.target is None:
            return False
        return m.grid.cell_at(*self.arrived) == m.target

    @_fails_on_error
    def _advance_at(self, m: BoatMission, xy: tuple[float, float], stamp: float) -> None:
        if self._check_end() or not m.reached(*xy, self._autopilot_arrived(m)):
            return
        self._sample_and_continue(m, stamp)

    def _advance(self, m: BoatMission, msg: PoseStamped, stamp: float) -> None:
        if not m.started:
            cell = conv.pose_cell(m.grid, msg)
            if cell is None or not m.grid.is_navigable(cell):
                return self._head_for_the_field(m, conv.pose_xy(msg), cell)
            if self.p["journal_path"]:  # also takes over heard cells of a run killed before its first sample
                m.open_journal(str(self.p["journal_path"]), self._header())
            m.start(cell, stamp, self._value_at(stamp))
            self._continue()
        elif not self._check_end() and m.reached(*conv.pose_xy(msg), self._autopilot_arrived(m)):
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
            self.get_logger().info(f"first pose ({xy[0]:.1f}, {xy[1]:.1f}) is {where}: heading for the nearest "
                                   f"navigable cell {entry}; the mission starts in the first navigable cell entered")
            self.wp_pub.publish(conv.cell_pose(m.grid, entry, self.get_clock().now().to_msg()))

    def _sample_and_continue(self, m: BoatMission, stamp: float) -> None:
        m.sample(None, stamp, value=self._value_at(stamp))
        data = m.broadcast()
        if data is not None:
            self.visits_pub.publish(conv.bytes_msg(data))
        self._continue()

    def _continue(self) -> None:
        self._publish_path()
        if not self._check_end():
            self._decide()

    def _check_end(self) -> bool:
        """Horizon or time budget reached: status done, the last waypoint stays published."""
        assert self.mission is not None
        if not self.running:
            return True
        reason = self.mission.end_reason(self.last_stamp, float(self.p["time_budget"]))
        if reason:
            self._finish(reason)
        return bool(reason)

    def _finish(self, reason: str) -> None:
        assert self.mission is not None
        self.mission.finish(reason)
        self.get_logger().info(f"mission done ({reason}): {len(self.mission.visited)} samples")
        self._publish_path(now=True)
        self.publish_status()

    def _decide(self) -> None:
        m = self.mission
        assert m is not None
        here = m.cell
        target = m.decide()
        if target is None:
            return self._finish(f"no valid move from {here}")
        self.wp_pub.publish(conv.cell_pose(m.grid, target, self.get_clock().now().to_msg(), here))
        self.publish_status()

    # --- visits from teammates ----------------------------------------------------------------------------------
    @_fails_on_error
    def _on_visits(self, msg: UInt8MultiArray) -> None:
        try:
            visit = decode_visits(conv.msg_bytes(msg))
        except CommsError as exc:
            self.refused["visits"] += 1
            self.get_logger().warning(f"visits_in: junk message of {len(msg.data)} bytes refused: {exc}")
            return
        if self.mission is None:
            return self.pending.append(visit)
        self._hear(visit)
        self.publish_status()

    def _hear(self, visit: VisitMessage) -> None:
        assert self.mission is not None
        heard, log = self.mission.hear(visit), self.get_logger()
        where = f"visits_in: boat {visit.sender} seq {visit.seq}"
        if heard.ignored == "unknown sender":
            self.refused["visits"] += 1
            log.warning(f"{where}: message from unknown boat {visit.sender} (fleet of {self.p['n_boats']}) ignored")
        elif heard.ignored:
            (log.debug if heard.ignored == "own" else log.info)(f"{where}: {heard.ignored} message ignored")
        if heard.bad:
            self.refused["cells"] += len(heard.bad)
            log.warning(f"{where}: {len(heard.bad)} cell(s) outside the map or not navigable ignored, first "
                        f"{heard.bad[0]}")

    # --- outputs -----------------------------------------------------------------------------------------------
    def _publish_path(self, now: bool = False) -> None:
        """Publish the visited path, at most every PATH_PERIOD s unless ``now``.

        Why throttled: the Path grows with the mission, so publishing it on every sample would make a mission
        O(H^2); RViz and recorders do not need every step instantly (the status carries the visited list).
        """
        self._path_dirty = True
        wall, m = time.monotonic(), self.mission
        if m is None or (not now and wall - self._path_sent < PATH_PERIOD):
            return
        self._path_dirty, self._path_sent = False, wall
        self._path = conv.extend_path(m.grid, self._path, m.visited, m.stamps)
        self.path_pub.publish(self._path)

    def _flush_path(self) -> None:
        """Timer (node clock, so possibly fast sim time): send a pending path, still at most every PATH_PERIOD."""
        if self._path_dirty:
            self._publish_path()

    def status(self) -> dict[str, Any]:
        """The status message; ``state`` is ``paused`` for a running mission while the node is not active."""
        m = self.mission
        st = m.status(float(self.p["gamma"]), self.last_stamp) if m is not None else idle_status(self.boat, self.failure)
        if st["state"] == "running" and not self._on:
            st["state"] = "paused"
        st.update(name=self.name_, horizon=int(self.p["horizon"]), map_version=self.map_version,
                  refused=dict(self.refused), lifecycle="active" if self._on else "inactive")
        return st

    def publish_status(self) -> None:
        """Only while configured: the status topic exists from configure to cleanup."""
        if self.status_pub is not None:
            self.status_pub.publish(String(data=json.dumps(self.status())))


def main(argv: list[str] | None = None) -> int:
    return node_main(argv, "planner", __doc__.strip().splitlines()[0], SPECS, Planner, (ThetaError, MissionError))


if __name__ == "__main__":
    raise SystemExit(main())
