"""Scoremap loaders: files on disk -> validated :class:`Grid`.

Every format ends in the same ``Grid`` constructor, so the array checks (NaN, inf, negative, empty, mask
shape, no navigable cell) live in one place; the loaders add the file-level checks and pass ``source=`` (the
file path) so every error names the file. Formats (details in docs/FIELDS.md):

- ``.npy``: a 2-D score array in grid order (row 0 = south).
- ``.npz``: ``scores`` (required), ``navigable`` (bool), ``resolution``, ``origin``, ``geo_origin``; or a
  ``depth`` array (bathymetry, see :func:`load_bathymetry`).
- images (PNG/JPEG/TIFF/PGM/BMP via OpenCV, multi-page TIFF = one band per page) scored by a *band
  expression* such as ``"(g - r) / (g + r + 1e-6)"``; image row 0 is north, so rows are flipped.
- nav2 map_server YAML (``image``, ``resolution``, ``origin``, ``negate``, ``occupied_thresh``,
  ``free_thresh``, ``mode``) extended with ``geo_origin: [lat, lon]`` and ``scores:``.
- bathymetry depth arrays: shallower water scores higher, land and no-data masked, a depth band.
"""

from __future__ import annotations

import ast
import inspect
import math
import operator
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .grid import Grid, GridError


class LoaderError(GridError):
    """A scoremap file cannot be turned into a grid; the message names the file, field and value."""


IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".pgm", ".bmp")
YAML_EXTENSIONS = (".yaml", ".yml")
ARRAY_EXTENSIONS = (".npy", ".npz")
KNOWN_EXTENSIONS = ARRAY_EXTENSIONS + IMAGE_EXTENSIONS + YAML_EXTENSIONS
MAX_EXPRESSION_LENGTH = 2000
MAX_EXPRESSION_DEPTH = 64  # nesting levels: keeps the recursive walk far from Python's recursion limit

# nav2 map_server defaults (nav2_map_server map_saver / map_io).
NAV2_DEFAULT_OCCUPIED = 0.65
NAV2_DEFAULT_FREE = 0.25
NAV2_MODES = ("trinary", "scale", "raw")
NAV2_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")
YAML_EXTRA_KEYS = ("geo_origin", "scores")


# --------------------------------------------------------------------------------------------------------
# band expressions
# --------------------------------------------------------------------------------------------------------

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


# --------------------------------------------------------------------------------------------------------
# reading images into named bands
# --------------------------------------------------------------------------------------------------------


def _require_file(path: Path, what: str = "scoremap") -> None:
    if not path.exists():
        raise LoaderError(f"{path}: {what} file does not exist")
    if not path.is_file():
        raise LoaderError(f"{path}: {what} path is not a regular file")


def _imread_quiet(path: Path, multi: bool) -> Any:
    """OpenCV logs its own decoder errors to stderr; we raise a clear one instead, so silence it."""
    import cv2

    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        if multi:
            ok, pages = cv2.imreadmulti(str(path), flags=cv2.IMREAD_UNCHANGED)
            return list(pages) if ok else None
        return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        return None
    finally:
        cv2.utils.logging.setLogLevel(level)


def read_image_bands(path: str | Path) -> list[np.ndarray]:
    """The bands of an image file in file order (R, G, B[, A] for colour images), image row 0 = north.

    OpenCV returns colour as BGR(A); it is reordered here so that band ``b0`` is the file's first band.
    A multi-page TIFF whose pages are single-band images of one size is read as one band per page (how
    multispectral stacks are stored, since OpenCV reads at most 4 interleaved channels).
    """
    p = Path(path)
    _require_file(p, "image")
    img = _imread_quiet(p, multi=False)
    if p.suffix.lower() in (".tif", ".tiff"):
        pages = _imread_quiet(p, multi=True)
        if pages is not None and len(pages) > 1:
            if any(pg.ndim != 2 for pg in pages) or len({pg.shape for pg in pages}) != 1:
                raise LoaderError(
                    f"{p}: multi-page TIFF pages must be single-band images of one size, got "
                    f"{[pg.shape for pg in pages]}"
                )
            return [np.asarray(pg) for pg in pages]
    if img is None:
        raise LoaderError(
            f"{p}: cannot be read as an image by OpenCV (not an image, corrupt, or an unsupported layout such "
            "as a TIFF with more than 4 interleaved bands: store one band per page)"
        )
    img = np.asarray(img)
    if img.ndim == 2:
        return [img]
    n = img.shape[2]
    if n == 1:
        return [img[:, :, 0]]
    if n in (3, 4):
        order = [2, 1, 0] + ([3] if n == 4 else [])
        return [img[:, :, i] for i in order]
    return [img[:, :, i] for i in range(n)]


def default_band_names(n_bands: int) -> tuple[str, ...]:
    """Letter names for the common layouts; multispectral stacks get only ``b0..bN`` unless named."""
    return {1: ("gray",), 2: ("gray", "a"), 3: ("r", "g", "b"), 4: ("r", "g", "b", "a")}.get(n_bands, ())


def name_bands(
    bands: Sequence[np.ndarray], band_names: Sequence[str] | None = None, source: str = "<image>"
) -> dict[str, np.ndarray]:
    """Map band arrays to names: ``b0..bN`` always, plus letter names (defaults or ``band_names``).

    Values are float64 in the file's raw units (0..255 for 8-bit, 0..65535 for 16-bit), so that integer
    arithmetic never wraps inside an expression.
    """
    arrays = [np.asarray(b, dtype=np.float64) for b in bands]
    if band_names is None:
        names = default_band_names(len(arrays))
    else:
        if isinstance(band_names, str) or len(band_names) != len(arrays):
            raise LoaderError(
                f"{source}: band_names {band_names!r} must name each of the image's {len(arrays)} band(s)"
            )
        names = tuple(band_names)
        for nm in names:
            if not isinstance(nm, str) or not nm.isidentifier() or nm in BAND_FUNCTIONS:
                raise LoaderError(f"{source}: band_names entry {nm!r} is not a valid band name")
        if len(set(names)) != len(names):
            raise LoaderError(f"{source}: band_names {band_names!r} has duplicates")
    out: dict[str, np.ndarray] = {}
    for nm, arr in zip(names, arrays, strict=False):
        out[nm] = arr
    for i, arr in enumerate(arrays):
        out.setdefault(f"b{i}", arr)
    return out


def scores_from_image_array(
    image: np.ndarray,
    expression: str,
    *,
    clip_negative: bool = False,
    band_names: Sequence[str] | None = None,
    source: str = "<image>",
) -> np.ndarray:
    """Band expression over an in-memory image (H, W[, C]) in file band order, row 0 north.

    Returns scores in *grid* order (row 0 south). This is the same path the image loader takes, so
    generated images (fields.py) and image files are scored identically.
    """
    img = np.asarray(image)
    bands = [img] if img.ndim == 2 else [img[:, :, i] for i in range(img.shape[2])]
    named = name_bands(bands, band_names, source)
    return np.flipud(BandExpression(expression, source).evaluate(named, clip_negative=clip_negative))


# --------------------------------------------------------------------------------------------------------
# small validation helpers
# --------------------------------------------------------------------------------------------------------


def _number(
    value: Any, src: str, name: str, *, positive: bool = False, unit: tuple[float, float] | None = None
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise LoaderError(f"{src}: {name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise LoaderError(f"{src}: {name} must be finite, got {value!r}")
    if positive and v <= 0:
        raise LoaderError(f"{src}: {name} must be > 0, got {value!r}")
    if unit is not None and not unit[0] <= v <= unit[1]:
        raise LoaderError(f"{src}: {name} must be in [{unit[0]}, {unit[1]}], got {value!r}")
    return v


def _numbers(value: Any, src: str, name: str, length: int) -> tuple[float, ...]:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, list | tuple) or len(value) != length:
        raise LoaderError(f"{src}: {name} must be a list of {length} numbers, got {value!r}")
    return tuple(_number(v, src, f"{name}[{i}]") for i, v in enumerate(value))


def _scalar_from_npz(data: Any, key: str, src: str) -> Any:
    arr = np.asarray(data[key])
    if arr.ndim == 0:
        return arr.item()
    return arr.tolist()


def _geo(value: Any, src: str) -> tuple[float, float] | None:
    if value is None:
        return None
    lat, lon = _numbers(value, src, "geo_origin", 2)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise LoaderError(f"{src}: geo_origin must be [lat, lon] in degrees, got {value!r}")
    return (lat, lon)


def _mask_file(path: Path, shape: tuple[int, int], src: str) -> np.ndarray:
    """A navigability mask from .npy (grid order) or an image (north-up, flipped): non-zero = navigable."""
    _require_file(path, "mask")
    if path.suffix.lower() == ".npy":
        mask = _load_npy_array(path)
    elif path.suffix.lower() in IMAGE_EXTENSIONS:
        bands = read_image_bands(path)
        mask = np.flipud(bands[0])
    else:
        raise LoaderError(
            f"{src}: mask {path} must be a .npy array or an image ({', '.join(IMAGE_EXTENSIONS)})"
        )
    if mask.shape != tuple(shape):
        raise LoaderError(f"{src}: mask {path} has shape {mask.shape}, the scores have shape {tuple(shape)}")
    return np.asarray(mask) != 0


def _load_npy_array(path: Path) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise LoaderError(f"{path}: not a plain numeric .npy array ({exc})") from None
    except OSError as exc:
        raise LoaderError(f"{path}: cannot be read as .npy ({exc})") from None
    if isinstance(arr, np.lib.npyio.NpzFile):
        arr.close()
        raise LoaderError(f"{path}: holds an .npz archive, not an .npy array: rename it to .npz")
    return np.asarray(arr)


def _open_npz(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise LoaderError(
                    f"{path}: holds a single .npy array, not an .npz archive: rename it to .npy"
                )
            return {k: data[k] for k in data.files}
    except LoaderError:
        raise
    except Exception as exc:  # noqa: BLE001 - zipfile/pickle errors vary; all mean "unreadable archive"
        raise LoaderError(
            f"{path}: cannot be read as an .npz archive ({type(exc).__name__}: {exc})"
        ) from None


# --------------------------------------------------------------------------------------------------------
# loaders
# --------------------------------------------------------------------------------------------------------


def load_npy(
    path: str | Path,
    *,
    resolution: float = 1.0,
    origin: Sequence[float] = (0.0, 0.0),
    geo_origin: Sequence[float] | None = None,
    mask: str | Path | None = None,
) -> Grid:
    """A 2-D ``.npy`` score array in grid order (row 0 south); geometry from the arguments."""
    p = Path(path)
    _require_file(p)
    src = str(p)
    scores = _load_npy_array(p)
    if scores.ndim != 2:
        raise LoaderError(f"{src}: scores must be a 2-D array, got shape {scores.shape}")
    nav = None if mask is None else _mask_file(Path(mask), scores.shape, src)
    return Grid(scores, nav, resolution, tuple(origin), _geo(geo_origin, src), source=src)


NPZ_KEYS = ("scores", "navigable", "resolution", "origin", "geo_origin")


def load_npz(
    path: str | Path,
    *,
    resolution: float | None = None,
    origin: Sequence[float] | None = None,
    geo_origin: Sequence[float] | None = None,
) -> Grid:
    """``.npz`` with ``scores`` and optional ``navigable``/``resolution``/``origin``/``geo_origin``.

    Geometry arguments, when given, override the file's values (the file is the default, the caller wins).
    An archive holding ``depth`` and no ``scores`` is bathymetry: use :func:`load_bathymetry`.
    """
    p = Path(path)
    _require_file(p)
    src = str(p)
    data = _open_npz(p)
    if "scores" not in data:
        hint = " (it has 'depth': load it as bathymetry)" if "depth" in data else ""
        raise LoaderError(f"{src}: missing array 'scores'{hint}; arrays present: {sorted(data) or 'none'}")
    unknown = sorted(set(data) - set(NPZ_KEYS))
    if unknown:
        raise LoaderError(f"{src}: unknown array {unknown[0]!r}; allowed: {', '.join(NPZ_KEYS)}")
    return _grid_from_arrays(data, "scores", src, resolution, origin, geo_origin)


def _grid_from_arrays(
    data: Mapping[str, np.ndarray],
    key: str,
    src: str,
    resolution: float | None,
    origin: Sequence[float] | None,
    geo_origin: Sequence[float] | None,
    navigable: np.ndarray | None = None,
) -> Grid:
    scores = np.asarray(data[key])
    if scores.ndim != 2:
        raise LoaderError(f"{src}: array '{key}' must be 2-D, got shape {scores.shape}")
    nav = navigable
    if nav is None and "navigable" in data:
        nav = np.asarray(data["navigable"])
        if nav.shape != scores.shape:
            raise LoaderError(
                f"{src}: array 'navigable' has shape {nav.shape}, '{key}' has shape {scores.shape}"
            )
        if nav.dtype != bool and not np.isin(nav, (0, 1)).all():
            raise LoaderError(
                f"{src}: array 'navigable' must be boolean (0/1), got values {np.unique(nav)[:5]}"
            )
    res: Any = resolution
    if res is None:
        res = _scalar_from_npz(data, "resolution", src) if "resolution" in data else 1.0
    res = _number(res, src, "resolution", positive=True)
    org: Any = origin
    if org is None:
        org = _scalar_from_npz(data, "origin", src) if "origin" in data else (0.0, 0.0)
    org = _numbers(org, src, "origin", 2)
    geo: Any = geo_origin
    if geo is None and "geo_origin" in data:
        geo = _scalar_from_npz(data, "geo_origin", src)
    return Grid(scores, nav, res, org, _geo(geo, src), source=src)


def load_image(
    path: str | Path,
    *,
    expression: str | None = None,
    clip_negative: bool = False,
    band_names: Sequence[str] | None = None,
    alpha_navigable: bool = False,
    mask: str | Path | None = None,
    resolution: float = 1.0,
    origin: Sequence[float] = (0.0, 0.0),
    geo_origin: Sequence[float] | None = None,
) -> Grid:
    """An image scored by a band expression; image row 0 (north) becomes grid row H-1.

    ``expression`` defaults to ``"gray"`` for single-band images and is required otherwise. With
    ``alpha_navigable`` the alpha band (``a``) gives navigability (alpha > 0 = navigable); ``mask`` is a
    separate mask file (non-zero = navigable).
    """
    p = Path(path)
    src = str(p)
    expr = BandExpression(expression, src) if expression is not None else None  # syntax errors first
    raw = read_image_bands(p)
    bands = name_bands(raw, band_names, src)
    if expr is None:
        if "gray" not in bands:
            raise LoaderError(
                f"{src}: expression is required for a {len(raw)}-band image; bands: {', '.join(bands)}"
            )
        expr = BandExpression("gray", src)
    scores = np.flipud(expr.evaluate(bands, clip_negative=clip_negative))
    nav = None
    if alpha_navigable:
        if "a" not in bands:
            raise LoaderError(
                f"{src}: alpha_navigable=True but the image has no alpha band; bands: {', '.join(bands)}"
            )
        nav = np.flipud(bands["a"] > 0)
    if mask is not None:
        m = _mask_file(Path(mask), scores.shape, src)
        nav = m if nav is None else (nav & m)
    return Grid(scores, nav, resolution, tuple(origin), _geo(geo_origin, src), source=src)


def nav2_occupancy(
    bands: Sequence[np.ndarray], *, negate: bool, occupied_thresh: float, free_thresh: float, mode: str
) -> np.ndarray:
    """nav2 map_server's occupancy values (0 free, 100 occupied, -1 unknown) in image order.

    Mirrors nav2_map_server map_io.cpp: shade = mean of the colour channels scaled to [0, 1] (in trinary
    mode a 4th alpha channel joins the mean as opacity); p = shade if negate else 1 - shade; trinary:
    occupied if p > occupied_thresh, free if p < free_thresh, unknown otherwise; scale: non-opaque pixels
    unknown, in-between cells get rint(100 (p - free) / (occupied - free)); raw: value = round(255 shade)
    used as is, values above 100 unknown.
    """
    first = np.asarray(bands[0])
    top = float(np.iinfo(first.dtype).max) if np.issubdtype(first.dtype, np.integer) else 1.0
    arrs = [np.asarray(b, dtype=np.float64) / top for b in bands]
    alpha = arrs[3] if len(arrs) == 4 else (arrs[1] if len(arrs) == 2 else None)
    colour = arrs[:3] if len(arrs) >= 3 else arrs[:1]
    channels = list(colour)
    if mode == "trinary" and alpha is not None:
        channels.append(alpha)
    shade = np.mean(channels, axis=0)
    occ = shade if negate else 1.0 - shade
    out = np.full(shade.shape, -1, dtype=np.int16)
    if mode == "raw":
        val = np.round(shade * 255.0)
        ok = (val >= 0) & (val <= 100)
        out[ok] = val[ok].astype(np.int16)
        return out
    occupied = occupied_thresh < occ
    free = occ < free_thresh
    if mode == "trinary":
        out[occupied] = 100
        out[free & ~occupied] = 0
        return out
    between = ~occupied & ~free
    out[between] = np.rint((occ[between] - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
    out[occupied] = 100
    out[free & ~occupied] = 0
    if alpha is not None:
        out[alpha < 1.0] = -1
    return out


def _yaml_bool01(value: Any, src: str, name: str) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    raise LoaderError(f"{src}: {name} must be 0, 1, true or false, got {value!r}")


def load_nav2_yaml(
    path: str | Path,
    *,
    clip_negative: bool = False,
    resolution: float | None = None,
    origin: Sequence[float] | None = None,
    geo_origin: Sequence[float] | None = None,
) -> Grid:
    """nav2 map_server YAML; the mask is nav2's occupancy: only FREE (0) cells are navigable.

    Extensions: ``geo_origin: [lat, lon]``; ``scores:`` either a band expression over the map image
    (``"gray"``), a file name (``.npy`` grid order / ``.npz`` / image, relative to the YAML's folder), or a
    mapping ``{file: ..., expression: ..., clip_negative: ...}``. Without ``scores`` every free cell
    scores 1 (a uniform prior). Relative paths resolve against the YAML's folder.
    """
    import yaml

    p = Path(path)
    _require_file(p, "map YAML")
    src = str(p)
    try:
        doc = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise LoaderError(f"{src}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise LoaderError(f"{src}: must be a YAML mapping of map_server keys, got {type(doc).__name__}")
    unknown = sorted(str(k) for k in doc if k not in NAV2_KEYS + YAML_EXTRA_KEYS)
    if unknown:
        raise LoaderError(
            f"{src}: unknown key {unknown[0]!r}; allowed: {', '.join(NAV2_KEYS + YAML_EXTRA_KEYS)}"
        )
    for key in ("image", "resolution", "origin"):
        if key not in doc:
            raise LoaderError(f"{src}: missing required key {key!r}")
    image = doc["image"]
    if not isinstance(image, str) or not image:
        raise LoaderError(f"{src}: image must be a file name, got {image!r}")
    res = _number(doc["resolution"], src, "resolution", positive=True)
    org = doc["origin"]
    if not isinstance(org, list | tuple) or len(org) not in (2, 3):
        raise LoaderError(f"{src}: origin must be [x, y, yaw], got {org!r}")
    org_xy = _numbers(list(org[:2]), src, "origin", 2)
    if len(org) == 3 and _number(org[2], src, "origin[2] (yaw)") != 0.0:
        raise LoaderError(f"{src}: origin yaw must be 0 (rotated maps are not supported), got {org[2]!r}")
    negate = _yaml_bool01(doc.get("negate", 0), src, "negate")
    occ_t = _number(
        doc.get("occupied_thresh", NAV2_DEFAULT_OCCUPIED), src, "occupied_thresh", unit=(0.0, 1.0)
    )
    free_t = _number(doc.get("free_thresh", NAV2_DEFAULT_FREE), src, "free_thresh", unit=(0.0, 1.0))
    if free_t > occ_t:
        raise LoaderError(f"{src}: free_thresh ({free_t}) must not exceed occupied_thresh ({occ_t})")
    mode = doc.get("mode", "trinary")
    if mode not in NAV2_MODES:
        raise LoaderError(f"{src}: mode must be one of {', '.join(NAV2_MODES)}, got {mode!r}")
    geo = _geo(doc.get("geo_origin"), src)

    img_path = (p.parent / image) if not Path(image).is_absolute() else Path(image)
    raw_bands = read_image_bands(img_path)
    occupancy = np.flipud(
        nav2_occupancy(raw_bands, negate=negate, occupied_thresh=occ_t, free_thresh=free_t, mode=mode)
    )
    nav = occupancy == 0
    shape = nav.shape
    scores = _yaml_scores(doc.get("scores"), p, raw_bands, shape, clip_negative)
    return Grid(
        scores,
        nav,
        res if resolution is None else resolution,
        org_xy if origin is None else tuple(origin),
        geo if geo_origin is None else _geo(geo_origin, src),
        source=src,
    )


def _yaml_scores(
    spec: Any, yaml_path: Path, map_bands: list[np.ndarray], shape: tuple[int, int], clip_negative: bool
) -> np.ndarray:
    src = str(yaml_path)
    if spec is None:
        return np.ones(shape)
    expression: str | None = None
    file: str | None = None
    if isinstance(spec, str):
        if Path(spec).suffix.lower() in KNOWN_EXTENSIONS:
            file = spec
        else:
            expression = spec
    elif isinstance(spec, dict):
        extra = sorted(str(k) for k in spec if k not in ("file", "expression", "clip_negative"))
        if extra:
            raise LoaderError(
                f"{src}: scores: unknown key {extra[0]!r}; allowed: file, expression, clip_negative"
            )
        file, expression = spec.get("file"), spec.get("expression")
        if file is not None and not isinstance(file, str):
            raise LoaderError(f"{src}: scores.file must be a file name, got {file!r}")
        if expression is not None and not isinstance(expression, str):
            raise LoaderError(f"{src}: scores.expression must be a string, got {expression!r}")
        if "clip_negative" in spec:
            clip_negative = _yaml_bool01(spec["clip_negative"], src, "scores.clip_negative")
        if file is None and expression is None:
            raise LoaderError(f"{src}: scores needs 'file' or 'expression', got {spec!r}")
    else:
        raise LoaderError(f"{src}: scores must be a band expression, a file name or a mapping, got {spec!r}")
    label = f"{src}: scores"
    if file is None:
        named = name_bands(map_bands, None, label)
        return np.flipud(BandExpression(expression, label).evaluate(named, clip_negative=clip_negative))
    fpath = (yaml_path.parent / file) if not Path(file).is_absolute() else Path(file)
    suffix = fpath.suffix.lower()
    if suffix in ARRAY_EXTENSIONS and expression is not None:
        raise LoaderError(f"{src}: scores.expression applies to images only, not to {file!r}")
    if suffix == ".npy":
        _require_file(fpath, "scores")
        scores = _load_npy_array(fpath)
    elif suffix == ".npz":
        scores = np.asarray(load_npz(fpath).scores)
    elif suffix in IMAGE_EXTENSIONS:
        scores = np.asarray(load_image(fpath, expression=expression, clip_negative=clip_negative).scores)
    else:
        raise LoaderError(f"{src}: scores file {file!r} must be .npy, .npz or an image")
    if scores.shape != shape:
        raise LoaderError(
            f"{src}: scores file {fpath} has shape {scores.shape}, the map image has shape {shape}"
        )
    return scores


DEEP_POLICIES = ("zero", "mask")


def bathymetry_scores(
    depth: np.ndarray,
    *,
    min_depth: float = 0.0,
    max_depth: float | None = None,
    deep: str = "zero",
    source: str = "<depth>",
) -> tuple[np.ndarray, np.ndarray]:
    """(scores, navigable) from depths in metres, positive down; shallower water scores higher.

    - land: depth <= 0, and no-data (NaN): not navigable;
    - too shallow: 0 < depth < ``min_depth`` (the boat's draft margin): not navigable;
    - too deep: depth > ``max_depth``: navigable with score 0 (``deep="zero"``) or not navigable
      (``deep="mask"``);
    - in the band: score = (d_hi - depth) / (d_hi - d_lo) in [0, 1], d_lo = shallowest in-band depth,
      d_hi = ``max_depth`` or the deepest in-band depth; 1 everywhere if the band holds one depth.
    """
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise LoaderError(f"{source}: depth must be a 2-D array, got shape {d.shape}")
    if np.isinf(d).any():
        r, c = np.argwhere(np.isinf(d))[0]
        raise LoaderError(f"{source}: depth contains inf at [row {r}, col {c}] (use NaN for no-data)")
    min_depth = _number(min_depth, source, "min_depth")
    if min_depth < 0:
        raise LoaderError(f"{source}: min_depth must be >= 0, got {min_depth}")
    if max_depth is not None:
        max_depth = _number(max_depth, source, "max_depth")
        if max_depth <= min_depth:
            raise LoaderError(f"{source}: max_depth ({max_depth}) must exceed min_depth ({min_depth})")
    if deep not in DEEP_POLICIES:
        raise LoaderError(f"{source}: deep must be one of {', '.join(DEEP_POLICIES)}, got {deep!r}")
    with np.errstate(invalid="ignore"):
        water = np.isfinite(d) & (d > 0) & (d >= min_depth)
        too_deep = water & (d > max_depth) if max_depth is not None else np.zeros(d.shape, bool)
    band = water & ~too_deep
    scores = np.zeros(d.shape)
    if band.any():
        d_lo = float(d[band].min())
        d_hi = float(max_depth) if max_depth is not None else float(d[band].max())
        scores[band] = 1.0 if d_hi <= d_lo else (d_hi - d[band]) / (d_hi - d_lo)
    nav = band | (too_deep if deep == "zero" else np.zeros(d.shape, bool))
    return scores, nav


def load_bathymetry(
    path: str | Path,
    *,
    min_depth: float = 0.0,
    max_depth: float | None = None,
    deep: str = "zero",
    elevation: bool = False,
    nodata: float | None = None,
    resolution: float | None = None,
    origin: Sequence[float] | None = None,
    geo_origin: Sequence[float] | None = None,
) -> Grid:
    """Bathymetry (``.npy`` grid order, ``.npz`` with ``depth`` + geometry, single-band TIFF north-up).

    Depths are metres positive down; ``elevation=True`` takes heights (negative under water) instead.
    ``nodata`` marks a sentinel value as no-data like NaN. See :func:`bathymetry_scores` for the rule.
    """
    p = Path(path)
    _require_file(p, "bathymetry")
    src = str(p)
    suffix = p.suffix.lower()
    data: dict[str, np.ndarray] = {}
    if suffix == ".npy":
        depth = _load_npy_array(p)
    elif suffix == ".npz":
        data = _open_npz(p)
        if "depth" not in data:
            raise LoaderError(f"{src}: missing array 'depth'; arrays present: {sorted(data) or 'none'}")
        allowed = ("depth", "navigable", "resolution", "origin", "geo_origin")
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            raise LoaderError(f"{src}: unknown array {unknown[0]!r}; allowed: {', '.join(allowed)}")
        depth = data["depth"]
    elif suffix in (".tif", ".tiff"):
        bands = read_image_bands(p)
        if len(bands) != 1:
            raise LoaderError(f"{src}: a bathymetry TIFF must have one band, got {len(bands)}")
        depth = np.flipud(bands[0])
    else:
        raise LoaderError(
            f"{src}: bathymetry must be .npy, .npz or .tif/.tiff, got {suffix or 'no extension'!r}"
        )
    if not np.issubdtype(np.asarray(depth).dtype, np.number):
        raise LoaderError(f"{src}: depth must be numeric, got dtype {np.asarray(depth).dtype}")
    d = np.asarray(depth, dtype=np.float64).copy()
    if nodata is not None:
        d[d == _number(nodata, src, "nodata")] = np.nan
    if elevation:
        d = -d
    scores, nav = bathymetry_scores(d, min_depth=min_depth, max_depth=max_depth, deep=deep, source=src)
    if "navigable" in data:
        extra = np.asarray(data["navigable"])
        if extra.shape != nav.shape:
            raise LoaderError(
                f"{src}: array 'navigable' has shape {extra.shape}, 'depth' has shape {nav.shape}"
            )
        nav = nav & (extra != 0)
    return _grid_from_arrays({**data, "scores": scores}, "scores", src, resolution, origin, geo_origin, nav)


# --------------------------------------------------------------------------------------------------------
# dispatch and saving
# --------------------------------------------------------------------------------------------------------

KINDS = ("scores", "bathymetry")


def load_scoremap(path: str | Path, **options: Any) -> Grid:
    """Load any supported scoremap file, dispatching on the extension.

    ``kind="bathymetry"`` reads .npy/.npz/.tif as depths (an .npz holding ``depth`` and no ``scores`` is
    bathymetry automatically). ``band_expression`` is an alias of ``expression``. ``normalize=True`` rescales the scores so the maximum is 1 (the scale the
    policy was trained on). Other options go to the format's loader; an option the format does not take is
    an error naming it.
    """
    p = Path(path)
    src = str(p)
    kind = options.pop("kind", None)
    if "band_expression" in options:  # alias: the name the docs and node parameters use for it
        if "expression" in options:
            raise LoaderError(f"{src}: give either expression or band_expression, not both")
        options["expression"] = options.pop("band_expression")
    normalize = options.pop("normalize", False)
    if not isinstance(normalize, bool):
        raise LoaderError(f"{src}: option normalize must be true or false, got {normalize!r}")
    if kind is not None and kind not in KINDS:
        raise LoaderError(f"{src}: option kind must be one of {', '.join(KINDS)}, got {kind!r}")
    suffix = p.suffix.lower()
    if suffix not in KNOWN_EXTENSIONS:
        raise LoaderError(
            f"{src}: unknown scoremap extension {suffix or '(none)'!r}; known: {', '.join(KNOWN_EXTENSIONS)}"
        )
    _require_file(p)
    loader: Callable[..., Grid]
    if kind == "bathymetry" or (kind is None and suffix == ".npz" and _npz_is_bathymetry(p)):
        loader = load_bathymetry
    elif suffix == ".npy":
        loader = load_npy
    elif suffix == ".npz":
        loader = load_npz
    elif suffix in YAML_EXTENSIONS:
        loader = load_nav2_yaml
    else:
        loader = load_image
    accepted = [n for n, prm in inspect.signature(loader).parameters.items() if prm.kind is prm.KEYWORD_ONLY]
    for name in options:
        if name not in accepted:
            raise LoaderError(
                f"{src}: option {name!r} does not apply to {loader.__name__} ({suffix}); "
                f"valid: {', '.join(accepted + ['kind', 'normalize'])}"
            )
    grid = loader(p, **options)
    if normalize:
        peak = float(grid.scores.max())
        if peak > 0:
            grid = grid.with_scores(grid.scores / peak)
    return grid


def _npz_is_bathymetry(path: Path) -> bool:
    try:
        with np.load(path, allow_pickle=False) as data:
            files = set(getattr(data, "files", ()))
    except Exception:  # noqa: BLE001 - the loader proper reports the unreadable file
        return False
    return "depth" in files and "scores" not in files


def save_npz(grid: Grid, path: str | Path) -> None:
    """Write a grid as the ``.npz`` format :func:`load_npz` reads (exact float64 round trip)."""
    arrays: dict[str, np.ndarray] = {
        "scores": np.asarray(grid.scores, dtype=np.float64),
        "navigable": np.asarray(grid.navigable, dtype=bool),
        "resolution": np.float64(grid.resolution),
        "origin": np.asarray(grid.origin, dtype=np.float64),
    }
    if grid.geo_origin is not None:
        arrays["geo_origin"] = np.asarray(grid.geo_origin, dtype=np.float64)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
