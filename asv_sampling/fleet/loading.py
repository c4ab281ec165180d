"""Fleet loading: one YAML (+ command-line overrides) -> a validated :class:`~.model.FleetConfig`.

Pure Python (no rclpy), tested without a ROS graph; ``fleet/placement.py`` puts the result on its field and
``fleet/processes.py`` turns it into the processes of a mission. Every key is optional; a key left out takes the default shown here.
``config/fleet_default.yaml``, read when no fleet file is given, is a complete example (it sets
``time_limit: 300``, ``sim.time_scale: 10`` and ``sim.max_turn_rate: 1.0``)::

    field: fields/demo_bay.npz      # scoremap file; relative paths: the YAML's folder, then config/
    field_options: {}               # keyword options of core.scoremaps.load_scoremap
    geo_origin: null                # [lat, lon] of map x=y=0 overriding the field's (MAVLink needs one)
    n_boats: 3                      # without a 'boats' list; never fewer than the boats listed
    horizon: 80                     # samples after the start cell
    seed: 0
    gamma: 0.99
    start: corners                  # same | random | corners | dock | "R,C;R,C" (for boats without 'start');
                                    # corners: each boat on the navigable cell nearest a map corner (fits any field)
    dock: null                      # the launch point of start: dock: [row, col] or {lat: L, lon: L}
    theta: null                     # θ file for every boat (null: the shipped config/theta_default.yaml)
    autopilot: sim                  # sim | mavlink-sim | mavlink (default of boats without one)
    time_limit: 600                 # wall seconds before fleet_mission stops waiting
    lost_after: 10.0                # wall seconds without a pose before a boat counts as lost (it may rejoin)
    comms: {comm_range: 0.2, comm_range_m: null, comm_period: 10, loss_probability: 0.0, latency: 0.0,
            bandwidth: 0.0, queue_limit: 50, silence_timeout: 30.0, seed: null}
    sim: {time_scale: 20.0, max_speed: 2.0, max_turn_rate: 1.5, pose_rate: 2.0, clock_rate: 50.0,
          arrival_radius: 1.0, fail_at: {}}   # fail_at: {boat_name: mission seconds}
    mavlink: {base_port: 5760, port_step: 10, speedup: null}   # speedup: the autopilots' own speed (SITL
                                    # --speedup, 1 for real boats); sim.time_scale must equal it (see _tie_clock)
    planner: {}                     # extra planner parameters (nodes/planner_params.py names), passed through;
                                    # adaptive: true (+ adaptive_* settings) plans on the posterior; the adaptive
                                    # and gp_ucb ones are checked here (check_planner)
    truth: {field: null, noise_std: 0.0, seed: null}   # rehearsal truth field -> sensor_sim per boat (null: off);
                                    # field: a scoremap file, prior, shifted:DX,DY, perturbed:S or a paper
                                    # distribution (core/truth.py); seed null: the mission seed
    network: {}                     # a fleet on a real radio: domains, hosts, discovery (fleet/network.py)
    start_at: null                  # UTC start of every boat, "2025-06-01T08:00:00Z" (fleet/network.py)
    boats:
      - {name: boat0, start: [r, c], theta: FILE, autopilot: sim, connection: "tcp:127.0.0.1:5760"}

What belongs to one field: cells (``dock: [row, col]``, start cells, ``boats[i].start``) and geodetic points
(``dock: {lat, lon}``) are checked against the field only where they are used, in ``fleet/placement.py``: a dock
when ``start`` is ``dock``, start cells when they place a boat. So ``--scoremap my_field.npz`` with the default
fleet (whose ``dock`` is the built-in field's ramp) runs from the corners of the user's field, and only
``--start dock`` without ``--dock`` is refused, naming the dock and what to pass.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from ..core.yamldoc import YamlError, parse_yaml
from ..nodes.topics import boat_name_error
from ..paths import share_path
from .model import (
    AUTOPILOTS,
    OVERRIDES,
    BoatConfig,
    CommsConfig,
    Dock,
    FleetConfig,
    FleetConfigError,
    SimConfig,
    TruthConfig,
    field_error,
)
from .network import fleet_id_of, parse_network, parse_start_at

if TYPE_CHECKING:
    from ..core.grid import Cell


# --- field checks ------------------------------------------------------------------------------------------------
_TOP_KEYS = {
    "field", "field_options", "geo_origin", "n_boats", "horizon", "seed", "gamma", "start", "theta", "autopilot",
    "time_limit", "comms", "sim", "mavlink", "planner", "boats", "lost_after", "truth", "dock", "signing", "network",
    "start_at",
}
_BOAT_KEYS = {"name", "start", "theta", "autopilot", "connection"}


def default_config_path() -> Path:
    return share_path("config", "fleet_default.yaml")



def _num(src: str, key: str, v: Any, *, lo: float | None = None, lo_open: bool = False, hi: float | None = None,
         integer: bool = False) -> Any:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise field_error(src, key, f"must be a number, got {v!r}")
    if integer and (not isinstance(v, int) and not float(v).is_integer()):
        raise field_error(src, key, f"must be an integer, got {v!r}")
    if not math.isfinite(float(v)):
        raise field_error(src, key, f"must be finite, got {v!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise field_error(src, key, f"must be {'>' if lo_open else '>='} {lo}, got {v!r}")
    if hi is not None and v > hi:
        raise field_error(src, key, f"must be <= {hi}, got {v!r}")
    return int(v) if integer else float(v)


def _cell(src: str, key: str, v: Any) -> Cell:
    if isinstance(v, str):
        parts = v.replace(" ", "").split(",")
    elif isinstance(v, Sequence):
        parts = list(v)
    else:
        raise field_error(src, key, f"must be [row, col], got {v!r}")
    if len(parts) != 2:
        raise field_error(src, key, f"must be [row, col], got {v!r}")
    try:
        r, c = (int(p) for p in parts)
    except (TypeError, ValueError):
        raise field_error(src, key, f"must be two integers [row, col], got {v!r}") from None
    if r < 0 or c < 0:
        raise field_error(src, key, f"row and col must be >= 0, got {v!r}")
    return (r, c)


def parse_start(value: Any, src: str = "--start", key: str = "start") -> str | list[Cell]:
    """'same' | 'random' | 'corners' | 'dock' | 'R,C;R,C' | [[r,c], ...] -> kind or list of cells.

    Kinds and the "R,C;R,C" syntax are the team simulator's (``core.team.START_KINDS``, ``parse_cells``), plus
    the fleet's own ``dock`` (every boat from the ``dock`` point); a TeamError becomes a FleetConfigError naming
    the field.
    """
    from ..core.team import START_KINDS, TeamError, parse_cells  # core.team pulls numba: not at --help time

    kinds = (*START_KINDS, "dock")
    if isinstance(value, str):
        v = value.strip()
        if v in kinds:
            return v
        if not any(ch.isdigit() for ch in v):
            raise field_error(src, key, f"must be one of {', '.join(kinds)} or 'R,C[;R,C...]', got {value!r}")
        try:
            cells = parse_cells(v)
        except TeamError as exc:
            raise field_error(src, key, str(exc)) from None
        return [_cell(src, f"{key}[{i}]", c) for i, c in enumerate(cells)]
    if isinstance(value, Sequence) and value:
        return [_cell(src, f"{key}[{i}]", c) for i, c in enumerate(value)]
    raise field_error(src, key, f"must be one of {', '.join(kinds)} or a list of [row, col], got {value!r}")


def parse_dock(value: Any, src: str = OVERRIDES, key: str = "dock") -> Dock | None:
    """``[row, col]`` / ``"R,C"`` (a cell) or ``{lat: L, lon: L}`` (degrees) -> Dock; None stays None."""
    if value is None:
        return None
    if isinstance(value, Mapping):
        _check_keys(src, key, value, {"lat", "lon"})
        if set(value) != {"lat", "lon"}:
            raise field_error(src, key, f"a geodetic dock needs both lat and lon, got {dict(value)!r}")
        return Dock(lat_lon=(_num(src, f"{key}.lat", value["lat"], lo=-90, hi=90),
                             _num(src, f"{key}.lon", value["lon"], lo=-180, hi=180)), named_in=(src, key))
    if isinstance(value, str | Sequence):
        return Dock(cell=_cell(src, key, value), named_in=(src, key))
    raise field_error(src, key, f"must be [row, col] or {{lat: L, lon: L}}, got {value!r}")


def _resolve_file(src_dir: Path | None, value: Any, src: str, key: str) -> str:
    if not isinstance(value, str) or not value:
        raise field_error(src, key, f"must be a file path, got {value!r}")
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
        raise field_error(src, key, f"must be a mapping, got {type(v).__name__} {v!r}")
    return dict(v)


def _check_keys(src: str, where: str, d: Mapping, allowed: set[str]) -> None:
    unknown = sorted(set(map(str, d)) - allowed)
    if unknown:
        raise FleetConfigError(f"{src}: unknown field(s) {unknown} in {where}; known: {sorted(allowed)}")


def _overridable(raw: Mapping[str, Any], ov: Mapping[str, Any], src: str, key: str, flag: str, default: Any,
                 **limits: Any) -> Any:
    """A number from the file (checked even when overridden), then the command line's value if given."""
    value = _num(src, key, raw.get(key, default), **limits)
    if key in ov:
        value = _num(OVERRIDES, flag, ov[key], **limits)
    return value


# --- loading -----------------------------------------------------------------------------------------------------
def load_fleet(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> FleetConfig:
    """Read a fleet YAML (default ``config/fleet_default.yaml``) and apply CLI ``overrides``.

    Override keys (all optional, ``None`` = not given): ``scoremap``, ``boats`` (count), ``comm_range``
    (fraction of D_max), ``comm_range_m``, ``comm_period``, ``horizon``, ``seed``, ``start``, ``dock`` ('R,C';
    implies start dock unless ``start`` is given), ``autopilot``, ``connections`` (list or 'C0;C1'),
    ``time_scale``, ``loss``, ``time_limit``, ``fail_at`` ({boat: s}), ``truth`` (a truth spec replacing
    ``truth.field``), ``adaptive`` (True: ``planner.adaptive: true``).
    Raises FleetConfigError naming the file, field and value.
    """
    p = Path(path) if path is not None else default_config_path()
    src = str(p)
    try:
        data = p.read_bytes()
        text = data.decode("utf-8")
    except OSError as exc:
        raise FleetConfigError(f"{src}: cannot read fleet file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise FleetConfigError(f"{src}: not a UTF-8 text file (byte {exc.start}: {exc.reason})") from None
    try:
        raw = parse_yaml(text)
    except YamlError as exc:
        raise FleetConfigError(f"{src}: invalid YAML{exc.where()}: {exc.problem}") from None
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise FleetConfigError(f"{src}: top level must be a mapping of fields, got {type(raw).__name__}")
    return fleet_from_dict(raw, src=src, src_dir=p.parent, overrides=overrides, fleet_id=fleet_id_of(data))


def fleet_from_dict(
    raw: Mapping[str, Any],
    src: str = "<dict>",
    src_dir: Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    fleet_id: str | None = None,
) -> FleetConfig:
    """Validate a fleet mapping (the YAML's content) plus overrides; see :func:`load_fleet`. ``fleet_id``: the
    fleet file's identity (default: that of the mapping's YAML dump)."""
    ov = {k: v for k, v in (overrides or {}).items() if v is not None}
    _check_keys(src, "the fleet file", raw, _TOP_KEYS)
    field_path = _resolve_file(src_dir, raw.get("field", "fields/demo_bay.npz"), src, "field")
    if "scoremap" in ov:
        field_path = _resolve_file(None, str(ov["scoremap"]), OVERRIDES, "--scoremap")
    field_options = _mapping(src, "field_options", raw.get("field_options"))
    geo_origin = _geo_origin(src, raw.get("geo_origin"))
    horizon = _overridable(raw, ov, src, "horizon", "--horizon", 80, lo=1, integer=True)
    seed = _overridable(raw, ov, src, "seed", "--seed", 0, lo=0, integer=True)
    gamma = _num(src, "gamma", raw.get("gamma", 0.99), lo=0, hi=1)
    time_limit = _overridable(raw, ov, src, "time_limit", "--time-limit", 600.0, lo=0, lo_open=True)
    lost_after = _num(src, "lost_after", raw.get("lost_after", 10.0), lo=0, lo_open=True)
    start = parse_start(raw.get("start", "corners"), src, "start")
    if "start" in ov:
        start = parse_start(ov["start"], OVERRIDES, "--start")
    dock = parse_dock(raw.get("dock"), src, "dock")
    if "dock" in ov:  # --dock R,C: that dock, and every boat from it unless --start says otherwise
        dock = parse_dock(ov["dock"], OVERRIDES, "--dock")
        start = start if "start" in ov else "dock"
    if start == "dock" and dock is None:
        raise field_error(OVERRIDES if "start" in ov else src, "start",
                          "'dock' needs a launch point: set 'dock: [row, col]' (or {lat: L, lon: L}) or --dock R,C")
    theta = raw.get("theta")
    if theta is not None:
        theta = _resolve_file(src_dir, theta, src, "theta")
    default_ap = raw.get("autopilot", "sim")
    if default_ap not in AUTOPILOTS:
        raise field_error(src, "autopilot", f"must be one of {', '.join(AUTOPILOTS)}, got {default_ap!r}")
    comms = _comms(src, _mapping(src, "comms", raw.get("comms")), ov)
    sim = _sim(src, _mapping(src, "sim", raw.get("sim")), ov)
    base_port, port_step, speedup = _mavlink(src, _mapping(src, "mavlink", raw.get("mavlink")))
    sim = _tie_clock(src, sim, speedup, time_scale_given="time_scale" in ov or "time_scale" in (raw.get("sim") or {}))
    planner = _mapping(src, "planner", raw.get("planner"))
    if ov.get("adaptive"):  # --adaptive
        planner["adaptive"] = True
    planner = check_planner(planner, OVERRIDES if ov.get("adaptive") else src)
    signing = raw.get("signing", True)  # YAML reads on / off as true / false
    if not isinstance(signing, bool):
        raise field_error(src, "signing", f"must be on or off, got {signing!r}")
    truth = _truth(src, src_dir, raw.get("truth"), ov)
    boats = _boats(src, src_dir, raw, ov, default_ap)
    unknown_fail = sorted(set(sim.fail_at) - {b.name for b in boats})
    if unknown_fail:
        raise field_error(src, "sim.fail_at", f"names boats not in the fleet: {unknown_fail}")
    if "start" in ov or "dock" in ov:  # an explicit --start (or --dock) beats per-boat starts in the file
        boats = tuple(replace(b, start=None) for b in boats)
    network = parse_network(src, raw.get("network"), [b.name for b in boats], src_dir)
    start_at = parse_start_at(src, raw.get("start_at"))
    if fleet_id is None:
        fleet_id = fleet_id_of(yaml.safe_dump(dict(raw), sort_keys=True).encode())
    return FleetConfig(
        field=field_path, field_options=field_options, boats=boats, horizon=horizon, seed=seed, gamma=gamma,
        start=start, dock=dock, theta=theta, time_limit=time_limit, geo_origin=geo_origin, comms=comms, sim=sim,
        mavlink_base_port=base_port, mavlink_port_step=port_step, mavlink_speedup=speedup, lost_after=lost_after,
        planner=planner, truth=truth, signing=signing, network=network, start_at=start_at, fleet_id=fleet_id,
        source=src, field_source=OVERRIDES if "scoremap" in ov else src,
        start_source=OVERRIDES if ("start" in ov or "dock" in ov) else src,
    )


def _geo_origin(src: str, geo: Any) -> tuple[float, float] | None:
    if geo is None:
        return None
    if not isinstance(geo, Sequence) or isinstance(geo, str) or len(geo) != 2:
        raise field_error(src, "geo_origin", f"must be [lat, lon], got {geo!r}")
    return (_num(src, "geo_origin[0]", geo[0], lo=-90, hi=90), _num(src, "geo_origin[1]", geo[1], lo=-180, hi=180))


def _truth(src: str, src_dir: Path | None, t: Any, ov: Mapping[str, Any]) -> TruthConfig:
    """The ``truth`` block (null or a mapping); --truth SPEC replaces its field. A spec with a file suffix is a
    truth scoremap file, resolved like ``field``; anything else must be a spec ``core.truth`` knows."""
    from ..core.truth import TruthError, check_truth_spec

    t = _mapping(src, "truth", t)
    _check_keys(src, "truth", t, set(TruthConfig.__dataclass_fields__))
    spec, fsrc = t.get("field"), src
    if "truth" in ov:
        spec, fsrc = ov["truth"], OVERRIDES
    if spec is not None:
        if not isinstance(spec, str) or not spec.strip():
            raise field_error(fsrc, "truth.field", f"must be a truth spec or file, got {spec!r}")
        if Path(spec).suffix and ":" not in spec:
            spec = _resolve_file(src_dir if fsrc == src else None, spec, fsrc, "truth.field")
        try:
            check_truth_spec(spec)
        except TruthError as exc:
            raise field_error(fsrc, "truth.field", str(exc)) from None
    seed = t.get("seed")
    return TruthConfig(
        field=spec,
        noise_std=_num(src, "truth.noise_std", t.get("noise_std", 0.0), lo=0),
        seed=None if seed is None else _num(src, "truth.seed", seed, lo=0, integer=True),
    )



def check_planner(planner: Mapping[str, Any], src: str) -> dict[str, Any]:
    """The ``planner`` block with its adaptive and gp_ucb parameters checked by the planner's own validators
    (``nodes/planner_params.py``; integers given for decimals become decimals, as ROS needs) and ``adaptive: true``
    refused for a method that cannot learn. Why here: a fleet must fail before it starts, naming the file and field,
    not as a planner exiting 2 mid-launch. Other keys pass through verbatim."""
    from ..core.adaptive_boat import planner_method
    from ..core.mission import MissionError
    from ..nodes.planner_params import ADAPTIVE_PARAMS, SPECS
    from .processes import FLEET_METHOD

    specs = {sp.name: sp for sp in SPECS}
    out = dict(planner)
    for key, value in planner.items():
        if not str(key).startswith(("adaptive", "gp_ucb")):
            continue
        if key not in ADAPTIVE_PARAMS:
            raise field_error(src, f"planner.{key}", f"is not a planner parameter; known: {', '.join(ADAPTIVE_PARAMS)}")
        default = specs[key].default
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not type(default):
            raise field_error(src, f"planner.{key}", f"must be a {type(default).__name__}, got {value!r}")
        why = specs[key].validator(value) if specs[key].validator is not None else None
        if why:
            raise field_error(src, f"planner.{key}", f"{why}, got {value!r}")
        out[key] = value
    if out.get("adaptive"):
        try:
            planner_method(str(out.get("method", FLEET_METHOD)), True)
        except MissionError as exc:
            raise field_error(src, "planner.adaptive", str(exc)) from None
    return out


def _comms(src: str, c: Mapping[str, Any], ov: Mapping[str, Any]) -> CommsConfig:
    """The ``comms`` block; --comm-range / --comm-range-m replace both range keys (only one may be set)."""
    _check_keys(src, "comms", c, set(CommsConfig.__dataclass_fields__))
    cr = c.get("comm_range", 0.2)
    crm = c.get("comm_range_m")
    if "comm_range" in ov:
        cr, crm = ov["comm_range"], None
    if "comm_range_m" in ov:
        cr, crm = None, ov["comm_range_m"]
    if cr is not None and crm is not None:
        raise field_error(src, "comms.comm_range_m", f"give comm_range or comm_range_m, not both ({cr!r}, {crm!r})")
    csrc = OVERRIDES if ("comm_range" in ov or "comm_range_m" in ov) else src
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
        comms = replace(comms, comm_period=_num(OVERRIDES, "--comm-period", ov["comm_period"], lo=1, integer=True))
    if "loss" in ov:
        comms = replace(comms, loss_probability=_num(OVERRIDES, "--loss", ov["loss"], lo=0, hi=1))
    return comms


def _sim(src: str, s: Mapping[str, Any], ov: Mapping[str, Any]) -> SimConfig:
    """The ``sim`` block; --fail-at adds to (or replaces entries of) ``sim.fail_at``."""
    _check_keys(src, "sim", s, set(SimConfig.__dataclass_fields__))
    fail_at = {str(k): _num(src, f"sim.fail_at.{k}", v, lo=0)
               for k, v in _mapping(src, "sim.fail_at", s.get("fail_at")).items()}
    if "fail_at" in ov:
        fail_at.update({str(k): _num(OVERRIDES, f"--fail-at {k}", v, lo=0) for k, v in dict(ov["fail_at"]).items()})
    d = SimConfig()

    def positive(key: str, default: float) -> float:
        return _num(src, f"sim.{key}", s.get(key, default), lo=0, lo_open=True)

    sim = SimConfig(
        time_scale=positive("time_scale", d.time_scale), max_speed=positive("max_speed", d.max_speed),
        max_turn_rate=positive("max_turn_rate", d.max_turn_rate), pose_rate=positive("pose_rate", d.pose_rate),
        clock_rate=positive("clock_rate", d.clock_rate), arrival_radius=positive("arrival_radius", d.arrival_radius),
        fail_at=fail_at,
    )
    if "time_scale" in ov:
        sim = replace(sim, time_scale=_num(OVERRIDES, "--time-scale", ov["time_scale"], lo=0, lo_open=True))
    return sim


def _mavlink(src: str, m: Mapping[str, Any]) -> tuple[int, int, float | None]:
    """(base_port, port_step) of the simulated autopilots, and the autopilots' speedup (None: not given)."""
    _check_keys(src, "mavlink", m, {"base_port", "port_step", "speedup"})
    base_port = _num(src, "mavlink.base_port", m.get("base_port", 5760), lo=1, hi=65535, integer=True)
    port_step = _num(src, "mavlink.port_step", m.get("port_step", 10), lo=1, integer=True)
    sp = m.get("speedup")
    speedup = None if sp is None else _num(src, "mavlink.speedup", sp, lo=0, lo_open=True)
    return base_port, port_step, speedup


def _tie_clock(src: str, sim: SimConfig, speedup: float | None, time_scale_given: bool) -> SimConfig:
    """The one place tying the mission clock to the autopilots' clock.

    Why: mission time (sim_clock, ``sim.time_scale`` x wall) stamps every sample, paces the comms model and the
    planners' time budget; an autopilot (ArduPilot SITL ``--speedup``, or 1 for a real boat) moves the boat at its
    own speed. Two different speeds make every mission-time figure wrong, silently. So with ``mavlink.speedup``
    given, ``sim.time_scale`` follows it when not given, and a different explicit one is refused. (mavlink-sim
    boats: the simulator is started at ``sim.time_scale``, see :func:`autopilot_speedup`.)
    """
    if speedup is None or sim.time_scale == speedup:
        return sim
    if not time_scale_given:
        return replace(sim, time_scale=speedup)
    raise field_error(src, "sim.time_scale",
                      f"{sim.time_scale:g} differs from mavlink.speedup {speedup:g}: the mission clock must run at "
                      f"the autopilots' speed (SITL --speedup; 1 for real boats); set sim.time_scale: {speedup:g} "
                      "or leave it out")



def _boats(src: str, src_dir: Path | None, raw: Mapping[str, Any], ov: Mapping[str, Any],
           default_ap: str) -> tuple[BoatConfig, ...]:
    """The listed boats, then default ones up to ``n_boats`` (or --boats); names unique, connections checked."""
    listed = raw.get("boats") or []
    if not isinstance(listed, Sequence) or isinstance(listed, str):
        raise field_error(src, "boats", f"must be a list of boat mappings, got {listed!r}")
    n = _num(src, "n_boats", raw.get("n_boats", max(len(listed), 1) if listed else 3), lo=1, integer=True)
    if "boats" in ov:
        n = _num(OVERRIDES, "--boats", ov["boats"], lo=1, integer=True)
    else:
        n = max(n, len(listed))
    boats = [_boat(src, src_dir, i, listed[i] if i < len(listed) else {}, default_ap, ov.get("autopilot"))
             for i in range(n)]
    if len({b.name for b in boats}) != len(boats):
        raise field_error(src, "boats", f"boat names must be unique, got {[b.name for b in boats]}")
    if "connections" in ov:
        boats = _with_connections(boats, ov["connections"])
    for b in boats:
        if b.autopilot == "mavlink" and not b.connection:
            raise field_error(src, f"boats[{b.index}].connection",
                       f"boat {b.name} uses autopilot 'mavlink' and needs a connection string (or --connections)")
    return tuple(boats)


def _boat(src: str, src_dir: Path | None, i: int, b: Any, default_ap: str, override_ap: str | None) -> BoatConfig:
    """Boat ``i`` from its mapping in the file ({} for a default boat); --autopilot (``override_ap``) beats the
    boat's own autopilot, which beats the fleet's default."""
    where = f"boats[{i}]"
    if not isinstance(b, Mapping):
        raise field_error(src, where, f"must be a mapping, got {b!r}")
    _check_keys(src, where, b, _BOAT_KEYS)
    name = b.get("name", f"boat{i}")
    if boat_name_error(name):
        raise field_error(src, f"{where}.name", f"must be a ROS name (letter, then letters/digits/_), got {name!r}")
    ap = b.get("autopilot", default_ap) if override_ap is None else override_ap
    if ap not in AUTOPILOTS:
        raise field_error(src, f"{where}.autopilot", f"must be one of {', '.join(AUTOPILOTS)}, got {ap!r}")
    conn = b.get("connection")
    if conn is not None and (not isinstance(conn, str) or not conn.strip()):
        raise field_error(src, f"{where}.connection", f"must be a connection string, got {conn!r}")
    bt = b.get("theta")
    return BoatConfig(
        name=name,
        index=i,
        start=None if b.get("start") is None else _cell(src, f"{where}.start", b["start"]),
        theta=None if bt is None else _resolve_file(src_dir, bt, src, f"{where}.theta"),
        autopilot=ap,
        connection=conn,
    )


def _with_connections(boats: list[BoatConfig], conns: Any) -> list[BoatConfig]:
    """--connections: one MAVLink connection string per boat, in boat order (list or 'C0;C1')."""
    conns = [x.strip() for x in conns.split(";") if x.strip()] if isinstance(conns, str) else list(conns)
    if len(conns) != len(boats):
        raise field_error(OVERRIDES, "--connections", f"{len(conns)} connection(s) given for {len(boats)} boats: {conns}")
    return [replace(b, connection=cs) for b, cs in zip(boats, conns, strict=True)]

