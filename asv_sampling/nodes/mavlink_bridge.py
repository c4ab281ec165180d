"""mavlink_bridge: one boat's planner <-> its ArduPilot Rover autopilot over MAVLink.

Why: the planner's map-frame waypoints must reach the autopilot as latitude/longitude and its telemetry come back
as a map-frame pose exactly as kinematic_sim does, so the planner cannot tell the difference. What it *decides* (arrival, the drive-through,
end actions, hold and release, the fence, the clock hold, link supervision) is one object usable without ROS,
:class:`~asv_sampling.mavlink.guided_mission.GuidedMission` (its docstring and docs/MAVLINK.md say how it
behaves); this node only converts messages and parameters. One process per boat, in namespace ``/boatN``:

- subscribes ``waypoint`` (PoseStamped, map frame, reliable TRANSIENT_LOCAL depth 1; another frame is refused),
  ``/scoremap`` (the fence and, unless ``geo_origin`` is set, the geodetic origin) and ``planner/status`` (String
  JSON, latched: once its ``state`` is ``done`` or ``failed`` the mission is over and ``end_action`` runs);
- publishes ``pose`` (PoseStamped, map frame, reliable depth 10, stamped with the node clock) on every
  GLOBAL_POSITION_INT that is a real position, ``fix`` (NavSatFix, likewise), ``vehicle_state`` (String JSON:
  mode, armed, link_up, last_statustext, ready, reached, stuck, ...; TRANSIENT_LOCAL depth 1) on change and at
  1 Hz, and ``waypoint_reached`` (PoseStamped, map frame, stamped, TRANSIENT_LOCAL depth 1): the map target the
  autopilot declared arrival at, once per target (how the planner learns the boat got there);
- under ``use_sim_time`` no target goes out while /clock is still at 0 (the mission has not started;
  fleet_mission's sim_clock holds time until the whole graph has matched);
- a lifecycle node (:class:`~asv_sampling.nodes.lifecycle.ManagedNode`): configure checks the parameters, opens
  the link and watches; activate drives; deactivate holds, the link open (else the GCS failsafe takes the boat);
  cleanup closes it; SIGINT before the mission is over puts the boat in HOLD (``hold_on_exit``).
"""

from __future__ import annotations

import json
import logging
import sys
from typing import Any

from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import NavSatFix, NavSatStatus
from std_msgs.msg import Float64MultiArray, String

from asv_sampling.core.geodesy import parse_lat_lon
from asv_sampling.core.grid import GridError
from asv_sampling.mavlink.client import ClientConfig, MavlinkClient, MavlinkError, parse_connection
from asv_sampling.mavlink.guided_mission import GuidedMission
from asv_sampling.mavlink.guided_options import Fix, GuidedEvents, GuidedOptions, parse_end_action
from asv_sampling.mavlink.mission import BOOT_TIMEOUT_S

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
    ParamSpec("boot_timeout", BOOT_TIMEOUT_S, "seconds the geofence upload waits for a vehicle that is still "
              "initialising (ArduPilot answers NO_SPACE until its mission storage is up)", positive, read_only=True),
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
              "rtl or hold (motors off, the boat drifts)", parsed_by(parse_end_action), read_only=True),
    ParamSpec("signing_key_file", "", "MAVLink 2 signing key file ('' = no signing)", None, read_only=True),
    ParamSpec("require_signing", True, "never arm over an unsigned link (no signing_key_file); false only with "
              "the fleet file's signing: off, warned at every start", None, read_only=True),
    ParamSpec("hold_on_exit", True, "put the boat in HOLD when the node stops before the mission is over"),
    ParamSpec("resume_after_failsafe", True,
              "with auto_arm: re-engage (GUIDED, arm) once the vehicle reports 'GCS Failsafe Cleared'"),
)
DIAG_KEYS = ("link_up", "mode", "armed", "fix_type", "position_valid", "ekf_ok", "ready", "target",
             "distance_to_target", "reached", "stuck", "waypoints_refused", "reconnects", "mission", "end_action_done",
             "signed", "signature_refused", "bad_signatures", "unsigned_refused", "arming_refused")
MAVLINK_LOG = logging.getLogger("asv_sampling.mavlink")


class _RosLogHandler(logging.Handler):
    """The MAVLink side's logs on the node's ROS logger; on stderr once a signal took the ROS context down."""

    def __init__(self, node: MavlinkBridge) -> None:
        super().__init__(logging.INFO)
        self._node = node

    def emit(self, record: logging.LogRecord) -> None:
        msg = record.getMessage()
        if not self._node.context.ok():
            sys.stderr.write(f"[{NAME} boat {self._node.params['boat_index']}] {msg}\n")
            sys.stderr.flush()
            return
        log = self._node.get_logger()
        if record.levelno >= logging.ERROR:
            log.error(msg)
        elif record.levelno >= logging.WARNING:
            log.warning(msg)
        else:
            log.info(msg)


class MavlinkBridge(ManagedNode):
    """One boat's bridge: parameters -> a GuidedMission per configure; messages in, its events out."""

    def __init__(self) -> None:
        super().__init__(NAME, SPECS, domain_errors=(MavlinkError,))
        self.p = self.params
        self._geo = parse_lat_lon(self.p["geo_origin"])
        self._fence = None
        if self.p["fence"]:
            from asv_sampling.core.areas import WaypointFence

            try:
                self._fence = WaypointFence(self.p["fence"])
            except GridError as exc:  # AreaError: the file, field and value
                raise ParamError(f"{NAME}: parameter fence: {exc}") from None
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self.client: MavlinkClient | None = None  # made by configure; kept (closed) after cleanup
        self.mission: GuidedMission | None = None  # made by configure, closed by cleanup
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self._handler = _RosLogHandler(self)
        MAVLINK_LOG.addHandler(self._handler)
        MAVLINK_LOG.setLevel(logging.INFO)
        self.autostart()

    # ----- lifecycle ---------------------------------------------------------------------------------------
    def load(self) -> None:
        """configure: the client and the mission from the parameters (a bad one refuses), the topics, then open
        the link and watch."""
        p = self.p
        self.client = MavlinkClient(ClientConfig(
            connection=p["connection"], source_system=p["source_system"], source_component=p["source_component"],
            target_system=p["target_system"], target_component=p["target_component"],
            heartbeat_hz=p["heartbeat_rate"], link_timeout_s=p["link_timeout"], position_rate_hz=p["telemetry_rate"],
            progress_timeout_s=p["progress_timeout"], arrival_radius=p["arrival_radius"],
            signing_key_file=p["signing_key_file"] or None,
        ))
        self._pubs = {
            "pose": self.create_publisher(PoseStamped, topics.POSE, topics.pose_qos()),
            "fix": self.create_publisher(NavSatFix, topics.FIX, topics.pose_qos()),  # a stream, like the pose
            "state": self.create_publisher(String, topics.VEHICLE_STATE, topics.latched_qos()),
            "reached": self.create_publisher(PoseStamped, topics.WAYPOINT_REACHED, topics.latched_qos()),
        }
        options = GuidedOptions(**{name: p[name] for name in GuidedOptions.names() if name in p},
                                clock_wait_reason="use_sim_time and /clock still at 0 (the mission has not started)")
        self.mission = GuidedMission(
            self.client, options, fence=self._fence, geo_origin=self._geo, clock_started=self._clock_started,
            events=GuidedEvents(position=self._on_position, state=self._on_state, reached=self._on_reached))
        self._subs = [
            self.create_subscription(PoseStamped, topics.WAYPOINT, self._on_waypoint, topics.latched_qos()),
            self.create_subscription(String, topics.STATUS, self._on_planner_status, topics.latched_qos()),
            self.create_subscription(Float64MultiArray, topics.SCOREMAP, self._on_scoremap, topics.latched_qos()),
        ]
        if not p["signing_key_file"] and not p["require_signing"]:
            self.get_logger().warning("MAVLink link NOT signed (require_signing false: the fleet file's signing: "
                                      "off, or a simulator): anyone who can reach this link can command the boat")
        self.mission.open()

    def start(self) -> None:
        """activate: engage again (after a HOLD the boat needs GUIDED) and forward; the held target goes out again."""
        self.mission.activate()

    def hold(self) -> None:
        """deactivate: stop forwarding; the boat goes to HOLD (unless end_action placed it)."""
        self.mission.deactivate()

    def release(self) -> None:
        """cleanup / shutdown / exit: close the mission and its link (HOLD per hold_on_exit), drop the topics.
        A later configure starts afresh (the planner's latched topics come again)."""
        if self.mission is not None:
            self.mission.close()
            self.mission = None
        for sub in self._subs:
            self.destroy_subscription(sub)
        for pub in self._pubs.values():
            self.destroy_publisher(pub)
        self._subs, self._pubs = [], {}

    def health(self) -> Health:
        d = self.mission.state_dict()
        level, message = self.mission.health(d)
        return Health(level, message, {k: "" if d.get(k) is None else d[k] for k in DIAG_KEYS})

    def close(self) -> None:
        """SIGINT / the node's end: close as ``hold_on_exit`` says (no deactivate HOLD first), log the outcome."""
        self.release()
        MAVLINK_LOG.removeHandler(self._handler)

    def on_param(self, name: str, value: Any) -> None:
        super().on_param(name, value)
        if self.mission is not None and name in GuidedOptions.names():
            self.mission.set_option(name, value)

    def _clock_started(self) -> bool:
        """Under use_sim_time, a /clock still at 0 means the mission has not started (no target goes out)."""
        return not self._sim_time or self.get_clock().now().nanoseconds != 0

    # ----- ROS in ---------------------------------------------------------------------------------------
    def _on_scoremap(self, msg: Float64MultiArray) -> None:
        try:
            grid, version = conversions.msg_to_grid(msg)
        except ValueError as exc:
            self.get_logger().error(f"refused /scoremap: {exc}; keeping the previous one")
            return
        self.mission.set_grid(grid, f"/scoremap v{version}")

    def _on_waypoint(self, msg: PoseStamped) -> None:
        frame = msg.header.frame_id
        if frame not in ("map", ""):
            self.mission.refuse(f"waypoint in frame {frame!r} (expected 'map')")
            return
        self.mission.waypoint(float(msg.pose.position.x), float(msg.pose.position.y))

    def _on_planner_status(self, msg: String) -> None:
        try:
            state = json.loads(msg.data).get("state")
        except (ValueError, AttributeError):
            self.get_logger().warning(f"planner/status is not a JSON object: {msg.data[:80]!r}; ignored")
            return
        self.mission.planner_state(state)

    # ----- ROS out (the mission's events, from its threads) ------------------------------------------------
    def _publish(self, name: str, msg: Any) -> None:
        """Publish unless shutting down (SIGINT shuts the ROS context down before ``close`` runs)."""
        pub = self._pubs.get(name)
        if pub is None or not self.context.ok():
            return
        try:
            pub.publish(msg)
        except Exception:
            if self.context.ok() and name != "state":
                raise

    def _on_position(self, f: Fix, pose: tuple[float, float, float] | None) -> None:
        """fix, and pose once the origin is known: one stamp for both, as they are one vehicle report."""
        stamp = self.get_clock().now().to_msg()
        fix = NavSatFix()
        fix.header.stamp = stamp
        fix.header.frame_id = "gps"
        fix.status.status = NavSatStatus.STATUS_FIX if f.fix_type >= 3 else NavSatStatus.STATUS_NO_FIX
        fix.status.service = NavSatStatus.SERVICE_GPS
        fix.latitude, fix.longitude, fix.altitude = f.lat, f.lon, f.alt
        fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
        self._publish("fix", fix)
        if pose is not None:
            self._publish("pose", conversions.pose_stamped(pose[0], pose[1], stamp, pose[2]))

    def _on_state(self, state: dict[str, Any]) -> None:
        self._publish("state", String(data=json.dumps(state, sort_keys=True)))

    def _on_reached(self, x: float, y: float) -> None:
        self._publish("reached", conversions.pose_stamped(x, y, self.get_clock().now().to_msg()))


def main(argv: list[str] | None = None) -> int:
    return node_main(argv, NAME, SUMMARY, SPECS, MavlinkBridge)


if __name__ == "__main__":
    raise SystemExit(main())
