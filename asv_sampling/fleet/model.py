"""The fleet's model: what one mission is (boats, radio, simulated time, truth, dock) as frozen dataclasses.

Why apart from the YAML: the runner, the process builder, the launch plan and the recorder read a
:class:`FleetConfig` and never a file; ``fleet/loading.py`` makes one from a fleet YAML (+ command-line
overrides) and ``fleet/placement.py`` puts it on its field (grid, truth, dock and start cells). Pure Python.
The file format and every default: ``fleet/loading.py``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..core.grid import Cell

AUTOPILOTS = ("sim", "mavlink-sim", "mavlink")
OVERRIDES = "command line"  # the source named in errors about command-line overrides


class FleetConfigError(ValueError):
    """An invalid fleet description or override; the message names file, field and value."""


@dataclass(frozen=True)
class BoatConfig:
    """One boat: its name (namespace), index (RNG stream, tie-break), start cell, θ, autopilot link."""

    name: str
    index: int
    start: Cell | None = None
    theta: str | None = None
    autopilot: str = "sim"
    connection: str | None = None


@dataclass(frozen=True)
class CommsConfig:
    """The emulated radio: range (fraction of D_max or metres; None: unlimited), period, loss, latency, bandwidth."""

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
    """The simulated boats and clock: time scale, kinematic limits, rates, arrival radius, injected failures."""

    time_scale: float = 20.0
    max_speed: float = 2.0
    max_turn_rate: float = 1.5
    pose_rate: float = 2.0
    clock_rate: float = 50.0
    arrival_radius: float = 1.0
    fail_at: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class TruthConfig:
    """The rehearsal's truth field (``core.truth``): what each boat's sensor_sim measures; ``field`` None: off.

    Why in the fleet file: the planners plan on the prior; with a truth field the report scores the same visited
    cells on both, so a rehearsal shows what a wrong prior costs.
    """

    field: str | None = None
    noise_std: float = 0.0
    seed: int | None = None


@dataclass(frozen=True)
class Dock:
    """The fleet's one launch point (``start: dock``): a cell, or a geodetic point that needs a geo_origin.

    Why a named point and not ``same``: a fleet leaves from a ramp or a pier, rarely from the map centre.
    """

    cell: Cell | None = None
    lat_lon: tuple[float, float] | None = None
    named_in: tuple[str, str] = ("<dict>", "dock")  # (source, field) for errors: the file's or --dock

    def to_dict(self) -> list | dict:
        return list(self.cell) if self.cell is not None else {"lat": self.lat_lon[0], "lon": self.lat_lon[1]}


@dataclass(frozen=True)
class FleetConfig:
    """A whole mission's description; ``boats`` have starts filled in by ``placement.with_starts``.

    ``source`` is the fleet file (named in errors); ``field_source`` / ``start_source`` who chose ``field`` /
    ``start``: that file, or the command line (``--scoremap``; ``--start`` or ``--dock``). Why keep them: an
    error names who set the value, and cells written in a fleet file (dock, starts) belong to that file's own
    field, so an error about one after ``--scoremap`` replaced the field says so.
    """

    field: str
    field_options: Mapping[str, Any]
    boats: tuple[BoatConfig, ...]
    horizon: int = 80
    seed: int = 0
    gamma: float = 0.99
    start: str | list[Cell] = "corners"
    dock: Dock | None = None
    theta: str | None = None
    time_limit: float = 600.0
    geo_origin: tuple[float, float] | None = None
    comms: CommsConfig = CommsConfig()
    sim: SimConfig = SimConfig()
    mavlink_base_port: int = 5760
    mavlink_port_step: int = 10
    mavlink_speedup: float | None = None
    lost_after: float = 10.0
    planner: Mapping[str, Any] = field(default_factory=dict)
    truth: TruthConfig = TruthConfig()
    signing: bool = True  # real autopilots (autopilot: mavlink) only over signed links; `signing: off` to allow it
    source: str = "<defaults>"
    field_source: str = "<defaults>"
    start_source: str = "<defaults>"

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
            "dock": self.dock.to_dict() if self.dock is not None else None,
            "theta": self.theta,
            "time_limit": self.time_limit,
            "comms": dict(self.comms.__dict__),
            "sim": {**self.sim.__dict__, "fail_at": dict(self.sim.fail_at)},
            "mavlink": {"base_port": self.mavlink_base_port, "port_step": self.mavlink_port_step,
                        "speedup": self.mavlink_speedup},
            "lost_after": self.lost_after,
            "planner": dict(self.planner),
            "truth": dict(self.truth.__dict__),
            "boats": [
                {"name": b.name, "index": b.index, "start": list(b.start) if b.start else None, "theta": b.theta,
                 "autopilot": b.autopilot, "connection": b.connection}
                for b in self.boats
            ],
        }


def radios_off(fleet: FleetConfig) -> bool:
    """A range of 0 (fraction or metres) means no communication at all, as in the core simulator."""
    c = fleet.comms
    return (c.comm_range is not None and c.comm_range <= 0) or (c.comm_range_m is not None and c.comm_range_m <= 0)


def mavlink_port(fleet: FleetConfig, boat: BoatConfig) -> int:
    """The TCP port of a boat's simulated autopilot (mavlink-sim): base_port + port_step * index."""
    return fleet.mavlink_base_port + fleet.mavlink_port_step * boat.index


def field_error(src: str, key: str, msg: str) -> FleetConfigError:
    """The one error format: ``SRC: field KEY: MSG``."""
    return FleetConfigError(f"{src}: field {key!r}: {msg}")



def truth_seed(fleet: FleetConfig) -> int:
    """The truth field's and sensor noise's seed: ``truth.seed``, else the mission seed."""
    return int(fleet.seed if fleet.truth.seed is None else fleet.truth.seed)



def key_store_path(fleet_file: str | Path, store: str | Path | None = None) -> Path:
    """A fleet's key store (fleet_keys): ``store``, else ``<fleet file stem>.keys`` next to the fleet file."""
    if store:
        return Path(store)
    f = Path(fleet_file)
    return f.with_name(f.stem + ".keys")


def autopilot_speedup(fleet: FleetConfig) -> float:
    """How fast the boats' autopilots run (mavlink-sim simulators are started at this speed)."""
    return fleet.sim.time_scale


def clock_warning(fleet: FleetConfig) -> str:
    """A warning when real autopilots' speed is unknown while the mission clock is sped up ('' = none)."""
    real = [b.name for b in fleet.boats if b.autopilot == "mavlink"]
    if real and fleet.mavlink_speedup is None and fleet.sim.time_scale != 1.0:
        return (f"boats {', '.join(real)} use external autopilots but mavlink.speedup is not set while the mission "
                f"clock runs at x{fleet.sim.time_scale:g}: set mavlink.speedup to the autopilots' speed (SITL "
                "--speedup; 1 for real boats) so that the mission clock follows it")
    return ""
