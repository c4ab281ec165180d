"""Child processes for nodes: the environment they need and clean start/stop.

The PyPI ROS wheels re-exec Python to set LD_LIBRARY_PATH, so a child must inherit it; rclpy hangs
if a process forks after ``rclpy.init``, so children are always fresh interpreters (Popen / spawn).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path


def ros_env(
    domain_id: int | None = None,
    log_dir: str | Path | None = None,
    localhost_only: bool = True,
    extra: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """A copy of this process's environment fit for a ROS child (LD_LIBRARY_PATH kept)."""
    env = dict(os.environ)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    if localhost_only:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("HOME", tempfile.gettempdir())
    if log_dir is not None:
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        env["ROS_LOG_DIR"] = str(log_dir)
    else:
        env.setdefault("ROS_LOG_DIR", str(Path(tempfile.gettempdir()) / "asv_sampling_ros_logs"))
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    if extra:
        env.update(extra)
    return env


PARENT_PID_ENV = "ASV_PARENT_PID"


def parent_gone() -> bool:
    """True when the process that spawned us (``spawn_module``) has died: we were re-parented."""
    parent = os.environ.get(PARENT_PID_ENV, "")
    return parent.isdigit() and os.getppid() != int(parent)


def spawn_module(
    module: str,
    args: Sequence[str] = (),
    env: Mapping[str, str] | None = None,
    stdout=None,
    stderr=None,
    cwd: str | Path | None = None,
) -> subprocess.Popen:
    """Start ``python -m module args...`` as its own process group (so Ctrl-C handling is ours).

    The child learns our pid (``PARENT_PID_ENV``): its own process group shields it from our Ctrl-C, so if we die
    without stopping it (SIGKILL, a crash) it would run on, orphaned, on our ROS domain; ``parent_gone`` lets it stop.
    """
    child_env = dict(env) if env is not None else ros_env()
    child_env[PARENT_PID_ENV] = str(os.getpid())
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        env=child_env,
        stdout=stdout,
        stderr=stderr,
        cwd=cwd,
        start_new_session=True,
    )


def stop_process(proc: subprocess.Popen, timeout: float = 10.0) -> int | None:
    """SIGINT (clean rclpy shutdown), then SIGTERM, then SIGKILL; returns the exit code."""
    if proc.poll() is not None:
        return proc.returncode
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            break
        try:
            return proc.wait(wait)
        except subprocess.TimeoutExpired:
            continue
    return proc.poll()


def stop_processes(procs: list[subprocess.Popen], timeout: float = 10.0) -> list[int | None]:
    """SIGINT all of them at once, in the given order (what must freeze first goes first), then wait up to
    ``timeout`` for all together; one still running after that goes through :func:`stop_process`. Why together: a
    fleet's processes shut down in parallel, so stopping them one by one would cost each one's full wait in turn."""
    for proc in procs:
        if proc.poll() is None:
            try:
                proc.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + timeout
    for proc in procs:
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            stop_process(proc, timeout=1.0)
    return [proc.returncode for proc in procs]
