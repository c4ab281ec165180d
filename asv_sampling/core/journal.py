"""Crash-safe on-disk journal of one planner's mission: what it sampled and what it heard.

Why: a planner process can be killed (power, SIGKILL, OOM) mid-survey. Restarted with the same journal it must
resume the *same* mission: the same visited list, the same heard cells zeroed, the same decision count and RNG
state, never sampling a cell twice. So every record is one JSON line, flushed and fsync'ed before the planner
acts on it; a torn last line (killed mid-write) is dropped on reopen; a journal of another mission is refused.

Format (JSON lines, append-only):
- line 1, header: ``{"kind": "header", "format": 1, "boat": 0, "seed": 7, "grid_shape": [H, W],
  "theta_hash": "...", ...extra}``; the planner's extra keys: ``greedy``, ``name`` (the boat's), and for a merge of
  the boats' own records (``docs/DEPLOY.md``, "Boat records"): ``fleet_id`` (first 16 hex digits of the SHA-256 of
  the fleet file's bytes; '' when the planner was started without one), ``start_wall`` (UTC epoch seconds on the
  boat's clock when the journal was created, i.e. when the mission started: the start-cell sample follows at once)
  and ``time_scale`` (mission seconds per wall second: 1 on real boats, a rehearsal's simulated clock otherwise).
  Only ``boat``, ``seed``, ``grid_shape`` and ``theta_hash`` must match on resume; a resumed journal keeps its
  first header.
- sample: ``{"kind": "sample", "cell": [r, c], "t": stamp_s, "mission_time": s, "decisions": n,
  "heading": h, "rng": <bit_generator.state after the draws so far>, "gained": belief score collected,
  "value": the boat's measurement current at the sample (null: none), "wall": UTC epoch seconds on the boat's
  clock when the sample was journaled}``. ``t`` is the ROS time of the pose that completed the sample (UTC epoch
  seconds on a real boat, the boat's simulated seconds in a rehearsal), ``mission_time`` = ``t`` minus the start
  sample's ``t``. ``wall`` is absent in journals written before it existed (read as None).
- heard: ``{"kind": "heard", "sender": b, "seq": s, "cells": [[r, c], ...], "obs": [[r, c, v], ...], "msg": B64}``
  (cells: only those new to this boat; obs, optional: every value the message carried, for an adaptive boat's
  posterior; msg, optional: the message itself (wire bytes, base64), so a resumed boat hears it again in place:
  a team model's teammate reports, ``core.mission.BoatMission.resume``)
- value: ``{"kind": "value", "index": i, "value": v}``  (the measurement of sample ``i`` when it arrived after the
  sample itself: the sensor's first reading at or after the pose that completed the sample)
- broadcast: ``{"kind": "broadcast", "seq": s, "t": i}``  (written when own visits message ``s`` is published at
  the broadcast instant of path index ``i``, so a restart knows which visits its teammates may not have had yet;
  records without ``t``, from older journals, mean the instant ``(s + 1) * k``)
- instant: ``{"kind": "instant", "t": i}``  (an adaptive boat synced its posterior after the messages of the
  broadcast instant at path index ``i``; ``core.adaptive``)

``JournalState.events`` keeps the order of samples, values, heard messages and instants: a resumed adaptive boat
replays its posterior from them exactly as it was built.
"""

from __future__ import annotations

import base64
import json
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from asv_sampling.core.comms import VisitMessage, decode_visits, encode_visits
from asv_sampling.core.grid import Cell, Grid

FORMAT = 1
_MATCH_KEYS = ("boat", "seed", "grid_shape", "theta_hash")


class JournalError(ValueError):
    """The journal file is unreadable, corrupt or belongs to another mission; the message names file and field."""


@dataclass(frozen=True)
class SampleRecord:
    cell: Cell
    t: float  # absolute time stamp (ROS time, seconds) of the pose that completed the sample
    mission_time: float  # seconds since the start-cell sample
    decisions: int  # policy decisions (act() calls) made before this record
    heading: int
    rng: dict[str, Any] | None  # numpy bit_generator.state at this point (None: not recorded)
    gained: float | None = None  # belief score collected (0 if heard or visited before); None: not recorded
    value: float | None = None  # the measured value current at the sample (None: no sensor)
    wall: float | None = None  # UTC epoch seconds (boat clock) when journaled; None: older journal


@dataclass
class JournalState:
    """Everything a restarted planner needs, as replayed from disk."""

    header: dict[str, Any]
    samples: list[SampleRecord] = field(default_factory=list)
    heard: list[Cell] = field(default_factory=list)  # in the order first heard
    heard_msgs: set[tuple[int, int]] = field(default_factory=set)  # (sender, seq)
    broadcasts: int = 0  # own visit messages published (their seqs are 0 .. broadcasts - 1)
    broadcast_t: int | None = None  # path index of the last broadcast instant (None: not recorded)
    # in order: ("sample", i, value at the time), ("value", i, v), ("heard", [(r, c, v), ...], message bytes or
    # None), ("instant", t)
    events: list[tuple] = field(default_factory=list)

    def last_broadcast_t(self, comm_period: int) -> int:
        """Path index of the last broadcast instant used (0 when none)."""
        if self.broadcasts == 0:
            return 0
        if self.broadcast_t is not None:
            return self.broadcast_t
        return self.broadcasts * max(int(comm_period), 0)  # older journals: message s went out at (s + 1) * k

    @property
    def visited(self) -> list[Cell]:
        return [s.cell for s in self.samples]


class Journal:
    """Append-only writer; open with :meth:`open` (creates, or resumes and validates)."""

    def __init__(self, path: Path, fh: Any) -> None:
        self.path = path
        self._fh = fh

    @classmethod
    def open(cls, path: str | os.PathLike, header: dict[str, Any]) -> tuple[Journal, JournalState]:
        """Create ``path`` with ``header`` or resume it; raises JournalError if it is another mission's.

        ``header`` must hold ``boat``, ``seed``, ``grid_shape``, ``theta_hash`` (those must match on resume);
        other keys are stored but not compared.
        """
        p = Path(path)
        missing = [k for k in _MATCH_KEYS if k not in header]
        if missing:
            raise JournalError(f"{p}: journal header lacks {missing}")
        head = {"kind": "header", "format": FORMAT, **_jsonable(header)}
        state, good_len = read_journal(p) if p.exists() else (None, 0)
        if state is not None:
            for k in _MATCH_KEYS:
                if state.header.get(k) != head[k]:
                    raise JournalError(
                        f"{p}: journal belongs to a different mission: {k} is {state.header.get(k)!r} in the "
                        f"journal but {head[k]!r} now (delete the file or choose another journal_path)"
                    )
            fh = open(p, "r+b")  # kept open for the mission
            fh.truncate(good_len)  # drop a torn last line so the next record starts on a fresh line
            fh.seek(good_len)
            j = cls(p, fh)
            j._sync_dir()
            return j, state
        p.parent.mkdir(parents=True, exist_ok=True)
        fh = open(p, "wb")
        j = cls(p, fh)
        j._write(head)
        j._sync_dir()
        return j, JournalState(header=head)

    def record_sample(
        self,
        cell: Cell,
        t: float,
        mission_time: float,
        decisions: int,
        heading: int = 0,
        rng: dict[str, Any] | None = None,
        gained: float | None = None,
        value: float | None = None,
        wall: float | None = None,
    ) -> None:
        record = {
            "kind": "sample",
            "cell": [int(cell[0]), int(cell[1])],
            "t": float(t),
            "mission_time": float(mission_time),
            "decisions": int(decisions),
            "heading": int(heading),
            "rng": _jsonable(rng),
            "gained": None if gained is None else float(gained),
            "value": None if value is None else float(value),
        }
        if wall is not None:
            record["wall"] = float(wall)
        self._write(record)

    def record_value(self, index: int, value: float) -> None:
        self._write({"kind": "value", "index": int(index), "value": float(value)})

    def record_heard(self, sender: int, seq: int, cells: list[Cell], obs: list | None = None,
                     msg: bytes | None = None) -> None:
        rec: dict[str, Any] = {
            "kind": "heard", "sender": int(sender), "seq": int(seq), "cells": [[int(r), int(c)] for r, c in cells]}
        if obs:
            rec["obs"] = [[int(r), int(c), float(v)] for r, c, v in obs]
        if msg is not None:
            rec["msg"] = base64.b64encode(msg).decode("ascii")
        self._write(rec)

    def record_instant(self, t: int) -> None:
        self._write({"kind": "instant", "t": int(t)})

    def record_broadcast(self, seq: int, t: int) -> None:
        self._write({"kind": "broadcast", "seq": int(seq), "t": int(t)})

    def close(self) -> None:
        if self._fh is not None and not self._fh.closed:
            self._fh.close()

    def _write(self, record: dict[str, Any]) -> None:
        line = json.dumps(record, separators=(",", ":")) + "\n"
        self._fh.write(line.encode())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def _sync_dir(self) -> None:
        """fsync the directory so a just-created journal survives a crash too."""
        fsync_dir(self.path.parent)


def fsync_dir(path: Path) -> None:
    """fsync a directory: a file just created or renamed in it survives a power cut (best effort)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def read_journal(path: str | os.PathLike) -> tuple[JournalState | None, int]:
    """Replay a journal: (state, byte length of its complete records). A torn last line is ignored.

    State is None when not even the header was committed (a crash while creating it): start afresh.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise JournalError(f"{p}: cannot read journal: {exc.strerror}") from None
    lines = raw.split(b"\n")
    # A record is committed only with its newline (written and fsync'ed in one piece before the planner acts),
    # so whatever follows the last newline is a torn write and is dropped.
    complete, good_len = lines[:-1], len(raw) - len(lines[-1])
    state: JournalState | None = None
    heard_set: set[Cell] = set()
    for n, line in enumerate(complete, start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except ValueError:
            raise JournalError(f"{p}: line {n} is not valid JSON (journal corrupt)") from None
        if not isinstance(rec, dict) or "kind" not in rec:
            raise JournalError(f"{p}: line {n} is not a journal record: {line[:80]!r}")
        kind = rec["kind"]
        if state is None:
            if kind != "header":
                raise JournalError(f"{p}: line 1 must be the header, got kind {kind!r}")
            if rec.get("format") != FORMAT:
                raise JournalError(f"{p}: header format is {rec.get('format')!r}, this code reads {FORMAT}")
            state = JournalState(header=rec)
            continue
        try:
            if kind == "sample":
                heading = _whole(rec.get("heading", 0), "heading")
                if not 0 <= heading < 8:
                    raise ValueError(f"heading {heading} is not in 0..7")
                if rec.get("rng") is not None and not isinstance(rec["rng"], dict):
                    raise TypeError(f"rng must be a bit generator state (a mapping), got {str(rec['rng'])[:40]}")
                state.samples.append(
                    SampleRecord(
                        cell=_cell(rec["cell"]),
                        t=float(rec["t"]),
                        mission_time=float(rec["mission_time"]),
                        decisions=_whole(rec["decisions"], "decisions"),
                        heading=heading,
                        rng=rec.get("rng"),
                        gained=None if rec.get("gained") is None else float(rec["gained"]),
                        value=None if rec.get("value") is None else float(rec["value"]),
                        wall=None if rec.get("wall") is None else float(rec["wall"]),
                    )
                )
                state.events.append(("sample", len(state.samples) - 1, state.samples[-1].value))
            elif kind == "broadcast":
                if int(rec["seq"]) + 1 >= state.broadcasts:
                    state.broadcasts = int(rec["seq"]) + 1
                    state.broadcast_t = int(rec["t"]) if rec.get("t") is not None else None
            elif kind == "value":
                i = _whole(rec["index"], "index")
                if not 0 <= i < len(state.samples):
                    raise ValueError(f"index {i} names no sample (the journal holds {len(state.samples)})")
                state.samples[i] = replace(state.samples[i], value=float(rec["value"]))
                state.events.append(("value", i, float(rec["value"])))
            elif kind == "heard":
                state.heard_msgs.add((int(rec["sender"]), int(rec["seq"])))
                for pair in rec["cells"]:
                    cell = _cell(pair)
                    if cell not in heard_set:
                        heard_set.add(cell)
                        state.heard.append(cell)
                obs = [(int(r), int(c), float(v)) for r, c, v in rec.get("obs") or ()]
                msg = base64.b64decode(rec["msg"], validate=True) if rec.get("msg") is not None else None
                if obs or msg is not None:
                    state.events.append(("heard", obs, msg))
            elif kind == "instant":
                state.events.append(("instant", int(rec["t"])))
            else:
                raise JournalError(f"{p}: line {n} has unknown kind {kind!r}")
        except JournalError:
            raise
        except (KeyError, TypeError, ValueError, OverflowError) as exc:  # base64's binascii.Error is a ValueError
            raise JournalError(f"{p}: line {n} ({kind}) is malformed: {str(exc)[:160]!r}") from None
    if state is None and good_len > 0:
        raise JournalError(f"{p}: journal has no header line")
    if state is not None and state.samples and state.samples[-1].rng is not None:
        _check_rng_state(p, state.samples[-1].rng)  # the one a resume restores
    return state, good_len


def _whole(value: Any, name: str) -> int:
    """A JSON integer (bools and floats refused: a journal writes exact integers)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must be an integer, got {str(value)[:40]}")
    return value


def _cell(value: Any) -> Cell:
    r, c = value
    return (_whole(r, "cell row"), _whole(c, "cell col"))


_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")


def _check_rng_state(p: Path, state: Any) -> None:
    """A numpy bit generator accepts ``state``: a resume must not fail half-way on a damaged RNG record."""
    import numpy as np

    name = state.get("bit_generator") if isinstance(state, dict) else None
    if name not in _BIT_GENERATORS:
        raise JournalError(f"{p}: the last sample's rng is not a numpy bit generator state ({str(name)[:40]!r})")
    try:
        getattr(np.random, name)().state = state
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise JournalError(f"{p}: the last sample's rng state is malformed ({str(exc)[:120]})") from None


def _jsonable(obj: Any) -> Any:
    """Plain JSON types (numpy ints/arrays and tuples converted) so records round-trip exactly."""
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _jsonable(obj.tolist())
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return float(obj)
    return obj


def journal_events(state: JournalState, grid: Grid | None = None) -> list[tuple]:
    """A journal's events in order, as ``BoatMission.resume`` and ``AdaptiveBrain.replay`` take them:
    ``("step", cell, heading)`` a sample, ``("own", (r, c, v))`` its measurement, ``("message", msg, cells)`` a
    teammate's message (cells: its navigable ones in ``grid``) or, from journals without the message,
    ``("heard", obs)`` its values, ``("instant",)`` a broadcast instant."""
    out: list[tuple] = []
    for ev in state.events:
        if ev[0] == "sample":
            rec = state.samples[ev[1]]
            out.append(("step", rec.cell, rec.heading))
        if ev[0] in ("sample", "value") and ev[2] is not None:
            r, c = state.samples[ev[1]].cell
            out.append(("own", (r, c, float(ev[2]))))
        elif ev[0] == "heard" and len(ev) > 2 and ev[2] is not None:
            msg = decode_visits(ev[2])
            cells = [c for c in msg.cells if grid is None or grid.is_navigable(c)]
            out.append(("message", msg, np.array(cells, dtype=np.int64).reshape(-1, 2)))
        elif ev[0] == "heard":
            out.append(("heard", ev[1]))
        elif ev[0] == "instant":
            out.append(("instant",))
    return out


def message_bytes(msg: VisitMessage) -> bytes:
    """A decoded message on the wire again (what the journal keeps of a heard message)."""
    extra: dict[str, Any] = {}
    if msg.values:
        extra = {"values": msg.values, "value_exponent": msg.value_exponent if msg.value_exponent is not None else -10}
    return encode_visits(msg.sender, msg.seq, msg.cells, position=msg.position, target=msg.target, step=msg.step,
                         heading=msg.heading, decisions=msg.decisions, intents=msg.intents, down=msg.down, **extra)
