"""Multiresolution state features and the boat's belief map with the structure that makes them cheap.

Layouts (``FeatureLayout``)
---------------------------
Both layouts are rings of 8 blocks around the boat's cell ``(r, c)``. Ring ``l`` has inner half-width
``h_l = (3**l - 1) // 2`` and outer half-width ``h_{l+1}``: ring 0 is the 8 neighbour cells (3x3 window), ring
``l`` is the 8 blocks of ``3**l x 3**l`` cells around the ``3**l``-wide window (the window grows to
``3**(l+1)``). The outermost ring (``l = levels - 1``) is made of *sectors*: its blocks extend from the
inner window out to the map edges, so the whole map is always summarised by a fixed number of features and one
θ deploys on any map size. Every ring keeps the same geometry on every map; rings that lie entirely off the map
are skipped (all-zero features, no cost), so the number of informative blocks grows logarithmically with the
map size until the map is covered (``levels = 5`` covers maps up to 121 cells across exactly, sectors beyond).

The 8 blocks of a ring are ordered like the headings (counter-clockwise from East): E, NE, N, NW, W, SW, S, SE.
Rotating a ring by ``s`` positions expresses the features in a frame turned by ``s * 45`` degrees (exact for
multiples of 90 degrees, a cyclic approximation for odd ``s``) — used by the rotation-shared and heading-frame
parametrisations (:data:`rotation_table`).

- ``"multires"`` (``16 * levels + 1`` features, ``24 * levels + 1`` with ``contrast``): per ring the 8 block
  means, then the 8 block validities, then (``contrast=True``) the 8 block contrasts; finally a bias of 1.
  *Mean* = mean current belief score over the block's valid cells (inside the map and navigable), 0 if none.
  *Validity* = valid cells / nominal block area for the fixed rings (off-map and land lower it) and valid
  cells / in-map cells for the sectors, so off-map or non-navigable space is explicit, never a silent zero.
  *Contrast* = ``(mean - min) / (max - min)`` over the ring's blocks that have valid cells (0 when the ring is
  flat): a scale-free "which way is best at this scale" signal. Why: on smooth fields the neighbour means
  differ by a few percent, so a linear softmax over raw means needs huge weights to act on them; contrast
  makes one-step greedy a weight of ~20 and lets training start from it (``train_policy --init greedy``).
  Measured on the validation set (800 iterations, exponential γ=0.99): contrast 55.1 vs 54.1 without
  (rotation_shared), 53.9 vs 51.7 (per_action).
- ``"legacy24"``: the authors' earlier 24 features: the 8 neighbour cells, the 8 3x3 blocks (9x9 window), the
  8 sectors from that window to the map edges; means only (``levels`` is 3).

Ring 0 (single cells) reads the belief values directly instead of the tables: exact, and cheaper.

Means are multiplied by ``Belief.scale = 1 / max(prior)``, a per-map constant, so θ transfers across fields
whatever their units.

Incremental structure (``Belief``)
----------------------------------
Scores only ever *decrease to zero* (a visited cell is zeroed). So ``current = prior - removed``: a static
summed-area table (SAT) of the prior plus a 2-D Fenwick tree of the removed mass (``O(log H log W)`` per zeroed
cell and per prefix query), plus a static SAT of the navigable mask. A ring needs 16 prefix values (a 4x4 lattice
of block corners), so a decision touches ``16 * levels`` prefixes regardless of block sizes; the map is never
sliced and summed. The hot loops are numba ``@njit(cache=True)``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numba import njit

from .grid import Cell, Grid

LAYOUT_KINDS = ("multires", "legacy24")
MAX_LEVELS = 12  # 3**12 = 531441: far more than any survey grid

# Direction index (heading order) of block (bi, bj) of the 3x3 ring lattice; bi = row band (0 south), bj = col band.
_DIR = np.array([[5, 6, 7], [4, -1, 0], [3, 2, 1]], dtype=np.int64)
_DR = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)
_DC = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int64)


@dataclass(frozen=True)
class FeatureLayout:
    """Which state features a policy sees; its ``to_dict`` is stored in θ files."""

    kind: str = "multires"
    levels: int = 5
    contrast: bool = False

    def __post_init__(self) -> None:
        if self.kind not in LAYOUT_KINDS:
            raise ValueError(f"unknown feature layout kind {self.kind!r}; expected one of {LAYOUT_KINDS}")
        if isinstance(self.levels, bool) or not isinstance(self.levels, int | np.integer):
            raise ValueError(f"feature layout levels must be an integer, got {self.levels!r}")
        object.__setattr__(self, "levels", int(self.levels))
        if not isinstance(self.contrast, bool | np.bool_):
            raise ValueError(f"feature layout contrast must be true or false, got {self.contrast!r}")
        object.__setattr__(self, "contrast", bool(self.contrast))
        if self.kind == "legacy24" and self.contrast:
            raise ValueError("legacy24 layout has means only (contrast must be false)")
        if self.kind == "legacy24" and self.levels != 3:
            raise ValueError(f"legacy24 layout has exactly 3 rings, got levels={self.levels}")
        if not 1 <= self.levels <= MAX_LEVELS:
            raise ValueError(f"feature layout levels must be in 1..{MAX_LEVELS}, got {self.levels}")

    @staticmethod
    def legacy24() -> FeatureLayout:
        return FeatureLayout("legacy24", 3)

    @property
    def validity(self) -> bool:
        """Whether validity features and a bias follow the means (multires only)."""
        return self.kind == "multires"

    @property
    def groups(self) -> int:
        """Groups of 8 ring features: 1 means, 2 + validity, 3 + contrast."""
        return 1 if not self.validity else (3 if self.contrast else 2)

    @property
    def per_ring(self) -> int:
        return 8 * self.groups

    def n_features(self) -> int:
        """Length of φ'_s."""
        return self.per_ring * self.levels + (1 if self.validity else 0)

    def coverage(self) -> int:
        """Largest map side whose every cell is covered by fixed rings alone, from any boat position."""
        return (3**self.levels - 1) // 2 + 1

    def feature_names(self) -> list[str]:
        dirs = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")
        names: list[str] = []
        for lvl in range(self.levels):
            names += [f"mean[{lvl}].{d}" for d in dirs]
            if self.validity:
                names += [f"valid[{lvl}].{d}" for d in dirs]
            if self.contrast:
                names += [f"contrast[{lvl}].{d}" for d in dirs]
        if self.validity:
            names.append("bias")
        return names

    def to_dict(self) -> dict:
        d: dict = {"kind": self.kind, "levels": self.levels}
        if self.kind == "multires":
            d["contrast"] = self.contrast
        return d

    @staticmethod
    def from_dict(d: dict) -> FeatureLayout:
        if not isinstance(d, dict):
            raise ValueError(f"feature layout must be a mapping with 'kind' and 'levels', got {d!r}")
        if "kind" not in d:
            raise ValueError("feature layout is missing field 'kind'")
        kind = d["kind"]
        levels = d.get("levels", 3 if kind == "legacy24" else None)
        if levels is None:
            raise ValueError("feature layout is missing field 'levels'")
        unknown = set(d) - {"kind", "levels", "contrast"}
        if unknown:
            raise ValueError(f"feature layout has unknown field(s) {sorted(unknown)}")
        return FeatureLayout(kind, levels, d.get("contrast", False))


def rotation_table(layout: FeatureLayout) -> np.ndarray:
    """``perm[s, k]``: index into φ'_s (world frame) of feature ``k`` in the frame turned by ``s * 45`` degrees.

    Ring entry ``j`` of the turned frame is world ring entry ``(j + s) % 8``; the bias maps to itself.
    """
    k = layout.n_features()
    perm = np.empty((8, k), dtype=np.int64)
    per = layout.per_ring
    for s in range(8):
        for i in range(k):
            if i >= per * layout.levels:
                perm[s, i] = i
            else:
                base = (i // 8) * 8
                perm[s, i] = base + (i - base + s) % 8
    return perm


# ----------------------------------------------------------------------------------------- numba kernels
@njit(cache=True)
def fen_add(fen: np.ndarray, r: int, c: int, v: float) -> None:
    """Add ``v`` at cell (r, c) of a 2-D Fenwick tree of shape (H+1, W+1)."""
    hh = fen.shape[0] - 1
    ww = fen.shape[1] - 1
    i = r + 1
    while i <= hh:
        j = c + 1
        while j <= ww:
            fen[i, j] += v
            j += j & (-j)
        i += i & (-i)


@njit(cache=True)
def fen_prefix(fen: np.ndarray, r: int, c: int) -> float:
    """Sum over rows [0, r) and cols [0, c)."""
    s = 0.0
    i = r
    while i > 0:
        j = c
        while j > 0:
            s += fen[i, j]
            j -= j & (-j)
        i -= i & (-i)
    return s


@njit(cache=True)
def zero_cells(values: np.ndarray, fen: np.ndarray, cells: np.ndarray) -> float:
    """Zero many cells (N, 2) of the belief; returns the total mass removed."""
    total = 0.0
    for n in range(cells.shape[0]):
        r = cells[n, 0]
        c = cells[n, 1]
        v = values[r, c]
        if v > 0.0:
            values[r, c] = 0.0
            fen_add(fen, r, c, v)
            total += v
    return total


@njit(cache=True)
def restore_cells(values: np.ndarray, fen: np.ndarray, cells: np.ndarray, amounts: np.ndarray) -> None:
    """Give zeroed cells (N, 2) their ``amounts`` back (the inverse of :func:`zero_cells`; cells must be zero)."""
    for n in range(cells.shape[0]):
        r = cells[n, 0]
        c = cells[n, 1]
        v = amounts[n]
        if v > 0.0 and values[r, c] == 0.0:
            values[r, c] = v
            fen_add(fen, r, c, -v)


@njit(cache=True)
def set_cells(values: np.ndarray, fen: np.ndarray, cells: np.ndarray, new: np.ndarray) -> None:
    """Set cells (N, 2) to ``new`` through the Fenwick tree of removed mass (``current = prior - removed``)."""
    for n in range(cells.shape[0]):
        r = cells[n, 0]
        c = cells[n, 1]
        d = values[r, c] - new[n]
        if d != 0.0:
            values[r, c] = new[n]
            fen_add(fen, r, c, d)


@njit(cache=True)
def _clip(x: int, hi: int) -> int:
    if x < 0:
        return 0
    if x > hi:
        return hi
    return x


@njit(cache=True)
def ring_features(
    prior_sat: np.ndarray,
    nav_sat: np.ndarray,
    fen: np.ndarray,
    values: np.ndarray,
    nav: np.ndarray,
    r: int,
    c: int,
    levels: int,
    groups: int,
    scale: float,
    out: np.ndarray,
) -> None:
    """φ'_s (world frame) of cell (r, c) into ``out``; see the module docstring for the layout.

    Ring 0 (single cells) reads the belief directly: exact, so its contrast still ranks the neighbours in
    the far tails of a hotspot where differences are far below the summed-area tables' rounding.

    ``groups``: 1 = means only (legacy24), 2 = means + validity, 3 = means + validity + contrast; a bias
    follows when ``groups >= 2``.
    """
    hh = nav_sat.shape[0] - 1
    ww = nav_sat.shape[1] - 1
    per = 8 * groups
    rb = np.empty(4, dtype=np.int64)
    cb = np.empty(4, dtype=np.int64)
    pv = np.empty((4, 4))
    nv = np.empty((4, 4), dtype=np.int64)
    cnt = np.empty(8, dtype=np.int64)
    side = 1  # 3**l
    covered = False
    for lvl in range(levels):
        base = lvl * per
        hin = (side - 1) // 2
        hout = (3 * side - 1) // 2
        if covered or (r - hin <= 0 and r + hin + 1 >= hh and c - hin <= 0 and c + hin + 1 >= ww):
            covered = True  # this and every outer ring lie off the map
            for k in range(per):
                out[base + k] = 0.0
            side *= 3
            continue
        last = lvl == levels - 1
        rb[0] = 0 if last else _clip(r - hout, hh)
        rb[1] = _clip(r - hin, hh)
        rb[2] = _clip(r + hin + 1, hh)
        rb[3] = hh if last else _clip(r + hout + 1, hh)
        cb[0] = 0 if last else _clip(c - hout, ww)
        cb[1] = _clip(c - hin, ww)
        cb[2] = _clip(c + hin + 1, ww)
        cb[3] = ww if last else _clip(c + hout + 1, ww)
        for i in range(4):
            for j in range(4):
                pv[i, j] = prior_sat[rb[i], cb[j]] - fen_prefix(fen, rb[i], cb[j])
                nv[i, j] = nav_sat[rb[i], cb[j]]
        nominal = side * side
        lo = np.inf
        hi = -np.inf
        if lvl == 0 and not last:
            for d in range(8):
                rr = r + _DR[d]
                cc = c + _DC[d]
                n = 1 if (0 <= rr < hh and 0 <= cc < ww and nav[rr, cc]) else 0
                cnt[d] = n
                mean = values[rr, cc] * scale if n > 0 else 0.0
                out[base + d] = mean
                if n > 0:
                    lo = min(lo, mean)
                    hi = max(hi, mean)
                if groups >= 2:
                    out[base + 8 + d] = float(n)
            if groups >= 3:
                span = hi - lo
                for d in range(8):
                    out[base + 16 + d] = (out[base + d] - lo) / span if cnt[d] > 0 and span > 0.0 else 0.0
            side *= 3
            continue
        for bi in range(3):
            for bj in range(3):
                d = _DIR[bi, bj]
                if d < 0:
                    continue
                s = pv[bi + 1, bj + 1] - pv[bi, bj + 1] - pv[bi + 1, bj] + pv[bi, bj]
                n = nv[bi + 1, bj + 1] - nv[bi, bj + 1] - nv[bi + 1, bj] + nv[bi, bj]
                cnt[d] = n
                mean = 0.0
                if n > 0 and s > 0.0:
                    mean = s / n * scale
                out[base + d] = mean
                if n > 0:
                    lo = min(lo, mean)
                    hi = max(hi, mean)
                if groups >= 2:
                    if last:
                        area = (rb[bi + 1] - rb[bi]) * (cb[bj + 1] - cb[bj])
                        out[base + 8 + d] = n / area if area > 0 else 0.0
                    else:
                        out[base + 8 + d] = n / nominal
        if groups >= 3:
            span = hi - lo
            for d in range(8):
                if cnt[d] > 0 and span > 1e-12 * scale:
                    out[base + 16 + d] = (out[base + d] - lo) / span
                else:
                    out[base + 16 + d] = 0.0
        side *= 3
    if groups >= 2:
        out[levels * per] = 1.0


# ----------------------------------------------------------------------------------------------- Belief
def _cells_and_values(cells: np.ndarray, values: np.ndarray, who: str) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) int64 cells and N float64 values, contiguous for the kernels; ValueError if the counts differ."""
    arr = np.ascontiguousarray(np.asarray(cells, dtype=np.int64).reshape(-1, 2))
    vals = np.ascontiguousarray(np.asarray(values, dtype=np.float64).reshape(-1))
    if len(arr) != len(vals):
        raise ValueError(f"{who}: {len(arr)} cells but {len(vals)} values")
    return arr, vals


class Belief:
    """A boat's own current scoremap, with the incremental structure that makes features cheap.

    The structure does not depend on the layout (``layout`` is only the default of :meth:`features`), so one
    belief serves policies of any layout. ``values`` starts as the grid's scores (or ``values`` given, e.g. a boat's own estimate) and only ever
    loses mass through :meth:`zero` (own samples, or visits heard from teammates).
    """

    def __init__(self, grid: Grid, layout: FeatureLayout | None = None, values: np.ndarray | None = None):
        self.grid = grid
        self.layout = layout if layout is not None else FeatureLayout()
        if values is None:
            vals = np.array(grid.scores, dtype=np.float64, copy=True)
        else:
            vals = np.array(values, dtype=np.float64, copy=True)
            if vals.shape != grid.shape:
                raise ValueError(f"belief values have shape {vals.shape}, grid has shape {grid.shape}")
            if not np.isfinite(vals).all() or (vals < 0).any():
                raise ValueError("belief values must be finite and >= 0")
        nav = np.array(grid.navigable, dtype=np.bool_, copy=True)
        vals[~nav] = 0.0
        self._values = vals
        self._nav = nav
        h, w = vals.shape
        sat = np.zeros((h + 1, w + 1))
        np.cumsum(np.cumsum(vals, axis=0), axis=1, out=sat[1:, 1:])
        nsat = np.zeros((h + 1, w + 1), dtype=np.int64)
        np.cumsum(np.cumsum(nav, axis=0, dtype=np.int64), axis=1, out=nsat[1:, 1:])
        self._prior_sat = sat
        self._nav_sat = nsat
        self._fen = np.zeros((h + 1, w + 1))
        peak = float(vals.max())
        self.scale = 1.0 / peak if peak > 0 else 1.0
        self._buf = np.empty(self.layout.n_features())

    @property
    def values(self) -> np.ndarray:
        """Current belief scores (read-only view)."""
        v = self._values.view()
        v.setflags(write=False)
        return v

    @property
    def shape(self) -> tuple[int, int]:
        return self._values.shape  # type: ignore[return-value]

    def _check(self, cell: Cell) -> tuple[int, int]:
        r, c = int(cell[0]), int(cell[1])
        h, w = self._values.shape
        if not (0 <= r < h and 0 <= c < w):
            raise ValueError(f"cell {(r, c)} is outside the {h}x{w} belief")
        return r, c

    def value(self, cell: Cell) -> float:
        r, c = self._check(cell)
        return float(self._values[r, c])

    def zero(self, cell: Cell) -> float:
        """Zero a sampled cell; returns the value removed (0 if already zero). Idempotent."""
        r, c = self._check(cell)
        v = float(self._values[r, c])
        if v > 0.0:
            self._values[r, c] = 0.0
            fen_add(self._fen, r, c, v)
        return v

    def zero_many(self, cells: Iterable[Cell] | np.ndarray) -> None:
        arr = np.asarray(list(cells) if not isinstance(cells, np.ndarray) else cells, dtype=np.int64)
        if arr.size == 0:
            return
        arr = arr.reshape(-1, 2)
        h, w = self._values.shape
        bad = (arr[:, 0] < 0) | (arr[:, 0] >= h) | (arr[:, 1] < 0) | (arr[:, 1] >= w)
        if bad.any():
            raise ValueError(f"cell {tuple(int(x) for x in arr[bad][0])} is outside the {h}x{w} belief")
        zero_cells(self._values, self._fen, np.ascontiguousarray(arr))

    def restore(self, cells: np.ndarray, amounts: np.ndarray) -> None:
        """Give zeroed cells their value back: a predicted teammate visit that never happened.

        Why it exists: scores otherwise only decrease; a coordinated boat zeroes the cells it predicts its
        teammates visit and must undo that when a report shows the prediction wrong. Cells not zero are left.
        """
        arr, amt = _cells_and_values(cells, amounts, "restore")
        if len(arr):
            restore_cells(self._values, self._fen, arr, amt)

    def refill(self, values: np.ndarray) -> None:
        """Take new current scores everywhere (a posterior update, ``core.adaptive``): the summed-area table is
        rebuilt from them and the removed mass forgotten (O(H W)). The value array is updated in place, so
        whoever shares it (a maxima brain of a team model) sees the new scores; copies keep their own tables.
        """
        vals = np.asarray(values, dtype=np.float64)
        if vals.shape != self._values.shape:
            raise ValueError(f"refill: values have shape {vals.shape}, the belief {self._values.shape}")
        self._values[...] = vals
        self._values[~self._nav] = 0.0
        h, w = self._values.shape
        sat = np.zeros((h + 1, w + 1))
        np.cumsum(np.cumsum(self._values, axis=0), axis=1, out=sat[1:, 1:])
        self._prior_sat = sat  # a new table: copies share the old one
        self._fen[...] = 0.0

    def set_many(self, cells: np.ndarray, values: np.ndarray) -> None:
        """Set a few cells to new values (O(log H log W) each): a posterior update that moved few cells."""
        arr, vals = _cells_and_values(cells, values, "set_many")
        if len(arr):
            set_cells(self._values, self._fen, arr, vals)

    def remaining(self) -> float:
        """Total current belief mass."""
        return float(self._prior_sat[-1, -1] - fen_prefix(self._fen, *self._values.shape))

    def features(self, cell: Cell) -> np.ndarray:
        """φ'_s at ``cell`` in the world frame (a fresh array of length ``layout.n_features()``)."""
        r, c = self._check(cell)
        out = np.empty(self.layout.n_features())
        ring_features(
            self._prior_sat, self._nav_sat, self._fen, self._values, self._nav, r, c, self.layout.levels, self.layout.groups,
            self.scale, out,
        )
        return out

    def copy(self) -> Belief:
        """Independent copy (the static tables are shared: they are never written)."""
        new = object.__new__(Belief)
        new.grid = self.grid
        new.layout = self.layout
        new._values = self._values.copy()
        new._nav = self._nav
        new._prior_sat = self._prior_sat
        new._nav_sat = self._nav_sat
        new._fen = self._fen.copy()
        new.scale = self.scale
        new._buf = np.empty(self.layout.n_features())
        return new
