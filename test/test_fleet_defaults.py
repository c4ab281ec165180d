"""The default fleet (config/fleet_default.yaml) on a user's own field: every default fits, or is used only where
it belongs (the built-in field's dock), and what does not fit is refused naming it and what to pass.

Through the config loader and placement (no ROS graph) and through the real ``fleet_mission`` CLI for its exit
codes and messages (it stops at exit 2 before any process starts); the mission itself on a user's field runs in
test_fleet_mission.py.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from asv_sampling.core.geodesy import enu_to_geodetic
from asv_sampling.core.team import nearest_navigable
from asv_sampling.fleet.loading import load_fleet
from asv_sampling.fleet.model import FleetConfigError
from asv_sampling.fleet.placement import load_field, time_limit_warning, with_starts
from asv_sampling.fleet.processes import build_processes

GEO = (44.6488, -63.5752)  # a user's survey area, nowhere near the built-in field's


def user_field(path: Path, shape: tuple[int, int] = (12, 12), resolution: float = 3.0,
               geo_origin: tuple[float, float] | None = None, land: tuple[tuple[int, int], ...] = ()) -> Path:
    """A user's own .npz scoremap: seeded scores, optional land cells and geodetic origin."""
    scores = np.random.default_rng(sum(shape)).random(shape)
    nav = np.ones(shape, dtype=bool)
    for cell in land:
        nav[cell] = False
    arrays = {"scores": scores, "navigable": nav, "resolution": np.float64(resolution)}
    if geo_origin is not None:
        arrays["geo_origin"] = np.asarray(geo_origin, dtype=np.float64)
    np.savez(path, **arrays)
    return path


def _placed(overrides: dict, fleet_file: Path | None = None):
    fleet = load_fleet(fleet_file, overrides)
    grid = load_field(fleet)
    return with_starts(fleet, grid), grid


@pytest.mark.parametrize("shape, resolution, land", [
    ((3, 3), 1.0, ()),
    ((12, 12), 3.0, ((0, 0), (11, 11), (5, 5), (6, 6))),  # land on two corners and mid-field
    ((5, 40), 10.0, ((0, 0), (0, 1), (1, 0))),
    ((40, 40), 5.0, ()),
])
def test_every_default_fits_a_users_field(tmp_path, shape, resolution, land):
    path = user_field(tmp_path / "my_field.npz", shape, resolution, land=land)
    for start in (None, "corners", "same", "random"):
        fleet, grid = _placed({"scoremap": str(path), "start": start})
        assert fleet.field == str(path.resolve()) and grid.shape == shape
        cells = [b.start for b in fleet.boats]
        assert all(grid.is_navigable(c) for c in cells), (start, cells)
        if start in (None, "corners"):  # the default: each boat on the navigable cell nearest a map corner
            h, w = shape
            corners = [(0, 0), (h - 1, w - 1), (0, w - 1)]
            assert cells == [nearest_navigable(grid, c) for c in corners]
        specs = build_processes(fleet, grid)
        assert len(specs) == 2 + 2 * fleet.n_boats + 1  # scoremap, comms, per boat sim + planner, clock
        for s in specs:
            if s.name == "kinematic_sim":
                assert grid.cell_at(s.parameters["start_x"], s.parameters["start_y"]) is not None
            if s.name == "comms_emulator":
                assert s.parameters["comm_range"] == 0.2 and s.parameters["comm_range_m"] == -1.0  # fraction
        assert time_limit_warning(fleet, grid) == ""


def test_the_issue_command_ignores_the_default_dock(tmp_path):
    """`--scoremap my_field.npz --boats 2 --horizon 15 --start "0,0;11,11"`: the default dock [20, 35] (the built-in
    field's ramp, off this 12x12 field) is not used, so it is not checked."""
    path = user_field(tmp_path / "my_field.npz")
    fleet, grid = _placed({"scoremap": str(path), "boats": 2, "horizon": 15, "start": "0,0;11,11"})
    assert fleet.dock is not None and fleet.dock.cell == (20, 35) and not grid.in_bounds((20, 35))
    assert [b.start for b in fleet.boats] == [(0, 0), (11, 11)] and fleet.horizon == 15


def test_the_default_dock_is_the_built_in_fields_and_used_only_by_start_dock(tmp_path):
    fleet, _ = _placed({"start": "dock"})  # the built-in field: its ramp
    assert [b.start for b in fleet.boats] == [(20, 35)] * 3
    path = user_field(tmp_path / "my_field.npz")
    with pytest.raises(FleetConfigError) as exc:
        _placed({"scoremap": str(path), "start": "dock"})
    msg = str(exc.value)
    assert msg.startswith(str(Path(load_fleet().source))) and "field 'dock': cell [20, 35] is outside the grid" in msg
    assert "12x12-cell field; the nearest navigable cell is [11, 11]" in msg
    assert "--scoremap replaced by my_field.npz: pass --dock R,C" in msg
    fleet, _ = _placed({"scoremap": str(path), "dock": "3,4"})  # --dock: the user's own ramp
    assert fleet.start == "dock" and [b.start for b in fleet.boats] == [(3, 4)] * 3


def test_a_users_own_fleet_file_on_its_own_georeferenced_field(tmp_path):
    """A geodetic dock and mavlink-sim boats through the field's own geo_origin (not the built-in field's)."""
    path = user_field(tmp_path / "harbour.npz", (12, 12), 4.0, geo_origin=GEO)
    g = load_field(load_fleet(None, {"scoremap": str(path)}))
    lat, lon = enu_to_geodetic(*g.cell_center((2, 9)), *GEO)
    fleet_file = tmp_path / "my_fleet.yaml"
    fleet_file.write_text(yaml.safe_dump({"field": "harbour.npz", "n_boats": 2, "start": "dock",
                                          "dock": {"lat": lat, "lon": lon}, "autopilot": "mavlink-sim"}))
    fleet, grid = _placed({}, fleet_file)
    assert grid.geo_origin == GEO and [b.start for b in fleet.boats] == [(2, 9)] * 2
    sims = [s for s in build_processes(fleet, grid) if s.name == "mavlink_boat_sim"]
    at = [(float(s.args[s.args.index("--lat") + 1]), float(s.args[s.args.index("--lon") + 1])) for s in sims]
    assert at == [pytest.approx((lat, lon), abs=1e-9)] * 2
    # the same file on a field without a geodetic origin: the dock (used) and mavlink-sim need one, named
    plain = user_field(tmp_path / "plain.npz", (12, 12), 4.0)
    with pytest.raises(FleetConfigError, match=r"my_fleet\.yaml: field 'dock': lat/lon .* needs a geodetic origin.*"
                                               r"--scoremap replaced by plain\.npz: pass --dock R,C"):
        _placed({"scoremap": str(plain)}, fleet_file)
    with pytest.raises(FleetConfigError, match="'geo_origin': --autopilot mavlink-sim needs a geodetic origin"):
        fleet, grid = _placed({"scoremap": str(plain), "start": "corners"}, fleet_file)
        build_processes(fleet, grid)


def test_start_cells_of_a_fleet_file_on_a_replaced_field_name_what_to_pass(tmp_path):
    fleet_file = tmp_path / "my_fleet.yaml"
    fleet_file.write_text(yaml.safe_dump({"n_boats": 2, "start": "20,35;30,5"}))  # cells of the built-in field
    small = user_field(tmp_path / "small.npz")
    with pytest.raises(FleetConfigError) as exc:
        _placed({"scoremap": str(small)}, fleet_file)
    assert str(exc.value).startswith(f"{fleet_file}: field 'start': ") and "outside the 12x12 grid" in str(exc.value)
    assert "pass --start R,C;R,C or --start corners" in str(exc.value)
    with pytest.raises(FleetConfigError, match=r"^command line: field '--start': .*outside the 12x12 grid$"):
        _placed({"scoremap": str(small), "start": "20,35"}, fleet_file)  # the user's own value: no hint


def test_the_time_limit_warns_on_a_field_of_coarse_cells(tmp_path):
    fleet, grid = _placed({})  # the built-in field: 80 samples of 5 m cells at 2 m/s, x10: >= 20 s of 300 s
    assert time_limit_warning(fleet, grid) == ""
    coarse = user_field(tmp_path / "coarse.npz", (20, 20), 100.0)
    fleet, grid = _placed({"scoremap": str(coarse)})
    warning = time_limit_warning(fleet, grid)
    assert "time_limit 300 s may cut the mission short" in warning and "at least 400 s" in warning
    assert "pass --time-limit 800" in warning
    fleet, grid = _placed({"scoremap": str(coarse), "time_limit": 800})
    assert time_limit_warning(fleet, grid) == ""


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "asv_sampling.cli.fleet_mission", *args], capture_output=True,
                          text=True, timeout=60, cwd=cwd)


@pytest.mark.timeout(120)
def test_cli_on_a_users_field_refuses_only_what_does_not_fit(tmp_path):
    user_field(tmp_path / "my_field.npz")
    for args, needle in [
        (["--start", "dock"], "field 'dock': cell [20, 35] is outside the grid on the 12x12-cell field; the nearest "
                              "navigable cell is [11, 11] (it was set for the fleet file's own field, which "
                              "--scoremap replaced by my_field.npz: pass --dock R,C)"),
        (["--dock", "12,3"], "command line: field '--dock': cell [12, 3] is outside the grid on the 12x12-cell field"),
        (["--start", "0,0;12,12"], "command line: field '--start': starts: boat 1 start (12, 12) is outside the 12x12"),
    ]:
        r = _cli("--scoremap", "my_field.npz", "--boats", "2", *args, "--out", str(tmp_path / "o"), cwd=tmp_path)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("fleet_mission: error: ") and needle in lines[0], lines
    assert not (tmp_path / "o").exists()
