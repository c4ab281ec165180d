"""comms_emulator: the fleet's radio. Relays each boat's visit broadcasts only to boats in range.

Why: boats must hear each other exactly as the paper's disk model says, and the planners must never talk to each
other directly, so a test or rehearsal exercises the same message path as a fleet on long-range radios.

- ``roster``: the boats it serves. For each it subscribes ``/<boat>/pose`` and ``/<boat>/visits_out`` and publishes
  ``/<boat>/visits_in``; topics of boats outside the roster are never subscribed (their messages are ignored).
  Payloads must decode with ``core.comms.decode_visits``; junk is dropped, counted (``rejected``) and logged.
- Range (disk model on map-frame positions, inclusive): ``comm_range_m`` metres when >= 0, else ``comm_range`` x
  D_max, with D_max from the latched ``/scoremap`` (until it arrives nothing can be gated: messages are dropped and
  counted as ``no_map``). A range of 0 means no communication (core convention), even between co-located boats.
- A boat is *alive* while heard (pose or visits) within ``silence_timeout`` seconds; forgotten boats are neither
  relayed to nor from until heard again. The gate is evaluated when the sender's radio starts transmitting.
- Loss: each (message, receiver) delivery is dropped with ``loss_probability``, drawn from a generator seeded by
  ``seed`` in roster order, so the same message order gives the same losses.
- Latency: deliveries are published ``latency`` seconds after transmission.
- Bandwidth (``bandwidth`` bytes/s per sender, 0 = unlimited): each sender's radio serialises its messages; a message
  of n bytes occupies the radio n/bandwidth seconds and waits (delay, FIFO) while the radio is busy; when more than
  ``queue_limit`` messages wait, the OLDEST waiting one is dropped (``dropped_queue``), so fresh visits win.
  Delivery time = transmission start + n/bandwidth + latency.
- Times are node-clock seconds, i.e. simulated seconds under ``use_sim_time`` (what fleet_mission uses).
- Counters per boat, latched on ``/comms/stats`` (std_msgs/String JSON): ``sent_messages``/``sent_bytes`` (its
  broadcasts, as the core's ``CommStats``), ``received_messages``/``received_bytes`` (deliveries to it), ``lost``
  (deliveries to it dropped by the loss model), ``out_of_range``, ``dropped_queue``, ``rejected``; ``totals`` sums
  them; also ``alive`` (boats heard within the timeout), ``positions`` (last pose, map metres), ``range_m``.
  Published at most every ``stats_period`` wall seconds when changed.
- ``/fleet/markers`` (MarkerArray) every 1/``marker_rate`` wall seconds: a sphere per boat (grey when forgotten),
  its pose trail (line strip) and its communication disk.
"""

from __future__ import annotations

import heapq
import json
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.comms import RANGE_TOLERANCE, CommsError, comm_range_cells, decode_visits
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
from .topics import boat_name_error, latched_qos, visits_qos

NAME = "comms_emulator"
SUMMARY = "Range-gated relay of /<boat>/visits_out to other boats' visits_in, with loss, latency and bandwidth."
COUNTERS = (
    "sent_messages",
    "sent_bytes",
    "received_messages",
    "received_bytes",
    "lost",
    "out_of_range",
    "dropped_queue",
    "rejected",
    "no_map",
)


def _roster(value: Any) -> str | None:
    names = list(value)
    if not names:
        return "must name at least one boat"
    for n in names:
        if reason := boat_name_error(n):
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
class BoatLink:
    """What the emulator knows about one rostered boat."""

    name: str
    position: tuple[float, float] | None = None
    last_heard: float | None = None
    radio_free_at: float = 0.0
    waiting: deque = field(default_factory=deque)  # (enqueue_time, bytes) awaiting the radio
    trail: list = field(default_factory=list)
    counters: dict = field(default_factory=lambda: dict.fromkeys(COUNTERS, 0))
    subs: list = field(default_factory=list)
    pub: Any = None


def _node_class() -> type:
    from geometry_msgs.msg import Point, PoseStamped
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray, String, UInt8MultiArray
    from visualization_msgs.msg import Marker, MarkerArray

    from . import conversions

    latched = latched_qos()

    class CommsEmulator(Node):
        """Subscribes every rostered boat, gates each broadcast by range at transmission time."""

        def __init__(self) -> None:
            super().__init__(NAME)
            self.p = declare_specs(self, SPECS, on_change=self._on_param)
            self._rng = np.random.default_rng(int(self.p["seed"]))
            self._grid = None
            self._boats: dict[str, BoatLink] = {}
            self._deliveries: list = []  # heap of (due, seq, receiver, bytes)
            self._seq = 0
            self._stats_dirty = True
            self._last_alive: list[str] = []
            self._steady = Clock(clock_type=ClockType.STEADY_TIME)
            self._stats_pub = self.create_publisher(String, "/comms/stats", latched)
            self._marker_pub = self.create_publisher(MarkerArray, "/fleet/markers", 10)
            self.create_subscription(Float64MultiArray, "/scoremap", self._on_scoremap, latched)
            self._set_roster(list(self.p["roster"]))
            self.create_timer(self.p["stats_period"], self._publish_stats, clock=self._steady)
            self._marker_timer = None
            self._start_marker_timer()
            self._queue_timer = self.create_timer(0.01, self._service_queues, clock=self._steady)

        # --- configuration ----------------------------------------------------------------------------
        def _on_param(self, name: str, value: Any) -> None:
            self.p[name] = value
            if name == "roster":
                self._set_roster(list(value))
            elif name == "marker_rate":
                self._start_marker_timer()
            self._stats_dirty = True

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
            for gone in [n for n in self._boats if n not in names]:
                link = self._boats.pop(gone)
                for s in link.subs:
                    self.destroy_subscription(s)
                self.destroy_publisher(link.pub)
            for n in names:
                if n in self._boats:
                    continue
                link = BoatLink(n)
                link.pub = self.create_publisher(UInt8MultiArray, f"/{n}/visits_in", visits_qos())
                link.subs = [
                    self.create_subscription(
                        PoseStamped, f"/{n}/pose", lambda m, n=n: self._on_pose(n, m), 10
                    ),
                    self.create_subscription(
                        UInt8MultiArray, f"/{n}/visits_out", lambda m, n=n: self._on_visits(n, m), visits_qos()
                    ),
                ]
                self._boats[n] = link
            self.get_logger().info(f"roster: {', '.join(names)}")

        def _on_scoremap(self, msg: Any) -> None:
            try:
                grid, _ = conversions.msg_to_grid(msg)
            except ValueError as exc:
                self.get_logger().error(f"refused /scoremap, keeping the last good one: {exc}")
                return
            self._grid = grid
            self._stats_dirty = True  # range_m may have changed

        def range_m(self) -> float | None:
            """Communication radius in metres, or None while it needs a scoremap not yet received."""
            if self.p["comm_range_m"] >= 0:
                return float(self.p["comm_range_m"])
            if self._grid is None:
                return None
            return comm_range_cells(self._grid, comm_range=self.p["comm_range"]) * self._grid.resolution

        # --- inputs ------------------------------------------------------------------------------------
        def now(self) -> float:
            return self.get_clock().now().nanoseconds * 1e-9

        def _alive(self, link: BoatLink, t: float) -> bool:
            return (
                link.position is not None
                and link.last_heard is not None
                and t - link.last_heard <= self.p["silence_timeout"]
            )

        def _on_pose(self, name: str, msg: Any) -> None:
            link = self._boats.get(name)
            if link is None:
                return
            x, y = float(msg.pose.position.x), float(msg.pose.position.y)
            if not (math.isfinite(x) and math.isfinite(y)) or msg.header.frame_id not in ("map", ""):
                self.get_logger().warning(f"{name}: ignored pose ({x}, {y}) in frame {msg.header.frame_id!r}")
                return
            t = self.now()
            if not self._alive(link, t):
                self._stats_dirty = True  # the 'alive' list changes: (re)heard boat
            link.position = (x, y)
            link.last_heard = t
            trail = link.trail
            if not trail or math.hypot(trail[-1][0] - x, trail[-1][1] - y) > 0.25:
                trail.append((x, y))
                self._stats_dirty = True  # positions in the stats moved
                if len(trail) > self.p["trail_length"]:
                    del trail[: len(trail) - self.p["trail_length"]]

        def _on_visits(self, name: str, msg: Any) -> None:
            link = self._boats.get(name)
            if link is None:
                return
            data = bytes(msg.data)
            t = self.now()
            try:
                decode_visits(data)
            except CommsError as exc:
                link.counters["rejected"] += 1
                self._stats_dirty = True
                self.get_logger().warning(f"{name}: dropped undecodable visits message: {exc}")
                return
            link.last_heard = t
            link.counters["sent_messages"] += 1
            link.counters["sent_bytes"] += len(data)
            self._stats_dirty = True
            link.waiting.append(data)
            if len(link.waiting) > self.p["queue_limit"]:
                link.waiting.popleft()
                link.counters["dropped_queue"] += 1
            self._service_sender(link, t)

        # --- the radio ---------------------------------------------------------------------------------
        def _service_sender(self, link: BoatLink, t: float) -> None:
            """Transmit waiting messages whose turn on the sender's radio has come."""
            bw = self.p["bandwidth"]
            while link.waiting and (bw <= 0 or link.radio_free_at <= t):
                data = link.waiting.popleft()
                start = t if bw <= 0 else max(t, link.radio_free_at)
                airtime = 0.0 if bw <= 0 else len(data) / bw
                link.radio_free_at = start + airtime
                self._transmit(link, data, start, start + airtime + self.p["latency"])

        def _transmit(self, sender: BoatLink, data: bytes, t: float, due: float) -> None:
            rng_m = self.range_m()
            if rng_m is None:
                sender.counters["no_map"] += 1
                self.get_logger().warning(
                    f"{sender.name}: message dropped, no /scoremap yet to turn comm_range into metres",
                    throttle_duration_sec=5.0,
                )
                return
            if not self._alive(sender, t):
                return  # a forgotten sender is not relayed (its own visits_out revives last_heard only)
            sx, sy = sender.position  # type: ignore[misc]
            for link in self._boats.values():
                if link is sender or not self._alive(link, t):
                    continue
                rx, ry = link.position  # type: ignore[misc]
                if rng_m <= 0 or math.hypot(rx - sx, ry - sy) > rng_m + RANGE_TOLERANCE * max(1.0, rng_m):
                    link.counters["out_of_range"] += 1
                    continue
                if self.p["loss_probability"] > 0 and self._rng.random() < self.p["loss_probability"]:
                    link.counters["lost"] += 1
                    continue
                if due <= t:
                    self._deliver(link, data)
                else:
                    self._seq += 1
                    heapq.heappush(self._deliveries, (due, self._seq, link.name, data))

        def _deliver(self, link: BoatLink, data: bytes) -> None:
            msg = UInt8MultiArray()
            msg.data = data
            publish_safely(self, link.pub, msg)
            link.counters["received_messages"] += 1
            link.counters["received_bytes"] += len(data)
            self._stats_dirty = True

        def _service_queues(self) -> None:
            if not self._deliveries and not any(b.waiting for b in self._boats.values()):
                return
            t = self.now()
            for link in self._boats.values():
                if link.waiting:
                    self._service_sender(link, t)
            while self._deliveries and self._deliveries[0][0] <= t:
                _, _, name, data = heapq.heappop(self._deliveries)
                link = self._boats.get(name)
                if link is not None:
                    self._deliver(link, data)

        # --- outputs -----------------------------------------------------------------------------------
        def stats(self) -> dict:
            """The counters as published on /comms/stats."""
            boats = {n: dict(b.counters) for n, b in self._boats.items()}
            totals = {k: int(sum(b[k] for b in boats.values())) for k in COUNTERS}
            t = self.now()
            alive = [n for n, b in self._boats.items() if self._alive(b, t)]
            positions = {n: list(b.position) for n, b in self._boats.items() if b.position is not None}
            return {"boats": boats, "totals": totals, "alive": alive, "positions": positions,
                    "range_m": self.range_m(), "time": t}

        def _publish_stats(self, force: bool = False) -> None:
            st = self.stats()
            if not (self._stats_dirty or force or st["alive"] != self._last_alive):
                return
            self._stats_dirty = False
            self._last_alive = st["alive"]
            publish_safely(self, self._stats_pub, String(data=json.dumps(st, sort_keys=True)))

        def _publish_markers(self) -> None:
            t = self.now()
            rng_m = self.range_m()
            stamp = self.get_clock().now().to_msg()
            out = MarkerArray()
            for i, (name, link) in enumerate(self._boats.items()):
                if link.position is None:
                    continue
                alive = self._alive(link, t)
                hue = _colour(i)
                x, y = link.position
                boat = Marker(ns="boats", id=i, type=Marker.SPHERE, action=Marker.ADD)
                boat.header.frame_id, boat.header.stamp = "map", stamp
                boat.pose.position.x, boat.pose.position.y = x, y
                boat.pose.orientation.w = 1.0
                size = 2.0 if self._grid is None else max(0.5, 0.8 * self._grid.resolution)
                boat.scale.x = boat.scale.y = boat.scale.z = size
                boat.color.r, boat.color.g, boat.color.b = hue if alive else (0.5, 0.5, 0.5)
                boat.color.a = 1.0
                boat.text = name
                trail = Marker(ns="paths", id=i, type=Marker.LINE_STRIP, action=Marker.ADD)
                trail.header.frame_id, trail.header.stamp = "map", stamp
                trail.pose.orientation.w = 1.0
                trail.scale.x = size * 0.2
                trail.color.r, trail.color.g, trail.color.b = hue
                trail.color.a = 0.9
                trail.points = [Point(x=px, y=py, z=0.0) for px, py in link.trail]
                out.markers.extend([boat, trail])
                if rng_m is not None and rng_m > 0 and alive:
                    disk = Marker(ns="comm", id=i, type=Marker.CYLINDER, action=Marker.ADD)
                    disk.header.frame_id, disk.header.stamp = "map", stamp
                    disk.pose.position.x, disk.pose.position.y = x, y
                    disk.pose.orientation.w = 1.0
                    disk.scale.x = disk.scale.y = 2.0 * rng_m
                    disk.scale.z = 0.05
                    disk.color.r, disk.color.g, disk.color.b = hue
                    disk.color.a = 0.12
                    out.markers.append(disk)
                else:
                    out.markers.append(Marker(ns="comm", id=i, action=Marker.DELETE))
            if out.markers:
                publish_safely(self, self._marker_pub, out)

        def close(self) -> None:
            """Flush the final counters (latched) if the context still allows (not after a signal)."""
            if self.context.ok():
                self._publish_stats(force=True)

    return CommsEmulator


def _colour(i: int) -> tuple[float, float, float]:
    palette = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16), (0.58, 0.4, 0.74),
               (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5), (0.74, 0.74, 0.13), (0.09, 0.75, 0.81)]
    return palette[i % len(palette)]


def main(argv: list[str] | None = None) -> int:
    return node_main(argv, NAME, SUMMARY, SPECS, lambda: _node_class()())


if __name__ == "__main__":
    raise SystemExit(main())
