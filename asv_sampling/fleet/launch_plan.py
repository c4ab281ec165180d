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


# --- one computer of a fleet on a real radio: boat.launch.py, shore.launch.py (docs/DEPLOY.md) -------------------
BOAT_LAUNCH_ARGUMENTS = {
    "fleet": ("", "the fleet YAML every boat carries (required)"),
    "boat": ("", "this boat: its name or index in the fleet file (required)"),
    "out_dir": ("", "the boat's records folder ('' = fleet_mission_out/<boat>); the same again to resume"),
    "record": ("true", "write the boat's bag (true | false)"),
    "storage": (DEFAULT_STORAGE, "bag storage: mcap | sqlite3"),
    "clock_offset": ("0", "rehearsals: seconds this computer's clock runs ahead"),
}
SHORE_LAUNCH_ARGUMENTS = {
    "fleet": ("", "the fleet YAML (required)"),
    "out_dir": ("", "the shore's records folder ('' = fleet_mission_out/shore)"),
    "record": ("true", "write the shore's bag (true | false)"),
    "monitor_only": ("false", "watch only: no command key, no commands"),
    "send_start": ("true", "send the start command at once"),
}


def _args(args: Mapping[str, str], known: Mapping[str, tuple[str, str]]) -> dict[str, str]:
    unknown = sorted(set(args) - set(known))
    if unknown:
        raise LaunchArgumentError(f"unknown launch argument(s) {unknown}; known: {sorted(known)}")
    a = {k: str(args.get(k, default)) for k, (default, _) in known.items()}
    if not a["fleet"].strip():
        raise LaunchArgumentError("launch argument fleet:=FLEET.yaml is required (the fleet file every computer "
                                  "carries)")
    return a


def _computer_entries(fleet: Any, computer: str, specs: list, out: Path, main: str) -> list[dict[str, Any]]:
    """A computer's entries: its environment first (every process on its own domain, LOCALHOST: ``set_env`` /
    ``unset_env``), then each process (``env``: what it needs beyond that), the main node last-but-not-least with
    ``on_exit`` shutdown. The fleet participant's radio profile is written to ``out/params`` here."""
    from .network import UNSET, local_env, write_profile

    write_profile(fleet, out / "params")
    out_entries: list[dict[str, Any]] = [{"kind": "unset_env", "name": k} for k in UNSET]
    out_entries += [{"kind": "set_env", "name": k, "value": v} for k, v in local_env(fleet, computer).items()]
    timeouts = {"sigterm_timeout": SIGTERM_TIMEOUT, "sigkill_timeout": SIGKILL_TIMEOUT}
    for s in specs:
        if not s.ros:
            cmd = list(s.argv) if s.argv else None
            out_entries.append({"kind": "process", "executable": s.executable, "args": list(s.args), "cmd": cmd,
                                "name": s.key, "env": dict(s.env), "on_exit": None, **timeouts})
            continue
        out_entries.append({"kind": "node", "on_exit": ON_EXIT_SHUTDOWN if s.name == main else None, "node": {
            "package": PKG, "executable": s.executable, "name": s.name, "namespace": s.namespace or "/",
            "parameters": [_plain(dict(s.parameters))], "arguments": list(s.args), "output": "screen",
            "additional_env": dict(s.env), **timeouts}})
    return out_entries


def boat_launch_entries(args: Mapping[str, str]) -> list[dict[str, Any]]:
    """``boat.launch.py``: boat ``boat``'s processes of ``fleet_mission --boat`` (``build_boat_processes``), the
    boat_recorder's exit ending the launch. Entries as :func:`fleet_launch_entries`, plus ``set_env`` /
    ``unset_env`` and each node's ``additional_env``."""
    from .processes import BOAT_RECORDER, build_boat_processes, find_boat

    a = _args(args, BOAT_LAUNCH_ARGUMENTS)
    if not a["boat"].strip():
        raise LaunchArgumentError("launch argument boat:=N is required (this boat's name or index)")
    if a["storage"] not in STORAGES:
        raise LaunchArgumentError(f"launch argument storage:={a['storage']!r}: must be one of {', '.join(STORAGES)}")
    try:
        offset = float(a["clock_offset"])
    except ValueError:
        raise LaunchArgumentError(f"launch argument clock_offset:={a['clock_offset']!r}: must be seconds") from None
    fleet = load_fleet(a["fleet"])
    grid = load_field(fleet)
    fleet = with_starts(fleet, grid)
    name = find_boat(fleet, a["boat"].strip()).name
    out = Path(a["out_dir"] or Path("fleet_mission_out") / name).resolve()
    specs = build_boat_processes(fleet, name, out, grid, clock_offset=offset, record=_bool("record", a["record"]),
                                 storage=a["storage"])
    return _computer_entries(fleet, name, specs, out, BOAT_RECORDER)


def shore_launch_entries(args: Mapping[str, str]) -> list[dict[str, Any]]:
    """``shore.launch.py``: the shore station (and a discovery server it hosts), its exit ending the launch."""
    from .processes import SHORE_STATION, build_shore_processes

    a = _args(args, SHORE_LAUNCH_ARGUMENTS)
    fleet = load_fleet(a["fleet"])
    out = Path(a["out_dir"] or Path("fleet_mission_out") / "shore").resolve()
    specs = build_shore_processes(fleet, out, monitor_only=_bool("monitor_only", a["monitor_only"]),
                                  send_start=_bool("send_start", a["send_start"]), record=_bool("record", a["record"]))
    return _computer_entries(fleet, "shore", specs, out, SHORE_STATION)


def launch_actions(entries: list[dict[str, Any]], reason: str) -> list[Any]:
    """The entries as ``launch`` actions (imported here, only under a ROS install: ``launch`` has no wheel).
    Shared by boat.launch.py and shore.launch.py."""
    from launch.actions import (
        EmitEvent,
        ExecuteProcess,
        RegisterEventHandler,
        SetEnvironmentVariable,
        UnsetEnvironmentVariable,
    )
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch_ros.actions import Node
    from launch_ros.substitutions import ExecutableInPackage

    actions: list[Any] = []
    for e in entries:
        if e["kind"] == "set_env":
            actions.append(SetEnvironmentVariable(e["name"], e["value"]))
            continue
        if e["kind"] == "unset_env":
            actions.append(UnsetEnvironmentVariable(e["name"]))
            continue
        if e["kind"] == "node":
            node = dict(e["node"])
            env = node.pop("additional_env", {})
            action = Node(**node, additional_env=env or None)
        else:
            cmd = e["cmd"] or [ExecutableInPackage(e["executable"], PKG), *e["args"]]
            action = ExecuteProcess(cmd=cmd, name=e["name"], output="screen", additional_env=e["env"] or None,
                                    sigterm_timeout=e["sigterm_timeout"], sigkill_timeout=e["sigkill_timeout"])
        actions.append(action)
        if e["on_exit"] == ON_EXIT_SHUTDOWN:
            actions.append(RegisterEventHandler(OnProcessExit(
                target_action=action, on_exit=[EmitEvent(event=Shutdown(reason=reason))])))
    return actions
