"""Mission recorder: the one observer of a mission, working from the topics alone.

Why one implementation: ``fleet_mission`` (in-process, beside the processes it spawned) and ``ros2 launch
asv_sampling fleet.launch.py`` (as the ``mission_recorder`` node) must decide readiness, the clock gate, boat
liveness, the end of the mission and the report in exactly the same way. :class:`MissionRecorder` holds that logic
on top of any rclpy node; its owner only drives :meth:`MissionRecorder.step` (fleet_mission adds what needs process
handles: child exit codes and Ctrl-C).

What it does, from the topics alone:
- records every mission topic (raw CDR, ``raw=True``) into the rosbag2 bag;
- *readiness*: every planner has the scoremap and says ``running``, every link is matched, every sim-time node
  subscribes /clock; then it opens the *clock gate*, the one extra /clock subscription that sim_clock's
  ``wait_for_subscribers`` counts, so simulated (mission) time starts for every boat on the same tick;
- *liveness*: a boat whose pose stream stops for ``lost_after`` **wall** seconds is *lost*, not failed: wall
  seconds, because the autopilot's clock (SITL speedup) and the mission clock (time_scale) are not the same thing,
  and a stalled autopilot is a wall-clock event. A lost boat heard again *rejoins* and its samples count. A boat
  never heard becomes lost only after ``STARTUP_DEADLINE`` wall seconds (DDS discovery on busy cores is slow).
- the end: every boat finished (planner ``done`` / ``failed``) or lost with nothing else running, the time limit
  (wall seconds after the clock started), an operator's ``/fleet/abort`` (std_srvs/Trigger), or a stop request.
  Boats still lost at the end count as failed. When the mission ends its owner stops the planners; the bridges
  put their boats in HOLD as they stop.
- the report: ``report.json`` (+ ``paths.png``, ``rewards.png``, GIS exports; prior- and truth-score rewards with a
  ``truth`` field), with the *real* start cells (each boat's first
  sampled cell; the configured one only for a boat that never sampled).
"""

from __future__ import annotations

import importlib
import json
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .bag import BagWriter
from .processes import fleet_brain_method
from .report import build_report, write_outputs

READY_TIMEOUT = 90.0  # wall seconds for every process to come up and match (2 shared cores, numba warm-up)
FINAL_SETTLE = 1.5  # wall seconds to collect the last status / comms stats after the mission ended
STARTUP_DEADLINE = 30.0  # wall seconds after the clock starts within which every boat must be heard once
PROGRESS_PERIOD = 10.0  # wall seconds between progress lines
ABORT_SERVICE = "/fleet/abort"  # std_srvs/Trigger: an operator ends the mission now

# topic -> (type, latched?) ; latched topics are TRANSIENT_LOCAL per docs/ARCHITECTURE.md
GLOBAL_TOPICS = {
    "/scoremap": ("std_msgs/msg/Float64MultiArray", True),
    "/scoremap/occupancy": ("nav_msgs/msg/OccupancyGrid", True),
    "/comms/stats": ("std_msgs/msg/String", True),
    "/fleet/markers": ("visualization_msgs/msg/MarkerArray", False),
    "/clock": ("rosgraph_msgs/msg/Clock", False),
}
BOAT_TOPICS = {
    "pose": ("geometry_msgs/msg/PoseStamped", False),
    "waypoint": ("geometry_msgs/msg/PoseStamped", True),
    "path": ("nav_msgs/msg/Path", False),
    "planner/status": ("std_msgs/msg/String", True),
    "visits_out": ("std_msgs/msg/UInt8MultiArray", False),
    "visits_in": ("std_msgs/msg/UInt8MultiArray", False),
    "waypoint_reached": ("geometry_msgs/msg/PoseStamped", True),
    "sensor": ("sensor_msgs/msg/Temperature", False),
}
BRIDGE_TOPICS = {
    "fix": ("sensor_msgs/msg/NavSatFix", False),
    "vehicle_state": ("std_msgs/msg/String", False),
}


def mission_topics(fleet: Any) -> dict[str, tuple[str, bool]]:
    """Every topic the recorder subscribes to, with its type and durability."""
    topics = dict(GLOBAL_TOPICS)
    for b in fleet.boats:
        for rel, info in BOAT_TOPICS.items():
            topics[f"/{b.name}/{rel}"] = info
        if b.autopilot != "sim":
            for rel, info in BRIDGE_TOPICS.items():
                topics[f"/{b.name}/{rel}"] = info
    return topics


def msg_class(msgtype: str) -> type:
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


@dataclass
class BoatWatch:
    """What the recorder knows about one boat. Times: ``*_wall`` monotonic seconds, ``*_sim`` mission seconds."""

    name: str
    status: dict = field(default_factory=dict)
    pose_count: int = 0
    first_pose_wall: float | None = None  # None: never heard
    last_pose_wall: float | None = None
    first_pose_sim: float | None = None
    last_pose_sim: float | None = None
    announced: bool = False  # first pose logged
    lost_since: float | None = None  # wall time the boat was declared lost (None: alive or not yet heard)
    lost_reason: str = ""
    times_lost: int = 0
    failed: bool = False  # for good: its process exited, or it was still lost when the mission ended
    fail_reason: str = ""

    @property
    def state(self) -> str:
        return str(self.status.get("state", "absent"))

    @property
    def finished(self) -> bool:
        return self.failed or self.state in ("done", "failed")

    @property
    def lost(self) -> bool:
        return self.lost_since is not None


def silence_reason(w: BoatWatch, now: float, t_clock0: float, lost_after: float) -> str:
    """Why boat ``w`` counts as lost at wall time ``now`` ('' while it does not).

    Heard boats: more than ``lost_after`` wall seconds since their last pose. Boats never heard: only after
    ``STARTUP_DEADLINE`` (and ``lost_after``) wall seconds since the clock started, because a slow start (DDS
    discovery of /clock under load) is not a silent boat.
    """
    if w.last_pose_wall is not None:
        gap = now - w.last_pose_wall
        if gap > lost_after:
            since = f"mission time {w.last_pose_sim:.1f} s" if w.last_pose_sim is not None else "its first pose"
            return f"no pose for {gap:.1f} s of wall time (silent since {since})"
        return ""
    waited = now - t_clock0
    if waited > max(STARTUP_DEADLINE, lost_after):
        return f"never heard: no pose in the first {waited:.0f} s of wall time after the clock started"
    return ""


class MissionJudge:
    """The verdicts, from what was heard: liveness, the end, the outcome, the failures (no ROS here)."""

    def __init__(self, fleet: Any, *, lost_after: float | None = None, log: Callable[[str], None] = print,
                 prefix: str = "mission_recorder") -> None:
        self.fleet = fleet
        self.lost_after = float(fleet.lost_after if lost_after is None else lost_after)  # wall seconds
        self._log = log
        self.prefix = prefix
        self.boats = {b.name: BoatWatch(b.name) for b in fleet.boats}
        self.sim_now: float | None = None
        self.t_clock0: float | None = None
        self._last_progress = 0.0
        self.aborted = ""  # why the mission was aborted ('' = it was not)

    def request_abort(self, why: str) -> None:
        """End the mission at the next step (end_reason 'aborted: <why>'), e.g. on /fleet/abort."""
        if not self.aborted:
            self.aborted = why
            self.log(f"aborting the mission: {why}")

    def log(self, text: str) -> None:
        self._log(f"{self.prefix}: {text}")

    # --- the mission --------------------------------------------------------------------------------------------
    def start(self, now: float | None = None) -> None:
        """Mission time starts now (the clock gate opened): liveness and the time limit count from here."""
        self.t_clock0 = time.monotonic() if now is None else now
        self._last_progress = self.t_clock0

    def fail(self, name: str, reason: str) -> None:
        """Mark a boat failed for good (e.g. its process exited); logged once."""
        w = self.boats[name]
        if w.finished:
            return
        w.failed, w.fail_reason = True, reason
        self.log(f"{name} failed: {reason}")

    def step(self, now: float | None = None) -> str | None:
        """One look at the mission after the clock gate opened: liveness, then the end (its reason) or None."""
        if self.t_clock0 is None:
            raise RuntimeError("step() before start()")
        now = time.monotonic() if now is None else now
        for w in self.boats.values():
            if w.first_pose_wall is not None and not w.announced:
                w.announced = True
                self.log(f"{w.name} first pose {w.first_pose_wall - self.t_clock0:.1f} s after the clock started "
                         f"(mission time {w.first_pose_sim or 0.0:.1f} s)")
            self._liveness(w, now)
        end = self.end_reason(now)
        if end is None and now - self._last_progress > PROGRESS_PERIOD:
            self._last_progress = now
            steps = {n: w.status.get("samples", 0) for n, w in self.boats.items()}
            lost = [n for n, w in self.boats.items() if w.lost and not w.finished]
            self.log(f"t={self.sim_now or 0:.0f} s samples {steps}" + (f", lost {lost}" if lost else ""))
        return end

    def _liveness(self, w: BoatWatch, now: float) -> None:
        if w.finished:
            return
        t0 = now if self.t_clock0 is None else self.t_clock0
        reason = silence_reason(w, now, t0, self.lost_after)
        if reason and not w.lost:
            w.lost_since, w.lost_reason = now, reason
            w.times_lost += 1
            self.log(f"{w.name} lost: {reason}")
        elif not reason and w.lost:
            self.log(f"{w.name} rejoined after {now - (w.lost_since or now):.1f} s lost "
                     f"(mission time {self.sim_now or 0.0:.1f} s)")
            w.lost_since, w.lost_reason = None, ""

    def end_reason(self, now: float) -> str | None:
        """Why the mission is over now (None: not over). 'all boats finished' is refined by :meth:`outcome`."""
        watches = list(self.boats.values())
        if self.aborted:
            return f"aborted: {self.aborted}"
        if all(w.finished or w.lost for w in watches):
            return "all boats finished"
        if self.t_clock0 is not None and now - self.t_clock0 > self.fleet.time_limit:
            return f"time limit {self.fleet.time_limit:g} s reached"
        return None

    def conclude(self) -> None:
        """The mission is over: a boat still lost now failed for good (its lost reason)."""
        for w in self.boats.values():
            if w.lost and not w.finished:
                w.failed, w.fail_reason = True, w.lost_reason

    def outcome(self) -> str:
        """Every boat finished: 'all boats finished' only if each one started and not every one failed."""
        watches = [self.boats[b.name] for b in self.fleet.boats]
        not_started = [w.name for w in watches if w.pose_count == 0 or not w.status.get("visited")]
        failed = [w.name for w in watches if w.failed or w.state == "failed"]
        if failed and len(failed) == len(watches):
            return f"all boats failed ({', '.join(failed)})"
        if not_started:
            return f"never started: {', '.join(not_started)}"
        return "all boats finished"

    def failures(self) -> dict[str, str]:
        """{boat: why} for every boat that failed, never started or did not finish."""
        out: dict[str, str] = {}
        for b in self.fleet.boats:
            w = self.boats[b.name]
            if w.failed or w.state == "failed":
                out[b.name] = w.fail_reason or str(w.status.get("reason", "")) or f"planner state {w.state}"
            elif w.pose_count == 0:
                out[b.name] = "never heard: no pose received"
            elif not w.status.get("visited"):
                out[b.name] = f"never sampled its start cell (planner state {w.state})"
        return out


class MissionRecorder(MissionJudge):
    """Records and judges one mission on ``node`` (any rclpy node; its executor is the owner's).

    ``clock_nodes``: how many sim-time nodes must subscribe /clock before the gate opens (the recorder's own
    subscription comes on top). ``log``: one line per event.
    """

    def __init__(
        self,
        node: Any,
        fleet: Any,
        grid: Any,
        *,
        clock_nodes: int,
        bag: BagWriter | None = None,
        lost_after: float | None = None,
        log: Callable[[str], None] = print,
        prefix: str = "mission_recorder",
    ) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.serialization import deserialize_message

        from ..nodes.topics import latched_qos

        super().__init__(fleet, lost_after=lost_after, log=log, prefix=prefix)
        from .placement import load_truth

        self.node = node
        self.grid = grid
        self.truth = load_truth(fleet, grid)  # the field each sensor_sim measures (None: no truth section)
        self.bag = bag
        self.clock_nodes = int(clock_nodes)
        self._deser = deserialize_message
        self.comms_stats: dict = {}
        self.clock_ticks = 0
        self.scoremap_seen = False
        self._gate: Any = None
        self._String = msg_class("std_msgs/msg/String")
        self._Clock = msg_class("rosgraph_msgs/msg/Clock")
        self._Pose = msg_class("geometry_msgs/msg/PoseStamped")
        self.topics = mission_topics(fleet)
        latched = latched_qos(100)  # a reader depth of 1 drops waypoints/statuses when the spin lags (load)
        volatile = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, (msgtype, is_latched) in self.topics.items():
            if bag is not None:
                bag.add_topic(topic, msgtype)
            qos = latched if is_latched else volatile
            if topic.endswith(("/fix", "/vehicle_state")):
                qos = best_effort  # the bridge's QoS is its own; best-effort volatile matches any publisher
            node.create_subscription(msg_class(msgtype), topic, lambda data, t=topic: self._on_raw(t, data), qos,
                                     raw=True)
        from std_srvs.srv import Trigger

        self.abort_service = node.create_service(Trigger, ABORT_SERVICE, self._on_abort)

    def _on_abort(self, request: Any, response: Any) -> Any:
        """/fleet/abort (std_srvs/Trigger): end the mission now; the owner stops every planner (bridges HOLD)."""
        if self.t_clock0 is None:
            response.success, response.message = False, "the mission has not started yet"
            return response
        self.request_abort("operator request on /fleet/abort")
        response.success, response.message = True, "mission aborted: planners stop, boats hold; report follows"
        return response

    # --- topics ------------------------------------------------------------------------------------------------
    def _on_raw(self, topic: str, data: bytes) -> None:
        if self.bag is not None:
            self.bag.write(topic, time.time_ns(), data)
        if topic == "/clock":
            msg = self._deser(data, self._Clock)
            self.sim_now = msg.clock.sec + 1e-9 * msg.clock.nanosec
            self.clock_ticks += 1
        elif topic == "/comms/stats":
            try:
                self.comms_stats = json.loads(self._deser(data, self._String).data)
            except ValueError:
                pass
        elif topic == "/scoremap":
            self.scoremap_seen = True
        elif topic.endswith("/planner/status"):
            w = self.boats.get(topic.split("/")[1])
            if w is not None:
                try:
                    w.status = json.loads(self._deser(data, self._String).data)
                except ValueError:
                    pass
        elif topic.endswith("/pose"):
            w = self.boats.get(topic.split("/")[1])
            if w is not None:
                now = time.monotonic()
                stamp = self._deser(data, self._Pose).header.stamp  # the pose's own mission time: exact even
                sim = stamp.sec + 1e-9 * stamp.nanosec  # when this spin lags behind /clock
                if w.pose_count == 0:
                    w.first_pose_wall, w.first_pose_sim = now, sim
                w.pose_count += 1
                w.last_pose_wall, w.last_pose_sim = now, sim

    # --- readiness and the clock gate --------------------------------------------------------------------------
    def missing(self) -> list[str]:
        """What is still missing before the clock may start (empty when ready)."""
        n = self.node
        missing = []
        if not self.scoremap_seen:
            missing.append("/scoremap")
        # Another mission (or a test's leftover) on this ROS_DOMAIN_ID would drive our nodes with its /clock and
        # mix its boats' poses with ours. Leftovers of a killed process vanish when their DDS lease expires.
        domain = os.environ.get("ROS_DOMAIN_ID", "0")
        clocks = n.count_publishers("/clock")
        if clocks != 1:
            missing.append("/clock publisher (sim_clock)" if clocks == 0 else
                           f"a single /clock publisher ({clocks} on ROS_DOMAIN_ID {domain}: another mission?)")
        if n.count_publishers("/scoremap") > 1:
            missing.append(f"a single /scoremap publisher (another mission on ROS_DOMAIN_ID {domain}?)")
        want = self.clock_nodes + 1  # every sim-time node + the recorder
        have = n.count_subscribers("/clock")
        if have < want:
            missing.append(f"/clock subscribers ({have} of {want})")
        for b in self.fleet.boats:
            w = self.boats[b.name]
            if w.state != "running":
                missing.append(f"{b.name} planner (state {w.state})")
            ns = f"/{b.name}"
            if n.count_publishers(f"{ns}/pose") < 1:
                missing.append(f"{ns}/pose publisher")
            if n.count_subscribers(f"{ns}/waypoint") < 2:  # simulator or bridge + recorder
                missing.append(f"{ns}/waypoint subscriber")
            sensing = self.truth is not None
            if n.count_subscribers(f"{ns}/pose") < 3 + sensing:  # planner + comms_emulator + recorder (+ sensor_sim)
                missing.append(f"{ns}/pose subscribers")
            if sensing and n.count_publishers(f"{ns}/sensor") < 1:
                missing.append(f"{ns}/sensor publisher (sensor_sim)")
            if n.count_subscribers(f"{ns}/visits_in") < 2 or n.count_publishers(f"{ns}/visits_in") < 1:
                missing.append(f"{ns}/visits_in link")
            if n.count_subscribers(f"{ns}/visits_out") < 2:  # comms_emulator + recorder
                missing.append(f"{ns}/visits_out subscriber")
        return missing

    def open_clock_gate(self) -> None:
        """Subscribe /clock once more: the last subscription sim_clock waits for before time starts."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        if self._gate is not None:
            return
        if self.sim_now:
            self.log(f"warning: /clock already at {self.sim_now:.1f} s before the start: something else on this "
                     "ROS_DOMAIN_ID subscribes /clock")
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._gate = self.node.create_subscription(self._Clock, "/clock", lambda _m: None, qos, raw=True)
        self.start()

    # --- the report ---------------------------------------------------------------------------------------------
    def report(self, complete: bool, end_reason: str, wall: float, out_dir: Path | None,
               extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """report.json content; ``extra`` (e.g. fleet_mission's exit codes) is merged last."""
        boats = []
        starts = []
        for b in self.fleet.boats:
            w = self.boats[b.name]
            st = dict(w.status)
            visited = st.get("visited", [])
            times = st.get("sampled_at", [])
            n = min(len(visited), len(times))
            boats.append({
                "name": b.name,
                "state": w.state,
                "reason": w.fail_reason or st.get("reason", ""),
                "failed": w.failed,
                "times_lost": w.times_lost,
                "visited": visited[:n],
                "sampled_at": times[:n],
                "values": list(st.get("values", []))[:n],
                "decisions": st.get("decisions", 0),
                "decisions_cut": st.get("decisions_cut", 0),
                "retargets": st.get("retargets", 0),
            })
            first = visited[0] if visited else b.start
            starts.append(list(first) if first is not None else None)
        fixed = {
            "complete": complete,
            "end_reason": end_reason,
            "failures": self.failures(),
            "interrupted": end_reason == "interrupted",
            "wall_time_s": wall,
            "mission_wall_s": (time.monotonic() - self.t_clock0) if self.t_clock0 is not None else 0.0,
            "mission_time_s": self.sim_now or 0.0,
            "method": fleet_brain_method(self.fleet),  # adaptive:METHOD with planner.adaptive (run_experiments' name)
            "seed": self.fleet.seed,
            "horizon": self.fleet.horizon,
            "starts": starts,
            "configured_starts": [list(b.start) if b.start is not None else None for b in self.fleet.boats],
            "comm_range": self.fleet.comms.comm_range,
            "comm_range_m": self.fleet.comms.comm_range_m,
            "comm_period": self.fleet.comms.comm_period,
            "lost_after_s": self.lost_after,
            "field": self.fleet.field,
            "bag": str(out_dir / "bag") if (self.bag is not None and out_dir is not None) else None,
            "bag_messages": dict(self.bag.counts) if self.bag is not None else {},
        }
        truth_info = None
        if self.truth is not None:
            from .model import truth_seed

            t = self.fleet.truth
            truth_info = {"field": t.field, "noise_std": t.noise_std, "seed": truth_seed(self.fleet)}
        report = build_report(self.grid, self.fleet.gamma, boats, self.comms_stats, {**fixed, **dict(extra or {})},
                              truth=self.truth, truth_info=truth_info)
        self._fleet_map = self._posterior(report)
        return report

    def _posterior(self, report: dict[str, Any]) -> Any:
        """The fleet's posterior of the measured values: its report section now, its files in :meth:`write`."""
        from .posterior_outputs import fleet_posterior

        return fleet_posterior(report, self.fleet, self.grid, self.truth,
                               [self.boats[b.name].status for b in self.fleet.boats], log=self.log)

    def write(self, report: Mapping[str, Any], out_dir: Path) -> None:
        """Everything :func:`fleet.report.write_outputs` writes, the fleet's posterior maps included."""
        write_outputs(report, self.grid, out_dir, log=self.log, fleet_map=getattr(self, "_fleet_map", None))
