"""mavlink_bridge: one boat's planner <-> its ArduPilot Rover autopilot over MAVLink.

Why: on a real fleet the planner's map-frame waypoints must reach the boat's autopilot as latitude/longitude
and the autopilot's telemetry must come back as the boat's map-frame pose, exactly as kinematic_sim does in
simulation, so the planner cannot tell the difference. One process per boat, in namespace ``/boatN``:

- subscribes ``waypoint`` (PoseStamped, map frame, reliable TRANSIENT_LOCAL depth 1) and ``/scoremap``
  (fence and, unless ``geo_origin`` is set, the geodetic origin);
- publishes ``pose`` (PoseStamped, map frame, reliable depth 10, stamped with the node clock) on every
  GLOBAL_POSITION_INT that is a real position (none from the lat = lon = 0 ArduPilot streams before its EKF has
  one), ``fix`` (NavSatFix, likewise) and ``vehicle_state`` (String JSON: mode, armed, link_up, last_statustext,
  ready, reached, stuck, ...; TRANSIENT_LOCAL depth 1) on change and at 1 Hz;
- publishes ``waypoint_reached`` (PoseStamped, map frame, stamped, reliable TRANSIENT_LOCAL depth 1): the map
  target the autopilot declared arrival at (MISSION_ITEM_REACHED, or NAV_CONTROLLER_OUTPUT within its
  WP_RADIUS), once per target. Rover loiters where it stopped, up to about WP_RADIUS + LOIT_RADIUS from the
  target, so this, not a distance, is how the planner learns the boat got there;
- subscribes ``planner/status`` (String JSON, latched): once its ``state`` is ``done`` or ``failed`` the mission
  is over and ``end_action`` runs: ``loiter`` (default) keeps the boat in GUIDED on its last target, where Rover
  loiters (and leaves it so at exit), ``rtl`` switches to RTL, ``hold`` to HOLD (motors off: the boat drifts).
- never forwards a waypoint outside the survey fence: the grid bounds shrunk by ``fence_margin``, the
  non-navigable cells and, with ``fence`` (a GeoJSON/KML/``.plan`` polygon file, ``core.areas.WaypointFence``),
  outside that polygon; a refused waypoint is logged and the last good target kept. With ``upload_fence`` the
  same polygon (and its keep-out zones) is uploaded once as the autopilot's own geofence (mission protocol).
- with ``auto_arm`` it waits for the vehicle to be ready, sets GUIDED and arms, once per link session (after a
  reboot or reconnect); it does not fight an operator who later switches mode: targets are only sent while the
  vehicle is in GUIDED and armed. Without ``auto_arm`` the operator puts the boat in GUIDED and arms it.
- targets go to the autopilot once; they are re-sent only when it lost them (``mavlink/targets.py``), also
  after a reconnect. Under ``use_sim_time`` none goes out while /clock is still at 0 (the mission has not
  started; fleet_mission's sim_clock holds time until the whole graph has matched).
- the MAVLink I/O and this supervision run in their own threads; SIGINT before the mission is over puts the boat
  in HOLD (``hold_on_exit``) and exits; the last log line says what was really done.
- a lifecycle node (:class:`~asv_sampling.nodes.lifecycle.ManagedNode`). **configure** checks the parameters
  (the signing key is read), opens the link and *watches*: pose, fix, vehicle_state and /diagnostics flow, our
  heartbeat keeps the vehicle's GCS failsafe quiet, but nothing is commanded, so an operator can check link, GPS
  and EKF before handing the boat over. **activate** drives: engage (``auto_arm``), forward waypoints (a waypoint
  that came while inactive, or the target held at deactivate, goes out then), end_action. **deactivate** stops
  forwarding and puts the boat in HOLD, the same as ``hold_on_exit``, unless end_action already decided where the
  boat stays (loiter at its last target, RTL, HOLD): that is left alone. The link stays open while inactive (a
  closed link would let the GCS failsafe take the boat, and telemetry keeps the boat visible to the mission).
  **cleanup** closes the link as an exit does. Why the link opens at configure, not at activate: "inactive"
  then means the same before the first activate and after a deactivate (link up, boat watched, not driven).
"""

from __future__ import annotations

import json
import logging
import math
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.impl.rcutils_logger import RcutilsLogger
from sensor_msgs.msg import NavSatFix, NavSatStatus
from std_msgs.msg import Float64MultiArray, String

from asv_sampling.core.geodesy import enu_to_geodetic, geodetic_to_enu, parse_lat_lon
from asv_sampling.core.grid import Grid, GridError
from asv_sampling.mavlink.client import (
    MODE_GUIDED,
    MODE_HOLD,
    ClientConfig,
    MavlinkClient,
    MavlinkError,
    parse_connection,
)
from asv_sampling.mavlink.targets import same_point

from . import conversions, topics
from .diagnostics import Health
from .lifecycle import ManagedNode
from .params import (
    ParamError,
    ParamSpec,
    Validator,
    node_main,
    non_negative,
    non_negative_int,
    parsed_by,
    positive,
)

NAME = "mavlink_bridge"
SUMMARY = ("Planner waypoints (map frame) -> ArduPilot Rover GUIDED targets over MAVLink; telemetry -> pose, "
           "fix, vehicle_state. Fence-checked; HOLD on exit.")


def _byte_id(lo: int) -> Validator:
    def check(value: Any) -> str | None:
        ok = isinstance(value, int) and not isinstance(value, bool) and lo <= value <= 255
        return None if ok else f"must be an integer {lo}..255"

    return check


END_ACTIONS = ("loiter", "rtl", "hold")


def _end_action(value: Any) -> str:
    if value not in END_ACTIONS:
        raise ValueError(f"must be one of {', '.join(END_ACTIONS)}, got {value!r}")
    return value


SPECS = (
    ParamSpec("boat_index", 0, "this boat's index (logs and vehicle_state)", non_negative_int),
    ParamSpec("connection", "tcp:127.0.0.1:5760", "pymavlink connection: tcp:H:P, udpin:H:P, udpout:H:P, DEV,BAUD",
              parsed_by(parse_connection), read_only=True),
    ParamSpec("source_system", 255, "our MAVLink system id as a GCS (the vehicle's SYSID_MYGCS)", _byte_id(1),
              read_only=True),
    ParamSpec("source_component", 190, "our MAVLink component id (190 = MISSIONPLANNER)", _byte_id(1), read_only=True),
    ParamSpec("target_system", 0, "the vehicle's system id (0: the first autopilot heard)", _byte_id(0), read_only=True),
    ParamSpec("target_component", 1, "the autopilot's component id", _byte_id(1), read_only=True),
    ParamSpec("geo_origin", "", "'lat, lon' of map x=y=0 in degrees; '' = take it from /scoremap",
              parsed_by(parse_lat_lon), read_only=True),
    ParamSpec("arrival_radius", 3.0, "distance (m) counted as arrived at the target (vehicle_state)", positive),
    ParamSpec("fence", "", "survey-area polygon file (GeoJSON, KML, QGC .plan geofence) waypoints must stay in "
              "('' = the grid and its navigable cells only)", read_only=True),
    ParamSpec("upload_fence", False, "upload the fence polygon as the autopilot's geofence once connected",
              read_only=True),
    ParamSpec("fence_margin", 0.0, "metres the grid bounds are shrunk by for the waypoint fence (>= 0)", non_negative),
    ParamSpec("auto_arm", True, "wait for readiness, set GUIDED and arm on every link session"),
    ParamSpec("connect_timeout", 60.0, "seconds to wait for the first vehicle heartbeat before retrying", positive),
    ParamSpec("ready_timeout", 120.0, "seconds to wait for fix/home/EKF before retrying", positive),
    ParamSpec("command_timeout", 5.0, "seconds to wait for a mode/arm confirmation per attempt", positive),
    ParamSpec("command_retries", 5, "attempts for a mode change or arming", non_negative_int),
    ParamSpec("link_timeout", 3.0, "seconds without a vehicle heartbeat that count as link loss", positive,
              read_only=True),
    ParamSpec("heartbeat_rate", 1.0, "GCS heartbeats per second of autopilot time", positive, read_only=True),
    ParamSpec("telemetry_rate", 5.0, "GLOBAL_POSITION_INT per second of autopilot time (pose rate)", positive,
              read_only=True),
    ParamSpec("progress_timeout", 30.0, "autopilot s without progress towards the target: re-issue it once, then "
              "report the boat stuck", positive, read_only=True),
    ParamSpec("end_action", "loiter", "when planner/status says done/failed: loiter (GUIDED at the last target), "
              "rtl or hold (motors off, the boat drifts)", parsed_by(_end_action), read_only=True),
    ParamSpec("signing_key_file", "", "MAVLink 2 signing key file ('' = no signing)", None, read_only=True),
    ParamSpec("hold_on_exit", True, "put the boat in HOLD when the node stops before the mission is over"),
    ParamSpec("resume_after_failsafe", True,
              "with auto_arm: re-engage (GUIDED, arm) once the vehicle reports 'GCS Failsafe Cleared'"),
)


class _RosLogHandler(logging.Handler):
    """Forward the MAVLink client's python logs to the node's ROS logger."""

    def __init__(self, logger: RcutilsLogger) -> None:
        super().__init__(logging.INFO)
        self._log = logger

    def emit(self, record: logging.LogRecord) -> None:
        msg = record.getMessage()
        if record.levelno >= logging.ERROR:
            self._log.error(msg)
        elif record.levelno >= logging.WARNING:
            self._log.warning(msg)
        else:
            self._log.info(msg)


class MavlinkBridge(ManagedNode):
    """One boat's bridge. State shared between threads is guarded by ``self._lock``."""

    def __init__(self) -> None:
        super().__init__(NAME, SPECS, domain_errors=(MavlinkError,))
        self.p = self.params
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()  # one _try_send at a time (ROS callbacks and the supervisor both call it)
        self._geo = parse_lat_lon(self.p["geo_origin"])
        self._geo_from_param = self._geo is not None
        self._fence = None
        if self.p["fence"]:
            from asv_sampling.core.areas import WaypointFence

            try:
                self._fence = WaypointFence(self.p["fence"])
            except GridError as exc:  # AreaError: the file, field and value
                raise ParamError(f"{NAME}: parameter fence: {exc}") from None
        self._grid: Grid | None = None
        self._pending: tuple[float, float] | None = None  # fence-checked map target awaiting the vehicle
        self._sent: tuple[float, float] | None = None  # map target last handed to the client
        self._sent_geo: tuple[float, float] | None = None  # ... and its latitude/longitude
        self._arrived_for: tuple[tuple[float, float], int] | None = None  # (map target, time_boot_ms) of an arrival
        self._through_for: tuple[float, float] | None = None  # the waypoint last given drive-through points...
        self._through_tries = 0  # ... and how many
        self._mission_over: str | None = None  # planner/status state 'done' or 'failed', once seen
        self._end_done = False  # end_action carried out
        self._refused = 0
        self._engaged_session = False
        self._driving = False  # active: engage, forward waypoints, end_action
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._held_logged: tuple[float, float] | None = None  # the waypoint last logged as held for /clock
        self._hold_due = False  # deactivated: the supervisor puts the boat in HOLD
        self._stop = threading.Event()
        self._stop.set()  # no link until configure
        self._last_state_json = ""
        self._last_state_pub = 0.0
        self.client: MavlinkClient | None = None  # made by configure; kept (closed) after cleanup
        self._link_closed = True
        self._thread: threading.Thread | None = None
        self._pose_pub: Any = None
        self._fix_pub: Any = None
        self._state_pub: Any = None
        self._reached_pub: Any = None
        self._subs: list[Any] = []
        self._handler = _RosLogHandler(self.get_logger())
        logging.getLogger("asv_sampling.mavlink").addHandler(self._handler)
        logging.getLogger("asv_sampling.mavlink").setLevel(logging.INFO)
        self._vehicle_handlers: dict[str, Callable[[Any], None]] = {
            "GLOBAL_POSITION_INT": self._on_position,
            "HEARTBEAT": lambda _msg: self._publish_state(),
            "STATUSTEXT": self._on_statustext,
        }
        self.autostart()

    # ----- lifecycle ---------------------------------------------------------------------------------------
    def load(self) -> None:
        """configure: the client from the parameters (a bad one refuses), the topics, then open the link and watch."""
        cfg = ClientConfig(
            connection=self.p["connection"], source_system=self.p["source_system"],
            source_component=self.p["source_component"], target_system=self.p["target_system"],
            target_component=self.p["target_component"], heartbeat_hz=self.p["heartbeat_rate"],
            link_timeout_s=self.p["link_timeout"], position_rate_hz=self.p["telemetry_rate"],
            progress_timeout_s=self.p["progress_timeout"], arrival_radius=self.p["arrival_radius"],
            signing_key_file=self.p["signing_key_file"] or None,
        )
        self.client = MavlinkClient(cfg)
        self._pose_pub = self.create_publisher(PoseStamped, topics.POSE, topics.pose_qos())
        self._fix_pub = self.create_publisher(NavSatFix, topics.FIX, topics.pose_qos())  # a stream, like the pose
        self._state_pub = self.create_publisher(String, topics.VEHICLE_STATE, topics.latched_qos())
        self._reached_pub = self.create_publisher(PoseStamped, topics.WAYPOINT_REACHED, topics.latched_qos())
        self._subs = [
            self.create_subscription(PoseStamped, topics.WAYPOINT, self._on_waypoint, topics.latched_qos()),
            self.create_subscription(String, topics.STATUS, self._on_planner_status, topics.latched_qos()),
            self.create_subscription(Float64MultiArray, topics.SCOREMAP, self._on_scoremap, topics.latched_qos()),
        ]
        self.client.add_listener(self._on_mavlink)
        self.client.add_link_listener(self._on_link)
        self.client.add_arrival_listener(self._on_arrival)
        self._stop = threading.Event()
        self._link_closed = False
        self._thread = threading.Thread(target=self._supervise, args=(self.client, self._stop),
                                        name="mavlink_supervisor", daemon=True)
        self._thread.start()

    def start(self) -> None:
        """activate: engage again (after a HOLD the boat needs GUIDED) and forward; the held target goes out again."""
        with self._lock:
            self._driving, self._hold_due, self._engaged_session = True, False, False
            if self._pending is None and self._sent is not None and self._mission_over is None:
                self._pending = self._sent  # HOLD dropped it from the autopilot
        self.get_logger().info("active: engaging the vehicle and forwarding waypoints")
        self._publish_state(force=True)

    def hold(self) -> None:
        """deactivate: stop forwarding; the supervisor puts the boat in HOLD (unless end_action placed it)."""
        with self._lock:
            self._driving = False
            self._hold_due = not self._end_done
        if self.context.ok():
            self.get_logger().info("inactive: no waypoints forwarded; " + (
                "HOLD requested" if self._hold_due else "end_action done: the boat is left as it is"))

    def release(self) -> None:
        """cleanup / shutdown / exit: stop the supervisor, close the link (HOLD per hold_on_exit), drop the topics."""
        self._driving = False
        self._stop.set()
        if self._thread is not None:
            self._thread.join(3.0)
            self._thread = None
        if self.client is not None and not self._link_closed:
            self._link_closed = True
            self._close_link(self.client)
        for sub in self._subs:
            self.destroy_subscription(sub)
        for pub in (self._pose_pub, self._fix_pub, self._state_pub, self._reached_pub):
            if pub is not None:
                self.destroy_publisher(pub)
        self._subs = []
        self._pose_pub = self._fix_pub = self._state_pub = self._reached_pub = None
        with self._lock:  # a later configure starts afresh (the planner's latched topics come again)
            self._engaged_session, self._hold_due, self._end_done = False, False, False
            self._pending = self._sent = self._sent_geo = self._mission_over = None
            self._arrived_for = self._through_for = None
            self._through_tries = 0
            self._grid = None
            if not self._geo_from_param:
                self._geo = None

    def health(self) -> Health:
        d = self.state_dict()
        keys = ("link_up", "mode", "armed", "fix_type", "position_valid", "ekf_ok", "ready", "target",
                "distance_to_target", "reached", "stuck", "waypoints_refused", "reconnects", "mission",
                "end_action_done")
        values = {k: "" if d.get(k) is None else d[k] for k in keys}
        if not d["link_up"]:
            return Health("error", f"link down: no heartbeat on {self.p['connection']}", values)
        if not d["position_valid"]:
            return Health("warn", f"no GPS position yet (fix type {d['fix_type']}, EKF ok {d['ekf_ok']})", values)
        if d["stuck"]:
            return Health("warn", "stuck: no progress towards the target", values)
        drive = f"{d['mode']}, {'armed' if d['armed'] else 'disarmed'}, GPS fix {d['fix_type']}"
        if self._driving and d["mission"] is None and not (d["mode"] == "GUIDED" and d["armed"]):
            return Health("warn", f"{drive}: waiting for GUIDED and armed", values)
        return Health("ok", drive if self._driving else f"{drive}; holding, not forwarding", values)

    def close(self) -> None:
        """SIGINT / the node's end: close as ``hold_on_exit`` says (no deactivate HOLD first), log the outcome."""
        self.release()
        logging.getLogger("asv_sampling.mavlink").removeHandler(self._handler)

    def on_param(self, name: str, value: Any) -> None:
        with self._lock:
            super().on_param(name, value)
        if name == "arrival_radius" and self.client is not None:
            self.client.cfg.arrival_radius = float(value)

    # ----- ROS inputs ---------------------------------------------------------------------------------
    def _on_scoremap(self, msg: Float64MultiArray) -> None:
        try:
            grid, version = conversions.msg_to_grid(msg)
        except ValueError as exc:
            self.get_logger().error(f"refused /scoremap: {exc}; keeping the previous one")
            return
        with self._lock:
            self._grid = grid
            if not self._geo_from_param and grid.geo_origin is not None:
                if self._geo is not None and tuple(self._geo) != tuple(grid.geo_origin):
                    self.get_logger().warning(f"/scoremap moved the geodetic origin {self._geo} -> {grid.geo_origin}")
                self._geo = tuple(grid.geo_origin)
            pending = self._pending
        self.get_logger().info(f"/scoremap v{version}: {grid.shape} cells, geo origin {self._geo}")
        if self._geo is None:
            self.get_logger().error("no geodetic origin: set geo_origin or publish a scoremap with one; "
                                    "waypoints cannot be placed on the Earth")
        if pending is not None:
            self._try_send()

    def _on_waypoint(self, msg: PoseStamped) -> None:
        frame = msg.header.frame_id
        x, y = float(msg.pose.position.x), float(msg.pose.position.y)
        if frame not in ("map", ""):
            self._refuse(f"waypoint in frame {frame!r} (expected 'map')")
            return
        if not (math.isfinite(x) and math.isfinite(y)):
            self._refuse(f"non-finite waypoint ({x}, {y})")
            return
        with self._lock:
            grid = self._grid
        if grid is None:
            # The fence is not known yet: remember it, check it when /scoremap arrives.
            with self._lock:
                self._pending = (x, y)
            self.get_logger().info(f"waypoint ({x:.2f}, {y:.2f}) held until /scoremap defines the fence")
            return
        why = self.fence_violation(grid, x, y)
        if why is not None:
            self._refuse(f"waypoint ({x:.2f}, {y:.2f}) outside the survey fence: {why}")
            return
        with self._lock:
            if self._sent == (x, y) and self._pending is None:
                return  # the autopilot has it: sending it again would move its loiter point to the boat
            self._pending = (x, y)
        self._try_send()

    def fence_violation(self, grid: Grid, x: float, y: float) -> str | None:
        """Why (x, y) is outside the survey fence (None: inside): margin-shrunk bounds, navigable cells only."""
        m = float(self.p["fence_margin"])
        h, w = grid.shape
        x0, y0 = grid.origin
        x1, y1 = x0 + w * grid.resolution, y0 + h * grid.resolution
        if not (x0 + m <= x <= x1 - m and y0 + m <= y <= y1 - m):
            return f"bounds x [{x0 + m:.2f}, {x1 - m:.2f}], y [{y0 + m:.2f}, {y1 - m:.2f}] (margin {m:g} m)"
        cell = grid.cell_at(x, y)
        if cell is None or not grid.is_navigable(cell):
            return f"cell {cell} is not navigable"
        return None if self._fence is None else self._fence.violation(x, y, self._geo)

    def _refuse(self, why: str) -> None:
        with self._lock:
            self._refused += 1
        self.get_logger().warning(f"refused {why}; not forwarded, keeping the last target")
        self._publish_state(force=True)

    # ----- to the vehicle ----------------------------------------------------------------------------------
    def _try_send(self) -> None:
        """Forward the pending target if the vehicle will act on it (GUIDED and armed)."""
        with self._send_lock:
            self._try_send_locked()

    def _try_send_locked(self) -> None:
        with self._lock:
            pending, geo, grid = self._pending, self._geo, self._grid
        if pending is None or geo is None or grid is None:
            return
        if self.fence_violation(grid, *pending) is not None:  # a held waypoint is checked once the fence exists
            with self._lock:
                self._pending = None
            self._refuse(f"held waypoint ({pending[0]:.2f}, {pending[1]:.2f}) outside the survey fence: "
                         f"{self.fence_violation(grid, *pending)}")
            return
        if self._clock_held():
            if self._held_logged != pending:
                self._held_logged = pending
                self.get_logger().info(f"waypoint ({pending[0]:.2f}, {pending[1]:.2f}) held: use_sim_time and "
                                       "/clock still at 0 (the mission has not started)")
            return  # kept pending until the mission clock runs
        st = self.client.state()
        if not (self._driving and st.link_up and st.mode == MODE_GUIDED and st.armed) or self._ended_away():
            return  # inactive, or the vehicle would not act on it: kept pending
        lat, lon = enu_to_geodetic(pending[0], pending[1], geo[0], geo[1])
        try:
            self.client.set_target(lat, lon)
        except MavlinkError as exc:
            self.get_logger().warning(f"target not sent: {exc}")
            return
        with self._lock:
            if self._pending == pending:
                self._pending = None
            self._sent, self._sent_geo = pending, (lat, lon)
        self.get_logger().info(f"target ({pending[0]:.2f}, {pending[1]:.2f}) m -> ({lat:.7f}, {lon:.7f})")

    def _clock_held(self) -> bool:
        """Under use_sim_time, a /clock still at 0: the mission has not started (sim_clock holds time until the
        whole graph has matched). Why hold targets then: an autopilot moves in its own time, so a boat sent off
        before the start could finish its samples while the fleet still waits for a slow planner (the mission then
        never starts); kinematic boats wait for /clock as well."""
        return self._sim_time and self.get_clock().now().nanoseconds == 0

    def _on_link(self, up: bool) -> None:
        if not up:
            self._new_session()  # re-engage and re-send after the link (or the vehicle) comes back
        self._publish_state(force=True)

    def _supervise(self, client: MavlinkClient, stop: threading.Event) -> None:
        """Connect; while active engage (ready -> GUIDED -> arm) once per link session and push pending targets;
        while inactive put the boat in HOLD once after a deactivate."""
        log = self.get_logger()
        while not stop.is_set():
            try:
                client.connect(self.p["connect_timeout"])
                if self._fence is not None and self.p["upload_fence"]:
                    self._upload_fence(client)
                break
            except MavlinkError as exc:
                log.warning(f"{exc}; retrying")
                self._publish_state(force=True)
                client.close(hold=False)
                stop.wait(1.0)
        while not stop.is_set():
            st = client.state()
            with self._lock:
                engaged, driving, hold_due = self._engaged_session, self._driving, self._hold_due
            if not driving:
                if hold_due and st.link_up:
                    self._hold_now(client, st.mode)
            elif st.link_up and not engaged and self._ended_away():
                with self._lock:
                    self._engaged_session = True  # the mission is over and the boat was sent away: leave it
            elif st.link_up and not engaged and self.p["auto_arm"]:
                try:
                    client.engage(ready_timeout_s=self.p["ready_timeout"],
                                  mode_timeout_s=self.p["command_timeout"],
                                  retries=max(1, self.p["command_retries"]))
                    with self._lock:
                        self._engaged_session = True
                    log.info("vehicle ready, GUIDED and armed")
                except MavlinkError as exc:
                    log.error(f"could not engage the vehicle: {exc}")
                    stop.wait(1.0)
            elif st.link_up and not engaged:
                with self._lock:
                    self._engaged_session = True  # operator-driven: nothing to do but wait for GUIDED
            if driving:
                self._try_send()
                with self._lock:
                    end_due = self._mission_over is not None and not self._end_done
                if end_due and st.link_up:
                    self._apply_end_action()
            self._publish_state()
            stop.wait(0.05)

    def _hold_now(self, client: MavlinkClient, mode: int | None) -> None:
        """After a deactivate (supervisor thread): HOLD, and forget the target so that a GUIDED switched on by
        hand does not resume it; activate sends it again."""
        try:
            if mode is None:
                outcome = "the vehicle is still initialising: nothing to hold"
            elif mode == MODE_HOLD:
                client.clear_target()
                outcome = "the boat is already in HOLD"
            else:
                client.hold(timeout_s=self.p["command_timeout"])
                outcome = "HOLD confirmed: motors off, the boat drifts with wind and current until activate"
        except MavlinkError as exc:
            self.get_logger().error(f"inactive: HOLD failed: {exc}; retrying")
            self._stop.wait(1.0)
            return
        with self._lock:
            self._hold_due = False
        self.get_logger().info(f"inactive: {outcome}")
        self._publish_state(force=True)

    def _upload_fence(self, client: MavlinkClient) -> None:
        """The fence polygon as the vehicle's geofence (FENCE mission type); a failure is logged, not fatal."""
        from asv_sampling.mavlink.mission import MAV_MISSION_TYPE_FENCE, MissionUploadError, fence_items

        try:
            items = fence_items(self._fence.area)
            client.mission().upload(items, mission_type=MAV_MISSION_TYPE_FENCE)
            self.get_logger().info(f"geofence uploaded: {len(items)} items from {self._fence.area.source}")
        except MissionUploadError as exc:
            self.get_logger().error(f"geofence not uploaded: {exc}")

    def _ended_away(self) -> bool:
        """The mission is over and end_action took the boat out of GUIDED (rtl, hold): no more engaging."""
        with self._lock:
            return self._end_done and self.p["end_action"] != "loiter"

    def _on_planner_status(self, msg: String) -> None:
        try:
            state = json.loads(msg.data).get("state")
        except (ValueError, AttributeError):
            self.get_logger().warning(f"planner/status is not a JSON object: {msg.data[:80]!r}; ignored")
            return
        if state not in ("done", "failed"):
            return
        with self._lock:
            first = self._mission_over is None
            if first:
                self._mission_over = state
        if first:
            self.get_logger().info(f"planner/status: mission {state}; end_action {self.p['end_action']}")

    def _apply_end_action(self) -> None:
        """From the supervisor: the mission is over; loiter at the last target, RTL or HOLD (retried if refused)."""
        action, log = self.p["end_action"], self.get_logger()
        with self._lock:
            over, sent = self._mission_over, self._sent
        try:
            if action == "loiter":
                where = "no target was ever sent" if sent is None else f"last target ({sent[0]:.2f}, {sent[1]:.2f})"
                log.info(f"mission {over}: end_action loiter: the boat stays in GUIDED, {where}; Rover loiters "
                         "within LOIT_RADIUS of where it stopped")
            else:
                self.client.clear_target()
                self.client.set_mode("RTL" if action == "rtl" else MODE_HOLD,
                                     timeout_s=self.p["command_timeout"], retries=max(1, self.p["command_retries"]))
                log.info(f"mission {over}: end_action {action}: " + (
                    "RTL confirmed, the boat returns home and loiters there" if action == "rtl"
                    else "HOLD confirmed: motors off, the boat drifts with wind and current"))
        except MavlinkError as exc:
            log.error(f"mission {over}: end_action {action} failed: {exc}; retrying")
            self._stop.wait(1.0)
            return
        with self._lock:
            self._end_done = True
        self._publish_state(force=True)

    # ----- from the vehicle ----------------------------------------------------------------------------
    def _on_mavlink(self, msg: Any) -> None:
        """Every vehicle message, from the client's I/O thread."""
        if self._closing():
            return  # shutting down: the ROS context may already be gone
        handler = self._vehicle_handlers.get(msg.get_type())
        if handler is not None:
            try:
                handler(msg)
            except Exception:
                if self._closing():
                    return  # the context went away meanwhile: nothing to publish to
                raise

    def _closing(self) -> bool:
        return self._stop.is_set() or not self.context.ok()

    def _publish(self, pub: Any, msg: Any) -> None:
        """Publish unless shutting down (SIGINT shuts the ROS context down before ``close`` runs)."""
        if self._closing():
            return
        try:
            pub.publish(msg)
        except Exception:
            if not self._closing():
                raise

    def _on_arrival(self, target: tuple[float, float, float], how: str) -> None:
        """From the I/O thread: the autopilot declared arrival; tell the planner at which map target."""
        with self._lock:
            sent, sent_geo = self._sent, self._sent_geo
        if sent is None or not same_point(sent_geo, target) or self._closing():
            return
        self.get_logger().info(f"autopilot declared arrival at target ({sent[0]:.2f}, {sent[1]:.2f}) ({how})")
        self._publish(self._reached_pub, conversions.pose_stamped(sent[0], sent[1], self.get_clock().now().to_msg()))
        self._publish_state(force=True)
        with self._lock:
            self._arrived_for = (sent, self.client.state().time_boot_ms or 0)

    def _drive_through(self, bx: float, by: float, t_ms: int) -> None:
        """The boat sits outside the target's cell 3 autopilot s after the declared arrival: drive through it.

        Why: Rover counts a target it is already within WP_RADIUS of as reached at once and then loiters where it
        is (real SITL: a boat 2.6 m from the next cell's centre, in its own cell, was "reached" and sat there for
        196 mission s); the planner samples only inside the cell, and re-sending the target changes nothing. A
        point WP_RADIUS + 0.5 m beyond the target makes a real leg that crosses the cell; the planner samples
        on the way and its next waypoint replaces this one. Waiting 3 s first leaves a boat that is still
        driving in alone (the bridge's own arrival rule fires as soon as it is within WP_RADIUS). At most 3
        times per waypoint (each from where the boat then is); never outside the fence.
        """
        with self._lock:
            geo, grid, sent, arrived = self._geo, self._grid, self._sent, self._arrived_for
            tries = self._through_tries if self._through_for == sent else 0
            over = self._mission_over is not None
        if (geo is None or grid is None or sent is None or arrived is None or arrived[0] != sent
                or t_ms - arrived[1] < 3000 or tries >= 3 or over):
            return
        d = math.hypot(sent[0] - bx, sent[1] - by)
        if grid.cell_at(bx, by) == grid.cell_at(*sent) or d < 1e-3:
            with self._lock:
                self._arrived_for = None  # in its cell after the arrival: the planner has its sample
            return
        st = self.client.state()
        reach = (st.wp_radius or 2.0) + 0.5
        ax, ay = sent[0] + (sent[0] - bx) / d * reach, sent[1] + (sent[1] - by) / d * reach
        why = self.fence_violation(grid, ax, ay)
        if why is not None:
            with self._lock:
                self._through_for, self._through_tries = sent, 3  # said once
            self.get_logger().warning(f"arrival declared {d:.1f} m from target ({sent[0]:.2f}, {sent[1]:.2f}), "
                                      f"outside its cell; no drive-through point inside the fence ({why})")
            return
        with self._lock:
            self._through_for, self._through_tries = sent, tries + 1
            self._arrived_for = (sent, t_ms + 10_000)  # look again 13 autopilot s from now
        try:
            self.client.set_target(*enu_to_geodetic(ax, ay, geo[0], geo[1]))
        except MavlinkError as exc:
            self.get_logger().warning(f"drive-through target not sent: {exc}")
            return
        self.get_logger().info(f"arrival declared {d:.1f} m from target ({sent[0]:.2f}, {sent[1]:.2f}), outside its "
                               f"cell: driving through it to ({ax:.2f}, {ay:.2f})")

    def _on_position(self, msg: Any) -> None:
        """GLOBAL_POSITION_INT -> fix, and the map-frame pose once the geodetic origin is known."""
        with self._lock:
            geo = self._geo
        st = self.client.state()
        if not st.position_valid:
            return  # the lat = lon = 0 ArduPilot sends before its EKF has a position, or no home/EKF yet
        stamp = self.get_clock().now().to_msg()
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        fix = NavSatFix()
        fix.header.stamp = stamp
        fix.header.frame_id = "gps"
        fix.status.status = NavSatStatus.STATUS_FIX if st.fix_type >= 3 else NavSatStatus.STATUS_NO_FIX
        fix.status.service = NavSatStatus.SERVICE_GPS
        fix.latitude, fix.longitude, fix.altitude = lat, lon, msg.alt * 1e-3
        fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
        self._publish(self._fix_pub, fix)
        if geo is None:
            return
        x, y = geodetic_to_enu(lat, lon, geo[0], geo[1])
        yaw = 0.0 if msg.hdg == 65535 else math.pi / 2.0 - math.radians(msg.hdg / 100.0)
        self._publish(self._pose_pub, conversions.pose_stamped(x, y, stamp, yaw))
        self._drive_through(x, y, int(msg.time_boot_ms))

    def _on_statustext(self, msg: Any) -> None:
        if "GCS Failsafe Cleared" in str(msg.text) and self.p["auto_arm"] and self.p["resume_after_failsafe"]:
            # The vehicle went to HOLD because it missed our heartbeat, not because an operator asked: once it
            # hears us again, resume the survey.
            self.get_logger().warning("GCS failsafe cleared: re-engaging (resume_after_failsafe)")
            self._new_session()
        self._publish_state()

    def _new_session(self) -> None:
        """The vehicle must be engaged again (link lost, failsafe): forget the engagement.

        The last target is not queued again: the client re-sends it only if the autopilot lost it (a GUIDED
        re-entry, a differing echo); a re-send to a boat loitering at it would move its loiter point to the boat.
        """
        with self._lock:
            self._engaged_session = False

    def state_dict(self) -> dict:
        st = self.client.state()
        ts = self.client.target_status()
        with self._lock:
            sent, pending, refused = self._sent, self._pending, self._refused
            over, end_done = self._mission_over, self._end_done
        d = self.client.distance_to_target()
        return {
            "boat_index": self.p["boat_index"], "mode": st.mode_name, "armed": st.armed, "link_up": st.link_up,
            "last_statustext": st.last_statustext, "ready": st.ready, "fix_type": st.fix_type,
            "ekf_ok": st.ekf_ok, "target": None if sent is None else [round(sent[0], 3), round(sent[1], 3)],
            "pending": pending is not None, "distance_to_target": None if d is None else round(d, 2),
            "at_target": d is not None and d <= float(self.p["arrival_radius"]),
            "waypoints_refused": refused, "reconnects": st.reconnects, "position_valid": st.position_valid,
            "reached": ts.reached, "reached_by": ts.reached_by, "stuck": ts.stuck, "target_resends": ts.resends,
            "last_resend": ts.last_resend, "wp_radius": st.wp_radius, "loit_radius": st.loit_radius,
            "mission": over, "end_action": self.p["end_action"], "end_action_done": end_done,
            "active": self._driving,
        }

    def _publish_state(self, force: bool = False) -> None:
        try:
            text = json.dumps(self.state_dict(), sort_keys=True)
        except Exception:  # noqa: BLE001 - during shutdown the client may be gone
            return
        now = time.monotonic()
        with self._lock:
            changed = text != self._last_state_json
            due = now - self._last_state_pub >= 1.0
            if not (force or changed or due):
                return
            self._last_state_json, self._last_state_pub = text, now
        try:
            self._publish(self._state_pub, String(data=text))
        except Exception:  # noqa: BLE001 - publisher destroyed at shutdown
            pass

    def _close_link(self, client: MavlinkClient) -> None:
        """Close the link (HOLD per ``hold_on_exit``, unless end_action placed the boat) and say what was done.

        On a signal the ROS context is gone by now: the last words then go to stderr instead of /rosout.
        """
        mlog = logging.getLogger("asv_sampling.mavlink")
        plain = None
        if not self.context.ok():
            mlog.removeHandler(self._handler)
            plain = logging.StreamHandler(sys.stderr)
            plain.setFormatter(logging.Formatter(f"[{NAME} boat {self.p['boat_index']}] %(message)s"))
            mlog.addHandler(plain)
        try:
            with self._lock:
                over, end_done = self._mission_over, self._end_done
            st = client.state()
            if over is not None and end_done:
                # The mission is over and end_action decided where the boat stays: a HOLD now would set it adrift.
                outcome = client.close(hold=False, timeout_s=3.0)
                outcome = (f"mission {over}, end_action {self.p['end_action']} done; boat left in {st.mode_name}"
                           + (" loitering at its last target (once our heartbeat stops, the vehicle's GCS failsafe, "
                              "if FS_GCS_ENABLE, applies FS_ACTION)" if st.mode == MODE_GUIDED else ""))
            else:
                outcome = client.close(hold=bool(self.p["hold_on_exit"]), timeout_s=3.0)
                if over is None:
                    outcome += " (stopped before the mission was over)"
            mlog.info(f"link closed: {outcome}")
        finally:
            if plain is not None:
                mlog.removeHandler(plain)
                mlog.addHandler(self._handler)


def main(argv: list[str] | None = None) -> int:
    return node_main(argv, NAME, SUMMARY, SPECS, MavlinkBridge)


if __name__ == "__main__":
    raise SystemExit(main())
