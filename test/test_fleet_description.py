"""Fleet description (YAML + overrides -> processes), launch mapping, report maths, bag writer, CLI errors.

No ROS graph here: build_processes is what both fleet_mission and launch/fleet.launch.py run, so it is tested as
data; the launch file itself cannot run without the ROS `launch` package.
"""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from asv_sampling.core.geodesy import enu_to_geodetic
from asv_sampling.core.grid import Grid
from asv_sampling.core.metrics import evaluate_paths
from asv_sampling.fleet.loading import fleet_from_dict, load_fleet
from asv_sampling.fleet.model import FleetConfigError, autopilot_speedup, clock_warning
from asv_sampling.fleet.placement import load_field, with_starts
from asv_sampling.fleet.processes import build_processes
from asv_sampling.fleet.report import build_report, sample_credits

ROOT = Path(__file__).resolve().parent.parent


def test_default_fleet_is_the_documented_default():
    f = load_fleet()
    assert [b.name for b in f.boats] == ["boat0", "boat1", "boat2"]
    assert f.comms.comm_range == 0.2 and f.comms.comm_range_m is None
    assert Path(f.field).name == "demo_bay.npz" and Path(f.field).exists()
    assert f.start == "corners" and all(b.autopilot == "sim" for b in f.boats)


def test_overrides_beat_the_file():
    f = load_fleet(None, {"boats": 5, "comm_range": 0.5, "horizon": 12, "seed": 3, "start": "1,2;3,4;5,6;7,8;9,9",
                          "comm_period": 4, "fail_at": {"boat4": 10.0}})
    assert [b.name for b in f.boats] == [f"boat{i}" for i in range(5)] and [b.index for b in f.boats] == list(range(5))
    assert (f.comms.comm_range, f.horizon, f.seed, f.comms.comm_period) == (0.5, 12, 3, 4)
    assert f.start == [(1, 2), (3, 4), (5, 6), (7, 8), (9, 9)] and f.sim.fail_at == {"boat4": 10.0}
    f2 = load_fleet(None, {"boats": 1, "comm_range_m": 40.0})
    assert f2.n_boats == 1 and f2.comms.comm_range is None and f2.comms.comm_range_m == 40.0


@pytest.mark.parametrize(
    "raw, needle",
    [
        ({"horizon": -3}, "'horizon': must be >= 1, got -3"),
        ({"horizn": 3}, "unknown field(s) ['horizn']"),
        ({"comms": {"comm_range": 1.5}}, "'comms.comm_range': must be <= 1"),
        ({"comms": {"comm_range": 0.2, "comm_range_m": 30}}, "not both"),
        ({"start": "middle"}, "'start': must be one of same, random, corners"),
        ({"boats": [{"name": "boat 0"}]}, "'boats[0].name'"),
        ({"boats": [{"name": "a"}, {"name": "a"}]}, "must be unique"),
        ({"boats": [{"autopilot": "mavlink"}]}, "needs a connection string"),
        ({"autopilot": "px4"}, "'autopilot': must be one of sim, mavlink-sim, mavlink, got 'px4'"),
        ({"sim": {"time_scale": 0}}, "'sim.time_scale': must be > 0"),
        ({"sim": {"fail_at": {"boat9": 3}}}, "names boats not in the fleet: ['boat9']"),
    ],
)
def test_invalid_descriptions_name_file_field_value(raw, needle):
    with pytest.raises(FleetConfigError) as exc:
        fleet_from_dict(raw, src="my_fleet.yaml")
    assert needle in str(exc.value) and str(exc.value).startswith("my_fleet.yaml")


def test_invalid_yaml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("boats: [\n  - {name: boat0\n")
    with pytest.raises(FleetConfigError, match=r"bad\.yaml: invalid YAML at line"):
        load_fleet(bad)
    with pytest.raises(FleetConfigError, match="cannot read fleet file"):
        load_fleet(tmp_path / "nope.yaml")
    with pytest.raises(FleetConfigError, match="field .*nope.npz"):
        load_field(fleet_from_dict({"field": str(tmp_path / "nope.npz")}))


def test_connections_override_and_count_check():
    f = load_fleet(None, {"autopilot": "mavlink", "connections": "tcp:127.0.0.1:5760;tcp:127.0.0.1:5770;udpin:0.0.0.0:14550"})
    assert [b.connection for b in f.boats] == ["tcp:127.0.0.1:5760", "tcp:127.0.0.1:5770", "udpin:0.0.0.0:14550"]
    with pytest.raises(FleetConfigError, match="2 connection"):
        load_fleet(None, {"autopilot": "mavlink", "connections": "tcp:a:1;tcp:b:2"})


def _grid() -> Grid:
    nav = np.ones((10, 12), dtype=bool)
    nav[0, 0] = False
    return Grid(np.arange(120, dtype=float).reshape(10, 12), nav, resolution=4.0, origin=(10.0, 20.0),
                geo_origin=(13.19, -59.64))


def test_starts_follow_the_core_rules():
    g = _grid()
    f = with_starts(fleet_from_dict({"start": "corners", "n_boats": 3}), g)
    assert f.boats[0].start != (0, 0) and g.is_navigable(f.boats[0].start)  # nearest navigable corner
    f = with_starts(fleet_from_dict({"start": "random", "seed": 4, "n_boats": 3}), g)
    f2 = with_starts(fleet_from_dict({"start": "random", "seed": 4, "n_boats": 3}), g)
    assert [b.start for b in f.boats] == [b.start for b in f2.boats]
    f = with_starts(fleet_from_dict({"start": "random", "boats": [{"start": [2, 3]}, {}]}), g)
    assert f.boats[0].start == (2, 3)
    with pytest.raises(FleetConfigError, match="not navigable"):
        with_starts(fleet_from_dict({"start": "0,0"}), g)


def test_start_dock_launches_every_boat_from_one_cell():
    g = _grid()
    f = with_starts(fleet_from_dict({"start": "dock", "dock": [4, 5], "n_boats": 3}), g)
    assert [b.start for b in f.boats] == [(4, 5)] * 3 and f.to_dict()["dock"] == [4, 5]
    f = with_starts(load_fleet(None, {"dock": "20,35"}), load_field(load_fleet()))  # --dock alone: start dock
    assert f.start == "dock" and [b.start for b in f.boats] == [(20, 35)] * 3
    f = with_starts(fleet_from_dict({"dock": [4, 5], "start": "corners", "n_boats": 2}), g)  # a dock unused
    assert f.boats[0].start != (4, 5)
    lat, lon = enu_to_geodetic(*g.cell_center((7, 2)), *g.geo_origin)  # a geodetic dock: its cell on the field
    f = with_starts(fleet_from_dict({"start": "dock", "dock": {"lat": lat, "lon": lon}, "n_boats": 2}), g)
    assert [b.start for b in f.boats] == [(7, 2), (7, 2)] and f.to_dict()["dock"] == {"lat": lat, "lon": lon}


@pytest.mark.parametrize(
    "raw, needle",
    [
        ({"start": "dock"}, "my_fleet.yaml: field 'start': 'dock' needs a launch point"),
        ({"start": "dock", "dock": [0, 0]}, "field 'dock': cell [0, 0] is not navigable (land or too shallow) on the "
                                            "10x12-cell field; the nearest navigable cell is [0, 1]"),
        ({"start": "dock", "dock": [3, 40]}, "field 'dock': cell [3, 40] is outside the grid"),
        ({"start": "dock", "dock": {"lat": 13.0}}, "field 'dock': a geodetic dock needs both lat and lon"),
        ({"start": "dock", "dock": {"lat": 0.0, "lon": 0.0}}, "outside the 10x12-cell field"),
        ({"start": "dock", "dock": "here"}, "field 'dock': must be [row, col], got 'here'"),
    ],
)
def test_bad_docks_are_named(raw, needle):
    with pytest.raises(FleetConfigError) as exc:
        with_starts(fleet_from_dict({"n_boats": 2, **raw}, src="my_fleet.yaml"), _grid())
    assert needle in str(exc.value) and str(exc.value).startswith("my_fleet.yaml")


def test_build_processes_sim_fleet():
    g = _grid()
    f = fleet_from_dict({"n_boats": 2, "start": "2,3;4,5", "sim": {"fail_at": {"boat1": 7.5}},
                         "planner": {"time_budget": 99.0}})
    specs = build_processes(f, g, journal_dir="/j")
    assert [s.key for s in specs] == ["scoremap_publisher", "comms_emulator", "boat0_kinematic_sim", "boat0_planner",
                                      "boat1_kinematic_sim", "boat1_planner", "sim_clock"]
    for s in specs:
        assert importlib.util.find_spec(s.module) is not None, s.module
        assert s.module == f"asv_sampling.nodes.{s.executable}"
        assert all(v is not None for v in s.parameters.values())
    by = {s.key: s for s in specs}
    sim1 = by["boat1_kinematic_sim"]
    assert sim1.namespace == "/boat1" and (sim1.parameters["start_x"], sim1.parameters["start_y"]) == g.cell_center((4, 5))
    assert sim1.parameters["fail_at"] == 7.5 and by["boat0_kinematic_sim"].parameters["fail_at"] == 0.0
    p1 = by["boat1_planner"].parameters
    assert (p1["boat_index"], p1["n_boats"], p1["comm_period"], p1["time_budget"]) == (1, 2, 10, 99.0)
    assert p1["journal_path"] == "/j/boat1.journal" and p1["use_sim_time"] is True
    assert by["comms_emulator"].parameters["roster"] == ["boat0", "boat1"]
    assert "use_sim_time" not in by["sim_clock"].parameters  # the clock source runs on wall time
    # the params file is a valid ROS 2 parameters file keyed by the node's full name
    doc = yaml.safe_load(sim1.params_yaml())
    assert doc["/boat1/kinematic_sim"]["ros__parameters"]["max_speed"] == f.sim.max_speed
    assert sim1.ros_args("/x.yaml") == ["--ros-args", "-r", "__node:=kinematic_sim", "-r", "__ns:=/boat1",
                                        "--params-file", "/x.yaml"]


def test_truth_section_adds_a_sensor_sim_per_boat(tmp_path):
    """truth: off by default; with a field every boat gets a sensor_sim measuring it (the truth seed: the mission's)."""
    from asv_sampling.fleet.placement import load_truth

    g = _grid()
    assert load_fleet().truth.field is None  # the shipped default rehearses on the prior alone
    assert all(s.name != "sensor_sim" for s in build_processes(fleet_from_dict({"n_boats": 2}), g))
    f = fleet_from_dict({"n_boats": 2, "seed": 7, "start": "2,3", "truth": {"field": "shifted:8,0", "noise_std": 0.1}})
    specs = build_processes(f, g)
    assert [s.key for s in specs][2:5] == ["boat0_kinematic_sim", "boat0_sensor_sim", "boat0_planner"]
    sensor1 = next(s for s in specs if s.key == "boat1_sensor_sim")
    assert importlib.util.find_spec(sensor1.module) is not None and sensor1.namespace == "/boat1"
    assert sensor1.parameters == {"boat_index": 1, "seed": 7, "truth": "shifted:8,0", "noise_std": 0.1,
                                  "use_sim_time": True}
    assert f.to_dict()["truth"] == {"field": "shifted:8,0", "noise_std": 0.1, "seed": None}
    truth = load_truth(f, g)
    assert truth.shape == g.shape and not np.array_equal(truth.scores, g.scores)
    # a truth file resolves like the field; the command line replaces the spec
    (tmp_path / "truth.npz").write_bytes(b"")
    f2 = fleet_from_dict({"truth": {"field": "truth.npz", "seed": 3}}, src_dir=tmp_path,
                         overrides={"truth": None})
    assert f2.truth.field == str((tmp_path / "truth.npz").resolve()) and f2.truth.seed == 3
    assert fleet_from_dict({}, overrides={"truth": "reef"}).truth.field == "reef"
    for raw, needle in (({"truth": {"field": "nonsense"}}, "'truth.field'"),
                        ({"truth": {"noise_std": -1}}, "'truth.noise_std': must be >= 0"),
                        ({"truth": {"feild": "prior"}}, "unknown field(s) ['feild'] in truth"),
                        ({"truth": {"field": "missing.npz"}}, "does not exist")):
        with pytest.raises(FleetConfigError, match=re.escape(needle)):
            fleet_from_dict(raw, src="f.yaml", src_dir=tmp_path)


def test_the_grid_fence_also_fences_the_bridges(tmp_path):
    fence = tmp_path / "area.geojson"
    fence.write_text("{}")
    f = fleet_from_dict({"n_boats": 1, "autopilot": "mavlink-sim", "field_options": {"fence": str(fence)}})
    bridge = next(s for s in build_processes(f, _grid()) if s.name == "mavlink_bridge")
    assert bridge.parameters["fence"] == str(fence.resolve())
    plain = next(s for s in build_processes(fleet_from_dict({"autopilot": "mavlink-sim"}), _grid())
                 if s.name == "mavlink_bridge")
    assert "fence" not in plain.parameters


def test_range_zero_turns_planner_broadcasts_off():
    f = fleet_from_dict({"comms": {"comm_range": 0.0}})
    planners = [s for s in build_processes(f, _grid()) if s.name == "planner"]
    assert all(s.parameters["comm_period"] == 0 for s in planners)


def test_build_processes_mavlink_sim_and_mavlink():
    g = _grid()
    f = fleet_from_dict({"n_boats": 2, "autopilot": "mavlink-sim", "start": "2,3"})
    specs = build_processes(f, g)
    names = [s.key for s in specs]
    assert "boat0_kinematic_sim" not in names
    assert names[2:5] == ["boat0_mavlink_boat_sim", "boat0_mavlink_bridge", "boat0_planner"]
    sim1 = next(s for s in specs if s.key == "boat1_mavlink_boat_sim")
    assert not sim1.ros and sim1.module == "asv_sampling.cli.mavlink_boat_sim"
    args = dict(zip(sim1.args[::2], sim1.args[1::2], strict=True))
    assert args["--port"] == "5770" and float(args["--speedup"]) == f.sim.time_scale
    lat, lon = enu_to_geodetic(*g.cell_center((2, 3)), 13.19, -59.64)
    assert (float(args["--lat"]), float(args["--lon"])) == pytest.approx((lat, lon), abs=1e-12)
    bridge = next(s for s in specs if s.key == "boat1_mavlink_bridge")
    assert bridge.parameters["connection"] == "tcp:127.0.0.1:5770" and bridge.parameters["auto_arm"] is True
    assert sim1.ros_args() == list(sim1.args)  # no --ros-args for a plain executable
    f = fleet_from_dict({"n_boats": 2, "autopilot": "mavlink", "signing": False},  # signing: test_fleet_signing
                        overrides={"connections": ["tcp:10.0.0.5:5760", "/dev/ttyUSB0,57600"]})
    bridges = [s for s in build_processes(f, g) if s.name == "mavlink_bridge"]
    assert [b.parameters["connection"] for b in bridges] == ["tcp:10.0.0.5:5760", "/dev/ttyUSB0,57600"]
    no_geo = Grid(np.ones((5, 5)))
    with pytest.raises(FleetConfigError, match="geodetic origin"):
        build_processes(fleet_from_dict({"autopilot": "mavlink-sim"}), no_geo)


def test_report_rewards_follow_core_conventions():
    g = Grid(np.arange(1, 17, dtype=float).reshape(4, 4))
    visited = [[[0, 0], [0, 1], [1, 1]], [[0, 1], [1, 1], [2, 1], [2, 2]]]
    boats = [{"name": "boat0", "visited": visited[0], "sampled_at": [0, 2, 4], "values": [0.5, None, 2]},
             {"name": "boat1", "visited": visited[1], "sampled_at": [0, 1, 3, 5]}]
    stats = {"boats": {"boat0": {"sent_messages": 2, "sent_bytes": 20}}, "totals": {"sent_messages": 2,
                                                                                       "sent_bytes": 20}}
    r = build_report(g, 0.9, boats, stats)
    m = evaluate_paths(g, [np.array(v) for v in visited], 0.9)
    assert r["team"]["discounted_reward"] == m["discounted_reward"] and r["team"]["overlap"] == m["overlap"]
    assert [b["discounted_reward"] for b in r["boats"]] == m["per_boat_discounted"]
    assert (r["team"]["messages"], r["team"]["bytes"], r["boats"][0]["messages"]) == (2, 20, 2)
    assert r["gamma"] == 0.9 and r["grid_shape"] == [4, 4]
    assert r["boats"][0]["values"] == [0.5, None, 2.0] and r["boats"][1]["values"] == []  # measurements kept
    credits = sample_credits(g, visited, 0.9)
    assert sum(c.sum() for c in credits) == pytest.approx(m["discounted_reward"])
    # boat1 takes (0,1) at t=0 (before boat0 at t=1) and (1,1) at t=1 (before boat0 at t=2)
    assert credits[0][1] == 0 and credits[1][0] == pytest.approx(2.0) and credits[0][2] == 0
    json.dumps(r)  # serialisable as is
    empty = build_report(g, 0.9, [{"name": "boat0", "visited": [], "sampled_at": []}, boats[1]], {})
    assert empty["boats"][0]["discounted_reward"] == 0.0
    assert empty["team"]["discounted_reward"] == pytest.approx(evaluate_paths(g, [np.array(visited[1])], 0.9)
                                                               ["discounted_reward"])


def test_bag_writer_roundtrip(tmp_path):
    from rosbags.typesys import Stores, get_typestore

    from asv_sampling.fleet.bag import BagError, BagWriter, read_bag

    ts = get_typestore(Stores.ROS2_JAZZY)
    String = ts.types["std_msgs/msg/String"]
    for storage in ("sqlite3", "mcap"):
        path = tmp_path / f"bag_{storage}"
        w = BagWriter(path, storage).open()
        w.add_topic("/boat0/planner/status", "std_msgs/msg/String")
        for i in range(3):
            w.write("/boat0/planner/status", 1000 + i, ts.serialize_cdr(String(data=f"s{i}"), "std_msgs/msg/String"))
        w.close()
        msgs = read_bag(path)["/boat0/planner/status"]
        assert [m.data for _, m in msgs] == ["s0", "s1", "s2"] and [t for t, _ in msgs] == [1000, 1001, 1002]
        with pytest.raises(BagError, match="already exists"):
            BagWriter(path)
    w = BagWriter(tmp_path / "b3").open()
    with pytest.raises(BagError, match="not in the ROS 2 Jazzy type store"):
        w.add_topic("/x", "my_msgs/msg/Nope")
    w.close()


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "asv_sampling.cli.fleet_mission", *args], capture_output=True,
                          text=True, timeout=60, cwd=cwd)


@pytest.mark.timeout(120)
def test_cli_errors_are_one_line_exit_2(tmp_path):
    bad = tmp_path / "fleet.yaml"
    bad.write_text("horizon: 0\n")
    for args, needle in [
        (["--config", str(bad)], "'horizon': must be >= 1, got 0"),
        (["--scoremap", str(tmp_path / "none.npz")], "none.npz"),
        (["--start", "nowhere"], "'--start'"),
        (["--boats", "2", "--start", "1,1;2,2;3,3"], "3 cells given for 2 boats"),
        (["--fail-at", "boat0"], "BOAT=SECONDS"),
        (["--dock", "5,38"], "command line: field '--dock': cell [5, 38] is not navigable"),
    ]:
        r = _cli(*args, "--out", str(tmp_path / "o"), cwd=tmp_path)
        assert r.returncode == 2, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("fleet_mission: error:") and needle in lines[0], lines
    r = _cli("--help", cwd=tmp_path)
    assert r.returncode == 0 and "--autopilot" in r.stdout and "--comm-range" in r.stdout


def test_the_mission_clock_follows_the_autopilots_speedup_or_is_refused():
    conns = {"connections": ["tcp:127.0.0.1:5760"]}
    f = fleet_from_dict({"n_boats": 1, "autopilot": "mavlink", "mavlink": {"speedup": 4}}, overrides=conns)
    assert f.sim.time_scale == 4.0 and f.mavlink_speedup == 4.0 and clock_warning(f) == ""
    with pytest.raises(FleetConfigError, match=r"sim\.time_scale.*10 differs from mavlink\.speedup 4"):
        fleet_from_dict({"n_boats": 1, "autopilot": "mavlink", "mavlink": {"speedup": 4}, "sim": {"time_scale": 10}},
                        overrides=conns)
    with pytest.raises(FleetConfigError, match=r"--time-scale|sim\.time_scale"):
        fleet_from_dict({"mavlink": {"speedup": 1}}, overrides={"time_scale": 20})
    unknown = fleet_from_dict({"n_boats": 1, "autopilot": "mavlink"}, overrides=conns)
    assert "mavlink.speedup is not set" in clock_warning(unknown) and "boat0" in clock_warning(unknown)
    sim = fleet_from_dict({"n_boats": 1, "autopilot": "mavlink-sim", "sim": {"time_scale": 7}})
    assert autopilot_speedup(sim) == 7.0 and clock_warning(sim) == ""
    assert fleet_from_dict({"lost_after": 4.5}).lost_after == 4.5
    with pytest.raises(FleetConfigError, match="lost_after"):
        fleet_from_dict({"lost_after": 0})


def test_adaptive_planners_from_the_fleet_file_and_the_command_line():
    """planner.adaptive (or --adaptive) reaches every planner with its settings checked by the planner's own table;
    a bad setting or a method that cannot learn fails at load, naming the file and field."""
    from asv_sampling.fleet.processes import fleet_brain_method, planner_parameters

    f = fleet_from_dict({"n_boats": 2, "planner": {"method": "lookahead", "adaptive": True, "adaptive_beta": 1,
                                                    "adaptive_register": "affine"}})
    assert fleet_brain_method(f) == "adaptive:lookahead"
    params = planner_parameters(f, f.boats[1], None)
    assert (params["adaptive"], params["adaptive_beta"], params["adaptive_register"]) == (True, 1.0, "affine")
    assert isinstance(params["adaptive_beta"], float)  # ROS refuses an integer for a double parameter
    g = fleet_from_dict({"n_boats": 2}, overrides={"adaptive": True})
    assert g.planner["adaptive"] is True and fleet_brain_method(g) == "adaptive:coordinated"
    assert fleet_brain_method(fleet_from_dict({})) == "coordinated"
    for planner, needle in (({"adaptive_beta": -1.0}, "'planner.adaptive_beta': must be a finite number >= 0, got -1.0"),
                            ({"adaptive_bta": 1.0}, "'planner.adaptive_bta': is not a planner parameter"),
                            ({"adaptive_register": 3}, "'planner.adaptive_register': must be a str, got 3"),
                            ({"adaptive_value_step": 0.3}, "'planner.adaptive_value_step': must be 0 (auto) or a power"),
                            ({"method": "gp_ucb", "adaptive": True}, "'planner.adaptive': adaptive: true needs method"),
                            ({"method": "random", "adaptive": True}, "got method 'random'")):
        with pytest.raises(FleetConfigError, match=re.escape(needle)) as exc:
            fleet_from_dict({"planner": planner}, src="f.yaml")
        assert str(exc.value).startswith("f.yaml")
    with pytest.raises(FleetConfigError, match=r"^command line: field 'planner.adaptive'"):
        fleet_from_dict({"planner": {"method": "random"}}, src="f.yaml", overrides={"adaptive": True})
