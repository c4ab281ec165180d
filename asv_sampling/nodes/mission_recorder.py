"""mission_recorder: the node that makes ``ros2 launch asv_sampling fleet.launch.py`` a whole mission.

Why a node: under ``ros2 launch`` nothing else decides when the mission starts and ends. This node carries the same
:class:`~asv_sampling.fleet.recorder.MissionRecorder` that fleet_mission runs in-process: it records the rosbag2
bag, opens the clock gate when the graph is ready (sim_clock holds mission time at 0 until then), follows boat
liveness (lost / rejoined), and when every planner is done or failed it writes ``report.json``, ``paths.png`` and
``rewards.png`` into ``out_dir`` and exits 0 (whether the mission was complete is in the report and the log). The
launch file shuts the whole launch down when it exits. A SIGINT (Ctrl-C) still writes a partial report (``end_reason: interrupted``).

It reads the same fleet YAML (``fleet_file``, ``boats``) as the launch, so it knows the roster, the expected
graph and the start cells. It runs on the wall clock (never ``use_sim_time``): readiness, liveness and the time
limit are wall-clock matters.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from rclpy.node import Node

from .diagnostics import Diagnostics, Health
from .params import ParamSpec, declare_specs, node_main, non_negative, non_negative_int, one_of

NAME = "mission_recorder"
SUMMARY = ("Record a fleet mission (bag), start its clock when the graph is ready, end it when every planner is "
           "done or failed, write report.json + plots, exit.")
DEFAULT_OUT = "fleet_mission_out"

SPECS = (
    ParamSpec("fleet_file", "", "fleet YAML ('' = the shipped config/fleet_default.yaml)", read_only=True),
    ParamSpec("boats", 0, "number of boats overriding the YAML (0 = the YAML's)", non_negative_int, read_only=True),
    ParamSpec("out_dir", "", f"folder for report.json, plots and bag ('' = {DEFAULT_OUT}/<date-time>); must not "
              "hold a mission yet", read_only=True),
    ParamSpec("storage", "mcap", "bag storage: mcap | sqlite3", one_of("mcap", "sqlite3"), read_only=True),
    ParamSpec("record", True, "write the rosbag2 bag", read_only=True),
    ParamSpec("ready_timeout", 0.0, "wall seconds to wait for the whole graph before giving up (0 = wait as long "
              "as it takes: under ros2 launch a slow start is not an error; what is missing is logged every 15 s)",
              non_negative, read_only=True),
)
WAITING_LOG_PERIOD = 15.0  # wall seconds between "still waiting for ..." lines


class RecorderSetupError(ValueError):
    """The fleet or the output folder is unusable; the message names the file, field or folder."""


def out_folder(value: str) -> Path:
    """The report folder: ``value``, or a fresh time-stamped one; refuses a folder that already holds a mission."""
    out = Path(value) if value else Path(DEFAULT_OUT) / time.strftime("%Y%m%d-%H%M%S")
    if (out / "bag").exists() or (out / "report.json").exists():
        raise RecorderSetupError(f"out_dir {str(out)!r}: already holds a mission (report.json or bag/); "
                                 "choose a new folder")
    return out


class MissionRecorderNode(Node):
    """Drives a MissionRecorder from a 10 Hz wall-clock timer: waiting -> mission -> settling -> done."""

    def __init__(self) -> None:
        super().__init__(NAME)
        from ..fleet.bag import BagError, BagWriter
        from ..fleet.loading import load_fleet
        from ..fleet.model import FleetConfigError
        from ..fleet.placement import load_field, with_starts
        from ..fleet.processes import build_processes
        from ..fleet.recorder import MissionRecorder

        p = declare_specs(self, SPECS)
        try:
            fleet = load_fleet(p["fleet_file"] or None, {"boats": p["boats"] or None})
            grid = load_field(fleet)
            fleet = with_starts(fleet, grid)
            specs = build_processes(fleet, grid)
        except FleetConfigError as exc:
            raise RecorderSetupError(str(exc)) from None
        self.out = out_folder(p["out_dir"])
        self.out.mkdir(parents=True, exist_ok=True)
        try:
            self.bag = BagWriter(self.out / "bag", p["storage"]).open() if p["record"] else None
        except BagError as exc:
            raise RecorderSetupError(str(exc)) from None
        clock_nodes = sum(1 for s in specs if s.ros and s.name != "sim_clock")
        self.rec = MissionRecorder(self, fleet, grid, clock_nodes=clock_nodes, bag=self.bag,
                                   lost_after=float(fleet.lost_after),
                                   log=lambda s: self.get_logger().info(s.split(": ", 1)[-1]))
        self.t0 = time.monotonic()
        self.phase = "waiting"
        self.end_reason = "stopped before start"
        self.complete = False
        self.settle_until = 0.0
        self.report: dict[str, Any] | None = None
        self.exit_code: int | None = None
        self.ready_timeout = float(p["ready_timeout"])
        self._last_waiting_log = self.t0
        self.get_logger().info(f"{fleet.n_boats} boats from {fleet.source}; report in {self.out}; waiting for the "
                               "graph")
        self.timer = self.create_timer(0.1, self._tick)
        self.diagnostics = Diagnostics(self, self._health, hardware_id="fleet")

    def _health(self) -> Health:
        """/diagnostics: the mission phase, each boat's samples and liveness."""
        boats = self.rec.boats.values()
        values: dict[str, Any] = {"phase": self.phase, "mission_time_s": self.rec.sim_now or 0.0}
        for w in boats:
            live = "failed" if w.failed else "lost" if w.lost else "heard" if w.pose_count else "not yet heard"
            values[f"{w.name}.samples"] = w.status.get("samples", 0)
            values[f"{w.name}.state"] = f"{w.state}, {live}"
        lost = [w.name for w in boats if w.lost and not w.finished]
        if self.phase == "done":
            return Health("ok" if self.complete else "warn", f"mission over: {self.end_reason}", values)
        if lost:
            return Health("warn", f"{self.phase}: lost {', '.join(lost)}", values)
        return Health("ok", self.phase, values)

    def _tick(self) -> None:
        from ..fleet.recorder import FINAL_SETTLE

        now = time.monotonic()
        if self.phase == "waiting":
            missing = self.rec.missing()
            if not missing:
                self.rec.open_clock_gate()
                self.phase = "mission"
                self.end_reason = "interrupted"
                self.get_logger().info(f"graph ready after {now - self.t0:.1f} s; clock started")
            elif self.ready_timeout and now - self.t0 > self.ready_timeout:
                self.end_reason = f"not ready after {self.ready_timeout:.0f} s: missing {', '.join(missing[:6])}"
                self.get_logger().error(self.end_reason)
                self._finish()
            elif now - self._last_waiting_log > WAITING_LOG_PERIOD:
                self._last_waiting_log = now
                more = f" and {len(missing) - 4} more" if len(missing) > 4 else ""
                self.get_logger().info(f"waiting {now - self.t0:.0f} s for: {', '.join(missing[:4])}{more}")
        elif self.phase == "mission":
            reason = self.rec.step(now)
            if reason is not None:
                self.rec.conclude()
                self.end_reason = self.rec.outcome() if reason == "all boats finished" else reason
                self.complete = self.end_reason == "all boats finished"
                self.get_logger().info(f"mission over: {self.end_reason}; collecting the last statuses")
                self.phase, self.settle_until = "settling", now + FINAL_SETTLE
        elif self.phase == "settling" and now >= self.settle_until:
            self._finish()

    def _finish(self) -> None:
        """Close the bag, write the report and plots; set the exit code (ends node_main's spin)."""
        if self.report is not None:
            return
        from ..fleet.report import summary_line

        if self.phase == "mission":
            self.rec.conclude()
        if self.bag is not None:
            self.bag.close()
        self.report = self.rec.report(self.complete, self.end_reason, time.monotonic() - self.t0, self.out)
        self.rec.write(self.report, self.out)
        self.phase = "done"
        log = self.get_logger()
        log.info(summary_line(self.report, NAME))
        for name, why in self.report["failures"].items():
            log.warning(f"{name} failed: {why}")
        log.info(f"report {self.out / 'report.json'}")
        if not self.complete:
            log.warning(f"mission not complete: {self.end_reason}")
        self.exit_code = 0  # the report is written: the recorder did its job (completeness is in the report)

    def close(self) -> None:
        """Stopped (Ctrl-C / launch shutdown) before the end: a partial report all the same."""
        if self.report is None:
            self._finish()


def main(argv: list[str] | None = None) -> int:
    return node_main(argv, NAME, SUMMARY, SPECS, MissionRecorderNode, domain_errors=(RecorderSetupError,))


if __name__ == "__main__":
    raise SystemExit(main())
