"""Validated ROS parameters and the common ``main`` of every node.

Why: every node must declare its parameters with descriptions, refuse a bad value (at start-up *and* when set at
run time with ``ros2 param set``) with a reason while keeping the old value, and answer ``--help`` without
starting ROS. Doing that once here keeps the nodes thin and their behaviour uniform.

Usage::

    SPECS = (ParamSpec("horizon", 100, "samples after the start cell", positive_int),)

    class MyNode(Node):
        def __init__(self):
            super().__init__("my_node")
            values = declare_specs(self, SPECS, on_change=self._on_param)

    def main(argv=None):
        return node_main(argv, "my_node", "What it does.", SPECS, MyNode)

A validator takes the new value and returns ``None`` when it is acceptable or a short reason string
(raising ``ValueError`` works too). rclpy's own type check still applies (a DOUBLE parameter refuses ``1``;
write ``1.0``).
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from asv_sampling.procs import PARENT_PID_ENV, parent_gone

Validator = Callable[[Any], "str | None"]
OnChange = Callable[[str, Any], None]

_REGISTRY_ATTR = "_asv_validated_params"
# Parameters whose value differs per boat: never in a shared params file (config/*.yaml), always passed last
# (``-p boat_index:=1`` after ``--params-file``; fleet_mission and the launch put them after any shared file).
PER_BOAT = ("boat_index",)


class ParamError(ValueError):
    """A parameter value is invalid; the message names the node, parameter and value."""


class NodeStartError(RuntimeError):
    """The node cannot start (e.g. an autostart lifecycle transition was refused); the message says why."""


Bounds = tuple[float, float]
INT_MAX = 2**63 - 1


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default (its type fixes the ROS type), description, optional validator.

    ``bounds`` = (lo, hi), closed, declared as the parameter's IntegerRange / FloatingPointRange so that
    ``ros2 param describe`` shows it; by default the validator's own (``positive``, ``in_range(0, 1)``, ...).
    The validator stays the judge (it also refuses what a closed range cannot say, e.g. ``> 0``).
    """

    name: str
    default: Any
    description: str
    validator: Validator | None = None
    read_only: bool = False
    bounds: Bounds | None = None

    @property
    def declared_bounds(self) -> Bounds | None:
        return self.bounds if self.bounds is not None else bounds_of(self.validator)


def bounds_of(validator: Validator | None) -> Bounds | None:
    """The closed (lo, hi) a validator enforces, if it says (validators made by :func:`bounded`)."""
    return getattr(validator, "bounds", None)


def bounded(lo: float, hi: float) -> Callable[[Validator], Validator]:
    """Decorator: the validator enforces (at least) the closed range [lo, hi]; declared as the ROS range."""

    def wrap(fn: Validator) -> Validator:
        fn.bounds = (lo, hi)  # type: ignore[attr-defined]
        return fn

    return wrap


def range_descriptor(default: Any, bounds: Bounds | None) -> dict[str, Any]:
    """ParameterDescriptor keyword arguments declaring ``bounds`` for a parameter of ``default``'s type."""
    if bounds is None or isinstance(default, bool):
        return {}
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange

    lo, hi = bounds
    if isinstance(default, int):
        lo_i = -INT_MAX - 1 if lo == -math.inf else int(math.ceil(lo))
        hi_i = INT_MAX if hi == math.inf else int(math.floor(hi))
        return {"integer_range": [IntegerRange(from_value=lo_i, to_value=hi_i, step=1)]}
    if isinstance(default, float):
        return {"floating_point_range": [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]}
    return {}


class _Registry:
    """Per-node validators and change hooks, behind one on-set and one post-set callback."""

    def __init__(self, node: Any) -> None:
        self.validators: dict[str, Validator | None] = {}
        self.hooks: dict[str, OnChange | None] = {}
        self.declaring = False
        self.last_reason = ""
        node.add_on_set_parameters_callback(self.on_set)
        node.add_post_set_parameters_callback(self.post_set)

    def check(self, name: str, value: Any) -> str | None:
        validator = self.validators.get(name)
        if validator is None:
            return None
        try:
            return validator(value)
        except (ValueError, TypeError) as exc:
            return str(exc) or type(exc).__name__

    def on_set(self, params: list) -> Any:
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            reason = self.check(p.name, p.value)
            if reason:
                self.last_reason = f"parameter {p.name!r} = {p.value!r}: {reason}"
                return SetParametersResult(successful=False, reason=self.last_reason)
        return SetParametersResult(successful=True)

    def post_set(self, params: list) -> None:
        if self.declaring:
            return
        for p in params:
            hook = self.hooks.get(p.name)
            if hook is not None:
                hook(p.name, p.value)


def _registry(node: Any) -> _Registry:
    reg = getattr(node, _REGISTRY_ATTR, None)
    if reg is None:
        reg = _Registry(node)
        setattr(node, _REGISTRY_ATTR, reg)
    return reg


def declare_validated(
    node: Any,
    name: str,
    default: Any,
    description: str,
    validator: Validator | None = None,
    *,
    read_only: bool = False,
    on_change: OnChange | None = None,
    bounds: Bounds | None = None,
) -> Any:
    """Declare ``name`` with a description and validator; return its (override-aware) value.

    A bad value from a params file or ``-p`` raises ParamError (the node cannot start on it); a bad value set
    later is refused with the validator's reason and the old value kept. ``on_change(name, value)`` runs after
    an accepted run-time change (not at declaration).
    """
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    reg = _registry(node)
    reg.validators[name] = validator
    reg.hooks[name] = on_change
    rng = range_descriptor(default, bounds if bounds is not None else bounds_of(validator))
    descriptor = ParameterDescriptor(description=description, read_only=read_only, **rng)
    reg.declaring = True
    try:
        param = node.declare_parameter(name, default, descriptor)
    except InvalidParameterValueException as exc:
        raise ParamError(f"{node.get_name()}: {reg.last_reason or exc}") from None
    except InvalidParameterTypeException as exc:
        raise ParamError(
            f"{node.get_name()}: parameter {name!r} must be of type {type(default).__name__} "
            f"like its default {default!r}: {str(exc).splitlines()[0]}"
        ) from None
    finally:
        reg.declaring = False
    return param.value


def set_validator(node: Any, name: str, validator: Validator | None) -> None:
    """Replace a declared parameter's validator (e.g. one that needs the node's state, installed after start-up)."""
    _registry(node).validators[name] = validator


def declare_specs(node: Any, specs: Sequence[ParamSpec], on_change: OnChange | None = None) -> dict[str, Any]:
    """Declare every spec (same ``on_change`` for all); return {name: value}."""
    return {
        s.name: declare_validated(
            node, s.name, s.default, s.description, s.validator, read_only=s.read_only, on_change=on_change,
            bounds=s.bounds,
        )
        for s in specs
    }


# --- validators ---------------------------------------------------------------------------------------------
def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


@bounded(0.0, math.inf)
def positive(value: Any) -> str | None:
    v = _number(value)
    return None if v is not None and math.isfinite(v) and v > 0 else "must be a finite number > 0"


@bounded(0.0, math.inf)
def non_negative(value: Any) -> str | None:
    v = _number(value)
    return None if v is not None and math.isfinite(v) and v >= 0 else "must be a finite number >= 0"


@bounded(1, math.inf)
def positive_int(value: Any) -> str | None:
    return None if isinstance(value, int) and not isinstance(value, bool) and value > 0 else "must be an integer > 0"


@bounded(0, math.inf)
def non_negative_int(value: Any) -> str | None:
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= 0
    return None if ok else "must be an integer >= 0"


def in_range(lo: float, hi: float) -> Validator:
    """Closed interval [lo, hi]."""

    @bounded(lo, hi)
    def check(value: Any) -> str | None:
        v = _number(value)
        return None if v is not None and lo <= v <= hi else f"must be a number in [{lo}, {hi}]"

    return check


def one_of(*choices: Any) -> Validator:
    def check(value: Any) -> str | None:
        return None if value in choices else f"must be one of {', '.join(map(repr, choices))}"

    return check


def parsed_by(parse: Callable[[Any], object]) -> Validator:
    """A parser as validator: the value is good when ``parse(value)`` returns; its ValueError is the reason.

    So a string parameter is checked by the very function that later reads it (``parse_lat_lon``,
    ``parse_connection``), and the two cannot disagree.
    """

    def check(value: Any) -> str | None:
        parse(value)
        return None

    return check


# --- main -----------------------------------------------------------------------------------------------------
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
