"""The fleet description's former single module, kept as an import path for code outside this package.

Why it still exists: scripts outside the repository (e.g. /work/tools/sitl_homes.py) and branches written
before the split import ``asv_sampling.fleet.config``. Nothing is defined here: the model is ``fleet/model.py``,
the YAML loading and overrides ``fleet/loading.py``, the fleet on its field ``fleet/placement.py``; code in this
repository imports from those.
"""

from .loading import default_config_path, fleet_from_dict, load_fleet, parse_dock, parse_start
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
    autopilot_speedup,
    clock_warning,
    field_error,
    mavlink_port,
    radios_off,
    truth_seed,
)
from .placement import dock_cell, load_field, load_truth, time_limit_warning, with_starts

__all__ = [
    "AUTOPILOTS", "OVERRIDES", "BoatConfig", "CommsConfig", "Dock", "FleetConfig", "FleetConfigError", "SimConfig",
    "TruthConfig", "autopilot_speedup", "clock_warning", "default_config_path", "dock_cell", "field_error",
    "fleet_from_dict", "load_field", "load_fleet", "load_truth", "mavlink_port", "parse_dock", "parse_start",
    "radios_off", "time_limit_warning", "truth_seed", "with_starts",
]
