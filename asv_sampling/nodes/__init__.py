"""asv_sampling.nodes.

Start-up guard: a node (``python -m asv_sampling.nodes.<node>``, as fleet_mission and the tests start them, or its
console script, as ``ros2 run asv_sampling <node>`` does) spends about a second importing rclpy, numpy and numba
before ``node_main`` runs. A SIGINT in that window (a mission stopped while it starts up) would print a
KeyboardInterrupt traceback from deep inside some import. While this package is imported as part of such a start
(``sys.argv[0]`` is ``-m`` during a ``-m`` start, or the path of a node's console script) and SIGINT has its usual
Python handler, SIGINT instead ends the process quietly with exit 0; ``params.node_main`` gives SIGINT back its
usual KeyboardInterrupt as soon as it starts. Importing this package in any other way changes nothing.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Any

NODE_EXECUTABLES = frozenset(
    {"planner", "scoremap_publisher", "comms_emulator", "kinematic_sim", "sim_clock", "mavlink_bridge",
     "mission_recorder", "sensor_sim", "boat_radio", "boat_recorder", "shore_station"}
)
# Nodes built on nodes/lifecycle.ManagedNode (they take ``autostart``); add a node here when it becomes one.
LIFECYCLE_NODES = frozenset({"sim_clock", "planner", "mavlink_bridge"})


def quiet_sigint(signum: int, frame: Any) -> None:
    """SIGINT before ``node_main`` runs: nothing has started yet, so just exit cleanly."""
    raise SystemExit(0)


if (
    (sys.argv[:1] == ["-m"] or (bool(sys.argv) and os.path.basename(sys.argv[0]) in NODE_EXECUTABLES))
    and threading.current_thread() is threading.main_thread()
    and signal.getsignal(signal.SIGINT) is signal.default_int_handler
):
    signal.signal(signal.SIGINT, quiet_sigint)
