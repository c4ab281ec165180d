"""The processes of a mission: a :class:`FleetConfig` -> the list of :class:`ProcessSpec` to start.

Why one place: ``fleet_mission`` and ``launch/fleet.launch.py`` must start exactly the same nodes with the same
parameters, so both map :func:`build_processes` output onto their own process machinery. Pure Python (no rclpy):
it is tested as data, without a ROS graph.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from ..core.geodesy import enu_to_geodetic
from .model import (
    BoatConfig,
    FleetConfig,
    autopilot_speedup,
    field_error,
    mavlink_port,
    radios_off,
    truth_seed,
)
from .placement import load_field, with_starts

if TYPE_CHECKING:
    from ..core.grid import Grid

PKG = "asv_sampling"


@dataclass(frozen=True)
class ProcessSpec:
    """One process of a mission: a ROS node (``ros=True``) or a plain executable (e.g. the MAVLink simulator).

    ``executable`` is the console script (``ros2 run asv_sampling <executable>``), ``module`` the Python module
    that ``procs.spawn_module`` runs; ``args`` precede any ``--ros-args``. ``env``: variables this process needs
    beyond its computer's (the fleet participant's radio profile). ``argv``: a program that is not one of ours
    (the Fast DDS discovery server), run as it is.
    """

    name: str
    executable: str
    module: str
    namespace: str = ""
    parameters: Mapping[str, Any] = field(default_factory=dict)
    args: tuple[str, ...] = ()
    ros: bool = True
    boat: str | None = None
    env: Mapping[str, str] = field(default_factory=dict)
    argv: tuple[str, ...] = ()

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


def build_processes(
    fleet: FleetConfig, grid: Grid | None = None, journal_dir: str | Path | None = None, clock_subscribers: int = 0
) -> list[ProcessSpec]:
    """Every process of the mission, in start order: scoremap_publisher, comms_emulator, per boat
    (simulator or MAVLink chain, sensor_sim with a ``truth`` field, then planner), sim_clock last (simulated
    time starts when it does).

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
    specs = [_scoremap_publisher(fleet), _comms_emulator(fleet)]
    for b in fleet.boats:
        specs += _autopilot_chain(fleet, b, grid)
        if fleet.truth.field is not None:
            specs.append(_sensor_sim(fleet, b))
        specs.append(ProcessSpec("planner", "planner", f"{PKG}.nodes.planner", f"/{b.name}",
                                 parameters=planner_parameters(fleet, b, journal_dir), boat=b.name))
    clock: dict[str, Any] = {"time_scale": float(fleet.sim.time_scale), "rate": float(fleet.sim.clock_rate)}
    if clock_subscribers > 0:
        clock["wait_for_subscribers"] = sum(1 for sp in specs if sp.ros) + int(clock_subscribers)
    specs.append(ProcessSpec("sim_clock", "sim_clock", f"{PKG}.nodes.sim_clock", parameters=clock))
    return specs


_SIM_TIME = {"use_sim_time": True}


# --- one computer of a fleet on a real radio (docs/DEPLOY.md) ------------------------------------------------------
BOAT_RECORDER = "boat_recorder"
SHORE_STATION = "shore_station"


def boat_uses_sim_time(fleet: FleetConfig) -> bool:
    """A boat runs its own simulated clock (``sim.time_scale`` x wall, from its own start) in a rehearsal; real
    boats (time scale 1) run on the wall clock: GPS-disciplined UTC, no shared /clock."""
    return float(fleet.sim.time_scale) != 1.0


def find_boat(fleet: FleetConfig, boat: str | int) -> BoatConfig:
    """Boat ``boat`` (its name or index) of the fleet; FleetConfigError naming the fleet file otherwise."""
    for b in fleet.boats:
        if str(boat) in (b.name, str(b.index)):
            return b
    raise field_error(fleet.source, "boats", f"has no boat {boat!r} (boats: {', '.join(b.name for b in fleet.boats)})")


def build_boat_processes(fleet: FleetConfig, boat: str | int, out_dir: str | Path, grid: Grid | None = None,
                         clock_offset: float = 0.0, record: bool = True, storage: str = "mcap") -> list[ProcessSpec]:
    """Every process of one boat's computer, in start order (docs/DEPLOY.md, "Bring-up"): its scoremap publisher
    (the map from the fleet file: no shore needed to plan), its own sim_clock in a rehearsal, its simulator or
    MAVLink chain, sensor_sim with a ``truth`` field, its planner (cumulative broadcasts, journal in
    ``out_dir/journal``), its radio node (the computer's one fleet participant) and its recorder (``out_dir``),
    whose exit ends the boat's bring-up. Lifecycle nodes start unconfigured: the recorder configures them at once
    and activates them at the start. ``clock_offset``: a rehearsal's error of this computer's clock, in seconds.
    """
    from .network import fleet_key_store, fleet_process_env

    if grid is None:
        grid = load_field(fleet)
    if any(b.start is None for b in fleet.boats):
        fleet = with_starts(fleet, grid)
    b = find_boat(fleet, boat)
    out = Path(out_dir).resolve()
    sim_time = boat_uses_sim_time(fleet)
    clock = {"use_sim_time": sim_time}
    specs = [replace(_scoremap_publisher(fleet), parameters={**_scoremap_publisher(fleet).parameters, **clock})]
    if sim_time:
        specs.append(ProcessSpec("sim_clock", "sim_clock", f"{PKG}.nodes.sim_clock", parameters={
            "time_scale": float(fleet.sim.time_scale), "rate": float(fleet.sim.clock_rate), "autostart": False}))
    for spec in _autopilot_chain(fleet, b, grid):
        own = {**spec.parameters, **clock} if spec.ros else {}
        if spec.executable == "mavlink_bridge":
            own["autostart"] = False
        specs.append(replace(spec, parameters=own))
    if fleet.truth.field is not None:
        specs.append(replace(_sensor_sim(fleet, b), parameters={**_sensor_sim(fleet, b).parameters, **clock}))
    planner = {**planner_parameters(fleet, b, out / "journal"), **clock, "autostart": False, "cumulative": True,
               "fleet_id": fleet.fleet_id, "time_scale": float(fleet.sim.time_scale),
               "wall_clock_offset": float(clock_offset)}
    specs.append(ProcessSpec("planner", "planner", f"{PKG}.nodes.planner", f"/{b.name}", parameters=planner,
                             boat=b.name))
    net = fleet.network
    radio = {"boat_index": b.index, "n_boats": fleet.n_boats,
             "digest_period": float(net.digest_period), "status_period": float(net.status_period),
             "range_gate": bool(net.range_gate),
             "comm_range": -1.0 if fleet.comms.comm_range is None else float(fleet.comms.comm_range),
             "comm_range_m": -1.0 if fleet.comms.comm_range_m is None else float(fleet.comms.comm_range_m),
             "fleet_id": fleet.fleet_id, "keys": str(fleet_key_store(fleet)),
             "command_state": str(out / "commands.json"), "sender_counter": str(out / "visits_counter"),
             "auth_state": str(out / "visits_auth.json"), **clock}
    specs.append(ProcessSpec("boat_radio", "boat_radio", f"{PKG}.nodes.boat_radio", f"/{b.name}", parameters=radio,
                             boat=b.name, env=fleet_process_env(fleet, out / "params" / "fleet_radio.xml",
                                                                f"{b.name}_radio")))
    specs += _discovery_servers(fleet, b.name)
    specs.append(ProcessSpec(BOAT_RECORDER, BOAT_RECORDER, f"{PKG}.nodes.boat_recorder", f"/{b.name}", parameters={
        "fleet_file": str(Path(fleet.source).resolve()), "boat": b.name, "out_dir": str(out),
        "clock_offset": float(clock_offset), "record": bool(record), "storage": storage}, boat=b.name))
    return specs


def build_shore_processes(fleet: FleetConfig, out_dir: str | Path, *, monitor_only: bool = False,
                          send_start: bool = True, record: bool = True, start_delay: float = 0.0
                          ) -> list[ProcessSpec]:
    """The shore station's processes: a discovery server if the shore hosts one, then the shore station node (the
    shore computer's one fleet participant; its services and displays on the shore's own domain)."""
    from .network import fleet_key_store, fleet_process_env

    out = Path(out_dir).resolve()
    net = fleet.network
    params = {"fleet_file": str(Path(fleet.source).resolve()), "out_dir": str(out),
              "keys": str(fleet_key_store(fleet)), "command_period": float(net.command_period),
              "monitor_only": bool(monitor_only), "send_start": bool(send_start), "record": bool(record),
              "start_delay": float(start_delay)}
    return [*_discovery_servers(fleet, "shore"),
            ProcessSpec(SHORE_STATION, SHORE_STATION, f"{PKG}.nodes.shore_station", parameters=params,
                        env=fleet_process_env(fleet, out / "params" / "fleet_radio.xml", "shore_station"))]


def _discovery_servers(fleet: FleetConfig, computer: str) -> list[ProcessSpec]:
    import sys

    from .network import discovery_server_argv

    exe = str(Path(sys.prefix) / "bin" / "fast-discovery-server")  # shipped by the ros_fastrtps wheel
    return [ProcessSpec(f"discovery_server{i}", "fast-discovery-server", "", argv=tuple(argv), ros=False,
                        env={"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"})
            for i, argv in enumerate(discovery_server_argv(fleet, computer, exe))]


def _scoremap_publisher(fleet: FleetConfig) -> ProcessSpec:
    sm: dict[str, Any] = {"scoremap_file": fleet.field, **_SIM_TIME}
    if fleet.field_options:
        sm["loader_options"] = yaml.safe_dump(_plain(fleet.field_options), default_flow_style=True).strip()
    if fleet.geo_origin is not None:
        sm["geo_origin"] = f"{fleet.geo_origin[0]!r}, {fleet.geo_origin[1]!r}"
    return ProcessSpec("scoremap_publisher", "scoremap_publisher", f"{PKG}.nodes.scoremap_publisher", parameters=sm)


def _comms_emulator(fleet: FleetConfig) -> ProcessSpec:
    c = fleet.comms
    return ProcessSpec(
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
            **_SIM_TIME,
        },
    )


def _autopilot_chain(fleet: FleetConfig, b: BoatConfig, grid: Grid) -> list[ProcessSpec]:
    """What moves boat ``b``: kinematic_sim, or mavlink_bridge (after mavlink_boat_sim for 'mavlink-sim')."""
    ns = f"/{b.name}"
    s = fleet.sim
    x, y = grid.cell_center(b.start)
    if b.autopilot == "sim":
        return [ProcessSpec(
            "kinematic_sim", "kinematic_sim", f"{PKG}.nodes.kinematic_sim", ns,
            parameters={
                "start_x": float(x), "start_y": float(y), "initial_heading": 0.0,
                "max_speed": float(s.max_speed), "max_turn_rate": float(s.max_turn_rate),
                "rate": float(s.pose_rate), "fail_at": float(s.fail_at.get(b.name, 0.0)),
                **_SIM_TIME,
            },
            boat=b.name,
        )]
    specs = []
    if b.autopilot == "mavlink-sim":
        if grid.geo_origin is None:
            raise field_error(fleet.source, "geo_origin",
                              "--autopilot mavlink-sim needs a geodetic origin: the field has none; set geo_origin")
        lat, lon = enu_to_geodetic(x, y, grid.geo_origin[0], grid.geo_origin[1])
        port = mavlink_port(fleet, b)
        specs.append(ProcessSpec(
            "mavlink_boat_sim", "mavlink_boat_sim", f"{PKG}.cli.mavlink_boat_sim", ns,
            args=("--name", b.name, "--port", str(port), "--speedup", repr(float(autopilot_speedup(fleet))),
                  "--lat", repr(float(lat)), "--lon", repr(float(lon)),
                  "--cruise-speed", repr(float(s.max_speed)),
                  "--turn-rate", repr(math.degrees(float(s.max_turn_rate)))),
            ros=False, boat=b.name,
        ))
        conn = f"tcp:127.0.0.1:{port}"
    else:
        conn = str(b.connection)
    bridge: dict[str, Any] = {"boat_index": b.index, "connection": conn,
                              "arrival_radius": float(s.arrival_radius), "auto_arm": True, **_SIM_TIME,
                              **_signing(fleet, b)}
    if fleet.field_options.get("fence"):  # the survey polygon the grid was cut with also fences the autopilot
        bridge["fence"] = str(Path(str(fleet.field_options["fence"])).expanduser().resolve())
    specs.append(ProcessSpec("mavlink_bridge", "mavlink_bridge", f"{PKG}.nodes.mavlink_bridge", ns,
                             parameters=bridge, boat=b.name))
    return specs


def _signing(fleet: FleetConfig, b: BoatConfig) -> dict[str, Any]:
    """The bridge's signing parameters: a real autopilot's link is signed with the boat's key from the fleet's
    key store (fleet_keys init / install-signing), unless the fleet file says ``signing: off`` (the bridge then
    warns at every start); the project's simulator boats run unsigned."""
    if b.autopilot != "mavlink":
        return {"require_signing": False}
    if not fleet.signing:
        return {"require_signing": False}
    from ..core.auth import KeyStore
    from .network import fleet_key_store

    key = KeyStore(fleet_key_store(fleet)).mavlink_key_path(b.name)
    if not key.is_file():
        raise field_error(fleet.source, "signing",
                          f"boat {b.name} (autopilot: mavlink) has no MAVLink signing key at {key}: run fleet_keys "
                          f"init {fleet.source} and fleet_keys install-signing for each boat, or set signing: off "
                          "(anyone with a radio can then command the boats)")
    return {"signing_key_file": str(key.resolve()), "require_signing": True}


def _sensor_sim(fleet: FleetConfig, b: BoatConfig) -> ProcessSpec:
    """Boat ``b``'s simulated sensor: the fleet's truth field (+ noise) at each pose, on ``/<boat>/sensor``."""
    return ProcessSpec(
        "sensor_sim", "sensor_sim", f"{PKG}.nodes.sensor_sim", f"/{b.name}",
        parameters={"boat_index": b.index, "seed": truth_seed(fleet), "truth": str(fleet.truth.field),
                    "noise_std": float(fleet.truth.noise_std), **_SIM_TIME},
        boat=b.name,
    )


FLEET_METHOD = "coordinated"


def fleet_method(fleet: FleetConfig) -> str:
    """How this fleet's planners decide: its ``planner.method``, else ``FLEET_METHOD``."""
    return str(fleet.planner.get("method", FLEET_METHOD))


def fleet_brain_method(fleet: FleetConfig) -> str:
    """The method's name as ``run_experiments`` and ``simulate_team`` know it: ``adaptive:METHOD`` when the planners
    plan on the posterior (``planner.adaptive``), else :func:`fleet_method` (the report and the kernel warm-up)."""
    method = fleet_method(fleet)
    return f"adaptive:{method}" if fleet.planner.get("adaptive") and not method.startswith("adaptive:") else method


def planner_parameters(fleet: FleetConfig, boat: BoatConfig, journal_dir: str | Path | None) -> dict[str, Any]:
    """The planner's parameters for one boat (names from nodes/planner.py), fleet 'planner' extras last.

    A fleet plans with ``FLEET_METHOD`` unless its ``planner.method`` says otherwise: boats that model their
    teammates from the roster share the work, where the paper's ``policy`` (the planner node's own default, for a
    boat run alone) lets boats from one dock shadow each other.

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
        "fleet_starts": ";".join(f"{b.start[0]},{b.start[1]}" for b in fleet.boats if b.start is not None),
        "comm_range": -1.0 if fleet.comms.comm_range is None else float(fleet.comms.comm_range),
        "comm_range_m": -1.0 if fleet.comms.comm_range_m is None else float(fleet.comms.comm_range_m),
        "use_sim_time": True,
        "method": fleet_method(fleet),
    }
    if theta:
        params["theta_file"] = str(theta)
    if journal_dir is not None:
        params["journal_path"] = str(Path(journal_dir) / f"{boat.name}.journal")
    params.update(_plain(dict(fleet.planner)))
    return params
