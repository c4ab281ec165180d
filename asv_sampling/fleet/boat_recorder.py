"""A boat's own bring-up and records: when its nodes are configured, started, held and stopped, and what it keeps.

Why one implementation: ``fleet_mission --boat N`` and ``ros2 launch asv_sampling boat.launch.py`` run the same
``boat_recorder`` node (``nodes/boat_recorder.py``), which drives :class:`BoatSequence` (the decisions: no ROS)
and writes :class:`BoatRecords` (docs/DEPLOY.md, "Boat records").

The sequence, on the boat's own clock (UTC; a rehearsal may offset it):

- *bring-up*: every lifecycle node (the planner, the MAVLink bridge, a rehearsal's sim_clock) is configured at once;
  *ready* when they are all configured and the planner holds its map (from the fleet file: no shore needed).
- *waiting*: until the start time, the earlier of the fleet file's ``start_at`` and a shore start command's time
  (``core.fleet_commands.start_time``); a boat that was already under way (its journal holds samples: a reboot)
  starts again at once, held if it was held.
- *running*: every lifecycle node active. A shore ``pause`` deactivates the planner and the bridge (the boat holds
  where it is, its clock and radio run on), ``resume`` activates them again; ``abort`` deactivates them for good.
- the end: the planner says done or failed, an abort, or ``time_limit`` wall seconds after the start; the boat
  keeps its radio up for ``linger`` seconds (teammates that missed its last broadcast get its repeats), then the
  recorder writes ``report_boat.json`` and exits: 0 when its mission is done, 1 otherwise.

Held and aborted states survive a restart (``phase.json`` in the boat's folder), since the shore's commands are
not obeyed twice.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.fleet_commands import start_time
from ..core.journal import fsync_dir

WAITING_LOG_PERIOD = 15.0  # wall seconds between "still waiting for ..." lines
ENDED = ("done", "failed", "aborted", "time_limit")


@dataclass
class BoatSequence:
    """The decisions of a boat's bring-up (module docstring). ``lifecycle``: fully-qualified node names in
    activation order (the planner after what moves the boat, sim_clock last, so time starts with everything
    active); ``held``: those a pause deactivates."""

    lifecycle: tuple[str, ...]
    held: tuple[str, ...]
    start_at: float | None
    time_limit: float
    linger: float
    phase: str = "bringup"
    state: dict[str, str] = field(default_factory=dict)  # node -> unconfigured | inactive | active (as last known)
    planner: dict[str, Any] = field(default_factory=dict)  # the planner's latest status
    command_at: float | None = None
    paused: bool = False
    aborted: bool = False
    started_wall: float | None = None
    ended_wall: float | None = None
    end_reason: str = ""
    resumed: bool = False

    # --- inputs ------------------------------------------------------------------------------------------
    def command(self, cmd: str, at: float | None, now: float) -> None:
        """A verified shore command (the radio node's ``fleet_command``)."""
        if cmd == "start":
            self.command_at = now if at is None else at
        elif cmd == "pause":
            self.paused = True
        elif cmd == "resume":
            self.paused = False
        elif cmd == "abort":
            self.aborted = True

    def start_time(self) -> float | None:
        return start_time(self.start_at, self.command_at)

    @property
    def ready(self) -> bool:
        """Every lifecycle node configured and the planner holding its map."""
        return (all(self.state.get(n) in ("inactive", "active") for n in self.lifecycle)
                and int(self.planner.get("map_version", -1)) >= 0)

    # --- the decisions -----------------------------------------------------------------------------------
    def wanted(self) -> dict[str, str]:
        """What each lifecycle node should be now: inactive (configured) or active."""
        running = self.phase in ("running", "paused", "lingering") and not self.aborted
        out = {}
        for n in self.lifecycle:
            hold = n in self.held and (self.paused or self.aborted or bool(self.end_reason))
            out[n] = "active" if running and not hold else "inactive"
        return out

    def step(self, now: float) -> str | None:
        """Advance the phase at boat time ``now``; returns the new phase when it changed."""
        before = self.phase
        st = str(self.planner.get("state", ""))
        if self.phase == "bringup" and self.ready:
            self.resumed = int(self.planner.get("samples", 0)) > 0
            self.phase = "waiting"
        if self.phase in ("bringup", "waiting") and self.aborted:
            self._end("aborted", now)
        elif self.phase == "waiting":
            t = self.start_time()
            if self.resumed or (t is not None and now >= t):
                self.phase, self.started_wall = ("paused" if self.paused else "running"), now
        elif self.phase in ("running", "paused"):
            if self.aborted:
                self._end("aborted", now)
            elif st in ("done", "failed"):
                self._end(st, now)
            elif self.started_wall is not None and now - self.started_wall > self.time_limit:
                self._end("time_limit", now)
            else:
                self.phase = "paused" if self.paused else "running"
        elif self.phase == "lingering" and self.ended_wall is not None and now - self.ended_wall >= self.linger:
            self.phase = "over"
        return self.phase if self.phase != before else None

    def _end(self, reason: str, now: float) -> None:
        self.end_reason, self.ended_wall = reason, now
        self.phase = "lingering"

    @property
    def exit_code(self) -> int:
        return 0 if self.end_reason == "done" else 1

    def missing(self) -> list[str]:
        """What bring-up still waits for (for the log)."""
        out = [f"{n} configured ({self.state.get(n, 'not heard')})" for n in self.lifecycle
               if self.state.get(n) not in ("inactive", "active")]
        if int(self.planner.get("map_version", -1)) < 0:
            out.append(f"planner's map (state {self.planner.get('state', 'not heard')})")
        return out

    def to_dict(self) -> dict[str, Any]:
        """What the radio node tells the shore and the records keep (``boat_state``)."""
        return {"phase": self.end_reason if self.phase in ("lingering", "over") else self.phase, "paused": self.paused,
                "aborted": self.aborted, "start_wall": self.started_wall, "end_wall": self.ended_wall,
                "end_reason": self.end_reason, "start_at": self.start_at, "command_at": self.command_at}

    # --- what survives a restart --------------------------------------------------------------------------
    def restore(self, saved: Mapping[str, Any]) -> None:
        self.paused = bool(saved.get("paused", False))
        self.aborted = bool(saved.get("aborted", False))
        self.command_at = saved.get("command_at")


class BoatRecords:
    """The files of a boat's folder the recorder writes (docs/DEPLOY.md, "Boat records")."""

    def __init__(self, out_dir: str | Path, clock: Callable[[], float] = time.time) -> None:
        self.out = Path(out_dir)
        self.clock = clock
        self.out.mkdir(parents=True, exist_ok=True)
        self._status = open(self.out / "status.jsonl", "a")  # noqa: SIM115 - kept open for the mission

    def bag_path(self) -> Path:
        return next_bag_path(self.out)

    def status(self, status: Mapping[str, Any]) -> None:
        """One planner status, stamped with the boat's wall time (one line per change)."""
        self._status.write(json.dumps({"wall": self.clock(), "status": status}, separators=(",", ":")) + "\n")
        self._status.flush()

    def radio(self, stats: Mapping[str, Any]) -> None:
        """The radio node's latest counters (``radio.json``, replaced each time)."""
        _write_json(self.out / "radio.json", stats)

    def load_phase(self) -> dict[str, Any]:
        try:
            return json.loads((self.out / "phase.json").read_text())
        except (OSError, ValueError):
            return {}

    def save_phase(self, phase: Mapping[str, Any]) -> None:
        _write_json(self.out / "phase.json", phase)

    def report(self, report: Mapping[str, Any]) -> Path:
        path = self.out / "report_boat.json"
        _write_json(path, report, indent=1)
        return path

    def close(self) -> None:
        self._status.close()


def next_bag_path(out: str | Path) -> Path:
    """The next free ``out/bag/<k>/`` (one bag per bring-up of a boat, or per run of the shore station)."""
    root = Path(out) / "bag"
    root.mkdir(parents=True, exist_ok=True)
    taken = [int(p.name) for p in root.iterdir() if p.name.isdigit()]
    return root / str(max(taken, default=-1) + 1)


def _write_json(path: Path, data: Mapping[str, Any], indent: int | None = None) -> None:
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=indent)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


def boat_report(fleet: Any, boat: Any, seq: BoatSequence, radio: Mapping[str, Any], extra: Mapping[str, Any]) -> dict:
    """``report_boat.json``: the boat's own summary (everything in it is also in its journal and status.jsonl)."""
    st = seq.planner
    visited = st.get("visited", [])
    return {
        "boat": boat.index, "name": boat.name, "fleet_id": fleet.fleet_id, "fleet_file": fleet.source,
        "complete": seq.end_reason == "done", "end_reason": seq.end_reason or "interrupted",
        "state": st.get("state"), "reason": st.get("reason", ""), "samples": len(visited), "horizon": fleet.horizon,
        "visited": visited, "sampled_at": st.get("sampled_at", []), "values": st.get("values", []),
        "collected": st.get("collected"), "discounted_collected": st.get("discounted_collected"),
        "heard": st.get("heard"), "decisions": st.get("decisions"), "corrections": st.get("corrections", 0),
        "declared_down": st.get("declared_down", 0), "messages_sent": st.get("messages_sent"),
        "start_wall": seq.started_wall, "end_wall": seq.ended_wall, "start_at": seq.start_at,
        "start_command_at": seq.command_at, "resumed": seq.resumed, "time_scale": float(fleet.sim.time_scale),
        "radio": dict(radio), **dict(extra),
    }
