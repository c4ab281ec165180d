"""A fleet's real autopilots (autopilot: mavlink) get signed links by default: each bridge gets its boat's key from
the fleet's key store (fleet_keys init), a missing key is a clear error, and ``signing: off`` lets them run
unsigned (the bridge then warns at every start); the project's simulator boats run unsigned."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.cli import fleet_keys
from asv_sampling.core.grid import Grid
from asv_sampling.fleet.config import FleetConfigError, load_fleet
from asv_sampling.fleet.processes import build_processes


def _grid() -> Grid:
    return Grid(np.ones((10, 12)), np.ones((10, 12), dtype=bool), resolution=4.0, origin=(0.0, 0.0),
                geo_origin=(13.19, -59.64))


def _fleet(tmp_path, extra: str = "") -> str:
    f = tmp_path / "bay.yaml"
    f.write_text("n_boats: 2\nautopilot: mavlink\nstart: corners\n"
                 "boats: [{name: boat0, connection: 'tcp:127.0.0.1:5760'}, "
                 "{name: boat1, connection: '/dev/ttyUSB0,57600'}]\n" + extra)
    return str(f)


def _bridges(path: str) -> list[dict]:
    return [s.parameters for s in build_processes(load_fleet(path), _grid()) if s.name == "mavlink_bridge"]


def test_real_boats_sign_with_their_own_key_from_the_store(tmp_path, capsys) -> None:
    path = _fleet(tmp_path)
    with pytest.raises(FleetConfigError, match=r"bay\.yaml: field 'signing': boat boat0 .* no MAVLink signing key "
                                               r".*fleet_keys init .*signing: off"):
        _bridges(path)
    assert fleet_keys.main(["init", path]) == 0
    capsys.readouterr()
    b0, b1 = _bridges(path)
    store = tmp_path / "bay.keys"
    assert b0["signing_key_file"] == str((store / "mavlink" / "boat0.key").resolve()) and b0["require_signing"]
    assert b1["signing_key_file"] == str((store / "mavlink" / "boat1.key").resolve()) and b1["require_signing"]


def test_signing_off_runs_unsigned_and_a_bad_value_is_named(tmp_path) -> None:
    b0, b1 = _bridges(_fleet(tmp_path, "signing: off\n"))
    assert b0["require_signing"] is False and "signing_key_file" not in b0
    with pytest.raises(FleetConfigError, match="'signing': must be on or off, got 'maybe'"):
        _bridges(_fleet(tmp_path, "signing: maybe\n"))


def test_simulator_boats_run_unsigned(tmp_path) -> None:
    f = tmp_path / "sim.yaml"
    f.write_text("n_boats: 1\nautopilot: mavlink-sim\n")
    (b,) = _bridges(str(f))
    assert b["require_signing"] is False and "signing_key_file" not in b
