"""Inter-boat communication: the visit-message codec (also the ROS wire format) and the simulator's channel.

Wire format (the bytes of a ``std_msgs/UInt8MultiArray`` on ``/<boat>/visits_out|visits_in``). Every integer
is an unsigned LEB128 varint (7 bits per byte, low bits first, high bit = "more follows"); a *signed* value is
zigzag-mapped first (0, -1, 1, -2, ... -> 0, 1, 2, 3, ...). A cell travels as its row-major index r*S + c.

Version 1 (what the paper's ``policy`` boats and the planner's plain broadcasts send)::

    byte 0      version = 1
    byte 1      flags: bit 0 = a position follows the cells, bit 1 = a target follows; other bits must be 0
    varint      sender (boat index)
    varint      seq (per-sender message counter)
    varint      stride S = 1 + the largest column among all cells in the message (1 when there are none)
    varint      count N of visited cells
    N x zigzag  delta of the row-major index r*S + c from the previous cell's index (the first from 0)
    [varint]    position index r*S + c            (when flag bit 0)
    [varint]    target index r*S + c              (when flag bit 1; the maxima-search claim)

Version 2 (coordinated boats, ``core.coordination``): the same layout with ``flags`` a varint and more optional
fields, appended after the target in flag-bit order. S also covers the intent cells::

    bit 2  varint       step: path index of the sender's last sample (the cell ``position`` names)
    bit 3  varint       heading (0..7) at that sample
    bit 4  varint       decisions: how many decisions the sender has made (its RNG draws follow from it)
    bit 5  varint M, M x zigzag   intents: the sender's next intended cells, deltas chained from the
                        position's index (from 0 without a position)
    bit 6  varint D, D x varint   down: the boat indices the sender believes have failed, ascending, as
                        deltas from the previous index + 1 (the first from 0)

Version 3 (adaptive boats, ``core.adaptive``): version 2 plus the values measured at the cells, after ``down``::

    bit 7  zigzag q        the value quantum is 2**q (units of the measurements; q = -10 for a unit-peak field)
           varint M        how many of the N cells carry a value
           [ceil(N/8) B]   when M < N: presence bitmap, bit i % 8 of byte i // 8 set = cell i has a value
           M x zigzag      value codes round(v / 2**q), deltas chained from 0, in cell order

The quantisation error is at most half a quantum (2**q / 2; uniform, standard deviation 2**q / sqrt(12)): with
the default quantum of 1/1024 of the prior's peak that is 0.05 % of the peak, 0.03 % standard deviation, far below
any sensor's noise. Values along a path are smooth, so most deltas take one byte: a message of ten cells grows
by about 13 bytes (2.6 bytes per cell in all; ~100 bit/s per boat at a broadcast per second, against a ~20
kbit/s radio).

:func:`encode_visits` writes the lowest version that carries what is given: version 1 when the message holds only
version-1 fields (so a plain broadcast is byte-for-byte what it always was), version 2 with any later field but
values, version 3 with values; :func:`decode_visits` reads all three.
Cells keep the sender's order (a boat's consecutive visits are neighbours, so most deltas are +-1 or +-S:
one or two bytes per cell). Anything truncated, over-long, of an unknown version, with unknown flags or
trailing bytes raises :class:`CommsError`.

Range: the disk model of the paper, :func:`core.radio.within_range`. Boats *i* and *j* hear each other iff
the Euclidean distance between their cell centres, in cells, is ``<= range`` (inclusive, with a relative 1e-9
tolerance that absorbs the rounding of "fraction of D_max" conversions). A range ``<= 0`` (the paper's 0 %)
means no communication at all, even between boats on the same cell. Range, liveness and loss are
:class:`core.radio.RadioModel`'s, the same model the ROS comms emulator runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .grid import Cell, Grid
from .radio import RadioError, RadioModel, RadioSettings, within_range

WIRE_VERSION = 3  # the newest version written; 1 and 2 are still written for messages without values, and read
WIRE_VERSIONS = (1, 2, 3)
FLAG_POSITION = 0x01
FLAG_TARGET = 0x02
FLAG_STEP = 0x04
FLAG_HEADING = 0x08
FLAG_DECISIONS = 0x10
FLAG_INTENTS = 0x20
FLAG_DOWN = 0x40
FLAG_VALUES = 0x80
_V1_FLAGS = FLAG_POSITION | FLAG_TARGET
_V2_FLAGS = _V1_FLAGS | FLAG_STEP | FLAG_HEADING | FLAG_DECISIONS | FLAG_INTENTS | FLAG_DOWN
_KNOWN_FLAGS = {1: _V1_FLAGS, 2: _V2_FLAGS, 3: _V2_FLAGS | FLAG_VALUES}
_MAX_VARINT_BYTES = 10  # 64-bit values


class CommsError(ValueError):
    """A visit message or a communication setting is invalid; the message names the field and value."""


@dataclass(frozen=True)
class VisitMessage:
    """One decoded broadcast: the sender's newly visited cells, optionally its state, claim and intents.

    Version-2 fields (``step`` ... ``down``) are None / empty in a version-1 message; ``values`` (version 3) is
    empty or one entry per cell (None where the cell has no value), ``value_exponent`` its quantum 2**q.
    """

    sender: int
    seq: int
    cells: list[Cell]
    position: Cell | None = None
    target: Cell | None = None
    step: int | None = None
    heading: int | None = None
    decisions: int | None = None
    intents: tuple[Cell, ...] = ()
    down: tuple[int, ...] = ()
    version: int = 1
    values: tuple[float | None, ...] = ()
    value_exponent: int | None = None

    @cached_property
    def cells_array(self) -> np.ndarray:
        """``cells`` as an (N, 2) int64 array, built once per message however many boats receive it."""
        return np.array(self.cells, dtype=np.int64).reshape(-1, 2)


# --- codec ------------------------------------------------------------------------------------------------


def _put_varint(out: bytearray, value: int) -> None:
    while value >= 0x80:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)


def _zigzag(value: int) -> int:
    return (value << 1) if value >= 0 else ((-value) << 1) - 1


def _unzigzag(value: int) -> int:
    return (value >> 1) if not value & 1 else -((value + 1) >> 1)


def _check_cell(cell: object, what: str) -> Cell:
    try:
        r, c = cell  # type: ignore[misc]
        ri, ci = int(r), int(c)
    except (TypeError, ValueError):
        raise CommsError(f"encode_visits: {what} must be a (row, col) pair of integers, got {cell!r}") from None
    if ri != r or ci != c or ri < 0 or ci < 0:
        raise CommsError(f"encode_visits: {what} must be non-negative integers, got {cell!r}")
    return (ri, ci)


def _check_uint(value: object, name: str) -> int:
    try:
        v = int(value)  # type: ignore[call-overload]
    except (TypeError, ValueError):
        raise CommsError(f"encode_visits: {name} must be a non-negative integer, got {value!r}") from None
    if v != value or v < 0 or v >= 1 << 63:
        raise CommsError(f"encode_visits: {name} must be an integer in [0, 2^63), got {value!r}")
    return v


def _check_cells(cells: Sequence[Cell] | np.ndarray, name: str) -> list[Cell]:
    arr = np.asarray(cells)
    if arr.size == 0:
        return []
    if arr.ndim == 2 and arr.shape[1] == 2 and np.issubdtype(arr.dtype, np.integer):
        if (arr < 0).any():
            bad = arr[(arr < 0).any(axis=1)][0]
            raise CommsError(f"encode_visits: {name} must be non-negative, got {tuple(int(v) for v in bad)}")
        return [(int(r), int(c)) for r, c in arr.tolist()]
    return [_check_cell(cell, f"{name}[{i}]") for i, cell in enumerate(cells)]


def _put_chain(out: bytearray, cells: Sequence[Cell], stride: int, prev: int) -> None:
    for r, c in cells:
        idx = r * stride + c
        _put_varint(out, _zigzag(idx - prev))
        prev = idx


def encode_visits(
    sender: int,
    seq: int,
    cells: Sequence[Cell] | np.ndarray,
    *,
    position: Cell | None = None,
    target: Cell | None = None,
    step: int | None = None,
    heading: int | None = None,
    decisions: int | None = None,
    intents: Sequence[Cell] | np.ndarray = (),
    down: Sequence[int] = (),
    values: Sequence[float | None] = (),
    value_exponent: int = -10,
) -> bytes:
    """Compact bytes for one broadcast (format in the module docstring); inverse of :func:`decode_visits`.

    Version 1 when only ``position`` / ``target`` are given, version 2 when any later field but values is,
    version 3 with ``values`` (one per cell, None for none; quantised to 2**value_exponent).
    """
    s = _check_uint(sender, "sender")
    q = _check_uint(seq, "seq")
    checked = _check_cells(cells, "cells")
    extras = [(_check_cell(p, name), name) for p, name in ((position, "position"), (target, "target")) if p is not None]
    plan = _check_cells(intents, "intents")
    counters = [(_check_uint(v, name), flag) for v, name, flag in (
        (step, "step", FLAG_STEP), (heading, "heading", FLAG_HEADING), (decisions, "decisions", FLAG_DECISIONS),
    ) if v is not None]
    if heading is not None and not 0 <= int(heading) < 8:
        raise CommsError(f"encode_visits: heading must be in 0..7, got {heading!r}")
    failed = sorted({_check_uint(b, "down") for b in down})
    codes = _value_codes(values, len(checked), value_exponent)
    cols = [c for _, c in checked] + [p[1] for p, _ in extras] + [c for _, c in plan]
    stride = 1 + max(cols) if cols else 1
    flags = (FLAG_POSITION if position is not None else 0) | (FLAG_TARGET if target is not None else 0)
    for _, flag in counters:
        flags |= flag
    flags |= (FLAG_INTENTS if plan else 0) | (FLAG_DOWN if failed else 0) | (FLAG_VALUES if codes else 0)
    version = 1 if not flags & ~_V1_FLAGS else (2 if not flags & FLAG_VALUES else 3)
    out = bytearray((version,))
    if version == 1:
        out.append(flags)
    else:
        _put_varint(out, flags)
    _put_varint(out, s)
    _put_varint(out, q)
    _put_varint(out, stride)
    _put_varint(out, len(checked))
    _put_chain(out, checked, stride, 0)
    for (r, c), _ in extras:
        _put_varint(out, r * stride + c)
    for v, _ in counters:
        _put_varint(out, v)
    if plan:
        _put_varint(out, len(plan))
        p = _check_cell(position, "position") if position is not None else None
        _put_chain(out, plan, stride, p[0] * stride + p[1] if p is not None else 0)
    if failed:
        _put_varint(out, len(failed))
        prev = 0
        for b in failed:
            _put_varint(out, b - prev)
            prev = b + 1
    if codes:
        _put_varint(out, _zigzag(int(value_exponent)))
        present = [c for c in codes if c is not None]
        _put_varint(out, len(present))
        if len(present) < len(codes):
            bitmap = bytearray((len(codes) + 7) // 8)
            for i, c in enumerate(codes):
                if c is not None:
                    bitmap[i // 8] |= 1 << (i % 8)
            out += bitmap
        prev = 0
        for c in present:
            _put_varint(out, _zigzag(c - prev))
            prev = c
    return bytes(out)


def _value_codes(values: Sequence[float | None], n_cells: int, exponent: int) -> list[int | None]:
    """Integer codes round(v / 2**q) per cell ([] when no cell has a value); CommsError on a bad value."""
    vals = list(values) if values is not None else []
    if not vals or all(v is None for v in vals):
        return []
    if len(vals) != n_cells:
        raise CommsError(f"encode_visits: {len(vals)} values given for {n_cells} cells")
    try:
        q = int(exponent)
    except (TypeError, ValueError):
        raise CommsError(f"encode_visits: value_exponent must be an integer, got {exponent!r}") from None
    if q != exponent or not -60 <= q <= 60:
        raise CommsError(f"encode_visits: value_exponent must be an integer in [-60, 60], got {exponent!r}")
    codes: list[int | None] = []
    for i, v in enumerate(vals):
        if v is None:
            codes.append(None)
            continue
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise CommsError(f"encode_visits: values[{i}] must be a number or None, got {v!r}") from None
        if not math.isfinite(f):
            raise CommsError(f"encode_visits: values[{i}] must be finite, got {v!r}")
        code = round(math.ldexp(f, -q))
        if abs(code) >= 1 << 62:
            raise CommsError(f"encode_visits: values[{i}] = {v!r} is too large for the quantum 2**{q}")
        codes.append(code)
    return codes


class _Reader:
    __slots__ = ("data", "pos")

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    def varint(self, name: str) -> int:
        value = 0
        shift = 0
        start = self.pos
        data = self.data
        while True:
            if self.pos >= len(data):
                raise CommsError(f"visit message truncated in field {name!r} at byte {start} (length {len(data)})")
            if self.pos - start >= _MAX_VARINT_BYTES:
                raise CommsError(f"visit message field {name!r} at byte {start} is an over-long varint")
            b = data[self.pos]
            self.pos += 1
            value |= (b & 0x7F) << shift
            if not b & 0x80:
                return value
            shift += 7


def decode_visits(data: bytes | bytearray | memoryview | Sequence[int]) -> VisitMessage:
    """Parse :func:`encode_visits` bytes (version 1, 2 or 3); raises CommsError naming the field on anything malformed."""
    try:
        raw = bytes(data)
    except (TypeError, ValueError):
        raise CommsError(f"visit message must be bytes (0..255 values), got {type(data).__name__}") from None
    if len(raw) < 2:
        raise CommsError(f"visit message too short: {len(raw)} byte(s), need at least the version and flags")
    version = raw[0]
    if version not in WIRE_VERSIONS:
        raise CommsError(f"visit message field 'version' = {version}, only versions {WIRE_VERSIONS} are understood")
    rd = _Reader(raw)
    rd.pos = 1
    flags = raw[1] if version == 1 else rd.varint("flags")
    if version == 1:
        rd.pos = 2
    known = _KNOWN_FLAGS[version]
    if flags & ~known:
        raise CommsError(
            f"visit message field 'flags' = {flags:#04x} has unknown bits for version {version} (known: {known:#04x})"
        )
    sender = rd.varint("sender")
    seq = rd.varint("seq")
    stride = rd.varint("stride")
    if stride < 1:
        raise CommsError("visit message field 'stride' = 0, must be >= 1")
    cells = _read_chain(rd, raw, "count", "cells", stride, 0)
    position = divmod(rd.varint("position"), stride) if flags & FLAG_POSITION else None
    target = divmod(rd.varint("target"), stride) if flags & FLAG_TARGET else None
    step = rd.varint("step") if flags & FLAG_STEP else None
    heading = rd.varint("heading") if flags & FLAG_HEADING else None
    if heading is not None and heading >= 8:
        raise CommsError(f"visit message field 'heading' = {heading}, must be in 0..7")
    decisions = rd.varint("decisions") if flags & FLAG_DECISIONS else None
    intents: list[Cell] = []
    if flags & FLAG_INTENTS:
        start = position[0] * stride + position[1] if position is not None else 0
        intents = _read_chain(rd, raw, "intents count", "intents", stride, start)
    down: list[int] = []
    if flags & FLAG_DOWN:
        n = rd.varint("down count")
        if n > len(raw) - rd.pos:
            raise CommsError(f"visit message field 'down count' = {n} but only {len(raw) - rd.pos} byte(s) follow")
        prev = 0
        for i in range(n):
            b = prev + rd.varint(f"down[{i}]")
            down.append(b)
            prev = b + 1
    values: list[float | None] = []
    exponent: int | None = None
    if flags & FLAG_VALUES:
        exponent, values = _read_values(rd, raw, len(cells))
    if rd.pos != len(raw):
        raise CommsError(f"visit message has {len(raw) - rd.pos} trailing byte(s) after byte {rd.pos}")
    return VisitMessage(
        sender, seq, cells, position, target, step, heading, decisions,  # type: ignore[arg-type]
        tuple(intents), tuple(down), version, tuple(values), exponent,
    )


def _read_values(rd: _Reader, raw: bytes, n: int) -> tuple[int, list[float | None]]:
    """The version-3 values field: exponent, count, optional presence bitmap, chained codes."""
    q = _unzigzag(rd.varint("value exponent"))
    if not -60 <= q <= 60:
        raise CommsError(f"visit message field 'value exponent' = {q}, must be in [-60, 60]")
    m = rd.varint("values count")
    if m > n:
        raise CommsError(f"visit message field 'values count' = {m} but the message has only {n} cell(s)")
    present = [True] * n
    if m < n:
        nbytes = (n + 7) // 8
        if rd.pos + nbytes > len(raw):
            raise CommsError(f"visit message truncated in field 'values bitmap' at byte {rd.pos} (length {len(raw)})")
        bitmap = raw[rd.pos : rd.pos + nbytes]
        rd.pos += nbytes
        present = [bool(bitmap[i // 8] >> (i % 8) & 1) for i in range(n)]
        if n % 8 and bitmap[-1] >> (n % 8):
            raise CommsError("visit message field 'values bitmap' has bits set past the last cell")
        if sum(present) != m:
            raise CommsError(f"visit message field 'values bitmap' marks {sum(present)} cell(s), 'values count' = {m}")
    out: list[float | None] = []
    code = 0
    for i in range(n):
        if present[i]:
            code += _unzigzag(rd.varint(f"values[{i}]"))
            out.append(math.ldexp(float(code), q))
        else:
            out.append(None)
    return q, out


def _read_chain(rd: _Reader, raw: bytes, count_name: str, name: str, stride: int, start: int) -> list[Cell]:
    """A count and that many zigzag index deltas chained from ``start``."""
    count = rd.varint(count_name)
    if count > len(raw) - rd.pos:  # every cell takes at least one byte
        raise CommsError(
            f"visit message field {count_name!r} = {count} but only {len(raw) - rd.pos} byte(s) follow (truncated?)"
        )
    cells: list[Cell] = []
    idx = start
    for i in range(count):
        idx += _unzigzag(rd.varint(f"{name}[{i}]"))
        if idx < 0:
            raise CommsError(f"visit message field '{name}[{i}]' decodes to a negative index {idx}")
        r, c = divmod(idx, stride)
        cells.append((r, c))
    return cells


# --- range ------------------------------------------------------------------------------------------------


def comm_range_cells(grid: Grid, comm_range: float | None = None, comm_range_m: float | None = None) -> float:
    """Communication radius in cells from a fraction of D_max (0..1) or from metres (exactly one of them).

    ``None`` for both means unlimited range (``inf``): everybody hears everybody.
    """
    if comm_range is not None and comm_range_m is not None:
        raise CommsError(
            f"give comm_range (fraction of D_max) or comm_range_m (metres), not both: {comm_range!r}, {comm_range_m!r}"
        )
    if comm_range is None and comm_range_m is None:
        return float("inf")
    if comm_range is not None:
        try:
            f = float(comm_range)
        except (TypeError, ValueError):
            raise CommsError(f"comm_range must be a fraction of D_max in [0, 1], got {comm_range!r}") from None
        if not np.isfinite(f) or not 0.0 <= f <= 1.0:
            raise CommsError(f"comm_range must be a fraction of D_max in [0, 1], got {comm_range!r}")
        return f * grid.d_max_cells
    try:
        m = float(comm_range_m)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise CommsError(f"comm_range_m must be a non-negative number of metres, got {comm_range_m!r}") from None
    if np.isnan(m) or m < 0:
        raise CommsError(f"comm_range_m must be a non-negative number of metres, got {comm_range_m!r}")
    return m / grid.resolution


def in_range_matrix(positions: np.ndarray, range_cells: float) -> np.ndarray:
    """(K, K) bool: who hears whom under the disk model (diagonal False). Range <= 0 disables everything."""
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    d = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    out = within_range(d, range_cells)
    np.fill_diagonal(out, False)
    return out


def in_range(a: Cell, b: Cell, range_cells: float) -> bool:
    """Disk model for one pair (inclusive boundary); range <= 0 means no communication."""
    return bool(within_range(float(np.hypot(a[0] - b[0], a[1] - b[1])), range_cells))


# --- the simulator's channel ------------------------------------------------------------------------------


@dataclass
class CommStats:
    """Per-boat traffic counters (bytes = len(encode_visits(...)) of each message sent)."""

    messages_sent: np.ndarray
    bytes_sent: np.ndarray
    messages_received: np.ndarray
    messages_lost: np.ndarray  # deliveries dropped by the loss model, counted at the would-be receiver

    @classmethod
    def zeros(cls, n: int) -> CommStats:
        return cls(*(np.zeros(n, dtype=np.int64) for _ in range(4)))


@dataclass
class Channel:
    """The team simulator's radio at broadcast instants (every ``period`` steps): range and loss gating.

    The boats build their own messages (``mission.BoatMission.broadcast``: the cells sampled since the last
    broadcast, the start cell in the first, optional extras); :meth:`deliver` hands each live boat's message to
    every *other live* boat within ``range_cells`` at that instant, unless the loss model drops that delivery
    (each (message, receiver) pair independently with probability ``loss``, drawn from ``rng`` in
    sender-then-receiver order). ``period <= 0`` or ``range_cells <= 0`` disables communication: nothing is
    sent or counted.

    Range, liveness, loss and the counters are a synchronous :class:`~.radio.RadioModel` (no latency, unlimited
    bandwidth, silence timeout 0): each broadcast instant is one tick of its clock, at which the live boats report
    their positions, so a boat is alive exactly at the instants it is given alive.
    """

    n_boats: int
    range_cells: float
    period: int
    loss: float = 0.0
    rng: np.random.Generator | None = None

    def __post_init__(self) -> None:
        if int(self.n_boats) < 1:
            raise CommsError(f"n_boats must be >= 1, got {self.n_boats!r}")
        try:
            self.period = int(self.period)
        except (TypeError, ValueError):
            raise CommsError(f"comm_period must be an integer number of samples, got {self.period!r}") from None
        if float(self.range_cells) != float(self.range_cells):  # NaN
            raise CommsError(f"range_cells must be a number, got {self.range_cells!r}")
        try:
            settings = RadioSettings(range=float(self.range_cells), loss=float(self.loss), silence_timeout=0.0)
            self._radio = RadioModel(range(int(self.n_boats)), settings, self.rng)
        except RadioError as exc:
            raise CommsError(str(exc)) from None
        self._instant = 0.0  # the radio's clock: one tick per broadcast instant

    @property
    def enabled(self) -> bool:
        return self.period > 0 and self.range_cells > 0

    @property
    def stats(self) -> CommStats:
        """The radio's counters so far, as per-boat arrays."""
        c = self._radio.counters
        boats = range(int(self.n_boats))
        return CommStats(
            *(np.array([c[i][k] for i in boats], dtype=np.int64)
              for k in ("sent_messages", "sent_bytes", "received_messages", "lost"))
        )

    def due(self, t: int) -> bool:
        return self.period > 0 and t > 0 and t % self.period == 0

    def deliver(
        self,
        messages: Sequence[bytes | None],
        positions: Sequence[Cell] | np.ndarray,
        alive: Sequence[bool] | np.ndarray,
    ) -> list[list[VisitMessage]]:
        """Run one broadcast instant; returns each boat's inbox (decoded messages, sender order).

        ``messages[i]`` is boat i's encoded message, or None when it has nothing to say.
        """
        n = int(self.n_boats)
        inbox: list[list[VisitMessage]] = [[] for _ in range(n)]
        if not self.enabled:  # the paper's 0 %: radios off, nothing sent, nothing counted
            return inbox
        alive_arr = np.asarray(alive, dtype=bool)
        pos = np.asarray(positions).reshape(-1, 2)
        radio = self._radio
        self._instant += 1.0
        now = self._instant
        for i in range(n):
            if alive_arr[i]:
                radio.update_position(i, (pos[i, 0], pos[i, 1]), now)
        for i, data in enumerate(messages):
            if data is None or not alive_arr[i]:
                continue
            radio.submit(i, data, now)
            deliveries = radio.due(now)  # synchronous: this message's deliveries, receivers in boat order
            if deliveries:
                msg = decode_visits(data)  # every delivery goes through the real wire format, decoded once
                for d in deliveries:
                    inbox[d.receiver].append(msg)  # type: ignore[index]
        return inbox
