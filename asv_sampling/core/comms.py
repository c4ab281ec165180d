"""Inter-boat communication: the visit-message codec (also the ROS wire format) and the simulator's channel.

Wire format, version 1 (the bytes of a ``std_msgs/UInt8MultiArray`` on ``/<boat>/visits_out|visits_in``).
Every integer is an unsigned LEB128 varint (7 bits per byte, low bits first, high bit = "more follows");
a *signed* value is zigzag-mapped first (0, -1, 1, -2, ... -> 0, 1, 2, 3, ...)::

    byte 0      version = 1
    byte 1      flags: bit 0 = a position follows the cells, bit 1 = a target follows; other bits must be 0
    varint      sender (boat index)
    varint      seq (per-sender message counter)
    varint      stride S = 1 + the largest column among all cells in the message (1 when there are none)
    varint      count N of visited cells
    N x zigzag  delta of the row-major index r*S + c from the previous cell's index (the first from 0)
    [varint]    position index r*S + c            (when flag bit 0)
    [varint]    target index r*S + c              (when flag bit 1; the maxima-search claim)

Cells keep the sender's order (a boat's consecutive visits are neighbours, so most deltas are +-1 or +-S:
one or two bytes per cell). Anything truncated, over-long, with unknown flags or trailing bytes raises
:class:`CommsError`. ``encode_visits(sender, seq, cells)`` without the optional fields is what the ROS
planner sends; position and target are used by the simulator's shaping and maxima-search boats.

Range: the disk model of the paper, :func:`core.radio.within_range`. Boats *i* and *j* hear each other iff
the Euclidean distance between their cell centres, in cells, is ``<= range`` (inclusive, with a relative 1e-9
tolerance that absorbs the rounding of "fraction of D_max" conversions). A range ``<= 0`` (the paper's 0 %)
means no communication at all, even between boats on the same cell. Range, liveness and loss are
:class:`core.radio.RadioModel`'s, the same model the ROS comms emulator runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .grid import Cell, Grid
from .radio import RadioError, RadioModel, RadioSettings, within_range

WIRE_VERSION = 1
FLAG_POSITION = 0x01
FLAG_TARGET = 0x02
_KNOWN_FLAGS = FLAG_POSITION | FLAG_TARGET
_MAX_VARINT_BYTES = 10  # 64-bit values


class CommsError(ValueError):
    """A visit message or a communication setting is invalid; the message names the field and value."""


@dataclass(frozen=True)
class VisitMessage:
    """One decoded broadcast: the sender's newly visited cells, optionally its position and claimed target."""

    sender: int
    seq: int
    cells: list[Cell]
    position: Cell | None = None
    target: Cell | None = None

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


def encode_visits(
    sender: int,
    seq: int,
    cells: Sequence[Cell] | np.ndarray,
    *,
    position: Cell | None = None,
    target: Cell | None = None,
) -> bytes:
    """Compact bytes for one broadcast (format in the module docstring); inverse of :func:`decode_visits`."""
    s = _check_uint(sender, "sender")
    q = _check_uint(seq, "seq")
    arr = np.asarray(cells)
    if arr.size == 0:
        checked: list[Cell] = []
    elif arr.ndim == 2 and arr.shape[1] == 2 and np.issubdtype(arr.dtype, np.integer):
        if (arr < 0).any():
            bad = arr[(arr < 0).any(axis=1)][0]
            raise CommsError(f"encode_visits: cells must be non-negative, got {tuple(int(v) for v in bad)}")
        checked = [(int(r), int(c)) for r, c in arr.tolist()]
    else:
        checked = [_check_cell(cell, f"cells[{i}]") for i, cell in enumerate(cells)]
    extras = [(_check_cell(p, name), name) for p, name in ((position, "position"), (target, "target")) if p is not None]
    cols = [c for _, c in checked] + [p[1] for p, _ in extras]
    stride = 1 + max(cols) if cols else 1
    flags = (FLAG_POSITION if position is not None else 0) | (FLAG_TARGET if target is not None else 0)
    out = bytearray((WIRE_VERSION, flags))
    _put_varint(out, s)
    _put_varint(out, q)
    _put_varint(out, stride)
    _put_varint(out, len(checked))
    prev = 0
    for r, c in checked:
        idx = r * stride + c
        _put_varint(out, _zigzag(idx - prev))
        prev = idx
    for (r, c), _ in extras:
        _put_varint(out, r * stride + c)
    return bytes(out)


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
    """Parse :func:`encode_visits` bytes; raises CommsError naming the field on anything malformed."""
    try:
        raw = bytes(data)
    except (TypeError, ValueError):
        raise CommsError(f"visit message must be bytes (0..255 values), got {type(data).__name__}") from None
    if len(raw) < 2:
        raise CommsError(f"visit message too short: {len(raw)} byte(s), need at least the version and flags")
    if raw[0] != WIRE_VERSION:
        raise CommsError(f"visit message field 'version' = {raw[0]}, only version {WIRE_VERSION} is understood")
    flags = raw[1]
    if flags & ~_KNOWN_FLAGS:
        raise CommsError(f"visit message field 'flags' = {flags:#04x} has unknown bits (known: {_KNOWN_FLAGS:#04x})")
    rd = _Reader(raw)
    rd.pos = 2
    sender = rd.varint("sender")
    seq = rd.varint("seq")
    stride = rd.varint("stride")
    if stride < 1:
        raise CommsError("visit message field 'stride' = 0, must be >= 1")
    count = rd.varint("count")
    if count > len(raw) - rd.pos:  # every cell takes at least one byte
        raise CommsError(
            f"visit message field 'count' = {count} but only {len(raw) - rd.pos} byte(s) follow (truncated?)"
        )
    cells: list[Cell] = []
    idx = 0
    for i in range(count):
        idx += _unzigzag(rd.varint(f"cells[{i}]"))
        if idx < 0:
            raise CommsError(f"visit message field 'cells[{i}]' decodes to a negative index {idx}")
        r, c = divmod(idx, stride)
        cells.append((r, c))
    position = divmod(rd.varint("position"), stride) if flags & FLAG_POSITION else None
    target = divmod(rd.varint("target"), stride) if flags & FLAG_TARGET else None
    if rd.pos != len(raw):
        raise CommsError(f"visit message has {len(raw) - rd.pos} trailing byte(s) after byte {rd.pos}")
    return VisitMessage(sender, seq, cells, position, target)  # type: ignore[arg-type]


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
