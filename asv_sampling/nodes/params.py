"""Validated ROS parameters: declared with descriptions and ranges, refused with a reason when bad.

Why: every node must declare its parameters with descriptions, refuse a bad value (at start-up *and* when set at
run time with ``ros2 param set``) with a reason while keeping the old value, and answer ``--help`` without
starting ROS. Doing that once here keeps the nodes thin and their behaviour uniform. What a parameter is (its
spec, the validators) is ``param_specs`` (plain Python); how a node process runs is ``node_main``. Nodes import
all three from here, the one door.

Usage::

    SPECS = (ParamSpec("horizon", 100, "samples after the start cell", positive_int),)

    class MyNode(Node):
        def __init__(self):
            super().__init__("my_node")
            values = declare_specs(self, SPECS, on_change=self._on_param)

    def main(argv=None):
        return node_main(argv, "my_node", "What it does.", SPECS, MyNode)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from .node_main import NodeStartError, help_text, ignore_sigint, node_main, publish_safely, wants_help
from .param_specs import (
    Bounds,
    ParamError,
    ParamSpec,
    Validator,
    bounded,
    bounds_of,
    in_range,
    non_negative,
    non_negative_int,
    one_of,
    parsed_by,
    positive,
    positive_int,
)

__all__ = [
    "INT_MAX", "PER_BOAT", "Bounds", "NodeStartError", "OnChange", "ParamError", "ParamSpec", "Validator", "bounded",
    "bounds_of", "declare_specs", "declare_validated", "help_text", "ignore_sigint", "in_range", "node_main",
    "non_negative", "non_negative_int", "one_of", "parsed_by", "positive", "positive_int", "publish_safely",
    "range_descriptor", "set_validator", "wants_help",
]

OnChange = Callable[[str, Any], None]

_REGISTRY_ATTR = "_asv_validated_params"
# Parameters whose value differs per boat: never in a shared params file (config/*.yaml), always passed last
# (``-p boat_index:=1`` after ``--params-file``; fleet_mission and the launch put them after any shared file).
PER_BOAT = ("boat_index",)

INT_MAX = 2**63 - 1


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
