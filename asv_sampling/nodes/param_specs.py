"""What a node parameter is: its spec (name, default, description, validator, declared range) and the validators.

Why apart from the ROS side (``params``): a spec and its validator are plain data and functions, so ``--help``
(``node_main``), the fleet's process list and the tests read them without rclpy. A validator takes the new value
and returns ``None`` when it is acceptable or a short reason string (raising ``ValueError`` works too). rclpy's
own type check still applies (a DOUBLE parameter refuses ``1``; write ``1.0``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

Validator = Callable[[Any], "str | None"]
Bounds = tuple[float, float]


class ParamError(ValueError):
    """A parameter value is invalid; the message names the node, parameter and value."""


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
