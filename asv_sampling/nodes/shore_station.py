"""shore_station: the optional shore laptop: starts the fleet, aborts it, pauses a boat, and shows what it hears.

Why it is built this way (docs/DEPLOY.md):
- It is the shore computer's one participant on the fleet domain (``nodes/fleet_context.FleetParticipant``); its
  services and displays are on the shore's own domain, where the operator's tools (``ros2 service call``, RViz,
  Foxglove) find them: ``/fleet/start``, ``/fleet/abort``, ``/<boat>/pause``, ``/<boat>/resume``
  (std_srvs/Trigger), ``/<boat>/fleet_status`` (the boat's latest summary, JSON, latched), ``/diagnostics`` (one
  status per boat), ``/fleet/markers`` (each boat where it last said it was).
- Commands are signed with the shore's key (``core.fleet_commands.ShoreCommands``: Ed25519, counters strictly
  increasing across restarts) and repeated every ``command_period`` seconds until every boat acknowledges them
  in its status. ``send_start``: the start goes out when the station starts. Without the private key it can only
  watch (``monitor_only``), and says so.
- Nothing on the boats depends on it: they start at ``start_at`` without it and keep their own records. It records
  a bag of what reached it (``out_dir/bag``) and ``shore_report.json``, and exits 0 once every boat said its
  mission ended (1 at ``time_limit``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import String, UInt8MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ..core.fleet_commands import CommandError, ShoreCommands
from ..core.fleet_link import ShoreView
from . import topics
from .conversions import bytes_msg
from .fleet_context import FleetParticipant
from .params import (
    ParamSpec,
    declare_specs,
    node_main,
    non_negative,
    positive,
    publish_safely,
)

NAME = "shore_station"
SUMMARY = "The fleet's optional shore station: signed start / abort / pause / resume, what it hears, a bag."
PERIOD = 0.5  # wall seconds between command repeats checks and displays
PROGRESS_PERIOD = 10.0

SPECS = (
    ParamSpec("fleet_file", "", "the fleet YAML every boat carries", read_only=True),
    ParamSpec("out_dir", "", "where the shore's bag and shore_report.json go", read_only=True),
    ParamSpec("keys", "", "the fleet's key store (the shore's command private key)", read_only=True),
    ParamSpec("command_period", 2.0, "seconds between repeats of an unacknowledged command", positive,
              read_only=True),
    ParamSpec("monitor_only", False, "watch only: no command key, no commands", read_only=True),
    ParamSpec("send_start", True, "send the start command at once", read_only=True),
    ParamSpec("start_delay", 0.0, "a start it sends says: start this many seconds from now (0 = now)",
              non_negative, read_only=True),
    ParamSpec("record", True, "record a bag of what reached the shore", read_only=True),
    ParamSpec("time_limit", 0.0, "wall seconds before the station gives up waiting (0 = none)", non_negative,
              read_only=True),
)


class ShoreStation(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        self.fleet_side = FleetParticipant.from_env()  # first: the computer's fleet participant is participant 0
        super().__init__(NAME)
        from ..core.auth import KeyStore, KeyStoreError, SenderCounter
        from ..fleet.bag import BagWriter
        from ..fleet.loading import load_fleet
        from ..fleet.model import FleetConfigError
        from ..fleet.placement import load_field

        p = self.p = declare_specs(self, SPECS)
        self.fleet = fleet = load_fleet(p["fleet_file"] or None)
        self.grid = load_field(fleet)
        self.out = Path(p["out_dir"] or "shore_out")
        self.out.mkdir(parents=True, exist_ok=True)
        names = tuple(b.name for b in fleet.boats)
        self.view = ShoreView(names, silence=3.0 * float(fleet.network.status_period))
        self.commands: ShoreCommands | None = None
        if not p["monitor_only"]:
            try:
                key = KeyStore(p["keys"]).command_private_key()
            except KeyStoreError as exc:
                raise FleetConfigError(f"{exc}; make the keys with `fleet_keys init {fleet.source}` or watch only "
                                       "with --monitor-only") from None
            counter = SenderCounter(self.out / "command_counter")
            self.commands = ShoreCommands(fleet.fleet_id, names, key, counter.next, float(p["command_period"]))
        n = fleet.n_boats
        f = self.fleet_side.node
        self.command_pub = f.create_publisher(UInt8MultiArray, topics.FLEET_COMMAND, topics.fleet_command_qos(n))
        raw = {topics.FLEET_STATUS: ("std_msgs/msg/String", topics.fleet_status_qos(n + 1)),
               topics.FLEET_VISITS: ("std_msgs/msg/UInt8MultiArray", topics.fleet_visits_qos(n + 1)),
               topics.FLEET_COMMAND: ("std_msgs/msg/UInt8MultiArray", topics.fleet_command_qos(n))}
        from ..fleet.boat_recorder import next_bag_path

        self.bag = BagWriter(next_bag_path(self.out)).open() if p["record"] else None
        from ..fleet.recorder import msg_class

        for topic, (msgtype, qos) in raw.items():
            if self.bag is not None:
                self.bag.add_topic(topic, msgtype)
            f.create_subscription(msg_class(msgtype), topic, lambda d, t=topic: self._on_raw(t, d), qos, raw=True)
        self.heard = dict.fromkeys(raw, 0)
        self.status_pubs = {b: self.create_publisher(String, f"/{b}/fleet_status", topics.latched_qos()) for b in names}
        self.marker_pub = self.create_publisher(MarkerArray, topics.MARKERS, 10)
        from diagnostic_msgs.msg import DiagnosticArray

        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_service(Trigger, "/fleet/start", lambda q, r: self._serve(r, "start"))
        self.create_service(Trigger, "/fleet/abort", lambda q, r: self._serve(r, "abort"))
        for b in names:
            for cmd in ("pause", "resume"):
                self.create_service(Trigger, f"/{b}/{cmd}", lambda q, r, b=b, c=cmd: self._serve(r, c, b))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self.fleet_side.spin_some, clock=steady)
        self.create_timer(PERIOD, self._tick, clock=steady)
        self.exit_code: int | None = None
        self.t0 = time.monotonic()
        self._progress = self.t0
        self._ended_at: float | None = None
        self.get_logger().info(f"shore station for {', '.join(names)}: {self.fleet_side.description}, "
                               + ("watching only (no commands)" if self.commands is None else "commands signed"))
        if self.commands is not None and p["send_start"]:
            self._issue("start", at=time.time() + float(p["start_delay"]))

    # --- commands ------------------------------------------------------------------------------------------
    def _issue(self, cmd: str, boat: str | None = None, at: float | None = None) -> str:
        assert self.commands is not None
        data = self.commands.issue(cmd, time.time(), boat=boat, at=at)
        publish_safely(self.fleet_side.node, self.command_pub, bytes_msg(data))
        what = f"{cmd} {boat}" if boat else cmd
        self.get_logger().info(f"command {what} sent; repeated until every boat acknowledges")
        return what

    def _serve(self, response: Any, cmd: str, boat: str | None = None) -> Any:
        if self.commands is None:
            response.success, response.message = False, "watching only: no shore command key"
            return response
        try:
            at = time.time() + float(self.p["start_delay"]) if cmd == "start" else None
            what = self._issue(cmd, boat, at=at)
        except CommandError as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success, response.message = True, f"{what} sent to the fleet (repeated until acknowledged)"
        return response

    # --- what it hears -------------------------------------------------------------------------------------
    def _on_raw(self, topic: str, data: bytes) -> None:
        from rclpy.serialization import deserialize_message

        self.heard[topic] += 1
        if self.bag is not None:
            self.bag.write(topic, time.time_ns(), data)
        if topic != topics.FLEET_STATUS:
            return
        try:
            summary = json.loads(deserialize_message(data, String).data)
        except ValueError:
            return
        name = self.view.hear(summary, time.time())
        if name is None:
            return
        publish_safely(self, self.status_pubs[name], String(data=json.dumps(summary)))
        if self.commands is not None:
            for done in self.commands.ack(name, summary.get("acks", [])):
                self.get_logger().info(f"{name} acknowledged {done}")

    def _tick(self) -> None:
        now = time.time()
        if self.commands is not None:
            for data in self.commands.due(now):
                publish_safely(self.fleet_side.node, self.command_pub, bytes_msg(data))
        self._display(now)
        if time.monotonic() - self._progress > PROGRESS_PERIOD:
            self._progress = time.monotonic()
            waiting = self.commands.waiting() if self.commands is not None else {}
            self.get_logger().info(self.view.line(now) + (f"; unacknowledged {waiting}" if waiting else ""))
        limit = float(self.p["time_limit"])
        if self.view.finished:
            self._ended_at = self._ended_at or time.monotonic()
            if time.monotonic() - self._ended_at > 2.0:
                self.get_logger().info("every boat's mission ended: " + self.view.line(now))
                self.exit_code = 0
        elif limit > 0 and time.monotonic() - self.t0 > limit:
            self.get_logger().warning(f"time limit {limit:g} s: " + self.view.line(now))
            self.exit_code = 1

    def _display(self, now: float) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        from .diagnostics import LEVELS
        from .radio_report import fleet_markers

        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        for name in self.view.boats:
            level, text = self.view.health(name, now)
            s = self.view.latest.get(name, {})
            arr.status.append(DiagnosticStatus(level=bytes([LEVELS[level]]), name=f"/{name}/fleet_status",
                                               message=text, hardware_id=name,
                                               values=[KeyValue(key=str(k), value=str(v)) for k, v in s.items()]))
        publish_safely(self, self.diag_pub, arr)
        publish_safely(self, self.marker_pub, fleet_markers(self._radio(now), {b: [] for b in self.view.boats}, 0.0,
                                                            arr.header.stamp, self.grid.resolution))

    def _radio(self, now: float) -> Any:
        """The boats where they last said they were, as the markers' radio model at time 0 = now (silent ones
        greyed)."""
        import math

        from ..core.comms import comm_range_cells
        from ..core.radio import RadioModel, RadioSettings

        c = self.fleet.comms
        metres = comm_range_cells(self.grid, c.comm_range if c.comm_range_m is None else None,
                                  c.comm_range_m) * self.grid.resolution
        radio = RadioModel(list(self.view.boats), RadioSettings(range=metres if math.isfinite(metres) else None,
                                                                silence_timeout=self.view.silence))
        for name, s in self.view.latest.items():
            if s.get("cell") is not None:
                radio.update_position(name, self.grid.cell_center(tuple(s["cell"])), self.view.heard[name] - now)
        return radio

    def close(self) -> None:
        report = {"boats": self.view.latest, "heard_wall": self.view.heard, "messages_heard": self.heard,
                  "unacknowledged": self.commands.waiting() if self.commands is not None else {},
                  "finished": self.view.finished, "fleet_id": self.fleet.fleet_id}
        (self.out / "shore_report.json").write_text(json.dumps(report, indent=1))
        if self.bag is not None:
            self.bag.close()
        self.fleet_side.close()


def main(argv: list[str] | None = None) -> int:
    from ..fleet.bag import BagError
    from ..fleet.model import FleetConfigError

    return node_main(argv, NAME, SUMMARY, SPECS, ShoreStation, (FleetConfigError, BagError))


if __name__ == "__main__":
    raise SystemExit(main())
