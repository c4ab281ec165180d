"""A child started by ``procs.spawn_module`` stops when its parent dies without stopping it (SIGKILL, a crash).

Why: children run in their own process group (our Ctrl-C handling), so nothing else ends them; an orphaned node keeps
publishing on the ROS domain and breaks the next mission there. Real processes, a real SIGKILL.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

PARENT = """
import sys, time
from asv_sampling.procs import ros_env, spawn_module
child = spawn_module(sys.argv[1], sys.argv[2:], env=ros_env(domain_id={domain}))
print(child.pid, flush=True)
time.sleep(600)
"""


def _gone(pid: int) -> bool:
    """Exited (or a zombie nobody reaped yet)."""
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True
    return "State:\tZ" in state


@pytest.mark.parametrize("module, args", [
    ("asv_sampling.cli.mavlink_boat_sim", ["--port", "0"]),
    ("asv_sampling.nodes.comms_emulator", []),
])
def test_child_stops_when_its_parent_is_killed(module, args, ros_domain_id, tmp_path):
    parent = subprocess.Popen([sys.executable, "-c", PARENT.format(domain=ros_domain_id), module, *args],
                              stdout=subprocess.PIPE, text=True, env={**os.environ, "HOME": str(tmp_path)})
    child = int(parent.stdout.readline())
    try:
        time.sleep(3.0)  # let the child get past start-up (rclpy.init, first spin); it must still be running
        assert not _gone(child), "the child died on its own before its parent"
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 30.0
        while not _gone(child) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert _gone(child), f"{module} (pid {child}) still runs 30 s after its parent was killed"
    finally:
        if not _gone(child):
            os.kill(child, signal.SIGKILL)
        if parent.poll() is None:
            parent.kill()
