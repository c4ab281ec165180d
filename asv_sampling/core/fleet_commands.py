"""Shore commands over the radio, without ROS: start, abort, pause and resume a boat; signed, repeated, acknowledged.

Why here, in the pure core: the shore station (``nodes/shore_station.py``) and each boat's radio node
(``nodes/boat_radio.py``) must agree on what a command is, when it is repeated and what a boat obeys; a test drives
both sides without a graph.

- A command is ``core.auth.sign_command(name, request)``: ``name`` the service it stands for (``/fleet/start``,
  ``/fleet/abort``, ``/<boat>/pause``, ``/<boat>/resume``), ``request`` a small JSON object: ``{"fleet": fleet_id}``
  and, for start, ``"at"`` (UTC epoch seconds on the shore's clock: the boats start then, or at once when it is
  past). Ed25519 by the shore's private key (``command/<id>.key``, on the shore only); a boat holds the public key
  (``command/<id>.pub``) and obeys only what verifies, is addressed to it, belongs to its fleet (``fleet_id``) and
  is newer than anything it accepted (the counter; persisted, so a replay after a reboot is refused too).
- There is no unsigned mode: a boat without the public key refuses every command and still starts at the fleet
  file's ``start_at``; a shore without the private key cannot send any. Why no escape for rehearsals: a boat that
  obeys unsigned commands on an open radio can be stopped by anyone in range, and ``fleet_keys init`` makes the
  keys in a second.
- The shore repeats every command every ``period`` seconds until each boat it names acknowledges it (idempotent:
  a boat acknowledges a repeat of what it already has without acting twice). A newer command retires the older
  ones it supersedes (abort: everything pending; a boat's pause or resume: that boat's earlier pause or resume), so
  the shore never repeats a command the boats would refuse as stale.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from .auth import CommandVerifier, sign_command
from .journal import fsync_dir

COMMANDS = ("start", "abort", "pause", "resume")
FLEET_WIDE = ("start", "abort")
REFUSALS = ("malformed", "unknown_key", "bad_signature", "other_fleet", "no_keys")


def save_state(path: Path, state: dict) -> None:
    """A small state file written so that a power cut leaves the old one or the new one whole (write, fsync,
    rename, fsync the folder): the accepted command counters here, the envelope counters of core.fleet_link."""
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w") as fh:
        json.dump(state, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


def load_state(path: Path | None) -> dict:
    """A state file of :func:`save_state`; {} when missing or damaged (the counters restart from what is heard)."""
    if path is None or not path.exists():
        return {}
    try:
        got = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return got if isinstance(got, dict) else {}


class CommandError(ValueError):
    """A command cannot be made as asked (unknown command, boat, missing key); the message says which."""


def command_name(cmd: str, boat: str | None = None) -> str:
    """The service a command stands for: ``/fleet/start``, ``/fleet/abort``, ``/<boat>/pause``, ``/<boat>/resume``."""
    if cmd not in COMMANDS:
        raise CommandError(f"unknown command {cmd!r}; known: {', '.join(COMMANDS)}")
    if cmd in FLEET_WIDE:
        return f"/fleet/{cmd}"
    if not boat:
        raise CommandError(f"command {cmd!r} needs a boat")
    return f"/{boat}/{cmd}"


def parse_name(name: str) -> tuple[str, str | None]:
    """(command, boat or None) of a command name; CommandError for anything else."""
    parts = name.strip("/").split("/")
    if len(parts) == 2 and parts[1] in COMMANDS and (parts[0] == "fleet") == (parts[1] in FLEET_WIDE):
        return parts[1], None if parts[0] == "fleet" else parts[0]
    raise CommandError(f"not a fleet command name: {name!r}")


@dataclass(frozen=True)
class Command:
    """A command a boat accepted: what, its counter (the acknowledgement's id) and, for start, when."""

    cmd: str
    counter: int
    at: float | None = None

    def to_dict(self) -> dict:
        return {"cmd": self.cmd, "id": self.counter, "at": self.at}


# --- the shore's side ---------------------------------------------------------------------------------------------
@dataclass
class Pending:
    """A command the shore keeps repeating until every boat in ``waiting`` acknowledged it."""

    name: str
    counter: int
    data: bytes
    waiting: set[str]
    last_sent: float


@dataclass
class ShoreCommands:
    """Signs commands and repeats them until acknowledged (module docstring).

    ``boats``: the roster's names; ``key``: (key id, Ed25519 private key); ``counter``: the next command counter
    (``core.auth.SenderCounter.next``: strictly increasing across shore restarts).
    """

    fleet_id: str
    boats: tuple[str, ...]
    key: tuple[int, bytes]
    counter: Callable[[], int]
    period: float = 2.0
    pending: list[Pending] = field(default_factory=list)
    acked: dict[str, set[int]] = field(default_factory=dict)

    def issue(self, cmd: str, now: float, boat: str | None = None, at: float | None = None) -> bytes:
        """Sign a new command (``boat`` for pause / resume; ``at`` for start); it is repeated from now on."""
        name = command_name(cmd, boat)
        if boat is not None and boat not in self.boats:
            raise CommandError(f"boat {boat!r} is not in the fleet ({', '.join(self.boats)})")
        request: dict = {"fleet": self.fleet_id}
        if cmd == "start":
            request["at"] = float(now if at is None else at)
        counter = int(self.counter())
        data = sign_command(name, json.dumps(request, sort_keys=True).encode(), private_key=self.key[1],
                            key_id=self.key[0], counter=counter)
        self._retire(cmd, boat)
        self.pending.append(Pending(name, counter, data, set(self.boats) if boat is None else {boat}, now))
        return data

    def _retire(self, cmd: str, boat: str | None) -> None:
        def superseded(p: Pending) -> bool:
            old, old_boat = parse_name(p.name)
            if cmd == "abort":
                return True
            return boat is not None and old_boat == boat and old in ("pause", "resume")

        self.pending = [p for p in self.pending if not superseded(p)]

    def due(self, now: float) -> list[bytes]:
        """The pending commands whose repeat is due (each at most every ``period`` seconds)."""
        out = []
        for p in self.pending:
            if now - p.last_sent >= self.period:
                p.last_sent = now
                out.append(p.data)
        return out

    def ack(self, boat: str, counters: Iterable[int]) -> list[str]:
        """A boat's acknowledgements (the counters it lists); returns the command names it completed."""
        got = self.acked.setdefault(boat, set())
        got.update(int(c) for c in counters)
        done = []
        for p in self.pending:
            if boat in p.waiting and p.counter in got:
                p.waiting.discard(boat)
                done.append(p.name)
        self.pending = [p for p in self.pending if p.waiting]
        return done

    def waiting(self) -> dict[str, list[str]]:
        """Command name -> the boats that have not acknowledged it yet."""
        return {p.name: sorted(p.waiting) for p in self.pending}


# --- a boat's side ------------------------------------------------------------------------------------------------
@dataclass
class Reception:
    """What a boat does with one command message: acknowledge it (``ack``: its counter), obey it (``command``),
    or neither (``reason``: why; "other_boat" for a command addressed to a teammate, which is no refusal)."""

    reason: str
    ack: int | None = None
    command: Command | None = None


GROUPS = {"start": ("start",), "abort": ("abort",), "hold": ("pause", "resume")}  # each its own newest-wins order


class BoatCommands:
    """The commands boat ``boat`` obeys: verified, for this fleet, newest wins (module docstring).

    Newest wins per group: start, abort, and pause/resume together (a stale pause must not undo a newer resume; a
    start must not be refused because a pause was signed after it). ``public_keys``: key id -> the shore's public
    key (empty: every command refused, ``no_keys``); ``state_path``: where the accepted counters are kept across
    restarts (None: in memory only).
    """

    def __init__(self, boat: str, fleet_id: str, public_keys: Mapping[int, bytes],
                 state_path: str | os.PathLike | None = None) -> None:
        self.boat, self.fleet_id = boat, fleet_id
        self.state_path = Path(state_path) if state_path else None
        self.refused = dict.fromkeys(REFUSALS, 0)
        self.applied: list[Command] = []
        self.acks: list[int] = []  # counters acknowledged, newest last
        saved = self._load()
        self.verifiers = {
            group: CommandVerifier(dict(public_keys), {command_name(c, boat) for c in cmds}, saved.get(group, {}))
            for group, cmds in GROUPS.items()
        } if public_keys else {}

    def _load(self) -> dict[str, dict[int, int]]:
        try:
            raw = load_state(self.state_path)["last_accepted"]
            return {g: {int(k): int(v) for k, v in raw[g].items()} for g in GROUPS if g in raw}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return {}  # a damaged state file: the counters restart from the commands heard

    def _save(self) -> None:
        if self.state_path is None or not self.verifiers:
            return
        save_state(self.state_path, {"last_accepted": {g: v.last_accepted for g, v in self.verifiers.items()}})

    def receive(self, data: bytes) -> Reception:
        """One message from the command topic (never raises on junk)."""
        if not self.verifiers:
            self.refused["no_keys"] += 1
            return Reception("no_keys")
        for verifier in self.verifiers.values():
            v = verifier.verify(data)
            if v.reason != "not_allowed":
                break
        else:
            return Reception("other_boat")
        if v.reason == "replay":  # signed by our shore, for us, not newer than what we obeyed: already done or
            self._acked(int(v.counter))  # superseded. Acknowledged (the shore stops repeating it), never obeyed.
            return Reception("replay", ack=v.counter)
        if not v.ok:
            self.refused[v.reason] += 1
            return Reception(v.reason)
        try:
            request = json.loads(v.request)
            fleet, at = request["fleet"], request.get("at")
            at = None if at is None else float(at)
        except (ValueError, KeyError, TypeError):
            self.refused["malformed"] += 1
            return Reception("malformed")
        if fleet != self.fleet_id:
            self.refused["other_fleet"] += 1
            return Reception("other_fleet")
        self._acked(int(v.counter))  # type: ignore[arg-type]
        self._save()
        cmd = Command(parse_name(v.name)[0], int(v.counter), at)  # type: ignore[arg-type]
        self.applied.append(cmd)
        return Reception("accepted", ack=cmd.counter, command=cmd)

    def _acked(self, counter: int) -> None:
        if counter not in self.acks:
            self.acks.append(counter)
            del self.acks[:-16]  # the newest few: the shore stops repeating once it sees its counter here


def start_time(start_at: float | None, command_at: float | None) -> float | None:
    """When a boat starts (UTC epoch seconds, its clock): the earlier of the fleet file's ``start_at`` and a start
    command's ``at``; None while neither is known. A time in the past means: start now."""
    times = [t for t in (start_at, command_at) if t is not None]
    return min(times) if times else None
