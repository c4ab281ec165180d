"""Topic names, boat names and QoS profiles of the fleet graph: the one place nodes, the recorder and the launch agree.

Why one module: a publisher and its subscribers must agree on the name *and* the QoS profile, or DDS silently
refuses to match them (a latched publisher with a volatile subscriber never delivers the last value). Per-boat
topics are relative names resolved in the boat's namespace ``/<boat>``; :func:`boat_topic` gives the absolute name
for nodes that serve the whole fleet (comms emulator, recorder). Importing this module does not import rclpy:
the QoS helpers do, when called, so ``--help`` and the fleet description stay ROS-free.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

# global topics
SCOREMAP = "/scoremap"
SCOREMAP_OCCUPANCY = "/scoremap/occupancy"
COMMS_STATS = "/comms/stats"
MARKERS = "/fleet/markers"
CLOCK = "/clock"

# per-boat topics (relative: resolved in the boat's namespace)
POSE = "pose"
WAYPOINT = "waypoint"
PATH = "path"
STATUS = "planner/status"
VISITS_OUT = "visits_out"
VISITS_IN = "visits_in"
FIX = "fix"
VEHICLE_STATE = "vehicle_state"
SENSOR = "sensor"  # sensor_msgs/Temperature: the measured value at the boat (nodes/sensor_sim.py, docs/FIELDS.md)
WAYPOINT_REACHED = "waypoint_reached"  # PoseStamped, latched: the target the autopilot declared reached

POSE_DEPTH = 10
SENSOR_DEPTH = 10
VISITS_DEPTH = 50

BOAT_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def boat_name_error(name: object) -> str | None:
    """Why ``name`` cannot be a boat's namespace (None when it can): a ROS name segment, letter first."""
    if not isinstance(name, str) or not BOAT_NAME.match(name):
        return f"boat name {name!r} is not a valid ROS name (letter, then letters/digits/_)"
    return None


def boat_topic(boat: str, topic: str) -> str:
    """Absolute name of a per-boat topic, e.g. ``boat_topic('boat1', POSE) == '/boat1/pose'``."""
    return f"/{boat}/{topic}"


def latched_qos(depth: int = 1) -> QoSProfile:
    """Reliable, TRANSIENT_LOCAL: a late subscriber still gets the last value (scoremap, waypoint, status)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def reliable_qos(depth: int) -> QoSProfile:
    """Reliable, volatile: every message of a stream (poses, visit broadcasts), none replayed to late joiners."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def pose_qos() -> QoSProfile:
    return reliable_qos(POSE_DEPTH)


def visits_qos() -> QoSProfile:
    return reliable_qos(VISITS_DEPTH)


def sensor_qos() -> QoSProfile:
    return reliable_qos(SENSOR_DEPTH)
