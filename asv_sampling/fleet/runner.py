"""Run a mission: spawn every process of the fleet description, record the topics, stop cleanly, report.

Why in-process recording: fleet_mission's own rclpy node (the *monitor*) subscribes to every mission topic with
``raw=True`` and writes the CDR bytes straight into the rosbag2 bag, and reads the few messages it needs to steer
the mission (planner status, comms stats, /clock, pose liveness) from the same stream. No extra process.

Sequence: write params files -> spawn scoremap_publisher, comms_emulator, per boat sim + planner (each its own
process, namespace /boatN) -> wait until every planner has the scoremap and every link is matched -> spawn
sim_clock (simulated time, i.e. mission time, starts now) -> wait for every planner's ``done`` (or a boat's
failure: silent longer than ``comms.silence_timeout`` simulated seconds, or its planner exiting), the time limit,
or a stop request (SIGINT) -> stop sim_clock (freezes the mission), collect the final status/stats, SIGINT all
others -> report.json, paths.png, rewards.png. A stop request still yields a (partial) report.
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
from .description import FleetConfig, ProcessSpec, build_processes, with_starts
from .report import build_report, plot_report, write_report

READY_TIMEOUT = 90.0  # wall seconds for every process to come up and match (2 shared cores, numba warm-up)
FINAL_SETTLE = 1.5  # wall seconds to collect the last status / comms stats after the clock stops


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
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.serialization import deserialize_message
        from rclpy.signals import SignalHandlerOptions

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
        self.scoremap_seen = False
        self._String = _msg_class("std_msgs/msg/String")
        self._Clock = _msg_class("rosgraph_msgs/msg/Clock")
        self.topics = mission_topics(fleet)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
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
        specs = build_processes(self.fleet, self.grid, journal_dir=self.out / "journal", clock_subscribers=1)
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
            clock_spec = next(s for s in specs if s.name == "sim_clock")
            for spec in specs:
                if spec is not clock_spec:
                    self._spawn(spec)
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
                clock = self._spawn(clock_spec)
                t_clock0 = time.monotonic()
                self.log(f"fleet_mission: graph ready after {t_clock0 - t_wall0:.1f} s; clock started "
                         f"(x{self.fleet.sim.time_scale:g})")
                end_reason = self._mission_loop(t_clock0)
                complete = end_reason == "all boats finished"
                if clock.proc.poll() is None:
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
            if m.sim_now is not None:
                for w in m.boats.values():
                    if w.finished:
                        continue
                    ref = w.last_pose_sim if w.last_pose_sim is not None else first_sim
                    if ref is not None and m.sim_now - ref > silence:
                        w.failed = True
                        w.fail_reason = f"no pose for {m.sim_now - ref:.1f} s of mission time (silent)"
                        self.log(f"fleet_mission: {w.name} failed: {w.fail_reason}")
            if all(w.finished for w in m.boats.values()):
                return "all boats finished"
            if time.monotonic() - t_clock0 > self.fleet.time_limit:
                return f"time limit {self.fleet.time_limit:g} s reached"
            if time.monotonic() - last_progress > 10.0:
                last_progress = time.monotonic()
                steps = {n: w.status.get("samples", 0) for n, w in m.boats.items()}
                self.log(f"fleet_mission: t={m.sim_now or 0:.0f} s samples {steps}")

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
