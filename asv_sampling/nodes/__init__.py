"""asv_sampling.nodes.

Start-up guard: ``python -m asv_sampling.nodes.<node>`` (how fleet_mission and the tests start every node) spends
about a second importing rclpy, numpy and numba before ``node_main`` runs. A SIGINT in that window (a mission
stopped while it starts up) would print a KeyboardInterrupt traceback from deep inside some import. While this
package is imported as part of such a ``-m`` start (``sys.argv[0] == "-m"`` only then) and SIGINT has its usual
Python handler, SIGINT instead ends the process quietly with exit 0; ``params.node_main`` gives SIGINT back its
usual KeyboardInterrupt as soon as it starts. Importing this package in any other way changes nothing.
"""

from __future__ import annotations

import signal
import sys
import threading
from typing import Any


def quiet_sigint(signum: int, frame: Any) -> None:
    """SIGINT before ``node_main`` runs: nothing has started yet, so just exit cleanly."""
    raise SystemExit(0)


if (
    sys.argv[:1] == ["-m"]
    and threading.current_thread() is threading.main_thread()
    and signal.getsignal(signal.SIGINT) is signal.default_int_handler
):
    signal.signal(signal.SIGINT, quiet_sigint)
