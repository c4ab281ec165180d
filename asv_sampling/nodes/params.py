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
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

Validator = Callable[[Any], "str | None"]
OnChange = Callable[[str, Any], None]

_REGISTRY_ATTR = "_asv_validated_params"


class ParamError(ValueError):
    """A parameter value is invalid; the message names the node, parameter and value."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default (its type fixes the ROS type), description, optional validator."""

    name: str
    default: Any
    description: str
    validator: Validator | None = None
    read_only: bool = False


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
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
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
            node, s.name, s.default, s.description, s.validator, read_only=s.read_only, on_change=on_change
        )
        for s in specs
    }


# --- validators ---------------------------------------------------------------------------------------------
def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def positive(value: Any) -> str | None:
    v = _number(value)
    return None if v is not None and math.isfinite(v) and v > 0 else "must be a finite number > 0"


def non_negative(value: Any) -> str | None:
    v = _number(value)
    return None if v is not None and math.isfinite(v) and v >= 0 else "must be a finite number >= 0"


def positive_int(value: Any) -> str | None:
    return None if isinstance(value, int) and not isinstance(value, bool) and value > 0 else "must be an integer > 0"


def non_negative_int(value: Any) -> str | None:
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= 0
    return None if ok else "must be an integer >= 0"


def in_range(lo: float, hi: float) -> Validator:
    """Closed interval [lo, hi]."""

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

    errors = (ParamError, *domain_errors)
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
            print(f"{prog}: error: {exc}", file=sys.stderr, flush=True)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and getattr(node, "exit_code", None) is None:
            executor.spin_once(timeout_sec=0.1)
        code = int(getattr(node, "exit_code", None) or 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except Exception:
        if rclpy.ok():
            raise  # a real failure: keep its traceback
        code = 0  # a signal shut the context down under us (e.g. mid-construction): a clean stop
    finally:
        _close(node, rclpy)
        rclpy.try_shutdown()
    return code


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
