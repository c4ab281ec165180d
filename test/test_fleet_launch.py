"""launch/fleet.launch.py and the mission_recorder node.

- The launch plan (what the launch file starts, in which order, how it ends) is plain data: tested always.
- The launch file's own description is loaded and checked when the ROS ``launch`` package imports (it is not on the
  package index, so the venv usually lacks it: skipped with that reason).
- The mission_recorder node, run as its own process beside the fleet's processes exactly as the launch starts them
  (entry by entry, shared params files first, per-node values last), writes the same report as fleet_mission for
  the same seed at range 0.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from asv_sampling.core.policy import Policy, save_theta
from asv_sampling.fleet.launch_plan import ON_EXIT_SHUTDOWN, LaunchArgumentError, fleet_launch_entries
from asv_sampling.fleet.loading import load_fleet
from asv_sampling.fleet.placement import load_field, with_starts
from asv_sampling.fleet.processes import build_processes
from asv_sampling.paths import share_path
from asv_sampling.procs import spawn_module, stop_process

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "launch" / "fleet.launch.py"
FIELD = share_path("config", "fields", "demo_bay.npz")


def test_launch_plan_is_fleet_missions_processes_plus_the_recorder_whose_exit_ends_the_launch() -> None:
    entries = fleet_launch_entries({"boats": "2"})
    fleet = load_fleet(None, {"boats": 2})
    grid = load_field(fleet)
    specs = build_processes(with_starts(fleet, grid), grid, clock_subscribers=2)
    assert [e["node"]["executable"] for e in entries] == [s.executable for s in specs] + ["mission_recorder"]
    assert [e["on_exit"] for e in entries] == [None] * len(specs) + [ON_EXIT_SHUTDOWN]
    clock = next(e["node"] for e in entries if e["node"]["executable"] == "sim_clock")
    # sim_clock holds mission time until every sim-time node + the recorder + its clock gate subscribe /clock
    assert clock["parameters"][-1]["wait_for_subscribers"] == sum(1 for s in specs if s.ros and s.name != "sim_clock") + 2
    recorder = entries[-1]["node"]
    assert recorder["parameters"] == [{"fleet_file": "", "boats": 2, "out_dir": "", "record": True,
                                     "storage": "mcap"}]
    assert all(int(e["node"]["sigterm_timeout"]) >= 10 for e in entries)  # planners need > launch's default 5 s
    assert clock["parameters"][-1]["autostart"] is True
    held = fleet_launch_entries({"boats": "2", "autostart": "false"})
    assert next(e["node"] for e in held if e["node"]["executable"] == "sim_clock")["parameters"][-1]["autostart"] is False
    # planners and bridges are lifecycle nodes too: the same argument brings them up (or leaves them unconfigured)
    for executable in ("planner", "sim_clock"):
        assert all(e["node"]["parameters"][-1]["autostart"] is True for e in entries
                   if e["node"]["executable"] == executable)
        assert all(e["node"]["parameters"][-1]["autostart"] is False for e in held
                   if e["node"]["executable"] == executable)


def test_per_boat_values_come_after_a_shared_planner_params_file(tmp_path) -> None:
    shared = share_path("config", "planner.yaml")
    entries = fleet_launch_entries({"boats": "2", "planner_params": str(shared)})
    planners = [e["node"] for e in entries if e["node"]["executable"] == "planner"]
    assert [p["namespace"] for p in planners] == ["/boat0", "/boat1"]
    for i, p in enumerate(planners):
        assert p["parameters"][0] == str(shared.resolve()) and p["parameters"][-1]["boat_index"] == i


def test_mavlink_sim_entry(tmp_path) -> None:
    doc = {"n_boats": 1, "autopilot": "mavlink-sim", "geo_origin": [43.0, -8.0], "field": str(FIELD)}
    p = tmp_path / "mav.yaml"
    p.write_text(yaml.safe_dump(doc))
    entries = fleet_launch_entries({"fleet": str(p)})
    procs = [e for e in entries if e["kind"] == "process"]
    assert len(procs) == 1 and procs[0]["executable"] == "mavlink_boat_sim" and "ros2" not in procs[0]["args"]
    assert "--port" in procs[0]["args"] and procs[0]["name"] == "boat0_mavlink_boat_sim"
    bridge = next(e["node"] for e in entries if e["kind"] == "node" and e["node"]["executable"] == "mavlink_bridge")
    assert bridge["parameters"][-1]["autostart"] is True
    held = fleet_launch_entries({"fleet": str(p), "autostart": "false"})
    assert all(e["node"]["parameters"][-1]["autostart"] is False for e in held if e["kind"] == "node"
               and e["node"]["executable"] in ("mavlink_bridge", "planner", "sim_clock"))


@pytest.mark.parametrize("args, words", [
    ({"boats": "abc"}, ["boats:='abc'", "whole number"]),
    ({"boats": "0"}, ["boats:='0'"]),
    ({"record": "maybe"}, ["record:='maybe'", "true or false"]),
    ({"storage": "rosbag"}, ["storage:='rosbag'", "mcap"]),
    ({"planner_params": "/nonexistent.yaml"}, ["planner_params", "no such file"]),
    ({"boat": "2"}, ["unknown launch argument", "boat"]),
])
def test_bad_launch_arguments_are_named(args, words) -> None:
    with pytest.raises(LaunchArgumentError) as exc:
        fleet_launch_entries(args)
    assert all(w in str(exc.value) for w in words), str(exc.value)


def test_the_launch_file_description_maps_the_plan() -> None:
    if importlib.util.find_spec("launch") is None or importlib.util.find_spec("launch_ros") is None:
        pytest.skip("the ROS 2 'launch' / 'launch_ros' packages are not installed (not on the package index)")
    from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch.events.process import ProcessExited
    from launch_ros.actions import Node

    from launch import LaunchContext

    spec = importlib.util.spec_from_file_location("fleet_launch", LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ld = mod.generate_launch_description()
    declared = [e.name for e in ld.entities if isinstance(e, DeclareLaunchArgument)]
    assert declared == ["fleet", "boats", "out_dir", "planner_params", "record", "autostart", "storage"]
    opaque = [e for e in ld.entities if isinstance(e, OpaqueFunction)][0]
    ctx = LaunchContext()
    ctx.launch_configurations.update({"fleet": "", "boats": "2", "out_dir": "", "planner_params": "",
                                      "record": "true", "autostart": "true", "storage": "mcap"})
    actions = opaque.execute(ctx)
    nodes = [a for a in actions if isinstance(a, Node)]
    handlers = [a for a in actions if isinstance(a, RegisterEventHandler)]
    assert len(nodes) == len(fleet_launch_entries({"boats": "2"}))
    assert len(handlers) == 1 and isinstance(handlers[0].event_handler, OnProcessExit)
    handler = handlers[0].event_handler
    recorder = [a for a in nodes if a.node_executable == "mission_recorder"]
    assert len(recorder) == 1

    def exited(action):
        return ProcessExited(action=action, name="x", cmd=["x"], cwd=None, env=None, pid=1, returncode=0)

    assert handler.matches(exited(recorder[0])) and not any(handler.matches(exited(n)) for n in nodes[:-1])
    on_exit = handler.describe()[1]
    assert len(on_exit) == 1 and isinstance(on_exit[0], EmitEvent) and isinstance(on_exit[0].event, Shutdown)


# --- the recorder node vs fleet_mission ------------------------------------------------------------------------
def _start_like_launch(entries: list[dict], tmp_path: Path, env: dict) -> tuple[list, subprocess.Popen]:
    """Start every node entry as its own process, as launch_ros does (params files in order, per-node last)."""
    procs = []
    recorder = None
    (tmp_path / "params").mkdir()
    for k, e in enumerate(entries):
        n = e["node"]
        args = ["--ros-args", "-r", f"__node:={n['name']}", "-r", f"__ns:={n['namespace']}"]
        for j, p in enumerate(n["parameters"]):
            if isinstance(p, dict):
                f = tmp_path / "params" / f"{k}_{j}.yaml"
                f.write_text(yaml.safe_dump({"/**": {"ros__parameters": p}}))
                p = f
            args += ["--params-file", str(p)]
        log = open(tmp_path / f"{k}_{n['executable']}.log", "w")  # noqa: SIM115 - the child owns it
        proc = spawn_module(f"asv_sampling.nodes.{n['executable']}", args, env=env, stdout=log,
                            stderr=subprocess.STDOUT, cwd=tmp_path)
        log.close()
        procs.append(proc)
        if e["on_exit"] == ON_EXIT_SHUTDOWN:
            recorder = proc
    assert recorder is not None
    return procs, recorder


@pytest.mark.timeout(240)
def test_recorder_node_report_equals_fleet_missions_at_range_0(ros_env, tmp_path) -> None:
    theta = tmp_path / "theta.yaml"
    save_theta(Policy(theta=np.random.default_rng(11).normal(0.0, 1.0, Policy().theta.size)), theta, {})
    cfg = tmp_path / "fleet.yaml"
    cfg.write_text(yaml.safe_dump({"theta": str(theta), "field": str(FIELD), "start": "random", "seed": 4,
                                   "horizon": 15, "n_boats": 2, "time_limit": 120, "sim": {"time_scale": 20.0},
                                   "comms": {"comm_range": 0.0}}))
    ref_out = tmp_path / "ref"
    r = subprocess.run([sys.executable, "-m", "asv_sampling.cli.fleet_mission", "--config", str(cfg),
                        "--out", str(ref_out), "--no-bag"], env=ros_env, cwd=tmp_path, capture_output=True,
                       text=True, timeout=150)
    assert r.returncode == 0, r.stdout + r.stderr
    ref = json.loads((ref_out / "report.json").read_text())

    out = tmp_path / "launched"
    entries = fleet_launch_entries({"fleet": str(cfg), "out_dir": str(out)})
    procs, recorder = _start_like_launch(entries, tmp_path, ros_env)
    try:
        code = recorder.wait(150)
    finally:
        for p in procs:
            stop_process(p)
    logs = "\n".join(f.read_text() for f in sorted(tmp_path.glob("*_mission_recorder.log")))
    assert code == 0, logs
    got = json.loads((out / "report.json").read_text())
    assert got["complete"] and got["end_reason"] == "all boats finished"
    assert got["starts"] == ref["starts"] and got["configured_starts"] == ref["configured_starts"]
    for a, b in zip(got["boats"], ref["boats"], strict=True):
        assert a["visited"] == b["visited"] and a["state"] == b["state"] == "done"
    for key in ("discounted_reward_index_rule", "total_reward", "overlap", "messages"):
        assert got["team"][key] == ref["team"][key], key
    assert (out / "paths.png").stat().st_size > 1000 and (out / "rewards.png").stat().st_size > 1000
    assert (out / "bag" / "metadata.yaml").exists() and got["bag_messages"]["/boat1/pose"] > 15


@pytest.mark.timeout(60)
def test_recorder_node_refuses_a_bad_fleet_or_a_used_out_dir_in_one_line(ros_env, tmp_path) -> None:
    used = tmp_path / "used"
    used.mkdir()
    (used / "report.json").write_text("{}")
    for params, words in ((["fleet_file:=/nonexistent/fleet.yaml"], "/nonexistent/fleet.yaml: cannot read fleet file"),
                          ([f"out_dir:={used}"], "already holds a mission")):
        args = [a for p in params for a in ("-p", p)]
        r = subprocess.run([sys.executable, "-m", "asv_sampling.nodes.mission_recorder", "--ros-args", *args],
                           env=ros_env, capture_output=True, text=True, timeout=45, cwd=tmp_path)
        assert r.returncode == 2, r.stdout + r.stderr
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("mission_recorder: error: ") and words in lines[0], r.stderr
