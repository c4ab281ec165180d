"""Run a mission: spawn every process of the fleet description, let the mission recorder judge it, stop, report.

Why in-process: fleet_mission's own rclpy node carries the :class:`~asv_sampling.fleet.recorder.MissionRecorder`
(the same one ``ros2 launch`` runs as the ``mission_recorder`` node): it records the bag and decides readiness,
the clock gate, liveness (lost / rejoined boats), the end and the report from the topics alone. This module adds
only what needs process handles: spawning, a child's exit (a boat's process exiting fails that boat; a core
process exiting aborts the mission), Ctrl-C (``stop_event``: a partial report), and the exit codes in the report.

Sequence: write params files -> spawn scoremap_publisher, comms_emulator, per boat sim + planner and sim_clock
(each its own process, namespace /boatN; sim_clock holds simulated time at 0) -> the recorder says the graph is
ready -> it opens the clock gate (mission time starts) -> the recorder says the mission is over (or the time
limit, or a stop request) -> stop sim_clock (freezes the mission), collect the final status/stats, SIGINT all
others -> report.json, paths.png, rewards.png. fleet_mission exits non-zero unless the mission is complete.
"""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..procs import ros_env, spawn_module, stop_process, stop_processes
from .bag import DEFAULT_STORAGE, BagWriter
from .model import FleetConfig
from .placement import with_starts
from .processes import ProcessSpec, build_processes
from .recorder import FINAL_SETTLE, READY_TIMEOUT, MissionRecorder


class MissionError(RuntimeError):
    """The mission could not start or a core process died; the message says which process and why."""

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code


class _RecorderNode:
    """fleet_mission's own rclpy node (own context, no signal handlers: Ctrl-C is fleet_mission's) + recorder."""

    def __init__(self, fleet: FleetConfig, grid: Any, bag: BagWriter | None, clock_nodes: int,
                 lost_after: float, log: Callable[[str], None]) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions

        self.context = Context()
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("fleet_mission", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.recorder = MissionRecorder(self.node, fleet, grid, clock_nodes=clock_nodes, bag=bag,
                                        lost_after=lost_after, log=log, prefix="fleet_mission")

    def spin(self, seconds: float) -> None:
        """Process callbacks for about ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                break
            self.executor.spin_once(timeout_sec=min(left, 0.05))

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
        storage: str = DEFAULT_STORAGE,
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
                self.recorder.fail(r.spec.boat, f"{r.spec.key} exited with code {code}: {_error_line(r.log)}")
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
        codes = stop_processes([r.proc for r in self.running], timeout=10.0)
        return {r.spec.key: code for r, code in zip(self.running, codes, strict=True)}

    # --- phases ----------------------------------------------------------------------------------------------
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
        clock_nodes = sum(1 for s in specs if s.ros and s.name != "sim_clock")
        self.own = _RecorderNode(self.fleet, self.grid, bag, clock_nodes,
                                 float(self.fleet.lost_after), self.log)
        rec = self.recorder = self.own.recorder
        complete = False
        end_reason = "not started"
        codes: dict[str, int | None] = {}
        try:
            clock = None
            for spec in specs:
                r = self._spawn(spec)
                if spec.name == "sim_clock":
                    clock = r
            self.log(f"fleet_mission: started {len(self.running)} processes; waiting for the graph to match")
            deadline = time.monotonic() + READY_TIMEOUT
            missing = rec.missing()
            while missing:
                if self.stop_event.is_set():
                    end_reason = "stopped before start"
                    break
                self._check_children("start-up")
                if time.monotonic() > deadline:
                    raise MissionError(f"not ready after {READY_TIMEOUT:.0f} s: missing {', '.join(missing[:6])}")
                self.own.spin(0.1)
                missing = rec.missing()
            if not self.stop_event.is_set():
                rec.open_clock_gate()
                self.log(f"fleet_mission: graph ready after {time.monotonic() - t_wall0:.1f} s; clock started "
                         f"(x{self.fleet.sim.time_scale:g})")
                end_reason = self._mission_loop()
                rec.conclude()
                if end_reason == "all boats finished":
                    end_reason = rec.outcome()
                complete = end_reason == "all boats finished"
                if clock is not None and clock.proc.poll() is None:
                    stop_process(clock.proc, timeout=3.0)
                self.own.spin(FINAL_SETTLE)  # last statuses and comms stats (stats_period is 1 s)
        finally:
            codes = self._stop_all()
            self.own.close()
            if bag is not None:
                bag.close()
        report = rec.report(complete, end_reason, time.monotonic() - t_wall0, self.out, {"exit_codes": codes})
        rec.write(report, self.out)
        return report

    def _mission_loop(self) -> str:
        while True:
            self.own.spin(0.1)
            if self.stop_event.is_set():
                return "interrupted"
            self._check_children("mission")
            reason = self.recorder.step()
            if reason is not None:
                return reason
