"""kinematic_sim: a unicycle boat that drives toward its waypoint and publishes its pose.

Why: tests and rehearsals need boats that move with plausible limits (top speed, turn rate) and take time to
reach a cell, without an autopilot (the model: ``core/kinematics``). One process per boat, in namespace ``/boatN``:

- subscribes ``waypoint`` (PoseStamped, map frame, reliable TRANSIENT_LOCAL depth 1);
- publishes ``pose`` (PoseStamped, map frame, reliable depth 10) every ``1/rate`` seconds of the node clock, stamped
  with the node clock, so with ``use_sim_time:=true`` stamps and rate follow /clock;
- time acceleration: either run with ``use_sim_time:=true`` and a /clock source (``sim_clock``; this is what
  ``fleet_mission`` uses) or, without /clock, set ``time_scale`` so each wall second integrates ``time_scale``
  simulated seconds (rate and stamps then stay in wall time). ``time_scale`` is ignored under use_sim_time.
- failure injection: at mission time ``fail_at`` (seconds; 0 = never) the boat stops and stops publishing.
  Mission time is the node clock under use_sim_time (sim_clock starts at 0) and otherwise scaled wall time since
  start-up.
- start: ``start_x``/``start_y`` (map metres) or, when ``start_row``/``start_col`` are >= 0, the centre of that cell
  of the latched /scoremap (the pose is published only once the scoremap is known).
"""

from __future__ import annotations

import math
import time
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from asv_sampling.core.kinematics import BoatState, step_unicycle

from . import conversions, topics
from .diagnostics import Diagnostics, Health
from .params import ParamError, ParamSpec, declare_specs, node_main, non_negative, positive, publish_safely

NAME = "kinematic_sim"
SUMMARY = "Unicycle boat kinematics toward the current waypoint; publishes pose; sim time and failure injection."


def _finite(value: Any) -> str | None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    return None if ok else "must be a finite number"


def _cell_index(value: Any) -> str | None:
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= -1
    return None if ok else "must be an integer >= 0, or -1 for 'use start_x/start_y'"


SPECS = (
    ParamSpec("start_x", 0.0, "start position x (east), map metres; used when start_row/start_col are -1", _finite),
    ParamSpec("start_y", 0.0, "start position y (north), map metres", _finite),
    ParamSpec("start_row", -1, "start cell row in the /scoremap grid (-1: use start_x/start_y)", _cell_index),
    ParamSpec("start_col", -1, "start cell column in the /scoremap grid (-1: use start_x/start_y)", _cell_index),
    ParamSpec("initial_heading", 0.0, "initial yaw, radians counter-clockwise from east (ENU)", _finite),
    ParamSpec("max_speed", 2.0, "top speed through the water, m/s (> 0)", positive),
    ParamSpec("max_turn_rate", 1.0, "turn-rate limit, rad/s (> 0)", positive),
    ParamSpec("rate", 2.0, "pose messages (and integration steps) per second of the node clock (> 0)", positive),
    ParamSpec("time_scale", 1.0, "simulated seconds per wall second when NOT using sim time (> 0)", positive),
    ParamSpec("fail_at", 0.0, "mission time (s) at which the boat stops and goes silent; 0 = never", non_negative),
    ParamSpec("arrival_tolerance", 0.01, "distance (m) at which the boat is on its waypoint and stops (> 0)", positive),
)


class KinematicSim(Node):
    """One simulated boat: integrates toward the waypoint on a node-clock timer."""

    def __init__(self) -> None:
        super().__init__(NAME)
        self.p = declare_specs(self, SPECS, on_change=self._on_param)
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._state: BoatState | None = None
        self._target: tuple[float, float] | None = None
        self._failed = False
        self._last_tick: float | None = None
        self._wall_start = time.monotonic()
        self._pub = self.create_publisher(PoseStamped, topics.POSE, topics.pose_qos())
        self.create_subscription(PoseStamped, topics.WAYPOINT, self._on_waypoint, topics.latched_qos())
        if self.p["start_row"] >= 0 or self.p["start_col"] >= 0:
            if self.p["start_row"] < 0 or self.p["start_col"] < 0:
                raise ParamError(
                    f"{NAME}: start_row and start_col must both be >= 0 (got {self.p['start_row']}, "
                    f"{self.p['start_col']})"
                )
            self.create_subscription(Float64MultiArray, topics.SCOREMAP, self._on_scoremap, topics.latched_qos())
        else:
            self._state = BoatState(self.p["start_x"], self.p["start_y"], self.p["initial_heading"])
        self._timer = self.create_timer(1.0 / self.p["rate"], self._tick)
        self.diagnostics = Diagnostics(self, self._health)

    def _health(self) -> Health:
        """/diagnostics: where the boat is and how far its target; ERROR once its injected failure struck."""
        if self._failed:
            return Health("error", f"failed at mission time {self.p['fail_at']:g} s (injected): no more poses")
        st = self._state
        if st is None:
            return Health("warn", "waiting for /scoremap to place the start cell")
        values: dict[str, Any] = {"x": st.x, "y": st.y, "yaw": st.yaw, "mission_time_s": self.mission_time()}
        if self._target is None:
            return Health("ok", "at the start, no waypoint yet", values)
        dist = math.hypot(self._target[0] - st.x, self._target[1] - st.y)
        return Health("ok", "moving to the waypoint" if dist > 0.01 else "at the waypoint",
                      {**values, "target_distance_m": dist})

    # --- inputs ---------------------------------------------------------------------------------------
    def _on_param(self, name: str, value: Any) -> None:
        self.p[name] = value
        if name == "rate":
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / value, self._tick)

    def _on_scoremap(self, msg: Float64MultiArray) -> None:
        if self._state is not None:
            return  # the start is fixed once; a later scoremap does not teleport the boat
        try:
            grid, _ = conversions.msg_to_grid(msg)
        except ValueError as exc:
            self.get_logger().error(f"refused /scoremap: {exc}")
            return
        cell = (self.p["start_row"], self.p["start_col"])
        if not grid.in_bounds(cell):
            self.get_logger().error(f"start cell {cell} is outside the {grid.shape} scoremap; not starting")
            return
        x, y = grid.cell_center(cell)
        self._state = BoatState(x, y, self.p["initial_heading"])
        self.get_logger().info(f"start cell {cell} -> ({x:.2f}, {y:.2f}) m")

    def _on_waypoint(self, msg: PoseStamped) -> None:
        if self._failed:
            return
        frame = msg.header.frame_id
        x, y = msg.pose.position.x, msg.pose.position.y
        if frame not in ("map", ""):
            self.get_logger().warning(f"refused waypoint in frame {frame!r} (expected 'map'); keeping target")
            return
        if not (math.isfinite(x) and math.isfinite(y)):
            self.get_logger().warning(f"refused non-finite waypoint ({x}, {y}); keeping target")
            return
        self._target = (float(x), float(y))

    # --- integration ----------------------------------------------------------------------------------
    def mission_time(self) -> float:
        """Seconds since mission start: sim time itself, or scaled wall time since start-up."""
        if self._sim_time:
            return self.get_clock().now().nanoseconds * 1e-9
        return (time.monotonic() - self._wall_start) * self.p["time_scale"]

    def _tick(self) -> None:
        if self._failed:
            return
        now = self.mission_time()
        dt = 0.0 if self._last_tick is None else max(0.0, now - self._last_tick)
        self._last_tick = now
        fail_at = self.p["fail_at"]
        if fail_at > 0 and now >= fail_at:
            self._failed = True
            self._timer.cancel()
            self.get_logger().warning(f"failure injected at mission time {now:.2f} s: stopped, silent")
            return
        if self._state is None:
            return
        self._state = step_unicycle(
            self._state,
            self._target,
            dt,
            self.p["max_speed"],
            self.p["max_turn_rate"],
            self.p["arrival_tolerance"],
        )
        self._publish()

    def _publish(self) -> None:
        s = self._state
        msg = conversions.pose_stamped(s.x, s.y, self.get_clock().now().to_msg(), s.yaw)
        publish_safely(self, self._pub, msg)


def main(argv: list[str] | None = None) -> int:
    return node_main(argv, NAME, SUMMARY, SPECS, KinematicSim)


if __name__ == "__main__":
    raise SystemExit(main())
