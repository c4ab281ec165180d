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

# a fleet on a real radio (docs/DEPLOY.md): the fleet domain's topics (one participant per computer) ...
FLEET_VISITS = "/fleet/visits"  # UInt8MultiArray: every boat's cumulative broadcasts (core/comms.py bytes)
FLEET_COMMAND = "/fleet/command"  # UInt8MultiArray: signed shore commands (core/fleet_commands.py)
FLEET_STATUS = "/fleet/status"  # String JSON: each boat's status summary and acknowledgements, to the shore
# ... and a boat's local topics between its radio node and its recorder
BOAT_COMMAND = "fleet_command"  # String JSON: a verified shore command, for the boat recorder to apply
RADIO_STATS = "radio/stats"  # String JSON: the radio node's counters (messages and bytes sent and heard)
BOAT_STATE = "boat_state"  # String JSON: the boat recorder's phase (waiting_start, running, paused, ...)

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


def fleet_visits_qos(n_computers: int) -> QoSProfile:
    """BEST_EFFORT, VOLATILE, KEEP_LAST one per computer: each broadcast supersedes its sender's last (cumulative),
    so a lost one is repaired by the next, where RELIABLE would add heartbeats, ACKNACKs and seconds of head-of-line
    delay on a lossy link and still deliver nothing written during a cut longer than the lease (docs/DEPLOY.md).
    The topic has no key, so every sender shares the reader's history: one slot per computer keeps one of each."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=max(1, int(n_computers)), reliability=ReliabilityPolicy.BEST_EFFORT)


def fleet_command_qos(n_boats: int) -> QoSProfile:
    """RELIABLE, TRANSIENT_LOCAL: a boat that (re)joins gets the shore's recent commands at once; the shore also
    repeats each until acknowledged. Depth: a pause and a resume per boat and the two fleet-wide commands."""
    return latched_qos(2 * max(1, int(n_boats)) + 2)


def fleet_status_qos(n_computers: int) -> QoSProfile:
    """BEST_EFFORT, KEEP_LAST one per boat: the newest status is all the shore wants; the boats keep the rest."""
    return fleet_visits_qos(n_computers)
