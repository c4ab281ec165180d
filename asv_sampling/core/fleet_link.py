"""One boat's link to the fleet over a real radio, without ROS: what its radio node sends, repeats and passes on.

Why here, in the pure core: a fleet on the water has no central relay. Each boat's radio node
(``nodes/boat_radio.py``) is its only participant on the fleet's DDS domain; it carries the planner's visit
broadcasts to the teammates and theirs back to the planner. What it decides (what to repeat and when, what to
pass on, the rehearsal's range gate, the counters) is this module's, so a test drives it with a made-up clock.

- **Out**: the planner's broadcasts are cumulative (``BoatMission(cumulative=True)``: the boat's whole visited
  set and its latest state), so the newest one supersedes every older one. The link sends each as it comes and
  repeats the newest every ``digest_period`` seconds, and at once when a new reader appears on the fleet topic (a
  teammate that booted late or rebooted, a healed partition, the shore coming back). Nothing sent during a
  partition is needed afterwards: the first message heard after it holds everything.
- **In**: every teammate message is passed to the planner once per ``(sender, seq)`` (a repeat heard again is
  dropped here, not logged by the planner); own messages, senders outside the fleet and junk are dropped and
  counted. The planner's own rules (``BoatMission.hear``) still apply: set union, duplicates harmless.
- **Authentication** (issue 18; ``core.auth``): with a ``sealer`` every message that leaves is wrapped in the
  HMAC envelope under the fleet key, each send and each repeat with a fresh per-sender counter (so a repeat is
  never mistaken for a replay); with a ``receiver`` every message heard is checked first: a bad tag, an unknown
  key or sender, a counter not above the last accepted one from that sender (a replay), an envelope whose sender
  is not the visits message's sender, or no envelope at all is refused and counted by reason (``auth_*``), and only
  the inner visits message goes on. The receiver's last accepted counters are :meth:`FleetLink.auth_state`, which
  the radio node keeps in a state file so that a rebooted boat refuses what it had already accepted.
- **Range gate** (rehearsals only: physically the radio is the gate): a message whose sender ``position`` is
  farther than ``range_cells`` from this boat's own cell is dropped, by the same disk rule as the simulator
  (``core.radio.within_range``). A message without a position, or before this boat knows its cell, passes.

Times are the caller's seconds (the radio node's clock: mission time in a rehearsal, UTC on a real boat).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from .auth import REASONS as AUTH_REASONS
from .auth import Receiver, Sealer
from .comms import CommsError, VisitMessage, decode_visits
from .grid import Cell
from .radio import within_range

LINK_COUNTERS = (
    "sent_messages",  # visit messages this boat put on the fleet topic (first sends and repeats)
    "sent_bytes",  # their payload bytes
    "repeats",  # of which repeats of the newest broadcast
    "heard_messages",  # visit messages heard on the fleet topic (own and repeats included)
    "heard_bytes",
    "passed",  # teammate messages passed on to the planner
    "own",  # own messages heard back
    "duplicate",  # a (sender, seq) passed on before
    "out_of_range",  # dropped by the rehearsal's range gate
    "unknown_sender",  # sender index outside the fleet
    "junk",  # not a visits message
    "auth_bytes",  # bytes the envelopes added to what was sent
    *(f"auth_{r}" for r in AUTH_REASONS if r != "accepted"),  # refused by the receiver, by core.auth's reason
    "auth_sender_mismatch",  # a good envelope around a visits message of another sender
)


@dataclass
class Verdict:
    """What :meth:`FleetLink.hear` decided about one message: pass it on (``message`` set) or why not."""

    reason: str  # "passed" or a LINK_COUNTERS drop reason
    message: VisitMessage | None = None
    error: str = ""  # the codec's error for junk
    payload: bytes = b""  # the visits message's bytes (inside the envelope): what goes on to the planner

    @property
    def passed(self) -> bool:
        return self.reason == "passed"


@dataclass
class FleetLink:
    """The visits side of one boat's fleet link (module docstring).

    ``boat``: this boat's index; ``n_boats``: the fleet size (senders at or above it are refused);
    ``digest_period``: seconds between repeats of the newest broadcast (<= 0: never repeat);
    ``range_cells``: the rehearsal's range gate in cells (None: no gate); ``sealer`` / ``receiver``: the
    envelope's sending and checking sides (None: plain visits messages, as the one-computer rehearsals use).
    """

    boat: int
    n_boats: int
    digest_period: float = 30.0
    range_cells: float | None = None
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(LINK_COUNTERS, 0))
    latest: bytes | None = None  # the newest own broadcast
    last_sent: float = -math.inf  # when anything was last sent
    own_cell: Cell | None = None  # this boat's cell now (the gate's centre)
    sealer: Sealer | None = None
    receiver: Receiver | None = None
    _passed: set[tuple[int, int]] = field(default_factory=set)
    _first_sent: float | None = None

    # --- out ------------------------------------------------------------------------------------------------
    def send(self, data: bytes, now: float) -> bytes:
        """The planner's new broadcast: remember it as the newest and send it now."""
        self.latest = bytes(data)
        return self._sent(self.latest, now, repeat=False)

    def repeat_due(self, now: float) -> bytes | None:
        """The newest broadcast again when ``digest_period`` passed since anything was sent, else None."""
        if self.latest is None or self.digest_period <= 0 or now - self.last_sent < self.digest_period:
            return None
        return self._sent(self.latest, now, repeat=True)

    def new_reader(self, now: float) -> bytes | None:
        """A reader appeared on the fleet topic: the newest broadcast at once (None before the first)."""
        return None if self.latest is None else self._sent(self.latest, now, repeat=True)

    def _sent(self, data: bytes, now: float, repeat: bool) -> bytes:
        if self.sealer is not None:
            sealed = self.sealer.seal(data)
            self.counts["auth_bytes"] += len(sealed) - len(data)
            data = sealed
        self.counts["sent_messages"] += 1
        self.counts["sent_bytes"] += len(data)
        self.counts["repeats"] += int(repeat)
        self.last_sent = now
        if self._first_sent is None:
            self._first_sent = now
        return data

    # --- in -------------------------------------------------------------------------------------------------
    def hear(self, data: bytes) -> Verdict:
        """One message from the fleet topic: pass it on to the planner, or the reason it is dropped (counted)."""
        self.counts["heard_messages"] += 1
        self.counts["heard_bytes"] += len(data)
        envelope = None
        if self.receiver is not None:
            envelope = self.receiver.accept(data)
            if not envelope.ok:
                return self._drop(f"auth_{envelope.reason}")
            data = envelope.payload
        try:
            msg = decode_visits(data)
        except CommsError as exc:
            return self._drop("junk", error=str(exc))
        if envelope is not None and envelope.sender != msg.sender:
            return self._drop("auth_sender_mismatch")  # a key holder speaking for another boat in the message
        if msg.sender == self.boat:
            return self._drop("own")
        if msg.sender >= self.n_boats:
            return self._drop("unknown_sender")
        key = (msg.sender, msg.seq)
        if key in self._passed:
            return self._drop("duplicate")
        if not self.in_range(msg.position):
            return self._drop("out_of_range")  # not remembered: heard again in range, it passes
        self._passed.add(key)
        self.counts["passed"] += 1
        return Verdict("passed", msg, payload=data)

    def in_range(self, position: Cell | None) -> bool:
        """The gate: within ``range_cells`` of this boat's cell (True without a gate, a position or a cell)."""
        if self.range_cells is None or position is None or self.own_cell is None:
            return True
        d = math.hypot(position[0] - self.own_cell[0], position[1] - self.own_cell[1])
        return bool(within_range(d, self.range_cells))

    @property
    def refused_auth(self) -> int:
        """Messages the envelope check refused (every reason)."""
        return sum(v for k, v in self.counts.items() if k.startswith("auth_") and k != "auth_bytes")

    def auth_state(self) -> dict[str, int]:
        """The receiver's last accepted counter per ``"<key id>:<sender>"`` (what survives a restart)."""
        if self.receiver is None:
            return {}
        return {f"{k}:{s}": int(c) for (k, s), c in sorted(self.receiver.last_accepted.items())}

    def restore_auth_state(self, state: dict[str, Any]) -> None:
        """Take back :meth:`auth_state` after a restart (entries that do not parse are skipped)."""
        if self.receiver is None:
            return
        for name, counter in state.items():
            try:
                kid, sender = (int(x) for x in str(name).split(":"))
                self.receiver.last_accepted[(kid, sender)] = max(int(counter),
                                                                 self.receiver.last_accepted.get((kid, sender), -1))
            except (TypeError, ValueError):
                continue

    def _drop(self, reason: str, error: str = "") -> Verdict:
        self.counts[reason] += 1
        return Verdict(reason, error=error)

    # --- figures --------------------------------------------------------------------------------------------
    def stats(self, now: float) -> dict[str, Any]:
        """The counters, and the sent bytes per second since the first send (what the radio budget counts)."""
        span = now - self._first_sent if self._first_sent is not None else 0.0
        rate = self.counts["sent_bytes"] / span if span > 0 else 0.0
        return {**self.counts, "sent_bytes_per_s": rate, "since": self._first_sent, "time": now}


def status_summary(status: dict[str, Any], extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The few fields of a planner status (docs/ARCHITECTURE.md) a boat tells the shore, about 200 bytes of JSON
    whatever the mission's length (the status itself carries every visited cell)."""
    visited = status.get("visited") or []
    out = {k: status.get(k) for k in ("boat", "name", "state", "reason", "samples", "horizon", "heard",
                                      "messages_sent", "mission_time", "lifecycle")}
    out["cell"] = visited[-1] if visited else None
    out["collected"] = round(float(status.get("collected", 0.0)), 6)
    out.update(extra or {})
    return out


ENDED_PHASES = ("done", "failed", "aborted", "time_limit")


@dataclass
class ShoreView:
    """What the shore station knows of each boat: its latest status summary and when it was heard (wall seconds).

    The shore hears only part of the mission (range, loss, its own absences); the boats' records are the truth.
    ``silence``: wall seconds unheard before a boat shows as silent.
    """

    boats: tuple[str, ...]
    silence: float = 30.0
    latest: dict[str, dict[str, Any]] = field(default_factory=dict)
    heard: dict[str, float] = field(default_factory=dict)

    def hear(self, summary: dict[str, Any], now: float) -> str | None:
        """A boat's summary; returns its name (None for a boat not in the fleet)."""
        name = summary.get("name")
        if name not in self.boats:
            return None
        self.latest[name], self.heard[name] = summary, now
        return str(name)

    def phase(self, name: str) -> str:
        return str(self.latest.get(name, {}).get("phase", "unheard"))

    @property
    def finished(self) -> bool:
        """Every boat said its mission ended."""
        return all(self.phase(n) in ENDED_PHASES for n in self.boats)

    def health(self, name: str, now: float) -> tuple[str, str]:
        """(level ok|warn|error|stale, message) of one boat as the shore sees it."""
        s = self.latest.get(name)
        if s is None:
            return "stale", "never heard"
        ago = now - self.heard[name]
        text = f"{s.get('phase')}: {s.get('samples', 0)}/{(s.get('horizon') or 0) + 1} samples, heard {ago:.0f} s ago"
        if s.get("phase") in ("failed", "aborted", "time_limit"):
            return "error", text
        if ago > self.silence:
            return "stale", text
        return ("warn" if s.get("refused_commands") or s.get("phase") == "paused" else "ok"), text

    def line(self, now: float) -> str:
        """One progress line: every boat's phase, samples and silence."""
        parts = []
        for n in self.boats:
            s = self.latest.get(n)
            parts.append(f"{n} unheard" if s is None else
                         f"{n} {s.get('phase')} {s.get('samples', 0)} samples ({now - self.heard[n]:.0f} s ago)")
        return "; ".join(parts)
