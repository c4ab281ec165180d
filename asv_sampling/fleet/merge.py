"""The boats' own records -> one mission report (``fleet_report``'s logic; docs/REPORTS.md).

Why from the boats' records and not from what the shore heard: the shore comes and goes, and a boat keeps every
sample in its crash-safe journal (``core/journal.py``) before it acts on it. Each boat's folder (``fleet_mission
--boat N --out DIR``; docs/DEPLOY.md "Boat records") holds ``journal/<boat>.journal`` and may hold
``status.jsonl``, ``report_boat.json``, ``bag/``, ``params/``, ``logs/``, ``fleet.json``; a whole
``fleet_mission --out DIR`` (one computer) holds every boat's journal in one ``journal/``.

What is read from where:
- samples (cell, ``mission_time`` -> ``sampled_at``, value, ``wall``), decisions: the journal, the authority (a
  torn last line after a crash is dropped; a resumed journal is one continuous path);
- state, reason, decisions cut short: the last line of ``status.jsonl`` when present, else ``report_boat.json``,
  else the journal (done when it holds the horizon's samples); a mission the boat recorder ended otherwise
  (``report_boat.json``'s ``end_reason``: aborted, time_limit, interrupted) is in that state;
- radio counters: ``report_boat.json``'s ``radio`` (the boat's fleet link counters) when present, else
  ``radio.json`` (the same counters, rewritten during the mission: a boat killed before its summary), else the
  journal's own broadcasts (bytes and deliveries unknown: 0);
- bags: ``bag/`` or ``bag/<k>/``, referenced with their messages per topic (not copied);
- the field, roster, seed, gamma, horizon, truth: the fleet description (``--config`` or the folders' fleet.json).

A shore station's folder (``shore_report.json``, no journal) is skipped with a note: the shore heard only part.

Refused with a :class:`MergeError` naming file, field and value: a folder without a journal, a corrupt journal,
two records of one boat, records of different fleets (fleet_id, seed, grid shape, time scale, or a boat name not
the roster's). A roster boat without records is reported as ``missing``, never dropped silently.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.journal import JournalError, JournalState, read_journal
from .bag import bag_message_counts
from .model import FleetConfig, FleetConfigError

JOURNAL_GLOB = "journal/*.journal"
SHORE_REPORT = "shore_report.json"  # what marks a shore station's folder (fleet_mission --shore): not read


class MergeError(ValueError):
    """Records that cannot be merged into one report; the message names the file, field and value."""


@dataclass
class BoatRecords:
    """One boat's records as found in its folder."""

    folder: Path
    journal: Path
    state: JournalState
    status: dict[str, Any] | None = None  # the last planner status of status.jsonl (None: no such file)
    summary: dict[str, Any] | None = None  # report_boat.json (None: none)
    radio: dict[str, Any] | None = None  # the fleet link counters: report_boat.json's, else radio.json's

    @property
    def index(self) -> int:
        return int(self.state.header["boat"])

    @property
    def name(self) -> str:
        return str(self.state.header.get("name", f"boat{self.index}"))

    def bags(self) -> list[str]:
        """The folder's bags: ``bag/`` (one bring-up, or a one-computer ``fleet_mission``) or ``bag/<k>/`` (one
        per bring-up of the boat)."""
        bag = self.folder / "bag"
        if not bag.is_dir():
            return []
        if (bag / "metadata.yaml").exists() or any(bag.glob("*.mcap")) or any(bag.glob("*.db3")):
            return [str(bag)]
        return [str(p) for p in sorted(bag.iterdir(), key=lambda p: (len(p.name), p.name)) if p.is_dir()]


# --- reading ---------------------------------------------------------------------------------------------------
def read_records(folders: Sequence[str | Path], log: Callable[[str], None] = print) -> list[BoatRecords]:
    """Every boat's records in ``folders``, in boat-index order; MergeError for a missing or corrupt journal or
    a boat given twice."""
    out: dict[int, BoatRecords] = {}
    seen: dict[Path, Path] = {}
    for f in folders:
        folder = Path(f)
        if not folder.is_dir():
            raise MergeError(f"{folder}: not a folder of boat records (expected {folder}/journal/<boat>.journal)")
        journals = sorted(folder.glob(JOURNAL_GLOB))
        if not journals and (folder / SHORE_REPORT).exists():
            log(f"{folder}: a shore station's records ({SHORE_REPORT}): not needed, the boats' journals are the "
                "record; skipped")
            continue
        if not journals:
            raise MergeError(f"{folder}: no journal: expected {folder}/journal/<boat>.journal (the planner's records "
                             "of that boat's samples)")
        for path in journals:
            real = path.resolve()
            if real in seen:
                raise MergeError(f"{path}: given twice (also as {seen[real]})")
            seen[real] = path
            rec = _read_one(folder, path, len(journals) == 1, log)
            if rec.index in out:
                raise MergeError(f"{path}: field 'boat': boat index {rec.index} ({rec.name}) already comes from "
                                 f"{out[rec.index].journal}: one boat's records twice?")
            out[rec.index] = rec
    if not out:
        raise MergeError(f"no boat's records among {[str(f) for f in folders]}: give the boats' folders "
                         "(each with journal/<boat>.journal)")
    return [out[i] for i in sorted(out)]


def _read_one(folder: Path, path: Path, alone: bool, log: Callable[[str], None]) -> BoatRecords:
    """One journal; the folder's status.jsonl and report_boat.json only when it is the folder's one boat."""
    try:
        state, _ = read_journal(path)
    except JournalError as exc:
        raise MergeError(str(exc)) from None
    if state is None:
        raise MergeError(f"{path}: the journal is empty (its header was never committed: the planner stopped as it "
                         "created it, before the boat's first sample)")
    boat = state.header.get("boat")
    if isinstance(boat, bool) or not isinstance(boat, int) or boat < 0:
        raise MergeError(f"{path}: header field 'boat' must be a boat index (0, 1, ...), got {boat!r}")
    status = _last_status(folder / "status.jsonl", log) if alone else None
    summary = _json_object(folder / "report_boat.json", log) if alone else None
    radio = (summary or {}).get("radio")
    if not isinstance(radio, dict):
        radio = _json_object(folder / "radio.json", log) if alone else None
    return BoatRecords(folder, path, state, status, summary, radio)


def _last_status(path: Path, log: Callable[[str], None]) -> dict[str, Any] | None:
    """The last planner status in status.jsonl (``{"wall": s, "status": {...}}`` per line); a torn last line is
    skipped, an unreadable file is a warning (the journal has the samples)."""
    if not path.exists():
        return None
    try:
        lines = path.read_bytes().split(b"\n")
    except OSError as exc:
        log(f"warning: {path}: not read ({exc.strerror}); state from the journal")
        return None
    for n in range(len(lines) - 1, -1, -1):
        if not lines[n].strip():
            continue
        try:
            rec = json.loads(lines[n])
        except ValueError:
            if n == len(lines) - 1:  # no newline yet: a write cut short
                continue
            log(f"warning: {path}: line {n + 1} is not JSON; state from the journal")
            return None
        status = rec.get("status") if isinstance(rec, dict) else None
        if not isinstance(status, dict):
            log(f"warning: {path}: line {n + 1} has no 'status' mapping; state from the journal")
            return None
        return status
    return None


def _json_object(path: Path, log: Callable[[str], None]) -> dict[str, Any] | None:
    """report_boat.json or radio.json (optional: the journal has the samples); unreadable is a warning."""
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        log(f"warning: {path}: not read ({exc}); not used")
        return None
    return doc if isinstance(doc, dict) else None


def fleet_description(folders: Sequence[str | Path], config: str | Path | None) -> tuple[FleetConfig, str]:
    """The fleet the records belong to and its identity ('' unknown): ``config`` (the fleet file every boat
    carries) or the folders' fleet.json (the fleet as resolved by the bring-up, with the fleet file's
    ``fleet_id``); fleet.json files that disagree are a mixed fleet."""
    from .loading import fleet_from_dict, load_fleet

    if config is not None:
        return load_fleet(config), fleet_id_of(config)
    found = [(Path(f) / "fleet.json") for f in folders if (Path(f) / "fleet.json").exists()]
    if not found:
        raise MergeError("no fleet description: none of the folders holds fleet.json; pass --config FLEET.yaml "
                         "(the fleet file the boats carry)")
    docs = []
    for p in found:
        try:
            doc = json.loads(p.read_text())
        except (OSError, ValueError) as exc:
            raise MergeError(f"{p}: not a fleet description ({exc})") from None
        if not isinstance(doc, dict):
            raise MergeError(f"{p}: not a fleet description (a JSON object), got {type(doc).__name__}")
        docs.append(doc)
    for p, doc in zip(found[1:], docs[1:], strict=True):
        for key in ("fleet_id", "field", "seed", "gamma", "horizon", "geo_origin", "truth"):
            if doc.get(key) != docs[0].get(key):
                raise MergeError(f"{p}: field {key!r} is {doc.get(key)!r} but {docs[0].get(key)!r} in {found[0]}: "
                                 "records of different fleets")
        if _roster(doc) != _roster(docs[0]):
            raise MergeError(f"{p}: field 'boats' (the roster) is {_roster(doc)} but {_roster(docs[0])} in "
                             f"{found[0]}: records of different fleets")
    fleet_id = str(docs[0].get("fleet_id") or "")  # the fleet file's identity, not a fleet file field
    # only what a report reads: the radio, autopilot and bring-up sections are not re-validated on this computer
    doc = {k: v for k, v in docs[0].items() if k in _REPORT_KEYS}
    doc["boats"] = [{k: v for k, v in b.items() if k in ("name", "start")} for b in doc.get("boats", [])
                    if isinstance(b, dict)]
    try:
        return fleet_from_dict(doc, src=str(found[0]), src_dir=found[0].parent), fleet_id
    except FleetConfigError as exc:
        raise MergeError(f"{exc} (pass --config FLEET.yaml if the fleet was resolved on another computer)") from None


_REPORT_KEYS = ("field", "field_options", "geo_origin", "horizon", "seed", "gamma", "comms", "planner", "truth",
                "boats")


def _roster(doc: dict[str, Any]) -> list[Any]:
    return [b.get("name") if isinstance(b, dict) else b for b in doc.get("boats", [])]


def fleet_id_of(path: str | Path) -> str:
    """A fleet file's identity as the boats journal it (``fleet_id``): the first 16 hex digits of the SHA-256 of
    its bytes."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def check_one_fleet(records: Sequence[BoatRecords], fleet: FleetConfig, grid: Any, fleet_id: str = "") -> None:
    """Every journal is of this fleet (``fleet_id``: its identity, '' unknown) and of one mission: fleet_id, seed,
    grid shape, time scale, roster, and every journaled cell a navigable cell of the fleet's field."""
    grid_shape = tuple(grid.shape)
    first: dict[str, tuple[Any, Path]] = {}
    for r in records:  # one mission: the journals agree with each other (older journals lack some fields)
        for key in ("fleet_id", "seed", "grid_shape", "time_scale"):
            value = r.state.header.get(key)
            if value is None or value == "":  # '': a planner started without a fleet file
                continue
            if key in first and value != first[key][0]:
                raise MergeError(f"{r.journal}: header field {key!r} is {value!r} but {first[key][0]!r} in "
                                 f"{first[key][1]}: records of different fleets")
            first.setdefault(key, (value, r.journal))
    roster = [b.name for b in fleet.boats]
    for r in records:  # ... and with the fleet description
        h, path = r.state.header, r.journal
        if fleet_id and h.get("fleet_id") and h["fleet_id"] != fleet_id:
            raise MergeError(f"{path}: header field 'fleet_id' is {h['fleet_id']!r} but the fleet file "
                             f"({fleet.source}) is {fleet_id!r}: records of another fleet file (or an edited one)")
        if h.get("seed") != fleet.seed:
            raise MergeError(f"{path}: header field 'seed' is {h.get('seed')!r} but the fleet's seed is "
                             f"{fleet.seed} ({fleet.source}): records of another mission")
        if list(h.get("grid_shape", [])) != list(grid_shape):
            raise MergeError(f"{path}: header field 'grid_shape' is {h.get('grid_shape')!r} but the fleet's field "
                             f"{fleet.field} is {list(grid_shape)}: records of another map")
        if r.index >= len(roster) or roster[r.index] != r.name:
            have = roster[r.index] if r.index < len(roster) else "no boat"
            raise MergeError(f"{path}: header fields 'boat', 'name' are {r.index}, {r.name!r} but the fleet's roster "
                             f"({fleet.source}) has {have!r} at index {r.index}: {roster}")
        for k, s in enumerate(r.state.samples):
            if not (grid.in_bounds(s.cell) and grid.is_navigable(s.cell)):
                raise MergeError(f"{path}: sample {k} field 'cell' {list(s.cell)} is not a navigable cell of the "
                                 f"fleet's field {fleet.field}: records of another map")


# --- the credit clock ----------------------------------------------------------------------------------------------
def credit_clock(records: Sequence[BoatRecords]) -> tuple[dict[int, list[float]], str, float | None]:
    """Per boat index, each sample's mission seconds since the fleet's common start, the clock used, and the
    start (UTC epoch seconds) where wall times were journaled.

    ``wall`` when every sample carries it (the boats' own UTC clocks, times ``time_scale`` for a rehearsal's sped-up
    mission): the fleet's start is the earliest boat's ``start_wall``. Else ``ros_time``: the samples' ``t``, one
    clock when the boats shared it (``fleet_mission``'s /clock, or real boats' system clocks); the start is the
    earliest start-cell sample."""
    with_samples = [r for r in records if r.state.samples]
    if not with_samples:
        return {r.index: [] for r in records}, "none", None
    if all(s.wall is not None for r in with_samples for s in r.state.samples):
        starts = [_start_wall(r) for r in with_samples]
        t0 = min(starts)
        times = {r.index: [(float(s.wall) - t0) * _scale(r) for s in r.state.samples] for r in with_samples}
        clock, start = "wall", t0
    else:
        t0 = min(r.state.samples[0].t for r in with_samples)
        times = {r.index: [s.t - t0 for s in r.state.samples] for r in with_samples}
        clock, start = "ros_time", None
    for r in with_samples:
        ts = times[r.index]
        for k in range(1, len(ts)):
            if ts[k] < ts[k - 1]:
                field = "wall" if clock == "wall" else "t"
                raise MergeError(f"{r.journal}: sample {k} field {field!r} goes back in time "
                                 f"({getattr(r.state.samples[k - 1], field)!r} then "
                                 f"{getattr(r.state.samples[k], field)!r}): the boat's clock was stepped")
    return {r.index: times.get(r.index, []) for r in records}, clock, start


def _start_wall(r: BoatRecords) -> float:
    v = r.state.header.get("start_wall")
    first = float(r.state.samples[0].wall)
    return float(v) if isinstance(v, int | float) and math.isfinite(v) and v <= first else first


def _scale(r: BoatRecords) -> float:
    v = r.state.header.get("time_scale", 1.0)
    return float(v) if isinstance(v, int | float) and math.isfinite(v) and v > 0 else 1.0


# --- the report ------------------------------------------------------------------------------------------------
def boat_entry(r: BoatRecords, fleet: FleetConfig, times: list[float]) -> dict[str, Any]:
    """What :func:`~.report.build_report` takes for one boat, from its records."""
    samples = r.state.samples
    st = r.status or r.summary or {}
    done = len(samples) >= fleet.horizon + 1
    state = st.get("state") or ("done" if done else "stopped")
    reason = st.get("reason") or ("horizon reached" if done else
                                  f"the journal ends after {max(0, len(samples) - 1)} of {fleet.horizon} steps")
    ended = (r.summary or {}).get("end_reason")
    if state not in ("done", "failed") and ended in RECORDER_ENDS:  # the recorder ended it (a held planner: paused)
        state, reason = ended, f"{RECORDER_ENDS[ended]} after {max(0, len(samples) - 1)} of {fleet.horizon} steps"
    return {
        "name": r.name,
        "state": state,
        "reason": reason,
        "failed": state == "failed",
        "visited": [list(s.cell) for s in samples],
        "sampled_at": [s.mission_time for s in samples],
        "fleet_time": times,
        "values": [s.value for s in samples],
        "decisions": int(st.get("decisions", samples[-1].decisions if samples else 0) or 0),
        "decisions_cut": int(st.get("decisions_cut", 0) or 0),
    }


RECORDER_ENDS = {"aborted": "aborted by the shore", "time_limit": "time limit reached",
                 "interrupted": "the boat's bring-up was interrupted"}  # report_boat.json end_reason -> why


def radio_counters(records: Sequence[BoatRecords]) -> dict[str, Any]:
    """The comms dict :func:`~.report.build_report` takes: the boat's fleet link counters (``core/fleet_link``
    names; repeats included) where it wrote them, else its journaled broadcasts (own visit messages published;
    bytes and deliveries unknown: 0). Deliveries (``received_messages``, as the comms emulator counts them): the
    teammates' messages that got through (``passed`` + ``duplicate``: not its own echoes, not out of the
    rehearsal's range), or ``heard_messages`` where those are not split."""
    boats, totals = {}, {"sent_messages": 0, "sent_bytes": 0, "received_messages": 0}
    for r in records:
        radio = r.radio or {}
        heard = _count(radio.get("heard_messages"), 0)
        if isinstance(radio.get("passed"), int):
            heard = _count(radio.get("passed"), 0) + _count(radio.get("duplicate"), 0)
        c = {"sent_messages": _count(radio.get("sent_messages"), r.state.broadcasts),
             "sent_bytes": _count(radio.get("sent_bytes"), 0),
             "received_messages": heard}
        boats[r.name] = c
        for k in totals:
            totals[k] += c[k]
    return {"boats": boats, "totals": totals}


def _count(v: Any, default: int) -> int:
    return int(v) if isinstance(v, int) and not isinstance(v, bool) and v >= 0 else default


def merge_report(fleet: FleetConfig, grid: Any, records: Sequence[BoatRecords], *, clock_tolerance: float,
                 extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """report.json content from the boats' records (the roster's boats without records: ``missing``).

    ``clock_tolerance``: seconds of the boats' clocks (their offsets); on the ``wall`` clock of a sped-up
    rehearsal that is ``time_scale`` times as many mission seconds."""
    from .model import truth_seed
    from .placement import load_truth
    from .processes import fleet_method
    from .report import build_report

    by_index = {r.index: r for r in records}
    times, clock, start_wall = credit_clock(records)
    scale = _scale(next((r for r in records if r.state.samples), records[0])) if clock == "wall" else 1.0
    # a folder's bags once (a one-computer fleet_mission folder: one bag of every boat)
    folder_bags = {r.folder: [{"path": b, "messages": bag_message_counts(b)} for b in r.bags()] for r in records}
    boats, missing, failures, unfinished = [], [], {}, []
    for i, b in enumerate(fleet.boats):
        r = by_index.get(i)
        if r is None:
            missing.append(b.name)
            failures[b.name] = "missing: no records of this boat were given"
            boats.append({"name": b.name, "state": "missing", "reason": "no records given", "missing": True,
                          "visited": [], "sampled_at": []})
            continue
        entry = boat_entry(r, fleet, times[i])
        boats.append(entry)
        if entry["state"] != "done":
            unfinished.append(b.name)
            failures[b.name] = f"{entry['state']}: {entry['reason']}"
        elif not entry["visited"]:
            unfinished.append(b.name)
            failures[b.name] = "never sampled its start cell"
    complete = not missing and not unfinished
    why = ([f"missing: {', '.join(missing)}"] if missing else []) + (
        [f"not finished: {', '.join(unfinished)}"] if unfinished else [])
    truth = load_truth(fleet, grid)
    truth_info = None
    if truth is not None:
        truth_info = {"field": fleet.truth.field, "noise_std": fleet.truth.noise_std, "seed": truth_seed(fleet)}
    ids = sorted({str(r.state.header.get("fleet_id")) for r in records if r.state.header.get("fleet_id")})
    fixed = {
        "complete": complete,
        "end_reason": "all boats finished" if complete else "; ".join(why),
        "failures": failures,
        "missing": missing,
        "interrupted": False,
        "method": fleet_method(fleet),
        "seed": fleet.seed,
        "horizon": fleet.horizon,
        "starts": [bt["visited"][0] if bt["visited"] else (list(b.start) if b.start is not None else None)
                   for bt, b in zip(boats, fleet.boats, strict=True)],
        "comm_range": fleet.comms.comm_range,
        "comm_range_m": fleet.comms.comm_range_m,
        "comm_period": fleet.comms.comm_period,
        "field": fleet.field,
        "mission_time_s": max((t[-1] for t in times.values() if t), default=0.0),
        "fleet_id": ids[0] if ids else None,
        "fleet_start_utc": _utc(start_wall),
        "records": {r.name: {"folder": str(r.folder), "journal": str(r.journal), "status": r.status is not None,
                             "report_boat": r.summary is not None, "radio": r.radio is not None,
                             "bags": folder_bags[r.folder]} for r in records},
        "bag_messages": _sum_counts(b["messages"] for bs in folder_bags.values() for b in bs),
    }
    report = build_report(grid, fleet.gamma, boats, radio_counters(records), {**fixed, **dict(extra or {})},
                          truth=truth, truth_info=truth_info, clock_tolerance=clock_tolerance * scale, clock=clock)
    report["credit"].update(clock_tolerance_clock_s=float(clock_tolerance), time_scale=scale)
    return report


def _sum_counts(counts: Iterable[dict[str, int] | None]) -> dict[str, int]:
    """Messages per topic over the boats' bags (``fleet_mission``'s ``bag_messages``); unreadable bags add none."""
    out: dict[str, int] = {}
    for c in counts:
        for topic, n in (c or {}).items():
            out[topic] = out.get(topic, 0) + n
    return dict(sorted(out.items()))


def _utc(epoch: float | None) -> str | None:
    if epoch is None:
        return None
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(epoch)) + f".{int(epoch % 1 * 1000):03d}Z"
