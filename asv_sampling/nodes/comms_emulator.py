"""comms_emulator: the fleet's radio. Relays each boat's visit broadcasts only to boats in range.

Why: boats must hear each other exactly as the paper's disk model says, and the planners must never talk to each
other directly, so a test or rehearsal exercises the same message path as a fleet on long-range radios. The radio
itself (range, liveness, loss, latency, bandwidth queue, counters) is ``core.radio.RadioModel``, the model the core
simulator's channel runs; this node only turns messages and parameters into its calls and publishes what it
delivers.

- ``roster``: the boats it serves. For each it subscribes ``/<boat>/pose`` and ``/<boat>/visits_out`` and publishes
  ``/<boat>/visits_in``; topics of boats outside the roster are never subscribed (their messages are ignored).
  Payloads must decode with ``core.comms.decode_visits``; junk is dropped, counted (``rejected``) and logged.
  Poses must be finite and in the ``map`` frame (or unnamed); others are ignored with a warning.
- Range (``core.radio.within_range`` on map-frame positions, inclusive): ``comm_range_m`` metres when >= 0, else
  ``comm_range`` x D_max, with D_max from the latched ``/scoremap`` (until it arrives nothing can be gated: messages
  are dropped and counted as ``no_map``). A range of 0 means no communication, even between co-located boats.
- A boat is *alive* while heard (pose or visits) within ``silence_timeout`` seconds; forgotten boats are neither
  relayed to nor from until heard again. The gate is evaluated when the sender's radio starts transmitting.
- Loss: each (message, receiver) delivery is dropped with ``loss_probability``, drawn from a generator seeded by
  ``seed`` in transmission order, then roster order, so the same message order gives the same losses.
- Bandwidth (``bandwidth`` bytes/s per sender, 0 = unlimited): each sender's radio serialises its messages; a message
  of n bytes occupies the radio n/bandwidth seconds and waits (FIFO) while the radio is busy; when more than
  ``queue_limit`` messages wait, the OLDEST waiting one is dropped (``dropped_queue``), so fresh visits win.
  Delivery time = transmission start + n/bandwidth + ``latency``. Deliveries due at once are published from the
  visits callback; later ones by a 10 ms (wall) timer, when their node-clock time has come.
- Times are node-clock seconds, i.e. simulated seconds under ``use_sim_time`` (what fleet_mission uses).
- Counters per boat (``core.radio.COUNTERS``), latched on ``/comms/stats`` (std_msgs/String JSON): ``sent_messages``
  / ``sent_bytes`` (its broadcasts, as the core's ``CommStats``), ``received_messages`` / ``received_bytes``
  (deliveries to it), ``lost`` (deliveries to it dropped by the loss model), ``out_of_range``, ``dropped_queue``,
  ``rejected``, ``no_map``; ``totals`` sums them; also ``alive`` (boats heard within the timeout), ``positions``
  (last pose, map metres), ``range_m`` and ``time``. Published at most every ``stats_period`` wall seconds, when
  anything but ``time`` changed.
- ``/fleet/markers`` (MarkerArray) every 1/``marker_rate`` wall seconds: a sphere per boat (grey when forgotten),
  its pose trail (line strip) and its communication disk.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from rclpy.timer import Timer
from std_msgs.msg import Float64MultiArray, String, UInt8MultiArray
from visualization_msgs.msg import MarkerArray

from ..core.comms import CommsError, comm_range_cells, decode_visits
from ..core.grid import Grid
from ..core.radio import RadioModel, RadioSettings
from . import topics
from .conversions import bytes_msg, msg_bytes, msg_to_grid, pose_xy
from .diagnostics import Diagnostics, Health
from .params import (
    ParamSpec,
    declare_specs,
    in_range,
    node_main,
    non_negative,
    positive,
    positive_int,
    publish_safely,
)
from .radio_report import extend_trail, fleet_markers, radio_stats

NAME = "comms_emulator"
SUMMARY = "Range-gated relay of /<boat>/visits_out to other boats' visits_in, with loss, latency and bandwidth."
QUEUE_PERIOD = 0.01  # wall seconds between checks for due deliveries


def _roster(value: Any) -> str | None:
    names = list(value)
    if not names:
        return "must name at least one boat"
    for n in names:
        if reason := topics.boat_name_error(n):
            return reason
    if len(set(names)) != len(names):
        return "boat names must be unique"
    return None


def _range_m(value: Any) -> str | None:
    ok = isinstance(value, float) and (value == -1.0 or (math.isfinite(value) and value >= 0))
    return None if ok else "must be a distance in metres >= 0, or -1 to use comm_range"


SPECS = (
    ParamSpec("roster", ["boat0", "boat1", "boat2"], "names of the boats relayed (namespaces /<name>)", _roster),
    ParamSpec("comm_range", 0.2, "range as a fraction of D_max in [0, 1] (used when comm_range_m is -1)", in_range(0, 1)),
    ParamSpec("comm_range_m", -1.0, "range in metres (>= 0), or -1 to use comm_range", _range_m),
    ParamSpec("loss_probability", 0.0, "probability each delivery is dropped, [0, 1]", in_range(0, 1)),
    ParamSpec("seed", 0, "seed of the loss model's random generator", read_only=True),
    ParamSpec("latency", 0.0, "delay from transmission to delivery, seconds (>= 0)", non_negative),
    ParamSpec("bandwidth", 0.0, "per-sender radio capacity in bytes/s (0 = unlimited)", non_negative),
    ParamSpec("queue_limit", 50, "messages waiting per sender before the oldest is dropped (> 0)", positive_int),
    ParamSpec("silence_timeout", 30.0, "seconds without pose or visits after which a boat is forgotten", positive),
    ParamSpec("marker_rate", 1.0, "/fleet/markers per wall second (0 = off)", non_negative),
    ParamSpec("stats_period", 1.0, "minimum wall seconds between /comms/stats messages (> 0)", positive),
    ParamSpec("trail_length", 500, "pose-trail points kept per boat for the markers (> 0)", positive_int),
)


@dataclass
class _Link:
    """The ROS side of one rostered boat: its topics and its marker trail."""

    pub: Publisher
    subs: list[Subscription]
    trail: list[tuple[float, float]] = field(default_factory=list)


class CommsEmulator(Node):
    """Subscribes every rostered boat and runs their broadcasts through one ``RadioModel``."""

    def __init__(self) -> None:
        super().__init__(NAME)
        self.p = declare_specs(self, SPECS, on_change=self._on_param)
        self._grid: Grid | None = None
        self._radio = RadioModel([], self._settings(), np.random.default_rng(int(self.p["seed"])))
        self._links: dict[str, _Link] = {}
        self._last_stats: dict | None = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        latched = topics.latched_qos()
        self._stats_pub = self.create_publisher(String, topics.COMMS_STATS, latched)
        self._marker_pub = self.create_publisher(MarkerArray, topics.MARKERS, 10)
        self.create_subscription(Float64MultiArray, topics.SCOREMAP, self._on_scoremap, latched)
        self._set_roster(list(self.p["roster"]))
        self.create_timer(self.p["stats_period"], self._publish_stats, clock=steady)
        self.create_timer(QUEUE_PERIOD, self._deliver_due, clock=steady)
        self._steady = steady
        self._marker_timer: Timer | None = None
        self._start_marker_timer()
        self.diagnostics = Diagnostics(self, self._health, hardware_id="fleet")

    def _health(self) -> Health:
        """/diagnostics: deliveries, drops by cause, who is heard (a rostered boat not heard: WARN)."""
        st = self.stats()
        silent = [n for n in self._links if n not in st["alive"]]
        values = {**st["totals"], "alive": ", ".join(st["alive"]) or "none",
                  "range_m": "unlimited" if st["range_m"] is None else st["range_m"]}
        if silent:
            return Health("warn", f"relaying; not hearing {', '.join(silent)}", values)
        return Health("ok", f"relaying for {len(st['alive'])} boats", values)

    # --- configuration --------------------------------------------------------------------------------------
    def _settings(self) -> RadioSettings:
        p = self.p
        return RadioSettings(
            range=self.range_m(), loss=p["loss_probability"], latency=p["latency"], bandwidth=p["bandwidth"],
            queue_limit=p["queue_limit"], silence_timeout=p["silence_timeout"],
        )

    def _on_param(self, name: str, value: Any) -> None:
        self.p[name] = value
        if name == "roster":
            self._set_roster(list(value))
        elif name == "marker_rate":
            self._start_marker_timer()
        self._radio.settings = self._settings()

    def _start_marker_timer(self) -> None:
        if self._marker_timer is not None:
            self._marker_timer.cancel()
            self.destroy_timer(self._marker_timer)
            self._marker_timer = None
        if self.p["marker_rate"] > 0:
            self._marker_timer = self.create_timer(
                1.0 / self.p["marker_rate"], self._publish_markers, clock=self._steady
            )

    def _set_roster(self, names: list[str]) -> None:
        for gone in [n for n in self._links if n not in names]:
            link = self._links.pop(gone)
            for s in link.subs:
                self.destroy_subscription(s)
            self.destroy_publisher(link.pub)
        for n in names:
            if n not in self._links:
                self._links[n] = _Link(
                    self.create_publisher(UInt8MultiArray, topics.boat_topic(n, topics.VISITS_IN), topics.visits_qos()),
                    [
                        self.create_subscription(PoseStamped, topics.boat_topic(n, topics.POSE),
                                                 lambda m, n=n: self._on_pose(n, m), topics.pose_qos()),
                        self.create_subscription(UInt8MultiArray, topics.boat_topic(n, topics.VISITS_OUT),
                                                 lambda m, n=n: self._on_visits(n, m), topics.visits_qos()),
                    ],
                )
        self._radio.set_roster(names)
        self.get_logger().info(f"roster: {', '.join(names)}")

    def _on_scoremap(self, msg: Float64MultiArray) -> None:
        try:
            grid, _ = msg_to_grid(msg)
        except ValueError as exc:
            self.get_logger().error(f"refused /scoremap, keeping the last good one: {exc}")
            return
        self._grid = grid
        self._radio.settings = self._settings()  # a comm_range fraction needs D_max

    def range_m(self) -> float | None:
        """Communication radius in metres, or None while it needs a scoremap not yet received."""
        if self.p["comm_range_m"] >= 0:
            return float(self.p["comm_range_m"])
        if self._grid is None:
            return None
        return comm_range_cells(self._grid, comm_range=self.p["comm_range"]) * self._grid.resolution

    # --- inputs ---------------------------------------------------------------------------------------------
    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_pose(self, name: str, msg: PoseStamped) -> None:
        link = self._links.get(name)
        if link is None:
            return
        x, y = pose_xy(msg)
        if not (math.isfinite(x) and math.isfinite(y)) or msg.header.frame_id not in ("map", ""):
            self.get_logger().warning(f"{name}: ignored pose ({x}, {y}) in frame {msg.header.frame_id!r}")
            return
        self._radio.update_position(name, (x, y), self.now())
        extend_trail(link.trail, (x, y), self.p["trail_length"])

    def _on_visits(self, name: str, msg: UInt8MultiArray) -> None:
        if name not in self._links:
            return
        data = msg_bytes(msg)
        try:
            decode_visits(data)
        except CommsError as exc:
            self._radio.reject(name)
            self.get_logger().warning(f"{name}: dropped undecodable visits message: {exc}")
            return
        self._radio.submit(name, data, self.now())
        if self._radio.settings.range is None:
            self.get_logger().warning(
                f"{name}: message dropped, no /scoremap yet to turn comm_range into metres",
                throttle_duration_sec=5.0,
            )
        self._deliver_due()

    # --- outputs --------------------------------------------------------------------------------------------
    def _deliver_due(self) -> None:
        nxt = self._radio.next_due()
        if nxt is None:
            return
        now = self.now()
        if nxt > now:
            return
        for d in self._radio.due(now):
            publish_safely(self, self._links[d.receiver].pub, bytes_msg(d.data))  # type: ignore[index]

    def stats(self) -> dict:
        """The counters as published on /comms/stats (``radio_report.radio_stats``)."""
        return radio_stats(self._radio, self._links, self.now())

    def _publish_stats(self, force: bool = False) -> None:
        st = self.stats()
        content = {k: v for k, v in st.items() if k != "time"}
        if content == self._last_stats and not force:
            return
        self._last_stats = content
        publish_safely(self, self._stats_pub, String(data=json.dumps(st, sort_keys=True)))

    def _publish_markers(self) -> None:
        trails = {name: link.trail for name, link in self._links.items()}
        cell = None if self._grid is None else self._grid.resolution
        out = fleet_markers(self._radio, trails, self.now(), self.get_clock().now().to_msg(), cell)
        if out.markers:
            publish_safely(self, self._marker_pub, out)

    def close(self) -> None:
        """Flush the final counters (latched) if the context still allows (not after a signal)."""
        if self.context.ok():
            self._publish_stats(force=True)


def main(argv: list[str] | None = None) -> int:
    return node_main(argv, NAME, SUMMARY, SPECS, CommsEmulator)


if __name__ == "__main__":
    raise SystemExit(main())
