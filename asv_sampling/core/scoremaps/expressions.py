"""Band expressions: a safe, whitelisted arithmetic over named image bands (never ``eval``-ed).

An expression such as ``"(g - r) / (g + r + 1e-6)"`` turns the bands of an image into scores. The text is parsed
with ``ast`` and walked node by node; only numbers, band names, arithmetic, comparisons, boolean operators and
the functions in :data:`BAND_FUNCTIONS` are allowed, and anything else is refused with a message naming it.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .validation import LoaderError

MAX_EXPRESSION_LENGTH = 2000
MAX_EXPRESSION_DEPTH = 64  # nesting levels: keeps the recursive walk far from Python's recursion limit

_BINOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
    ast.Mod: np.mod,
}
_CMPOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
}
# name -> (numpy function, number of arguments)
BAND_FUNCTIONS: dict[str, tuple[Callable[..., Any], int]] = {
    "abs": (np.abs, 1),
    "sqrt": (np.sqrt, 1),
    "exp": (np.exp, 1),
    "log": (np.log, 1),
    "clip": (np.clip, 3),
    "minimum": (np.minimum, 2),
    "maximum": (np.maximum, 2),
    "where": (np.where, 3),
}
_ALLOWED = (
    "numbers, band names, + - * / ** %, comparisons (< <= > >= == !=), and/or/not, "
    f"and the functions {', '.join(sorted(BAND_FUNCTIONS))}"
)


class BandExpression:
    """A parsed, whitelisted band expression; never ``eval``-ed, walked node by node.

    Parsing happens once (syntax and construct errors surface before any image is read); band names are
    checked against the image when evaluated, since only then are they known.
    """

    def __init__(self, text: str, source: str = "<expression>") -> None:
        if not isinstance(text, str) or not text.strip():
            raise LoaderError(f"{source}: band expression must be a non-empty string, got {text!r}")
        if len(text) > MAX_EXPRESSION_LENGTH:
            raise LoaderError(
                f"{source}: band expression is {len(text)} characters long (at most {MAX_EXPRESSION_LENGTH})"
            )
        self.text = text
        self.source = source
        try:
            tree = ast.parse(text.strip(), mode="eval")
        except SyntaxError as exc:
            raise LoaderError(
                f"{source}: band expression {text!r}: syntax error at column {exc.offset}: {exc.msg}"
            ) from None
        except (RecursionError, MemoryError):
            raise LoaderError(f"{source}: band expression {text[:60]!r}...: nested too deeply") from None
        self._tree = tree.body
        self.names: set[str] = set()
        self._check(self._tree)

    def _fail(self, what: str) -> LoaderError:
        return LoaderError(f"{self.source}: band expression {self.text!r}: {what}; allowed: {_ALLOWED}")

    def _check(self, node: ast.AST, depth: int = 0) -> None:
        if depth > MAX_EXPRESSION_DEPTH:
            raise self._fail(f"nested more than {MAX_EXPRESSION_DEPTH} levels deep")
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, int | float):
                raise self._fail(f"constant {node.value!r} is not a number")
            try:
                ok = math.isfinite(float(node.value))
            except OverflowError:
                ok = False
            if not ok:
                raise self._fail(f"constant {ast.unparse(node)[:40]} is not a finite float")
        elif isinstance(node, ast.Name):
            if node.id in BAND_FUNCTIONS:
                raise self._fail(f"function {node.id!r} used without a call")
            self.names.add(node.id)
        elif isinstance(node, ast.BinOp):
            if type(node.op) not in _BINOPS:
                raise self._fail(f"operator {type(node.op).__name__} is not allowed")
            self._check(node.left, depth + 1)
            self._check(node.right, depth + 1)
        elif isinstance(node, ast.UnaryOp):
            if not isinstance(node.op, ast.USub | ast.UAdd | ast.Not):
                raise self._fail(f"operator {type(node.op).__name__} is not allowed")
            self._check(node.operand, depth + 1)
        elif isinstance(node, ast.Compare):
            for op in node.ops:
                if type(op) not in _CMPOPS:
                    raise self._fail(f"comparison {type(op).__name__} is not allowed")
            self._check(node.left, depth + 1)
            for c in node.comparators:
                self._check(c, depth + 1)
        elif isinstance(node, ast.BoolOp):
            for v in node.values:
                self._check(v, depth + 1)
        elif isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in BAND_FUNCTIONS:
                name = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
                raise self._fail(f"unknown function {name!r}")
            if node.keywords:
                raise self._fail(f"function {node.func.id!r} takes no keyword arguments")
            want = BAND_FUNCTIONS[node.func.id][1]
            if len(node.args) != want or any(isinstance(a, ast.Starred) for a in node.args):
                raise self._fail(f"function {node.func.id!r} takes {want} argument(s), got {len(node.args)}")
            for a in node.args:
                self._check(a, depth + 1)
        else:
            raise self._fail(f"{type(node).__name__} ({ast.unparse(node)!r}) is not allowed")

    def _eval(self, node: ast.AST, bands: Mapping[str, np.ndarray]) -> Any:
        if isinstance(node, ast.Constant):
            return np.float64(node.value)  # floats only: no big-integer powers
        if isinstance(node, ast.Name):
            return bands[node.id]
        if isinstance(node, ast.BinOp):
            return _BINOPS[type(node.op)](self._eval(node.left, bands), self._eval(node.right, bands))
        if isinstance(node, ast.UnaryOp):
            v = self._eval(node.operand, bands)
            if isinstance(node.op, ast.Not):
                return np.logical_not(v)
            return -v if isinstance(node.op, ast.USub) else +v
        if isinstance(node, ast.Compare):
            left = self._eval(node.left, bands)
            result: Any = True
            for op, comp in zip(node.ops, node.comparators, strict=True):
                right = self._eval(comp, bands)
                result = np.logical_and(result, _CMPOPS[type(op)](left, right))
                left = right
            return result
        if isinstance(node, ast.BoolOp):
            combine = np.logical_and if isinstance(node.op, ast.And) else np.logical_or
            values = [self._eval(v, bands) for v in node.values]
            out = values[0]
            for v in values[1:]:
                out = combine(out, v)
            return out
        assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
        fn = BAND_FUNCTIONS[node.func.id][0]
        return fn(*(self._eval(a, bands) for a in node.args))

    def evaluate(self, bands: Mapping[str, np.ndarray], *, clip_negative: bool = False) -> np.ndarray:
        """Scores from named bands (all the same 2-D shape); refuses unknown bands, NaN/inf and negatives.

        Negative results are clipped to 0 only when ``clip_negative`` is set: a silently clipped index
        usually means the expression is wrong (e.g. ``r - g`` where ``g - r`` was meant).
        """
        unknown = sorted(self.names - set(bands))
        if unknown:
            raise LoaderError(
                f"{self.source}: band expression {self.text!r}: unknown band {unknown[0]!r}; "
                f"bands of this image: {', '.join(bands)}"
            )
        shape = next(iter(bands.values())).shape if bands else ()
        with np.errstate(all="ignore"):
            out = np.asarray(self._eval(self._tree, bands), dtype=np.float64)
        out = np.array(np.broadcast_to(out, shape), dtype=np.float64)
        bad = ~np.isfinite(out)
        if bad.any():
            r, c = np.argwhere(bad)[0] if out.ndim == 2 else (0, 0)
            raise LoaderError(
                f"{self.source}: band expression {self.text!r} gives {int(bad.sum())} non-finite value(s) "
                f"(division by zero or log/sqrt of a negative?), first at image [row {r}, col {c}]"
            )
        neg = out < 0
        if neg.any():
            if not clip_negative:
                raise LoaderError(
                    f"{self.source}: band expression {self.text!r} gives {int(neg.sum())} negative value(s) "
                    f"(min {out.min():.6g}); scores must be >= 0: fix the expression or pass clip_negative=True"
                )
            out[neg] = 0.0
        return out


def evaluate_band_expression(
    expression: str,
    bands: Mapping[str, np.ndarray],
    *,
    clip_negative: bool = False,
    source: str = "<bands>",
) -> np.ndarray:
    """Parse and evaluate one expression over ``bands`` (see :class:`BandExpression`)."""
    return BandExpression(expression, source).evaluate(bands, clip_negative=clip_negative)

