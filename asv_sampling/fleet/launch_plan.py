"""What ``launch/fleet.launch.py`` starts, as plain data: every entry and the one event handler.

Why plain data: ``launch`` is not on the package index, so CI cannot import the launch file; everything it decides
(which processes, with which parameters in which order, how the launch ends) is here and tested as data. The
launch file only maps each entry onto ``launch_ros.actions.Node`` / ``launch.actions.ExecuteProcess`` and
:data:`ON_EXIT_SHUTDOWN` onto ``RegisterEventHandler(OnProcessExit(target_action=<that entry>,
on_exit=[EmitEvent(Shutdown())]))``.

Rules:
- the processes are fleet_mission's (:func:`~asv_sampling.fleet.processes.build_processes`, with the clock
  gate: sim_clock waits for the mission_recorder's gate subscription), plus the ``mission_recorder`` node, whose
  exit shuts the launch down (the mission is over, the report written);
- every executable is started directly (the installed ``lib/asv_sampling/<executable>``), never through
  ``ros2 run``, so launch's SIGINT reaches the real process;
- a node's own (per-boat) parameters come last, after any shared params file, so they always win;
- bad launch arguments raise :class:`LaunchArgumentError` naming the argument and value.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..nodes import LIFECYCLE_NODES
from .bag import DEFAULT_STORAGE, STORAGES
from .loading import load_fleet
from .model import FleetConfigError
from .placement import load_field, with_starts
from .processes import PKG, _plain, build_processes

ON_EXIT_SHUTDOWN = "shutdown"  # entry["on_exit"]: the launch shuts down when this process exits
SIGTERM_TIMEOUT = "20"  # seconds after launch's SIGINT before SIGTERM: 9 processes finalizing on 2 busy cores
SIGKILL_TIMEOUT = "10"

LAUNCH_ARGUMENTS = {
    "fleet": ("", "fleet YAML ('' = the shipped config/fleet_default.yaml)"),
    "boats": ("", "number of boats overriding the YAML ('' = the YAML's)"),
    "out_dir": ("", "folder for report.json, plots and bag ('' = fleet_mission_out/<date-time>)"),
    "planner_params": ("", "a shared planner params file applied to every planner before the fleet file's values "
                       "(horizon, seed, method, ...: those win; set them in the fleet file)"),
    "record": ("true", "write the rosbag2 bag (true | false)"),
    "autostart": ("true", "lifecycle nodes configure + activate themselves (false: bring them up with "
                  "`ros2 lifecycle set <node> configure|activate`; the mission starts once they are active)"),
    "storage": (DEFAULT_STORAGE, "bag storage: mcap (Jazzy's default, Foxglove opens it) | sqlite3"),
}


class LaunchArgumentError(FleetConfigError):
    """A launch argument is invalid; the message names it and its value."""


def _boats(value: str) -> int | None:
    v = value.strip()
    if not v:
        return None
    try:
        n = int(v)
    except ValueError:
        n = 0
    if n < 1:
        raise LaunchArgumentError(f"launch argument boats:={value!r}: must be a whole number of boats >= 1 "
                                  "(or empty for the fleet file's)")
    return n


def _bool(name: str, value: str) -> bool:
    v = value.strip().lower()
    if v in ("true", "1", "yes", "on"):
        return True
    if v in ("false", "0", "no", "off"):
        return False
    raise LaunchArgumentError(f"launch argument {name}:={value!r}: must be true or false")


def _params_file(value: str) -> str | None:
    if not value.strip():
        return None
    p = Path(value).expanduser()
    if not p.is_file():
        raise LaunchArgumentError(f"launch argument planner_params:={value!r}: no such file")
    return str(p.resolve())


def fleet_launch_entries(args: Mapping[str, str]) -> list[dict[str, Any]]:
    """Launch arguments (strings, as launch gives them) -> the entries, in start order; see the module docstring.

    Entry: ``{"kind": "node", "node": {Node kwargs}, "on_exit": None | "shutdown"}`` or
    ``{"kind": "process", "executable": name, "args": [...], "name": key, "on_exit": None}``.
    """
    a = {k: str(args.get(k, default)) for k, (default, _) in LAUNCH_ARGUMENTS.items()}
    unknown = sorted(set(args) - set(LAUNCH_ARGUMENTS))
    if unknown:
        raise LaunchArgumentError(f"unknown launch argument(s) {unknown}; known: {sorted(LAUNCH_ARGUMENTS)}")
    boats = _boats(a["boats"])
    record = _bool("record", a["record"])
    if a["storage"] not in STORAGES:
        raise LaunchArgumentError(f"launch argument storage:={a['storage']!r}: must be one of {', '.join(STORAGES)}")
    autostart = _bool("autostart", a["autostart"])
    shared_planner = _params_file(a["planner_params"])
    fleet = load_fleet(a["fleet"] or None, {"boats": boats})
    grid = load_field(fleet)
    fleet = with_starts(fleet, grid)
    specs = build_processes(fleet, grid, clock_subscribers=2)  # + the recorder and its clock gate
    out: list[dict[str, Any]] = []
    timeouts = {"sigterm_timeout": SIGTERM_TIMEOUT, "sigkill_timeout": SIGKILL_TIMEOUT}
    for s in specs:
        if not s.ros:
            out.append({"kind": "process", "executable": s.executable, "args": list(s.args), "name": s.key,
                        "on_exit": None, **timeouts})
            continue
        params: list[Any] = [shared_planner] if (shared_planner and s.name == "planner") else []
        own = _plain(dict(s.parameters))
        if s.executable in LIFECYCLE_NODES:
            own["autostart"] = autostart
        params.append(own)  # per-node values last: they win over the shared file
        out.append({"kind": "node", "on_exit": None, "node": {
            "package": PKG, "executable": s.executable, "name": s.name, "namespace": s.namespace or "/",
            "parameters": params, "arguments": list(s.args), "output": "screen", **timeouts}})
    recorder = {"fleet_file": str(Path(fleet.source).resolve()) if a["fleet"] else "", "boats": boats or 0, "out_dir": a["out_dir"],
                "record": record, "storage": a["storage"]}
    out.append({"kind": "node", "on_exit": ON_EXIT_SHUTDOWN, "node": {
        "package": PKG, "executable": "mission_recorder", "name": "mission_recorder", "namespace": "/",
        "parameters": [recorder], "arguments": [], "output": "screen", **timeouts}})
    return out
