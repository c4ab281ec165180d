"""Run a mission: spawn every process of the fleet description, record the topics, stop cleanly, report.

Why in-process recording: fleet_mission's own rclpy node (the *monitor*) subscribes to every mission topic with
``raw=True`` and writes the CDR bytes straight into the rosbag2 bag, and reads the few messages it needs to steer
the mission (planner status, comms stats, /clock, pose liveness) from the same stream. No extra process.

Sequence: write params files -> spawn scoremap_publisher, comms_emulator, per boat sim + planner and sim_clock
(each its own process, namespace /boatN; sim_clock holds simulated time at 0) -> wait until every planner has the
scoremap, every link is matched and every node subscribes /clock -> open the *clock gate* (the monitor's one extra
/clock subscription that sim_clock's ``wait_for_subscribers`` counts: simulated time, i.e. mission time, starts
now; sim_clock's own start-up and discovery overlapped the others') -> wait for every planner's ``done`` (or a boat's
failure: silent longer than ``comms.silence_timeout`` simulated seconds, or its planner exiting), the time limit,
or a stop request (SIGINT) -> stop sim_clock (freezes the mission), collect the final status/stats, SIGINT all
others -> report.json, paths.png, rewards.png. A stop request still yields a (partial) report.

Silence and start-up: a boat's silence is measured from its last pose, and only once it has been heard at all.
Until its first pose a boat is merely *not yet heard*: its simulator must first discover /clock (its timers run on
simulated time) and, on 2 busy cores, DDS discovery of a late participant can take seconds of wall time, which at
x10-x20 is longer than ``silence_timeout`` of simulated time. So a boat never heard fails only after a wall-clock
start-up deadline (``STARTUP_DEADLINE``, and never before ``silence_timeout`` of mission time has passed), with the
reason "never heard". A mission is ``complete`` only when every boat finished, every boat started (was heard and
sampled its start cell) and at least one boat did not fail; otherwise ``end_reason`` and ``failures`` say which
boats failed and why, and fleet_mission exits non-zero.
"""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..procs import ros_env, spawn_module, stop_process
from .bag import BagWriter
from .config import FleetConfig, with_starts
from .processes import ProcessSpec, build_processes
from .report import build_report, plot_report, write_report

READY_TIMEOUT = 90.0  # wall seconds for every process to come up and match (2 shared cores, numba warm-up)
FINAL_SETTLE = 1.5  # wall seconds to collect the last status / comms stats after the clock stops
STARTUP_DEADLINE = 30.0  # wall seconds after the clock starts within which every boat must be heard once


class MissionError(RuntimeError):
    """The mission could not start or a core process died; the message says which process and why."""

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code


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
}
BRIDGE_TOPICS = {
    "fix": ("sensor_msgs/msg/NavSatFix", False),
    "vehicle_state": ("std_msgs/msg/String", False),
}


def mission_topics(fleet: FleetConfig) -> dict[str, tuple[str, bool]]:
    """Every topic the recorder subscribes to, with its type and durability."""
    topics = dict(GLOBAL_TOPICS)
    for b in fleet.boats:
        for rel, info in BOAT_TOPICS.items():
            topics[f"/{b.name}/{rel}"] = info
        if b.autopilot != "sim":
            for rel, info in BRIDGE_TOPICS.items():
                topics[f"/{b.name}/{rel}"] = info
    return topics


def _msg_class(msgtype: str) -> type:
    import importlib

    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


@dataclass
class BoatWatch:
    """What the monitor knows about one boat."""

    name: str
    status: dict = field(default_factory=dict)
    last_pose_sim: float | None = None
    pose_count: int = 0
    first_pose_wall: float | None = None  # monotonic wall time of the first pose (None: never heard)
    first_pose_sim: float | None = None
    announced: bool = False  # first pose logged
    failed: bool = False
    fail_reason: str = ""

    @property
    def state(self) -> str:
        return str(self.status.get("state", "absent"))

    @property
    def finished(self) -> bool:
        return self.failed or self.state in ("done", "failed")


class Monitor:
    """fleet_mission's own node: records every topic into the bag and tracks mission progress."""

    def __init__(self, fleet: FleetConfig, bag: BagWriter | None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.serialization import deserialize_message
        from rclpy.signals import SignalHandlerOptions

        from ..nodes.topics import latched_qos

        self._deser = deserialize_message
        self.context = Context()
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("fleet_mission", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.bag = bag
        self.boats = {b.name: BoatWatch(b.name) for b in fleet.boats}
        self.comms_stats: dict = {}
        self.stats_wall: float = 0.0
        self.sim_now: float | None = None
        self.clock_ticks = 0
        self.scoremap_seen = False
        self._gate: Any = None
        self._String = _msg_class("std_msgs/msg/String")
        self._Clock = _msg_class("rosgraph_msgs/msg/Clock")
        self.topics = mission_topics(fleet)
        latched = latched_qos()
        volatile = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, (msgtype, is_latched) in self.topics.items():
            if bag is not None:
                bag.add_topic(topic, msgtype)
            qos = latched if is_latched else volatile
            if topic.endswith(("/fix", "/vehicle_state")):
                qos = best_effort  # the bridge's QoS is its own; best-effort volatile matches any publisher
            self.node.create_subscription(
                _msg_class(msgtype), topic, lambda data, t=topic: self._on_raw(t, data), qos, raw=True
            )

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
                self.stats_wall = time.monotonic()
            except ValueError:
                pass
        elif topic == "/scoremap":
            self.scoremap_seen = True
        elif topic.endswith("/planner/status"):
            name = topic.split("/")[1]
            try:
                self.boats[name].status = json.loads(self._deser(data, self._String).data)
            except (ValueError, KeyError):
                pass
        elif topic.endswith("/pose"):
            w = self.boats.get(topic.split("/")[1])
            if w is not None:
                if w.pose_count == 0:
                    w.first_pose_wall = time.monotonic()
                    w.first_pose_sim = self.sim_now
                w.pose_count += 1
                w.last_pose_sim = self.sim_now

    def spin(self, seconds: float) -> None:
        """Process callbacks for about ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                break
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def count_publishers(self, topic: str) -> int:
        return self.node.count_publishers(topic)

    def open_clock_gate(self) -> None:
        """Subscribe /clock once more: the last subscription sim_clock waits for before time starts."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        if self._gate is None:
            qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
            self._gate = self.node.create_subscription(self._Clock, "/clock", lambda _m: None, qos, raw=True)

    def count_subscribers(self, topic: str) -> int:
        return self.node.count_subscribers(topic)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@dataclass
class Running:
    spec: ProcessSpec
    proc: subprocess.Popen
    log: Path


def _tail(path: Path, n: int = 3) -> str:
    try:
        lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return " | ".join(lines[-n:])


def _error_line(path: Path) -> str:
    """The child's own one-line error (``prog: error: ...``) if it printed one, else its last lines."""
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError:
        return ""
    for ln in reversed(lines):
        if ": error: " in ln:
            return ln.strip()
    return _tail(path)


class MissionRunner:
    """One mission run; :meth:`run` returns the report (also written to ``out_dir``)."""

    def __init__(
        self,
        fleet: FleetConfig,
        grid: Any,
        out_dir: str | Path,
        *,
        storage: str = "sqlite3",
        record: bool = True,
        log: Callable[[str], None] = print,
        stop_event: threading.Event | None = None,
    ) -> None:
        self.fleet = with_starts(fleet, grid) if any(b.start is None for b in fleet.boats) else fleet
        self.grid = grid
        self.out = Path(out_dir)
        self.storage = storage
        self.record = record
        self.log = log
        self.stop_event = stop_event or threading.Event()
        self.running: list[Running] = []
        self.specs: list[ProcessSpec] = []
        self.notes: list[str] = []

    # --- processes -----------------------------------------------------------------------------------------
    def _env(self) -> dict[str, str]:
        return ros_env(log_dir=self.out / "logs" / "ros")

    def _spawn(self, spec: ProcessSpec) -> Running:
        params_dir = self.out / "params"
        logs = self.out / "logs"
        params_file = None
        if spec.ros:
            params_file = params_dir / f"{spec.key}.yaml"
            params_file.write_text(spec.params_yaml())
        log_path = logs / f"{spec.key}.log"
        fh = open(log_path, "w")  # noqa: SIM115 - handed to the child, closed by the OS when it exits
        try:
            proc = spawn_module(spec.module, spec.ros_args(params_file), env=self._env(), stdout=fh,
                                stderr=subprocess.STDOUT)
        finally:
            fh.close()
        r = Running(spec, proc, log_path)
        self.running.append(r)
        return r

    def _check_children(self, phase: str) -> None:
        """A process that exits before the mission ends is fatal, except a boat's own (the boat failed)."""
        for r in self.running:
            code = r.proc.poll()
            if code is None:
                continue
            if r.spec.boat is not None and phase == "mission":
                w = self.monitor.boats[r.spec.boat]
                if not w.finished:
                    w.failed = True
                    w.fail_reason = f"{r.spec.key} exited with code {code}: {_error_line(r.log)}"
                    self.log(f"fleet_mission: {r.spec.boat} failed: {w.fail_reason}")
                continue
            if r.spec.name == "sim_clock" and phase == "mission":
                raise MissionError(f"sim_clock exited with code {code}: {_error_line(r.log)}")
            if r.spec.boat is None or phase != "mission":
                raise MissionError(
                    f"{r.spec.key} exited with code {code} during {phase}: {_error_line(r.log)} (log {r.log})",
                    code=2 if code == 2 else 1,
                )

    def _stop_all(self) -> dict[str, int | None]:
        """SIGINT every process (sim_clock first, so the mission freezes), then wait; escalate if needed."""
        import signal

        codes: dict[str, int | None] = {}
        for r in self.running:
            if r.proc.poll() is None:
                try:
                    r.proc.send_signal(signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + 10.0
        for r in self.running:
            try:
                r.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                stop_process(r.proc, timeout=1.0)
            codes[r.spec.key] = r.proc.returncode
        return codes

    # --- phases ----------------------------------------------------------------------------------------------
    def _ready(self) -> list[str]:
        """What is still missing before the clock may start (empty when ready)."""
        m = self.monitor
        missing = []
        if not m.scoremap_seen:
            missing.append("/scoremap")
        # Another mission (or a test's leftover) on this ROS_DOMAIN_ID would drive our nodes with its /clock and
        # mix its boats' poses with ours. Leftovers of a killed process vanish when their DDS lease expires.
        domain = os.environ.get("ROS_DOMAIN_ID", "0")
        clocks = m.count_publishers("/clock")
        if clocks != 1:
            missing.append("/clock publisher (sim_clock)" if clocks == 0 else
                           f"a single /clock publisher ({clocks} on ROS_DOMAIN_ID {domain}: another mission?)")
        if m.count_publishers("/scoremap") > 1:
            missing.append(f"a single /scoremap publisher (another mission on ROS_DOMAIN_ID {domain}?)")
        want = sum(1 for s in self.specs if s.ros and s.name != "sim_clock") + 1  # every sim-time node + recorder
        have = m.count_subscribers("/clock")
        if have < want:
            missing.append(f"/clock subscribers ({have} of {want})")
        for b in self.fleet.boats:
            w = m.boats[b.name]
            if w.state != "running":
                missing.append(f"{b.name} planner (state {w.state})")
            ns = f"/{b.name}"
            if m.count_publishers(f"{ns}/pose") < 1:
                missing.append(f"{ns}/pose publisher")
            if m.count_subscribers(f"{ns}/waypoint") < 2:  # simulator or bridge + recorder
                missing.append(f"{ns}/waypoint subscriber")
            if m.count_subscribers(f"{ns}/pose") < 3:  # planner + comms_emulator + recorder
                missing.append(f"{ns}/pose subscribers")
            if m.count_subscribers(f"{ns}/visits_in") < 2 or m.count_publishers(f"{ns}/visits_in") < 1:
                missing.append(f"{ns}/visits_in link")
            if m.count_subscribers(f"{ns}/visits_out") < 2:  # comms_emulator + recorder
                missing.append(f"{ns}/visits_out subscriber")
        return missing

    def run(self) -> dict[str, Any]:
        t_wall0 = time.monotonic()
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "params").mkdir(exist_ok=True)
        (self.out / "logs").mkdir(exist_ok=True)
        # sim_clock waits for every sim-time node, the recorder and the clock gate (see the module docstring)
        specs = build_processes(self.fleet, self.grid, journal_dir=self.out / "journal", clock_subscribers=2)
        self.specs = specs
        (self.out / "journal").mkdir(exist_ok=True)
        (self.out / "fleet.json").write_text(json.dumps(self.fleet.to_dict(), indent=1))
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # same discovery as the children
        bag = BagWriter(self.out / "bag", self.storage).open() if self.record else None
        self.monitor = Monitor(self.fleet, bag)
        complete = False
        end_reason = "not started"
        t_clock0: float | None = None
        codes: dict[str, int | None] = {}
        try:
            clock = None
            for spec in specs:
                r = self._spawn(spec)
                if spec.name == "sim_clock":
                    clock = r
            self.log(f"fleet_mission: started {len(self.running)} processes; waiting for the graph to match")
            deadline = time.monotonic() + READY_TIMEOUT
            missing = self._ready()
            while missing:
                if self.stop_event.is_set():
                    end_reason = "stopped before start"
                    break
                self._check_children("start-up")
                if time.monotonic() > deadline:
                    raise MissionError(f"not ready after {READY_TIMEOUT:.0f} s: missing {', '.join(missing[:6])}")
                self.monitor.spin(0.1)
                missing = self._ready()
            if not self.stop_event.is_set():
                if self.monitor.sim_now:
                    self.log(f"fleet_mission: warning: /clock already at {self.monitor.sim_now:.1f} s before the "
                             "start: something else on this ROS_DOMAIN_ID subscribes /clock")
                self.monitor.open_clock_gate()
                t_clock0 = time.monotonic()
                self.log(f"fleet_mission: graph ready after {t_clock0 - t_wall0:.1f} s; clock started "
                         f"(x{self.fleet.sim.time_scale:g})")
                end_reason = self._mission_loop(t_clock0)
                if end_reason == "all boats finished":
                    end_reason = self._outcome()
                complete = end_reason == "all boats finished"
                if clock is not None and clock.proc.poll() is None:
                    stop_process(clock.proc, timeout=3.0)
                self.monitor.spin(FINAL_SETTLE)  # last statuses and comms stats (stats_period is 1 s)
        finally:
            codes = self._stop_all()
            self.monitor.close()
            if bag is not None:
                bag.close()
        wall = time.monotonic() - t_wall0
        report = self._report(complete, end_reason, wall, t_clock0, codes)
        write_report(report, self.out)
        try:
            plot_report(self.grid, report, self.out)
        except Exception as exc:  # noqa: BLE001 - a plotting failure must not lose the report
            self.log(f"fleet_mission: warning: plots not written: {exc}")
        return report

    def _mission_loop(self, t_clock0: float) -> str:
        m = self.monitor
        silence = float(self.fleet.comms.silence_timeout)
        first_sim: float | None = None
        last_progress = time.monotonic()
        while True:
            m.spin(0.1)
            if self.stop_event.is_set():
                return "interrupted"
            self._check_children("mission")
            if m.sim_now is not None and first_sim is None:
                first_sim = m.sim_now
            for w in m.boats.values():
                if w.first_pose_wall is not None and not w.announced:
                    w.announced = True
                    self.log(f"fleet_mission: {w.name} first pose {w.first_pose_wall - t_clock0:.1f} s after "
                             f"the clock started (mission time {w.first_pose_sim or 0.0:.1f} s)")
            if m.sim_now is not None and first_sim is not None:
                waited = time.monotonic() - t_clock0
                for w in m.boats.values():
                    if w.finished:
                        continue
                    reason = self._silence(w, m.sim_now, first_sim, waited, silence)
                    if reason:
                        w.failed = True
                        w.fail_reason = reason
                        self.log(f"fleet_mission: {w.name} failed: {w.fail_reason}")
            if all(w.finished for w in m.boats.values()):
                return "all boats finished"
            if time.monotonic() - t_clock0 > self.fleet.time_limit:
                return f"time limit {self.fleet.time_limit:g} s reached"
            if time.monotonic() - last_progress > 10.0:
                last_progress = time.monotonic()
                steps = {n: w.status.get("samples", 0) for n, w in m.boats.items()}
                self.log(f"fleet_mission: t={m.sim_now or 0:.0f} s samples {steps}")

    @staticmethod
    def _silence(w: BoatWatch, sim_now: float, first_sim: float, waited: float, silence: float) -> str:
        """Why boat ``w`` counts as failed for silence now ('' while it does not).

        Heard boats: more than ``silence`` mission seconds since their last pose. Boats never heard: only after
        ``STARTUP_DEADLINE`` wall seconds since the clock started *and* ``silence`` mission seconds, because a
        slow start (DDS discovery of /clock under load) is not a silent boat.
        """
        if w.last_pose_sim is not None:
            gap = sim_now - w.last_pose_sim
            if gap > silence:
                return f"no pose for {gap:.1f} s of mission time (silent since {w.last_pose_sim:.1f} s)"
            return ""
        if w.pose_count == 0 and waited > STARTUP_DEADLINE and sim_now - first_sim > silence:
            return (f"never heard: no pose in the first {waited:.0f} s of wall time ({sim_now - first_sim:.1f} s "
                    f"of mission time) after the clock started")
        return ""

    def _outcome(self) -> str:
        """Every boat finished: 'all boats finished' only if each one started and not every one failed."""
        watches = [self.monitor.boats[b.name] for b in self.fleet.boats]
        not_started = [w.name for w in watches if w.pose_count == 0 or not w.status.get("visited")]
        failed = [w.name for w in watches if w.failed or w.state == "failed"]
        if failed and len(failed) == len(watches):
            return f"all boats failed ({', '.join(failed)})"
        if not_started:
            return f"never started: {', '.join(not_started)}"
        return "all boats finished"

    def _failures(self) -> dict[str, str]:
        """{boat: why} for every boat that failed, never started or did not finish."""
        out: dict[str, str] = {}
        for b in self.fleet.boats:
            w = self.monitor.boats[b.name]
            if w.failed or w.state == "failed":
                out[b.name] = w.fail_reason or str(w.status.get("reason", "")) or f"planner state {w.state}"
            elif w.pose_count == 0:
                out[b.name] = "never heard: no pose received"
            elif not w.status.get("visited"):
                out[b.name] = f"never sampled its start cell (planner state {w.state})"
        return out

    def _report(self, complete: bool, reason: str, wall: float, t_clock0: float | None,
                codes: dict[str, int | None]) -> dict[str, Any]:
        m = self.monitor
        boats = []
        for b in self.fleet.boats:
            w = m.boats[b.name]
            st = dict(w.status)
            visited = st.get("visited", [])
            times = st.get("sampled_at", [])
            n = min(len(visited), len(times))
            boats.append({
                "name": b.name,
                "state": w.state,
                "reason": w.fail_reason or st.get("reason", ""),
                "failed": w.failed,
                "visited": visited[:n],
                "sampled_at": times[:n],
            })
        extra = {
            "complete": complete,
            "end_reason": reason,
            "failures": self._failures(),
            "interrupted": reason == "interrupted",
            "wall_time_s": wall,
            "mission_wall_s": (time.monotonic() - t_clock0) if t_clock0 is not None else 0.0,
            "mission_time_s": m.sim_now or 0.0,
            "seed": self.fleet.seed,
            "horizon": self.fleet.horizon,
            "starts": [list(b.start) for b in self.fleet.boats],
            "comm_range": self.fleet.comms.comm_range,
            "comm_range_m": self.fleet.comms.comm_range_m,
            "comm_period": self.fleet.comms.comm_period,
            "field": self.fleet.field,
            "exit_codes": codes,
            "bag": str(self.out / "bag") if self.record else None,
            "bag_messages": dict(m.bag.counts) if m.bag is not None else {},
        }
        return build_report(self.grid, self.fleet.gamma, boats, m.comms_stats, extra)
