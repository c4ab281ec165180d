"""Fuzzing the fleet file (issue 18): every check fleet_mission runs before it starts a node.

A fleet file is the one document every boat carries and a user edits by hand. Mutated trees (any value for any
key, keys deleted or added) and mutated bytes go through the same chain ``fleet_mission`` runs before anything
starts (load_fleet, the field, the start cells, the clock warnings, the process list). The only error allowed out
is :class:`FleetConfigError` (fleet_mission prints it and exits 2), and its message names the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st
from test_fuzz_strategies import fuzz_settings, mutated_bytes, mutated_tree

from asv_sampling.fleet.loading import load_fleet
from asv_sampling.fleet.model import FleetConfigError, clock_warning
from asv_sampling.fleet.placement import load_field, time_limit_warning, with_starts
from asv_sampling.fleet.processes import build_processes

pytestmark = pytest.mark.timeout(300)

FLEET_DOC = {
    "field": "field.npz", "n_boats": 2, "horizon": 10, "seed": 0, "gamma": 0.99, "start": "corners",
    "dock": [1, 1], "theta": None, "autopilot": "sim", "time_limit": 60,
    "comms": {"comm_range": 0.5, "comm_period": 5, "loss_probability": 0.1, "latency": 0.0, "bandwidth": 0.0,
              "queue_limit": 50, "silence_timeout": 30.0, "seed": None},
    "sim": {"time_scale": 10.0, "max_speed": 2.0, "max_turn_rate": 1.0, "pose_rate": 2.0, "clock_rate": 50.0,
            "arrival_radius": 1.0, "fail_at": {"boat1": 30.0}},
    "mavlink": {"base_port": 5760, "port_step": 10},
    "planner": {"method": "policy"},
    "truth": {"field": "shifted:1,0", "noise_std": 0.1, "seed": None},
    "boats": [{"name": "boat0"}, {"name": "boat1", "autopilot": "mavlink-sim"}],
    "geo_origin": [45.0, -63.0],
}


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fleetfuzz")
    rng = np.random.default_rng(0)
    np.savez(d / "field.npz", scores=rng.random((8, 8)), resolution=np.float64(10.0))
    return d


def _prepare(path: Path) -> None:
    """fleet_mission's checks before it starts anything (cli/fleet_mission.main, in order)."""
    fleet = load_fleet(path, {})
    grid = load_field(fleet)
    fleet = with_starts(fleet, grid)
    clock_warning(fleet)
    time_limit_warning(fleet, grid)
    build_processes(fleet, grid)


def _check(path: Path) -> None:
    try:
        _prepare(path)
    except FleetConfigError as exc:
        assert str(exc).strip(), "an empty error"
        assert "\n" not in str(exc).strip() or len(str(exc)) < 2000


def test_the_seed_fleet_is_valid(folder):
    path = folder / "seed.yaml"
    path.write_text(yaml.safe_dump(FLEET_DOC))
    _prepare(path)


@fuzz_settings(150)
@given(data=st.data())
def test_fleet_file_mutated_tree(folder, data):
    doc = data.draw(mutated_tree(FLEET_DOC))
    path = folder / "tree.yaml"
    path.write_text(yaml.safe_dump(doc))
    _check(path)


@fuzz_settings(100)
@given(data=st.data())
def test_fleet_file_mutated_bytes(folder, data):
    path = folder / "bytes.yaml"
    path.write_bytes(data.draw(mutated_bytes(yaml.safe_dump(FLEET_DOC).encode())))
    _check(path)


@pytest.mark.parametrize("text,message", [
    ("n_boats: " + "[" * 3000 + "1" + "]" * 3000 + "\n", "maximum recursion depth"),  # was a RecursionError
    ("n_boats: 1" + "0" * 5000 + "\n", r"Exceeds the limit \(4300 digits\)"),  # was Python's int-limit ValueError
    ("n_boats: [1, 2\n", "at line 2: expected"),
])
def test_a_fleet_file_yaml_cannot_hold_is_a_fleet_config_error(folder, text, message):
    path = folder / "unusable.yaml"
    path.write_text(text)
    with pytest.raises(FleetConfigError, match=rf"unusable\.yaml: invalid YAML.*{message}"):
        load_fleet(path, {})
