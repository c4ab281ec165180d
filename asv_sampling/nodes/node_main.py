"""node_main: how every node process runs — ``--help`` without ROS, init, construct, spin, signals, clean stop.

Why one copy: every node must answer ``--help`` instantly, print a bad parameter or input as one line and exit 2
(never a traceback), and end cleanly on SIGINT / SIGTERM at any moment, also during start-up; each node's
``main()`` is one call of :func:`node_main`.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from asv_sampling.procs import PARENT_PID_ENV, parent_gone

from .param_specs import ParamError, ParamSpec


class NodeStartError(RuntimeError):
    """The node cannot start (e.g. an autostart lifecycle transition was refused); the message says why."""


def help_text(prog: str, summary: str, specs: Sequence[ParamSpec]) -> str:
    """Usage and the parameter table, printed by ``--help`` without touching ROS."""
    lines = [
        f"usage: {prog} [--help] [--ros-args [-r __ns:=/boatN] [-p NAME:=VALUE]... [--params-file FILE]]",
        "",
        summary,
        "",
        "parameters (NAME (default): description):",
    ]
    for s in specs:
        lines.append(f"  {s.name} ({s.default!r}): {s.description}")
    return "\n".join(lines)


def wants_help(argv: Sequence[str]) -> bool:
    """True when --help / -h appears before any --ros-args section."""
    for a in argv[1:]:
        if a == "--ros-args":
            return False
        if a in ("-h", "--help"):
            return True
    return False


def node_main(
    argv: Sequence[str] | None,
    prog: str,
    summary: str,
    specs: Sequence[ParamSpec],
    factory: Callable[[], Any],
    domain_errors: tuple[type[BaseException], ...] = (),
) -> int:
    """Run a node: --help, rclpy.init, construct (domain errors -> one line on stderr, exit 2), spin, shutdown.

    SIGINT / SIGTERM end the node cleanly (exit 0, no traceback) at any moment, also during ``rclpy.init`` or the
    node's construction: rclpy's signal handler shuts the context down at once, so the constructor's next rcl call
    (a timer, a publisher) raises RCLError; when the context is no longer ok that error means "we were stopped",
    not a bug. (A process that inherited SIGINT ignored, e.g. a background job, gets no KeyboardInterrupt at all,
    only that RCLError.) A node stops the spin with a code by setting its attribute ``exit_code``; a ``close()``
    method, if it has one, runs before ``destroy_node``.
    """
    argv = list(sys.argv if argv is None else argv)
    if not argv or argv[0].startswith("-"):
        argv = [prog, *argv]
    if wants_help(argv):
        print(help_text(prog, summary, specs))
        return 0
    try:
        _restore_sigint()
        return _run_node(argv, prog, factory, domain_errors)
    except KeyboardInterrupt:
        return 0  # interrupted before rclpy's handlers were in place, or a second Ctrl-C during clean-up
    finally:
        ignore_sigint()  # also through interpreter finalization, which would reset SIGINT to "kill"


def ignore_sigint() -> None:
    """From clean-up on, SIGINT is ignored: we are already stopping, and a second Ctrl-C must not kill us.

    Why: a terminal Ctrl-C reaches every node through its process group and ``ros2 launch`` forwards another SIGINT
    a moment later. Python resets a handled SIGINT to the default action (terminate, exit -2) during interpreter
    finalization, which takes seconds on a loaded machine; an ignored SIGINT stays ignored. SIGTERM still ends the
    process (launch escalates to it if the clean-up hangs).
    """
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _restore_sigint() -> None:
    """Give SIGINT back its usual KeyboardInterrupt if only the start-up guard of ``nodes/__init__`` holds it."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        from . import quiet_sigint

        if signal.getsignal(signal.SIGINT) is quiet_sigint:
            signal.signal(signal.SIGINT, signal.default_int_handler)


def _run_node(
    argv: list[str], prog: str, factory: Callable[[], Any], domain_errors: tuple[type[BaseException], ...]
) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    errors = (ParamError, NodeStartError, *domain_errors)
    try:
        rclpy.init(args=argv)
    except Exception as exc:  # noqa: BLE001 - rcl reports malformed --ros-args as a bare RCLError
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{prog}: error: invalid ROS arguments: {reason}", file=sys.stderr, flush=True)
        return 2
    node = None
    code = 0
    try:
        try:
            node = factory()
        except errors as exc:
            print(f"{prog}: error: {_without_prefix(str(exc), prog)}", file=sys.stderr, flush=True)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        next_parent_check = time.monotonic() + 1.0
        while rclpy.ok() and getattr(node, "exit_code", None) is None:
            executor.spin_once(timeout_sec=0.1)
            if time.monotonic() >= next_parent_check:
                next_parent_check = time.monotonic() + 1.0
                if parent_gone():
                    print(f"{prog}: the process that started it (pid {os.environ[PARENT_PID_ENV]}) is gone: stopping",
                          file=sys.stderr, flush=True)
                    break
        code = int(getattr(node, "exit_code", None) or 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except Exception:
        if not _stopping(rclpy):
            raise  # a real failure: keep its traceback
        code = 0  # a signal shut the context down under us (e.g. mid-construction): a clean stop
    finally:
        ignore_sigint()
        _close(node, rclpy)
        rclpy.try_shutdown()  # restores the SIGINT handler rclpy found: ignore_sigint again in node_main
    return code


def _without_prefix(message: str, prog: str) -> str:
    """``planner: parameter ...`` -> ``parameter ...``: node_main already prints ``planner: error:``."""
    return message[len(prog) + 2:] if message.startswith(f"{prog}: ") else message


def _stopping(rclpy: Any, grace: float = 0.5) -> bool:
    """True when the context is shut down now or within ``grace`` seconds.

    Why the grace: a SIGINT can break an rcl call (seen: ``take_message`` raising "Unable to convert call
    argument") a moment before rclpy's signal handling has shut the context down; a real bug leaves it alive.
    """
    import time

    end = time.monotonic() + grace
    while rclpy.ok():
        if time.monotonic() > end:
            return False
        time.sleep(0.02)
    return True


def _close(node: Any, rclpy: Any) -> None:
    """``close()`` then ``destroy_node``; after a signal their rcl calls may fail on the dead context: ignore that."""
    if node is None:
        return
    try:
        close = getattr(node, "close", None)
        if callable(close):
            close()
    except Exception:
        if rclpy.ok():
            raise
    try:
        node.destroy_node()
    except Exception:
        if rclpy.ok():
            raise


def publish_safely(node: Any, pub: Any, msg: Any) -> bool:
    """Publish, unless a signal shut the context down mid-callback (then drop the message: we are exiting)."""
    try:
        pub.publish(msg)
        return True
    except Exception:
        if node.context.ok():
            raise
        return False
