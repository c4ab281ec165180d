"""The fleet's radio: who hears a broadcast, when, and which deliveries are lost.

One implementation for both users: ``core.comms.Channel`` (the team simulator, synchronous: no latency, unlimited
bandwidth) and the ROS ``comms_emulator`` node (node-clock seconds, latency and a per-sender bandwidth queue). The
model never reads a clock: every call takes ``now`` from the caller (simulation instants or seconds), so the same
calls with the same seed give the same deliveries, and tests drive it with a simulated clock.

The model, per boat (a hashable id: a boat index or a ROS boat name, in a fixed roster order):

- Liveness: a boat is *alive* at ``t`` while its position is known and it was heard (``update_position`` or
  ``submit``) at a time ``>= t - silence_timeout``. A forgotten boat neither sends nor receives until heard again.
- Range: the paper's disk model, :func:`within_range` (inclusive; a range ``<= 0`` means no communication, even
  between co-located boats; ``None`` means the range is not known yet: every transmission is dropped and counted
  as ``no_map`` at its sender).
- Queue: ``submit`` counts the message as sent and appends it to the sender's FIFO. When more than ``queue_limit``
  messages wait, the OLDEST waiting one is dropped (``dropped_queue``), so fresh visits win. A message of n bytes
  occupies the sender's radio n/``bandwidth`` (air time; bandwidth 0 = unlimited, no air time); it starts when it is
  submitted or when the radio frees, whichever is later.
- Gate: evaluated when a transmission starts, on the positions and liveness known then. A sender that is not alive
  is dropped silently; every other live boat, in roster order, is ``out_of_range``, or ``lost`` (one draw from the
  generator per in-range receiver, only when ``loss > 0``: ``rng.random() < loss``), or gets a :class:`Delivery`
  due at start + air time + ``latency``.
- Order: before applying an input at ``now`` the model first runs every transmission that starts at or before
  ``now`` (earliest first, ties in roster order), so gates see exactly the inputs given before them. Loss draws
  therefore follow transmission order, then roster order: the same inputs give the same draws.
- :meth:`RadioModel.due` returns the deliveries due by ``now`` (by due time, FIFO on ties) and counts them
  ``received_messages`` / ``received_bytes`` at the receiver; a delivery to a boat removed from the roster is dropped.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from collections.abc import Hashable, Iterable
from dataclasses import dataclass, field, replace
from typing import Any, overload

import numpy as np

RANGE_TOLERANCE = 1e-9  # relative (times max(1, range)): absorbs the rounding of "fraction of D_max" conversions

COUNTERS = (
    "sent_messages",  # submitted, counted before any queue drop, gate or loss
    "sent_bytes",
    "received_messages",  # delivered to this boat
    "received_bytes",
    "lost",  # deliveries to this boat dropped by the loss model
    "out_of_range",  # transmissions this boat was alive for but too far from
    "dropped_queue",  # this boat's messages dropped from its full queue
    "rejected",  # this boat's messages refused before the radio (undecodable), see RadioModel.reject
    "no_map",  # this boat's transmissions dropped because the range was not known
)

BoatId = Hashable


class RadioError(ValueError):
    """A radio setting is invalid, or a call names a boat that is not in the roster."""


@overload
def within_range(distance: float, range_: float) -> bool: ...


@overload
def within_range(distance: np.ndarray, range_: float) -> np.ndarray: ...


def within_range(distance: float | np.ndarray, range_: float) -> bool | np.ndarray:
    """The disk rule, the one place it is written: ``distance <= range`` with a relative 1e-9 tolerance.

    Relative (``RANGE_TOLERANCE * max(1, range)``) so the rule is the same in cells and in metres; on the grids and
    range fractions the experiments use it decides exactly as an absolute 1e-9-cell tolerance did. ``range <= 0``
    disables communication. Works elementwise on arrays of distances.
    """
    limit = range_ + RANGE_TOLERANCE * max(1.0, range_) if range_ > 0 else -math.inf
    return distance <= limit


@dataclass(frozen=True)
class RadioSettings:
    """What the radio does; frozen so a change (a ROS parameter set at run time) is one validated ``replace``."""

    range: float | None = math.inf  # same units as the positions; None = not known yet (no_map)
    loss: float = 0.0  # probability each delivery is dropped
    latency: float = 0.0  # transmission start -> delivery, after the air time
    bandwidth: float = 0.0  # bytes per time unit per sender; 0 = unlimited
    queue_limit: int = 50  # messages waiting per sender before the oldest is dropped
    silence_timeout: float = math.inf  # a boat not heard for longer is forgotten

    def __post_init__(self) -> None:
        if self.range is not None and not _is_number(self.range):
            raise RadioError(f"range must be a number or None, got {self.range!r}")
        if not _is_number(self.loss) or not 0.0 <= self.loss <= 1.0:
            raise RadioError(f"loss must be a probability in [0, 1], got {self.loss!r}")
        for name in ("latency", "bandwidth", "silence_timeout"):
            v = getattr(self, name)
            if not _is_number(v) or v < 0:
                raise RadioError(f"{name} must be a number >= 0, got {v!r}")
        if math.isinf(self.latency) or math.isinf(self.bandwidth):
            raise RadioError(f"latency and bandwidth must be finite, got {self.latency!r}, {self.bandwidth!r}")
        if isinstance(self.queue_limit, bool) or not isinstance(self.queue_limit, int) or self.queue_limit < 1:
            raise RadioError(f"queue_limit must be an integer >= 1, got {self.queue_limit!r}")


def _is_number(v: Any) -> bool:
    try:
        return not math.isnan(float(v))
    except (TypeError, ValueError):
        return False


@dataclass(frozen=True, slots=True)
class Delivery:
    """One message for one receiver: ``sent`` is when the transmission started, ``due`` when it arrives."""

    due: float
    sent: float
    sender: BoatId
    receiver: BoatId
    data: bytes


@dataclass
class _Boat:
    position: tuple[float, float] | None = None
    last_heard: float | None = None
    free_at: float = -math.inf  # when the radio finishes its current transmission
    waiting: deque[tuple[float, bytes]] = field(default_factory=deque)  # (submitted at, data)
    counters: dict[str, int] = field(default_factory=lambda: dict.fromkeys(COUNTERS, 0))

    def next_start(self) -> float:
        return max(self.free_at, self.waiting[0][0])


class RadioModel:
    """The radio of a roster of boats; see the module docstring for the model and the order of random draws."""

    def __init__(
        self,
        boats: Iterable[BoatId],
        settings: RadioSettings | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self._rng = rng
        self._boats: dict[BoatId, _Boat] = {}
        self._deliveries: list[tuple[float, int, Delivery]] = []  # heap: (due, order, delivery)
        self._order = 0
        self.settings = settings if settings is not None else RadioSettings()
        self.set_roster(boats)

    # --- configuration -----------------------------------------------------------------------------------
    @property
    def settings(self) -> RadioSettings:
        return self._settings

    @settings.setter
    def settings(self, value: RadioSettings) -> None:
        if value.loss > 0 and self._rng is None:
            raise RadioError("a loss probability > 0 needs a seeded rng")
        self._settings = value

    def configure(self, **changes: Any) -> None:
        """Change some settings (validated together; on error the old ones stay)."""
        self.settings = replace(self._settings, **changes)

    @property
    def boats(self) -> tuple[BoatId, ...]:
        return tuple(self._boats)

    def set_roster(self, boats: Iterable[BoatId]) -> None:
        """Serve these boats, in this order; boats that stay keep their state, removed ones lose theirs."""
        names = list(boats)
        if len(set(names)) != len(names):
            raise RadioError(f"roster has duplicate boats: {names!r}")
        old = self._boats
        self._boats = {b: old[b] if b in old else _Boat() for b in names}

    @property
    def counters(self) -> dict[BoatId, dict[str, int]]:
        """Per-boat counters (:data:`COUNTERS`), a copy."""
        return {b: dict(s.counters) for b, s in self._boats.items()}

    # --- inputs --------------------------------------------------------------------------------------------
    def update_position(self, boat: BoatId, xy: tuple[float, float], now: float) -> None:
        """The boat reported its position at ``now``: it is heard (alive) and gated from there."""
        s = self._boat(boat)
        self._advance(now)
        s.position = (float(xy[0]), float(xy[1]))
        s.last_heard = now

    def submit(self, sender: BoatId, data: bytes, now: float) -> None:
        """The sender broadcasts ``data`` at ``now``: counted as sent, queued, transmitted in its turn."""
        s = self._boat(sender)
        self._advance(now)
        s.last_heard = now
        s.counters["sent_messages"] += 1
        s.counters["sent_bytes"] += len(data)
        s.waiting.append((now, bytes(data)))
        if len(s.waiting) > self._settings.queue_limit:
            s.waiting.popleft()
            s.counters["dropped_queue"] += 1
        self._advance(now)

    def reject(self, sender: BoatId) -> None:
        """Count a message of ``sender`` refused before the radio (e.g. undecodable); it is not heard."""
        self._boat(sender).counters["rejected"] += 1

    # --- outputs -------------------------------------------------------------------------------------------
    def due(self, now: float) -> list[Delivery]:
        """Deliveries due by ``now`` (by due time, FIFO on ties), counted as received."""
        self._advance(now)
        out: list[Delivery] = []
        while self._deliveries and self._deliveries[0][0] <= now:
            d = heapq.heappop(self._deliveries)[2]
            r = self._boats.get(d.receiver)
            if r is None:
                continue
            r.counters["received_messages"] += 1
            r.counters["received_bytes"] += len(d.data)
            out.append(d)
        return out

    def next_due(self) -> float | None:
        """When something next happens (a delivery or a transmission start), or None when nothing is pending."""
        times = [s.next_start() for s in self._boats.values() if s.waiting]
        if self._deliveries:
            times.append(self._deliveries[0][0])
        return min(times) if times else None

    def alive(self, boat: BoatId, now: float) -> bool:
        s = self._boat(boat)
        return (
            s.position is not None
            and s.last_heard is not None
            and now - s.last_heard <= self._settings.silence_timeout
        )

    def alive_boats(self, now: float) -> list[BoatId]:
        return [b for b in self._boats if self.alive(b, now)]

    def position(self, boat: BoatId) -> tuple[float, float] | None:
        return self._boat(boat).position

    # --- the radio -----------------------------------------------------------------------------------------
    def _boat(self, boat: BoatId) -> _Boat:
        try:
            return self._boats[boat]
        except KeyError:
            raise RadioError(f"boat {boat!r} is not in the roster {list(self._boats)!r}") from None

    def _advance(self, now: float) -> None:
        """Run every transmission that starts at or before ``now``: earliest first, ties in roster order."""
        while True:
            nxt: tuple[float, BoatId] | None = None
            for b, s in self._boats.items():
                if s.waiting and (start := s.next_start()) <= now and (nxt is None or start < nxt[0]):
                    nxt = (start, b)
            if nxt is None:
                return
            start, b = nxt
            s = self._boats[b]
            _, data = s.waiting.popleft()
            bw = self._settings.bandwidth
            airtime = len(data) / bw if bw > 0 else 0.0
            s.free_at = start + airtime
            self._transmit(b, s, data, start, start + airtime + self._settings.latency)

    def _transmit(self, name: BoatId, sender: _Boat, data: bytes, start: float, due: float) -> None:
        cfg = self._settings
        if cfg.range is None:
            sender.counters["no_map"] += 1
            return
        if not self.alive(name, start):
            return
        sx, sy = sender.position  # type: ignore[misc]
        for b, r in self._boats.items():
            if r is sender or not self.alive(b, start):
                continue
            rx, ry = r.position  # type: ignore[misc]
            if not within_range(float(np.hypot(rx - sx, ry - sy)), cfg.range):
                r.counters["out_of_range"] += 1
                continue
            if cfg.loss > 0 and self._rng.random() < cfg.loss:  # type: ignore[union-attr]
                r.counters["lost"] += 1
                continue
            self._order += 1
            heapq.heappush(self._deliveries, (due, self._order, Delivery(due, start, name, b, data)))
