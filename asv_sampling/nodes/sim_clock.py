"""sim_clock: publishes /clock running ``time_scale`` times faster than the wall clock.

Why: every mission node runs with ``use_sim_time:=true``, so one clock source makes a whole fleet (kinematics,
planner timers, comms latency, timeouts) run faster than real time consistently, and stamps in the bag stay
coherent. Simulated time starts at ``start_time`` (0 by default), so simulated time *is* mission time.

With ``wait_for_subscribers`` N > 0 time stays at ``start_time`` until N /clock subscriptions have matched (what
fleet_mission uses: a node that discovers the clock late would otherwise start its mission late).

The clock runs on the steady wall clock (this node never uses sim time itself); changing ``time_scale`` or
``paused`` at run time rebases so simulated time never jumps or goes backwards.

A lifecycle node (:class:`~asv_sampling.nodes.lifecycle.ManagedNode`, the worked example of that base):
configure creates the /clock publisher from the parameters, activate starts the ticks, **deactivate holds the
whole fleet's time** (every sim-time node freezes; activate resumes from the held time), cleanup releases the
publisher. ``autostart`` (default true) does configure + activate at start-up. /diagnostics: time, scale, state.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg

from . import topics
from .diagnostics import Health
from .lifecycle import ManagedNode
from .params import (
    ParamSpec,
    node_main,
    non_negative,
    non_negative_int,
    positive,
    publish_safely,
)

NAME = "sim_clock"
SUMMARY = "Publish /clock (rosgraph_msgs/Clock) at time_scale x wall speed for nodes running with use_sim_time."

SPECS = (
    ParamSpec("time_scale", 10.0, "simulated seconds per wall second (> 0)", positive),
    ParamSpec("rate", 50.0, "/clock messages per wall second (> 0); sim-time resolution is time_scale/rate", positive),
    ParamSpec("start_time", 0.0, "simulated time of the first message, seconds (>= 0)", non_negative, read_only=True),
    ParamSpec("paused", False, "hold simulated time still (messages keep being published)"),
    ParamSpec("wait_for_subscribers", 0, "hold time at start_time until this many /clock subscriptions have "
              "matched (+0.2 s), so every node starts on the same tick; 0 = start at once", non_negative_int,
              read_only=True),
)
SETTLE = 0.2  # wall seconds between the last match and the first tick, for the subscribers' side of matching


class SimClock(ManagedNode):
    """Wall-clock driven publisher of accelerated simulated time."""

    def __init__(self) -> None:
        super().__init__(NAME, SPECS)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._pub: Any = None
        self._timer: Any = None
        self._held = True  # not ticking (unconfigured, inactive)
        self._scale, self._paused, self._wait_for = 1.0, False, 0
        self._base_sim, self._base_wall = 0.0, time.monotonic()
        self._matched_at: float | None = None
        self.autostart()

    # --- lifecycle -------------------------------------------------------------------------------------------
    def load(self) -> None:
        p = self.params
        self._scale = float(p["time_scale"])
        self._paused = bool(p["paused"])
        self._base_sim = float(p["start_time"])
        self._base_wall = time.monotonic()
        self._wait_for = int(p["wait_for_subscribers"])
        self._pub = self.create_publisher(ClockMsg, topics.CLOCK, topics.reliable_qos(1))

    def start(self) -> None:
        self._base_wall = time.monotonic()  # resume from the held simulated time
        self._held = False
        self._timer = self.create_timer(1.0 / float(self.params["rate"]), self._tick, clock=self._steady)
        self._tick()

    def hold(self) -> None:
        self._rebase()
        self._held = True
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        if self.context.ok():  # not when a signal stopped us: rosout is gone then
            self.get_logger().info(f"holding simulated time at {self._base_sim:.2f} s")

    def release(self) -> None:
        if self._pub is not None:
            self.destroy_publisher(self._pub)
            self._pub = None

    def health(self) -> Health:
        values = {"time_s": self.sim_now(), "time_scale": self._scale, "paused": self._paused}
        if self._wait_for > 0:
            have = self._pub.get_subscription_count() if self._pub is not None else 0
            return Health("ok", f"holding time until {self._wait_for} /clock subscribers match ({have} now)",
                          {**values, "subscribers": have})
        return Health("ok", "held" if self._held else "paused" if self._paused else "running", values)

    # --- the clock --------------------------------------------------------------------------------------------
    def sim_now(self) -> float:
        """Current simulated time in seconds."""
        if self._held or self._paused or self._wait_for > 0:
            return self._base_sim
        return self._base_sim + self._scale * (time.monotonic() - self._base_wall)

    def _rebase(self) -> None:
        self._base_sim = self.sim_now()
        self._base_wall = time.monotonic()

    def on_param(self, name: str, value: Any) -> None:
        super().on_param(name, value)
        if name == "time_scale":
            self._rebase()
            self._scale = float(value)
        elif name == "paused":
            self._rebase()
            self._paused = bool(value)
        elif name == "rate" and self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / float(value), self._tick, clock=self._steady)

    def _tick(self) -> None:
        if self._pub is None:
            return
        if self._wait_for > 0:
            if self._pub.get_subscription_count() < self._wait_for:
                self._matched_at = None
            elif self._matched_at is None:
                self._matched_at = time.monotonic()
            elif time.monotonic() - self._matched_at >= SETTLE:
                self.get_logger().info(f"{self._wait_for} /clock subscribers matched: time starts")
                self._wait_for = 0
                self._base_wall = time.monotonic()
        t = self.sim_now()
        msg = ClockMsg()
        sec = int(t)
        msg.clock.sec = sec
        msg.clock.nanosec = int(round((t - sec) * 1e9)) % 1_000_000_000
        publish_safely(self, self._pub, msg)


def main(argv: list[str] | None = None) -> int:
    return node_main(argv, NAME, SUMMARY, SPECS, SimClock)


if __name__ == "__main__":
    raise SystemExit(main())
