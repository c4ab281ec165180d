"""YAML documents a user hands us (fleet files, θ files, nav2 map YAML): the one parse and its one error.

Why one place: ``yaml.safe_load`` fails in three ways on a user's file, a syntax error (``yaml.YAMLError``), an
integer of 4300+ digits (``ValueError`` from Python's int limit) and nesting deeper than the stack
(``RecursionError``). Each loader used to catch its own subset; the fleet file let the last two out as tracebacks.
"""

from __future__ import annotations

from typing import Any

import yaml


class YamlError(ValueError):
    """A text that is not a usable YAML document: ``problem`` in words, ``line`` (1-based) when YAML knows it,
    ``syntax`` False for a document YAML parsed but Python cannot hold (a huge integer, deep nesting)."""

    def __init__(self, problem: str, line: int | None = None, syntax: bool = True) -> None:
        super().__init__(problem)
        self.problem, self.line, self.syntax = problem, line, syntax

    def where(self) -> str:
        return f" at line {self.line}" if self.line is not None else ""


def parse_yaml(text: str) -> Any:
    """``yaml.safe_load(text)``; every way it fails is a :class:`YamlError`."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or (str(exc).splitlines() or [type(exc).__name__])[0]
        raise YamlError(str(problem), None if mark is None else mark.line + 1) from None
    except (ValueError, RecursionError) as exc:
        raise YamlError((str(exc).splitlines() or [type(exc).__name__])[0][:160], syntax=False) from None
