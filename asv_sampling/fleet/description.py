"""Fleet description: one YAML (+ CLI overrides) -> the list of processes a mission runs.

Why one place: ``fleet_mission`` and ``launch/fleet.launch.py`` must start exactly the same nodes with the same
parameters, so both map :func:`build_processes` output (a list of :class:`ProcessSpec`) onto their own process
machinery. Everything here is pure Python (no rclpy): it is tested without a ROS graph.

YAML schema (every key optional; defaults in ``config/fleet_default.yaml``)::

    field: fields/demo_bay.npz      # scoremap file; relative paths: the YAML's folder, then config/
    field_options: {}               # keyword options of core.scoremaps.load_scoremap
    geo_origin: null                # [lat, lon] of map x=y=0 overriding the field's (MAVLink needs one)
    n_boats: 3                      # boats when the 'boats' list is shorter (extra boats get defaults)
    horizon: 80                     # samples after the start cell
    seed: 0
    gamma: 0.99
    start: same                     # same | random | corners | "R,C;R,C" (used for boats without 'start')
    theta: null                     # θ file for every boat (null: the shipped config/theta_default.yaml)
    autopilot: sim                  # sim | mavlink-sim | mavlink (default of boats without one)
    time_limit: 600                 # wall seconds before fleet_mission stops waiting
    comms: {comm_range: 0.2, comm_range_m: null, comm_period: 10, loss_probability: 0.0, latency: 0.0,
            bandwidth: 0.0, queue_limit: 50, silence_timeout: 30.0, seed: null}
    sim: {time_scale: 20.0, max_speed: 2.0, max_turn_rate: 1.5, pose_rate: 2.0, clock_rate: 50.0,
          arrival_radius: 1.0, fail_at: {}}   # fail_at: {boat_name: mission seconds}
    mavlink: {base_port: 5760, port_step: 10}
    planner: {}                     # extra planner parameters, passed through verbatim
    boats:
      - {name: boat0, start: [r, c], theta: FILE, autopilot: sim, connection: "tcp:127.0.0.1:5760"}
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from ..nodes.topics import boat_name_error
from ..paths import share_path

AUTOPILOTS = ("sim", "mavlink-sim", "mavlink")
START_KINDS = ("same", "random", "corners")
PKG = "asv_sampling"


class FleetConfigError(ValueError):
    """An invalid fleet description or override; the message names file, field and value."""


@dataclass(frozen=True)
class BoatConfig:
    """One boat: its name (namespace), index (RNG stream, tie-break), start cell, θ, autopilot link."""

    name: str
    index: int
    start: tuple[int, int] | None = None
    theta: str | None = None
    autopilot: str = "sim"
    connection: str | None = None


@dataclass(frozen=True)
class CommsConfig:
    comm_range: float | None = 0.2
    comm_range_m: float | None = None
    comm_period: int = 10
    loss_probability: float = 0.0
    latency: float = 0.0
    bandwidth: float = 0.0
    queue_limit: int = 50
    silence_timeout: float = 30.0
    seed: int | None = None


@dataclass(frozen=True)
class SimConfig:
    time_scale: float = 20.0
    max_speed: float = 2.0
    max_turn_rate: float = 1.5
    pose_rate: float = 2.0
    clock_rate: float = 50.0
    arrival_radius: float = 1.0
    fail_at: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class FleetConfig:
    """A whole mission's description; ``boats`` have starts filled in by :func:`with_starts`."""

    field: str
    field_options: Mapping[str, Any]
    boats: tuple[BoatConfig, ...]
    horizon: int = 80
    seed: int = 0
    gamma: float = 0.99
    start: str | list[tuple[int, int]] = "corners"
    theta: str | None = None
    time_limit: float = 600.0
    geo_origin: tuple[float, float] | None = None
    comms: CommsConfig = CommsConfig()
    sim: SimConfig = SimConfig()
    mavlink_base_port: int = 5760
    mavlink_port_step: int = 10
    planner: Mapping[str, Any] = field(default_factory=dict)
    source: str = "<defaults>"

    @property
    def n_boats(self) -> int:
        return len(self.boats)

    def to_dict(self) -> dict:
        """A plain, YAML/JSON-friendly copy (written beside the report)."""
        return {
            "field": self.field,
            "field_options": dict(self.field_options),
            "geo_origin": list(self.geo_origin) if self.geo_origin else None,
            "horizon": self.horizon,
            "seed": self.seed,
            "gamma": self.gamma,
            "start": self.start if isinstance(self.start, str) else [list(c) for c in self.start],
            "theta": self.theta,
            "time_limit": self.time_limit,
            "comms": dict(self.comms.__dict__),
            "sim": {**self.sim.__dict__, "fail_at": dict(self.sim.fail_at)},
            "mavlink": {"base_port": self.mavlink_base_port, "port_step": self.mavlink_port_step},
            "planner": dict(self.planner),
            "boats": [
                {"name": b.name, "index": b.index, "start": list(b.start) if b.start else None, "theta": b.theta,
                 "autopilot": b.autopilot, "connection": b.connection}
                for b in self.boats
            ],
        }


@dataclass(frozen=True)
class ProcessSpec:
    """One process of a mission: a ROS node (``ros=True``) or a plain executable (e.g. the MAVLink simulator).

    ``executable`` is the console script (``ros2 run asv_sampling <executable>``), ``module`` the Python module
    that ``procs.spawn_module`` runs; ``args`` precede any ``--ros-args``.
    """

    name: str
    executable: str
    module: str
    namespace: str = ""
    parameters: Mapping[str, Any] = field(default_factory=dict)
    args: tuple[str, ...] = ()
    ros: bool = True
    boat: str | None = None

    @property
    def key(self) -> str:
        """Unique, file-name-safe id (``boat0_planner``)."""
        ns = self.namespace.strip("/")
        return f"{ns}_{self.name}" if ns else self.name

    @property
    def fqn(self) -> str:
        """Fully-qualified node name (the params-file key)."""
        return f"{self.namespace.rstrip('/')}/{self.name}" if self.namespace else f"/{self.name}"

    def params_yaml(self) -> str:
        """A ROS 2 parameters file for this node."""
        return yaml.safe_dump({self.fqn: {"ros__parameters": _plain(self.parameters)}}, sort_keys=True)

    def ros_args(self, params_file: str | Path | None = None) -> list[str]:
        """Command-line arguments for spawn_module: args, then namespace/name remaps and the params file."""
        out = list(self.args)
        if not self.ros:
            return out
        out += ["--ros-args", "-r", f"__node:={self.name}"]
        if self.namespace:
            out += ["-r", f"__ns:={self.namespace}"]
        if params_file is not None:
            out += ["--params-file", str(params_file)]
        return out


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value


# --- loading ----------------------------------------------------------------------------------------------------
_TOP_KEYS = {
    "field", "field_options", "geo_origin", "n_boats", "horizon", "seed", "gamma", "start", "theta", "autopilot",
    "time_limit", "comms", "sim", "mavlink", "planner", "boats",
}
_BOAT_KEYS = {"name", "start", "theta", "autopilot", "connection"}


def default_config_path() -> Path:
    return share_path("config", "fleet_default.yaml")


def _err(src: str, key: str, msg: str) -> FleetConfigError:
    return FleetConfigError(f"{src}: field {key!r}: {msg}")


def _num(src: str, key: str, v: Any, *, lo: float | None = None, lo_open: bool = False, hi: float | None = None,
         integer: bool = False) -> Any:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _err(src, key, f"must be a number, got {v!r}")
    if integer and (not isinstance(v, int) and not float(v).is_integer()):
        raise _err(src, key, f"must be an integer, got {v!r}")
    if not math.isfinite(float(v)):
        raise _err(src, key, f"must be finite, got {v!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise _err(src, key, f"must be {'>' if lo_open else '>='} {lo}, got {v!r}")
    if hi is not None and v > hi:
        raise _err(src, key, f"must be <= {hi}, got {v!r}")
    return int(v) if integer else float(v)


def _cell(src: str, key: str, v: Any) -> tuple[int, int]:
    if isinstance(v, str):
        parts = v.replace(" ", "").split(",")
    elif isinstance(v, Sequence):
        parts = list(v)
    else:
        raise _err(src, key, f"must be [row, col], got {v!r}")
    if len(parts) != 2:
        raise _err(src, key, f"must be [row, col], got {v!r}")
    try:
        r, c = (int(p) for p in parts)
    except (TypeError, ValueError):
        raise _err(src, key, f"must be two integers [row, col], got {v!r}") from None
    if r < 0 or c < 0:
        raise _err(src, key, f"row and col must be >= 0, got {v!r}")
    return (r, c)


def parse_start(value: Any, src: str = "--start", key: str = "start") -> str | list[tuple[int, int]]:
    """'same' | 'random' | 'corners' | 'R,C;R,C' | [[r,c], ...] -> kind or list of cells."""
    if isinstance(value, str):
        v = value.strip()
        if v in START_KINDS:
            return v
        if not any(ch.isdigit() for ch in v):
            raise _err(src, key, f"must be one of {', '.join(START_KINDS)} or 'R,C[;R,C...]', got {value!r}")
        return [_cell(src, f"{key}[{i}]", part) for i, part in enumerate(p for p in v.split(";") if p.strip())]
    if isinstance(value, Sequence) and value:
        return [_cell(src, f"{key}[{i}]", c) for i, c in enumerate(value)]
    raise _err(src, key, f"must be one of {', '.join(START_KINDS)} or a list of [row, col], got {value!r}")


def _resolve_file(src_dir: Path | None, value: Any, src: str, key: str) -> str:
    if not isinstance(value, str) or not value:
        raise _err(src, key, f"must be a file path, got {value!r}")
    p = Path(value).expanduser()
    if p.is_absolute():
        return str(p)
    candidates = ([src_dir / p] if src_dir else []) + [share_path("config", value), Path.cwd() / p]
    for cand in candidates:
        if cand.exists():
            return str(cand.resolve())
    return str((src_dir / p) if src_dir else p)


def _mapping(src: str, key: str, v: Any) -> dict:
    if v is None:
        return {}
    if not isinstance(v, Mapping):
        raise _err(src, key, f"must be a mapping, got {type(v).__name__} {v!r}")
    return dict(v)


def _check_keys(src: str, where: str, d: Mapping, allowed: set[str]) -> None:
    unknown = sorted(set(map(str, d)) - allowed)
    if unknown:
        raise FleetConfigError(f"{src}: unknown field(s) {unknown} in {where}; known: {sorted(allowed)}")


def load_fleet(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> FleetConfig:
    """Read a fleet YAML (default ``config/fleet_default.yaml``) and apply CLI ``overrides``.

    Override keys (all optional, ``None`` = not given): ``scoremap``, ``boats`` (count), ``comm_range``
    (fraction of D_max), ``comm_range_m``, ``comm_period``, ``horizon``, ``seed``, ``start``, ``autopilot``,
    ``connections`` (list or 'C0;C1'), ``time_scale``, ``loss``, ``time_limit``, ``fail_at`` ({boat: s}).
    Raises FleetConfigError naming the file, field and value.
    """
    p = Path(path) if path is not None else default_config_path()
    src = str(p)
    try:
        text = p.read_text()
    except OSError as exc:
        raise FleetConfigError(f"{src}: cannot read fleet file: {exc.strerror or exc}") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise FleetConfigError(f"{src}: invalid YAML{where}: {getattr(exc, 'problem', exc)}") from None
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise FleetConfigError(f"{src}: top level must be a mapping of fields, got {type(raw).__name__}")
    return fleet_from_dict(raw, src=src, src_dir=p.parent, overrides=overrides)


def fleet_from_dict(
    raw: Mapping[str, Any],
    src: str = "<dict>",
    src_dir: Path | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> FleetConfig:
    """Validate a fleet mapping (the YAML's content) plus overrides; see :func:`load_fleet`."""
    ov = {k: v for k, v in (overrides or {}).items() if v is not None}
    _check_keys(src, "the fleet file", raw, _TOP_KEYS)
    osrc = "command line"

    field_path = _resolve_file(src_dir, raw.get("field", "fields/demo_bay.npz"), src, "field")
    if "scoremap" in ov:
        field_path = _resolve_file(None, str(ov["scoremap"]), osrc, "--scoremap")
    field_options = _mapping(src, "field_options", raw.get("field_options"))
    geo = raw.get("geo_origin")
    geo_origin = None
    if geo is not None:
        if not isinstance(geo, Sequence) or isinstance(geo, str) or len(geo) != 2:
            raise _err(src, "geo_origin", f"must be [lat, lon], got {geo!r}")
        lat = _num(src, "geo_origin[0]", geo[0], lo=-90, hi=90)
        lon = _num(src, "geo_origin[1]", geo[1], lo=-180, hi=180)
        geo_origin = (lat, lon)

    horizon = _num(src, "horizon", raw.get("horizon", 80), lo=1, integer=True)
    if "horizon" in ov:
        horizon = _num(osrc, "--horizon", ov["horizon"], lo=1, integer=True)
    seed = _num(src, "seed", raw.get("seed", 0), lo=0, integer=True)
    if "seed" in ov:
        seed = _num(osrc, "--seed", ov["seed"], lo=0, integer=True)
    gamma = _num(src, "gamma", raw.get("gamma", 0.99), lo=0, hi=1)
    time_limit = _num(src, "time_limit", raw.get("time_limit", 600.0), lo=0, lo_open=True)
    if "time_limit" in ov:
        time_limit = _num(osrc, "--time-limit", ov["time_limit"], lo=0, lo_open=True)
    start = parse_start(raw.get("start", "corners"), src, "start")
    if "start" in ov:
        start = parse_start(ov["start"], osrc, "--start")
    theta = raw.get("theta")
    if theta is not None:
        theta = _resolve_file(src_dir, theta, src, "theta")
    default_ap = raw.get("autopilot", "sim")
    if default_ap not in AUTOPILOTS:
        raise _err(src, "autopilot", f"must be one of {', '.join(AUTOPILOTS)}, got {default_ap!r}")

    # comms
    c = _mapping(src, "comms", raw.get("comms"))
    _check_keys(src, "comms", c, set(CommsConfig.__dataclass_fields__))
    cr = c.get("comm_range", 0.2)
    crm = c.get("comm_range_m")
    if "comm_range" in ov:
        cr, crm = ov["comm_range"], None
    if "comm_range_m" in ov:
        cr, crm = None, ov["comm_range_m"]
    if cr is not None and crm is not None:
        raise _err(src, "comms.comm_range_m", f"give comm_range or comm_range_m, not both ({cr!r}, {crm!r})")
    csrc = osrc if ("comm_range" in ov or "comm_range_m" in ov) else src
    comms = CommsConfig(
        comm_range=None if cr is None else _num(csrc, "comms.comm_range", cr, lo=0, hi=1),
        comm_range_m=None if crm is None else _num(csrc, "comms.comm_range_m", crm, lo=0),
        comm_period=_num(src, "comms.comm_period", c.get("comm_period", 10), lo=1, integer=True),
        loss_probability=_num(src, "comms.loss_probability", c.get("loss_probability", 0.0), lo=0, hi=1),
        latency=_num(src, "comms.latency", c.get("latency", 0.0), lo=0),
        bandwidth=_num(src, "comms.bandwidth", c.get("bandwidth", 0.0), lo=0),
        queue_limit=_num(src, "comms.queue_limit", c.get("queue_limit", 50), lo=1, integer=True),
        silence_timeout=_num(src, "comms.silence_timeout", c.get("silence_timeout", 30.0), lo=0, lo_open=True),
        seed=None if c.get("seed") is None else _num(src, "comms.seed", c["seed"], lo=0, integer=True),
    )
    if "comm_period" in ov:
        comms = replace(comms, comm_period=_num(osrc, "--comm-period", ov["comm_period"], lo=1, integer=True))
    if "loss" in ov:
        comms = replace(comms, loss_probability=_num(osrc, "--loss", ov["loss"], lo=0, hi=1))

    # sim
    s = _mapping(src, "sim", raw.get("sim"))
    _check_keys(src, "sim", s, set(SimConfig.__dataclass_fields__))
    fail_at = {str(k): _num(src, f"sim.fail_at.{k}", v, lo=0) for k, v in _mapping(src, "sim.fail_at",
                                                                                   s.get("fail_at")).items()}
    if "fail_at" in ov:
        fail_at.update({str(k): _num(osrc, f"--fail-at {k}", v, lo=0) for k, v in dict(ov["fail_at"]).items()})
    d = SimConfig()
    sim = SimConfig(
        time_scale=_num(src, "sim.time_scale", s.get("time_scale", d.time_scale), lo=0, lo_open=True),
        max_speed=_num(src, "sim.max_speed", s.get("max_speed", d.max_speed), lo=0, lo_open=True),
        max_turn_rate=_num(src, "sim.max_turn_rate", s.get("max_turn_rate", d.max_turn_rate), lo=0, lo_open=True),
        pose_rate=_num(src, "sim.pose_rate", s.get("pose_rate", d.pose_rate), lo=0, lo_open=True),
        clock_rate=_num(src, "sim.clock_rate", s.get("clock_rate", d.clock_rate), lo=0, lo_open=True),
        arrival_radius=_num(src, "sim.arrival_radius", s.get("arrival_radius", d.arrival_radius), lo=0,
                            lo_open=True),
        fail_at=fail_at,
    )
    if "time_scale" in ov:
        sim = replace(sim, time_scale=_num(osrc, "--time-scale", ov["time_scale"], lo=0, lo_open=True))

    m = _mapping(src, "mavlink", raw.get("mavlink"))
    _check_keys(src, "mavlink", m, {"base_port", "port_step"})
    base_port = _num(src, "mavlink.base_port", m.get("base_port", 5760), lo=1, hi=65535, integer=True)
    port_step = _num(src, "mavlink.port_step", m.get("port_step", 10), lo=1, integer=True)
    planner = _mapping(src, "planner", raw.get("planner"))

    # boats
    listed = raw.get("boats") or []
    if not isinstance(listed, Sequence) or isinstance(listed, str):
        raise _err(src, "boats", f"must be a list of boat mappings, got {listed!r}")
    n = _num(src, "n_boats", raw.get("n_boats", max(len(listed), 1) if listed else 3), lo=1, integer=True)
    if "boats" in ov:
        n = _num(osrc, "--boats", ov["boats"], lo=1, integer=True)
    else:
        n = max(n, len(listed))
    boats: list[BoatConfig] = []
    for i in range(n):
        b = listed[i] if i < len(listed) else {}
        where = f"boats[{i}]"
        if not isinstance(b, Mapping):
            raise _err(src, where, f"must be a mapping, got {b!r}")
        _check_keys(src, where, b, _BOAT_KEYS)
        name = b.get("name", f"boat{i}")
        if boat_name_error(name):
            raise _err(src, f"{where}.name", f"must be a ROS name (letter, then letters/digits/_), got {name!r}")
        ap = b.get("autopilot", default_ap)
        if "autopilot" in ov:
            ap = ov["autopilot"]
        if ap not in AUTOPILOTS:
            raise _err(src, f"{where}.autopilot", f"must be one of {', '.join(AUTOPILOTS)}, got {ap!r}")
        conn = b.get("connection")
        if conn is not None and (not isinstance(conn, str) or not conn.strip()):
            raise _err(src, f"{where}.connection", f"must be a connection string, got {conn!r}")
        bt = b.get("theta")
        boats.append(
            BoatConfig(
                name=name,
                index=i,
                start=None if b.get("start") is None else _cell(src, f"{where}.start", b["start"]),
                theta=None if bt is None else _resolve_file(src_dir, bt, src, f"{where}.theta"),
                autopilot=ap,
                connection=conn,
            )
        )
    if len({b.name for b in boats}) != len(boats):
        raise _err(src, "boats", f"boat names must be unique, got {[b.name for b in boats]}")
    if "connections" in ov:
        conns = ov["connections"]
        conns = [x.strip() for x in conns.split(";") if x.strip()] if isinstance(conns, str) else list(conns)
        if len(conns) != len(boats):
            raise _err(osrc, "--connections", f"{len(conns)} connection(s) given for {len(boats)} boats: {conns}")
        boats = [replace(b, connection=cs) for b, cs in zip(boats, conns, strict=True)]
    for b in boats:
        if b.autopilot == "mavlink" and not b.connection:
            raise _err(src, f"boats[{b.index}].connection",
                       f"boat {b.name} uses autopilot 'mavlink' and needs a connection string (or --connections)")
    unknown_fail = sorted(set(fail_at) - {b.name for b in boats})
    if unknown_fail:
        raise _err(src, "sim.fail_at", f"names boats not in the fleet: {unknown_fail}")
    if "start" in ov:  # an explicit --start beats per-boat starts in the file
        boats = [replace(b, start=None) for b in boats]
    return FleetConfig(
        field=field_path,
        field_options=field_options,
        boats=tuple(boats),
        horizon=horizon,
        seed=seed,
        gamma=gamma,
        start=start,
        theta=theta,
        time_limit=time_limit,
        geo_origin=geo_origin,
        comms=comms,
        sim=sim,
        mavlink_base_port=base_port,
        mavlink_port_step=port_step,
        planner=planner,
        source=src,
    )


# --- grid-dependent resolution ------------------------------------------------------------------------------
def load_field(fleet: FleetConfig) -> Any:
    """The mission's Grid (core loader), with the fleet's geo_origin override; FleetConfigError on failure."""
    from ..core.grid import GridError
    from ..core.scoremaps import load_scoremap

    try:
        grid = load_scoremap(fleet.field, **dict(fleet.field_options))
    except (GridError, ValueError, TypeError) as exc:
        raise FleetConfigError(f"{fleet.source}: field {fleet.field!r}: {exc}") from None
    except OSError as exc:
        raise FleetConfigError(f"{fleet.source}: field {fleet.field!r}: {exc.strerror or exc}") from None
    if fleet.geo_origin is not None:
        grid = replace(grid, geo_origin=fleet.geo_origin)
    return grid


def with_starts(fleet: FleetConfig, grid: Any) -> FleetConfig:
    """Fill every boat's start cell: per-boat starts win, the rest follow ``fleet.start`` as the core does.

    Random starts use the team simulator's start stream (``default_rng([seed, STARTS_STREAM, 0])``) so a
    mission and ``simulate_team`` with the same seed start from the same cells.
    """
    import numpy as np

    from ..core.team import STARTS_STREAM, TeamError, resolve_starts

    spec = fleet.start if isinstance(fleet.start, str) else [list(c) for c in fleet.start]
    try:
        cells = resolve_starts(grid, spec, fleet.n_boats, np.random.default_rng([fleet.seed, STARTS_STREAM, 0]))
    except TeamError as exc:
        raise FleetConfigError(f"{fleet.source}: field 'start': {exc}") from None
    boats = []
    for b, cell in zip(fleet.boats, cells, strict=True):
        start = b.start if b.start is not None else cell
        if not grid.is_navigable(start):
            raise _err(fleet.source, f"boats[{b.index}].start", f"{start} is outside the grid or not navigable")
        boats.append(replace(b, start=(int(start[0]), int(start[1]))))
    return replace(fleet, boats=tuple(boats))


def mavlink_port(fleet: FleetConfig, boat: BoatConfig) -> int:
    return fleet.mavlink_base_port + fleet.mavlink_port_step * boat.index


def build_processes(
    fleet: FleetConfig, grid: Any = None, journal_dir: str | Path | None = None, clock_subscribers: int = 0
) -> list[ProcessSpec]:
    """Every process of the mission, in start order: scoremap_publisher, comms_emulator, per boat
    (simulator or MAVLink chain, then planner), sim_clock last (simulated time starts when it does).

    ``grid`` (default: loaded from ``fleet.field``) places start cells in the map frame and on the Earth.
    ``journal_dir``: where planners keep their crash-safe journals (None: the planner's default).
    ``clock_subscribers`` > 0: sim_clock holds time at 0 until that many /clock subscriptions matched on top of
    every sim-time node here (fleet_mission passes 2: its recorder and its clock gate, the subscription it adds
    once the whole graph is ready), so all boats start on the same tick.
    """
    if grid is None:
        grid = load_field(fleet)
    if any(b.start is None for b in fleet.boats):
        fleet = with_starts(fleet, grid)
    sim_time = {"use_sim_time": True}
    specs: list[ProcessSpec] = []
    sm: dict[str, Any] = {"scoremap_file": fleet.field, **sim_time}
    if fleet.field_options:
        sm["loader_options"] = yaml.safe_dump(_plain(fleet.field_options), default_flow_style=True).strip()
    if fleet.geo_origin is not None:
        sm["geo_origin"] = f"{fleet.geo_origin[0]!r}, {fleet.geo_origin[1]!r}"
    specs.append(ProcessSpec("scoremap_publisher", "scoremap_publisher", f"{PKG}.nodes.scoremap_publisher",
                             parameters=sm))
    c = fleet.comms
    specs.append(
        ProcessSpec(
            "comms_emulator", "comms_emulator", f"{PKG}.nodes.comms_emulator",
            parameters={
                "roster": [b.name for b in fleet.boats],
                "comm_range": 1.0 if c.comm_range is None else float(c.comm_range),  # None: unlimited
                "comm_range_m": -1.0 if c.comm_range_m is None else float(c.comm_range_m),
                "loss_probability": float(c.loss_probability),
                "seed": int(fleet.seed if c.seed is None else c.seed),
                "latency": float(c.latency),
                "bandwidth": float(c.bandwidth),
                "queue_limit": int(c.queue_limit),
                "silence_timeout": float(c.silence_timeout),
                **sim_time,
            },
        )
    )
    s = fleet.sim
    for b in fleet.boats:
        ns = f"/{b.name}"
        x, y = grid.cell_center(b.start)
        if b.autopilot == "sim":
            specs.append(
                ProcessSpec(
                    "kinematic_sim", "kinematic_sim", f"{PKG}.nodes.kinematic_sim", ns,
                    parameters={
                        "start_x": float(x), "start_y": float(y), "initial_heading": 0.0,
                        "max_speed": float(s.max_speed), "max_turn_rate": float(s.max_turn_rate),
                        "rate": float(s.pose_rate), "fail_at": float(s.fail_at.get(b.name, 0.0)),
                        **sim_time,
                    },
                    boat=b.name,
                )
            )
        else:
            if b.autopilot == "mavlink-sim":
                if grid.geo_origin is None:
                    raise _err(fleet.source, "geo_origin",
                               "--autopilot mavlink-sim needs a geodetic origin: the field has none; set geo_origin")
                from ..core.geodesy import enu_to_geodetic

                lat, lon = enu_to_geodetic(x, y, grid.geo_origin[0], grid.geo_origin[1])
                port = mavlink_port(fleet, b)
                specs.append(
                    ProcessSpec(
                        "mavlink_boat_sim", "mavlink_boat_sim", f"{PKG}.cli.mavlink_boat_sim", ns,
                        args=("--port", str(port), "--speedup", repr(float(s.time_scale)),
                              "--lat", repr(float(lat)), "--lon", repr(float(lon)),
                              "--cruise-speed", repr(float(s.max_speed)),
                              "--turn-rate", repr(math.degrees(float(s.max_turn_rate)))),
                        ros=False, boat=b.name,
                    )
                )
                conn = f"tcp:127.0.0.1:{port}"
            else:
                conn = str(b.connection)
            specs.append(
                ProcessSpec(
                    "mavlink_bridge", "mavlink_bridge", f"{PKG}.nodes.mavlink_bridge", ns,
                    parameters={"boat_index": b.index, "connection": conn,
                                "arrival_radius": float(s.arrival_radius), "auto_arm": True, **sim_time},
                    boat=b.name,
                )
            )
        specs.append(
            ProcessSpec("planner", "planner", f"{PKG}.nodes.planner", ns,
                        parameters=planner_parameters(fleet, b, journal_dir), boat=b.name)
        )
    clock: dict[str, Any] = {"time_scale": float(s.time_scale), "rate": float(s.clock_rate)}
    if clock_subscribers > 0:
        clock["wait_for_subscribers"] = sum(1 for sp in specs if sp.ros) + int(clock_subscribers)
    specs.append(ProcessSpec("sim_clock", "sim_clock", f"{PKG}.nodes.sim_clock", parameters=clock))
    return specs


def radios_off(fleet: FleetConfig) -> bool:
    """A range of 0 (fraction or metres) means no communication at all, as in the core simulator."""
    c = fleet.comms
    return (c.comm_range is not None and c.comm_range <= 0) or (c.comm_range_m is not None and c.comm_range_m <= 0)


def planner_parameters(fleet: FleetConfig, boat: BoatConfig, journal_dir: str | Path | None) -> dict[str, Any]:
    """The planner's parameters for one boat (names from nodes/planner.py), fleet 'planner' extras last.

    With the radios off (range 0) planners do not broadcast (comm_period 0), so nothing is sent or counted,
    exactly like ``simulate_team``'s disabled channel.
    """
    theta = boat.theta or fleet.theta
    params: dict[str, Any] = {
        "boat_index": boat.index,
        "horizon": int(fleet.horizon),
        "seed": int(fleet.seed),
        "comm_period": 0 if radios_off(fleet) else int(fleet.comms.comm_period),
        "arrival_radius": float(fleet.sim.arrival_radius),
        "gamma": float(fleet.gamma),
        "n_boats": int(fleet.n_boats),
        "use_sim_time": True,
    }
    if theta:
        params["theta_file"] = str(theta)
    if journal_dir is not None:
        params["journal_path"] = str(Path(journal_dir) / f"{boat.name}.journal")
    params.update(_plain(dict(fleet.planner)))
    return params


def launch_entries(specs: Sequence[ProcessSpec]) -> list[dict[str, Any]]:
    """What launch/fleet.launch.py creates, as plain data (tested here; the launch file only maps it).

    ROS nodes -> ``launch_ros.actions.Node(**entry['node'])``; plain executables (the MAVLink simulator) ->
    ``launch.actions.ExecuteProcess(cmd=entry['cmd'])`` via ``ros2 run``.
    """
    out: list[dict[str, Any]] = []
    for s in specs:
        if s.ros:
            out.append({
                "kind": "node",
                "node": {
                    "package": PKG,
                    "executable": s.executable,
                    "name": s.name,
                    "namespace": s.namespace or "/",
                    "parameters": [_plain(dict(s.parameters))],
                    "arguments": list(s.args),
                    "output": "screen",
                },
            })
        else:
            out.append({"kind": "process", "cmd": ["ros2", "run", PKG, s.executable, *s.args], "name": s.key})
    return out
