"""planner: one boat's online informed-sampling planner (the paper's policy), as a ROS 2 node.

Why it is built this way:
- The planner itself (the mission, when a pose completes a sample, a boat launched off the field, the journal and
  resume, maps mid-mission, the status) is ``core.boat_planner.BoatPlanner`` around ``core.mission.BoatMission``,
  the object the core simulation drives too, so with no communication a ROS mission reproduces ``simulate_team``
  of the same seed step for step. This node only converts messages and parameters, calls it and publishes what
  it says (``waypoint``, ``visits_out``, ``path``, ``planner/status``).
- Bad input (a malformed /scoremap, junk visit bytes, out-of-range cells, poses in another frame) is refused with a
  log line; the node keeps its last good state and keeps planning.
- A lifecycle node (:class:`~asv_sampling.nodes.lifecycle.ManagedNode`), so an operator can pause one boat without
  killing its process: **configure** loads θ, checks the roster parameters, warms up numba and subscribes (a bad θ
  or roster refuses it with the reason); **activate** plans; **deactivate** holds the mission (status ``paused``;
  maps, visits, poses and readings still taken in, so the next activate resumes it); **cleanup** closes the
  journal and forgets the mission (a later configure resumes it from the journal). ``autostart`` (default true)
  configures and activates at start-up. /diagnostics: lifecycle and mission state, samples, refused counts,
  decision latency.
"""

from __future__ import annotations

import functools
import json
import sys
import time
from collections.abc import Callable
from typing import Any

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from sensor_msgs.msg import Temperature
from std_msgs.msg import Float64MultiArray, String, UInt8MultiArray

from asv_sampling.core.boat_planner import BoatPlanner
from asv_sampling.core.comms import CommsError, decode_visits
from asv_sampling.core.grid import Cell
from asv_sampling.core.journal import JournalError
from asv_sampling.core.mission import MissionError, warm_up
from asv_sampling.core.policy import ThetaError, default_theta_path, load_theta
from asv_sampling.nodes import conversions as conv
from asv_sampling.nodes import topics
from asv_sampling.nodes.diagnostics import Health
from asv_sampling.nodes.lifecycle import ManagedNode
from asv_sampling.nodes.params import node_main
from asv_sampling.nodes.planner_params import SPECS, planner_settings

PATH_PERIOD = 0.5  # s, wall time between Path messages (always sent at the end)


def _fails_on_error(callback: Callable[..., None]) -> Callable[..., None]:
    """A journal that cannot be written or resumed, or a mission that cannot be built as asked, ends the mission
    (resuming would be unsafe): exit 2 with the reason."""

    @functools.wraps(callback)
    def run(self: Planner, *args: Any) -> None:
        try:
            callback(self, *args)
        except MissionError as exc:
            self._fatal(str(exc))
        except (JournalError, OSError) as exc:
            self._fatal(f"journal {self.p['journal_path']}: {getattr(exc, 'strerror', None) or exc}")

    return run


class Planner(ManagedNode):
    """Per-boat planner; see the module docstring."""

    def __init__(self) -> None:
        super().__init__("planner", SPECS, domain_errors=(ThetaError, MissionError))
        self.exit_code: int | None = None
        self.p = self.params
        self.boat = int(self.p["boat_index"])
        self.name_ = self.get_namespace().strip("/") or f"boat{self.boat}"
        self.pose_topic = f"{self.get_namespace().rstrip('/')}/{topics.POSE}"
        self._core: BoatPlanner | None = None  # from configure to cleanup
        self.wp_pub: Any = None
        self.path_pub: Any = None
        self.status_pub: Any = None
        self.visits_pub: Any = None
        self._io: list[tuple[str, Any]] = []  # ("subscription" | "timer", handle) made by configure
        self._path: PathMsg | None = None
        self._path_dirty, self._path_sent = False, -1e9
        self.autostart()

    # --- lifecycle -----------------------------------------------------------------------------------------------
    def load(self) -> None:
        """configure: θ, the parameters that need no map (roster), numba warm-up; then the topics."""
        theta_file = str(self.p["theta_file"]) or str(default_theta_path())
        policy = load_theta(theta_file)  # ThetaError: configure refused with the reason (autostart: exit 2)
        self._core = BoatPlanner(planner_settings(self.p, self.name_), policy, self)  # roster checked
        warm_up(policy)
        latched = topics.latched_qos()
        self.wp_pub = self.create_publisher(PoseStamped, topics.WAYPOINT, latched)
        self.path_pub = self.create_publisher(PathMsg, topics.PATH, latched)
        self.status_pub = self.create_publisher(String, topics.STATUS, latched)
        self.visits_pub = self.create_publisher(UInt8MultiArray, topics.VISITS_OUT, topics.visits_qos())
        subs = (
            (Float64MultiArray, topics.SCOREMAP, self._on_scoremap, latched),
            (PoseStamped, topics.POSE, self._on_pose, topics.pose_qos()),
            (UInt8MultiArray, topics.VISITS_IN, self._on_visits, topics.visits_qos()),
            (PoseStamped, topics.WAYPOINT_REACHED, self._on_reached, latched),
            (Temperature, topics.SENSOR, self._on_sensor, topics.sensor_qos()),
        )
        self._io = [("subscription", self.create_subscription(*sub)) for sub in subs]
        self._io.append(("timer", self.create_timer(PATH_PERIOD, self._flush_path)))
        self.get_logger().info(
            f"planner boat {self.boat} ({self.name_}): θ {theta_file} [{policy.action_set}, "
            f"{policy.parametrization}], horizon {self.p['horizon']}, seed {self.p['seed']}; waiting for /scoremap"
        )
        self.publish_status()

    def start(self) -> None:
        """activate: plan (``BoatPlanner.activate``)."""
        core = self.core
        self._activate()
        m = core.mission
        if m is not None and core.running:
            self.get_logger().info(f"active: planning, {len(m.visited)} samples so far" if m.started else
                                   f"active: scoremap v{core.map_version} in hand; waiting for {self.pose_topic}")
        elif m is None:
            self.get_logger().info("active: waiting for /scoremap")
        self.publish_status()

    @_fails_on_error
    def _activate(self) -> None:
        self.core.activate()

    def hold(self) -> None:
        """deactivate: no decision, sample or waypoint until activate; the mission and its inputs are kept."""
        self.core.active = False
        if not self.context.ok():  # a signal stopped us: nothing to tell, rosout is gone
            return
        m = self.core.mission
        self.get_logger().info(f"inactive: mission held at {len(m.visited) if m else 0} samples, no more waypoints "
                               "until activate")
        self.publish_status()

    def release(self) -> None:
        """cleanup / shutdown: close the journal, drop the topics and the mission."""
        if self._core is not None:
            self._core.close()
        for kind, handle in self._io:
            (self.destroy_timer if kind == "timer" else self.destroy_subscription)(handle)
        for pub in (self.wp_pub, self.path_pub, self.status_pub, self.visits_pub):
            if pub is not None:
                self.destroy_publisher(pub)
        self._io, self._core = [], None
        self.wp_pub = self.path_pub = self.status_pub = self.visits_pub = None
        self._path, self._path_dirty, self._path_sent = None, False, -1e9

    def close(self) -> None:
        """node_main's stop (SIGINT, exit): release only. No "paused" status on the way out: a mission stopped by
        its end (time limit, abort) keeps its last real state for the recorder's report."""
        if self._core is not None:
            self._core.active = False
        if self.lifecycle_state in ("active", "inactive"):
            self.release()

    def health(self) -> Health:
        return Health(*self.core.health(self.pose_topic))

    @property
    def core(self) -> BoatPlanner:
        """The planner, from configure to cleanup (the only time the node's callbacks and timers exist)."""
        assert self._core is not None, "planner not configured"
        return self._core

    def on_param(self, name: str, value: Any) -> None:
        super().on_param(name, value)
        if self._core is not None:
            self._core.configure(planner_settings(self.p, self.name_))
        self.publish_status()

    def _fatal(self, text: str) -> None:
        if self._core is not None:
            self._core.fail(text)
        self.get_logger().error(text)
        print(f"planner: error: {text}", file=sys.stderr, flush=True)
        self.publish_status()
        self.exit_code = 2

    # --- inputs --------------------------------------------------------------------------------------------------
    @_fails_on_error
    def _on_scoremap(self, msg: Float64MultiArray) -> None:
        core = self.core
        try:
            grid, version = conv.msg_to_grid(msg)
        except conv.ScoremapMessageError as exc:
            kept = f"keeping scoremap v{core.map_version}" if core.mission is not None else "still waiting"
            return self._refuse_map(f"/scoremap message refused ({kept}): {exc}")
        why = core.map_refusal(grid)
        if why:
            return self._refuse_map(f"/scoremap v{version} refused mid-mission: {why}; keeping v{core.map_version}")
        m = core.mission
        waiting = "" if m is not None and m.started else (
            f"; waiting for {self.pose_topic}" if core.active else "; inactive: planning starts on activate")
        self.get_logger().info(f"scoremap v{version} {grid.shape[0]}x{grid.shape[1]} accepted{waiting}")
        core.take_map(grid, version)
        self.publish_status()

    def _refuse_map(self, text: str) -> None:
        self.core.refused["scoremap"] += 1
        self.get_logger().error(text)
        self.publish_status()

    @_fails_on_error
    def _on_pose(self, msg: PoseStamped) -> None:
        core = self.core
        if not core.running:
            return
        if msg.header.frame_id not in ("map", ""):
            core.refused["poses"] += 1
            self.get_logger().warning(
                f"ignored pose in frame {msg.header.frame_id!r}: poses must be in 'map' (ENU metres)",
                throttle_duration_sec=5.0,
            )
            return self.publish_status()
        core.pose(conv.pose_xy(msg), conv.stamp_to_sec(msg.header.stamp))

    @_fails_on_error
    def _on_reached(self, msg: PoseStamped) -> None:
        self.core.autopilot_arrived(conv.pose_xy(msg))

    @_fails_on_error
    def _on_sensor(self, msg: Temperature) -> None:
        if self.core.reading(conv.stamp_to_sec(msg.header.stamp), float(msg.temperature)):
            self.publish_status()

    @_fails_on_error
    def _on_visits(self, msg: UInt8MultiArray) -> None:
        try:
            visit = decode_visits(conv.msg_bytes(msg))
        except CommsError as exc:
            self.core.refused["visits"] += 1
            self.get_logger().warning(f"visits_in: junk message of {len(msg.data)} bytes refused: {exc}")
            return
        if self.core.hear(visit):
            self.publish_status()

    # --- outputs (core.boat_planner.Outputs) ---------------------------------------------------------------------
    def publish_waypoint(self, cell: Cell, came_from: Cell | None) -> None:
        self.wp_pub.publish(conv.cell_pose(self.core.mission.grid, cell, self.get_clock().now().to_msg(), came_from))

    def publish_visits(self, data: bytes) -> None:
        self.visits_pub.publish(conv.bytes_msg(data))

    def log(self, level: str, text: str) -> None:
        """One call site per severity: rclpy refuses a call site whose severity changes between calls."""
        log = self.get_logger()
        if level == "debug":
            log.debug(text)
        elif level == "info":
            log.info(text)
        elif level == "warning":
            log.warning(text)
        else:
            log.error(text)

    def publish_path(self, now: bool = False) -> None:
        """Publish the visited path, at most every PATH_PERIOD s unless ``now``.

        Why throttled: the Path grows with the mission, so publishing it on every sample would make a mission
        O(H^2); RViz and recorders do not need every step instantly (the status carries the visited list).
        """
        self._path_dirty = True
        wall, m = time.monotonic(), self._core.mission if self._core is not None else None
        if m is None or (not now and wall - self._path_sent < PATH_PERIOD):
            return
        self._path_dirty, self._path_sent = False, wall
        self._path = conv.extend_path(m.grid, self._path, m.visited, m.stamps)
        self.path_pub.publish(self._path)

    def _flush_path(self) -> None:
        """Timer (node clock, so possibly fast sim time): send a pending path, still at most every PATH_PERIOD."""
        if self._path_dirty:
            self.publish_path()

    def publish_status(self) -> None:
        """Only while configured: the status topic exists from configure to cleanup."""
        if self.status_pub is not None:
            self.status_pub.publish(String(data=json.dumps(self.core.status())))


def main(argv: list[str] | None = None) -> int:
    return node_main(argv, "planner", __doc__.strip().splitlines()[0], SPECS, Planner, (ThetaError, MissionError))


if __name__ == "__main__":
    raise SystemExit(main())
