"""The processes of a mission: a :class:`FleetConfig` -> the list of :class:`ProcessSpec` to start.

Why one place: ``fleet_mission`` and ``launch/fleet.launch.py`` must start exactly the same nodes with the same
parameters, so both map :func:`build_processes` output onto their own process machinery. Pure Python (no rclpy):
it is tested as data, without a ROS graph.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from ..core.geodesy import enu_to_geodetic
from .model import (
    BoatConfig,
    FleetConfig,
    autopilot_speedup,
    field_error,
    key_store_path,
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

    key = KeyStore(key_store_path(fleet.source)).mavlink_key_path(b.name)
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
