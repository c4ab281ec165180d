"""fleet_mission end to end over real DDS: every node its own process, simulated time, report vs the core.

Tolerances (stated in the README figures too):
- comm range 0: the boats never hear each other, so each planner's decisions depend only on its own RNG stream
  ``default_rng([seed, i])`` and belief; the visited paths must equal ``simulate_team``'s exactly.
- comm range 20 %: messages reach the planners at slightly different sample indices than in the synchronous
  simulator (a boat merges what it heard when the message arrives, not at a broadcast instant), so the paths
  diverge after the first broadcast; the team discounted reward must be within 20 % of the core's, and the
  number of broadcasts (every comm_period samples per boat) must be equal.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosharness import call_idempotent

from asv_sampling.core.policy import Policy, load_theta, save_theta
from asv_sampling.core.scoremaps import load_scoremap
from asv_sampling.core.team import simulate_team
from asv_sampling.paths import share_path
from asv_sampling.procs import spawn_module, stop_process

FIELD = share_path("config", "fields", "demo_bay.npz")


@pytest.fixture(scope="module")
def theta_file(tmp_path_factory) -> Path:
    """A seeded θ (any θ works for ROS-vs-core agreement; this keeps the test independent of training)."""
    p = tmp_path_factory.mktemp("theta") / "theta.yaml"
    n = Policy().theta.size
    save_theta(Policy(theta=np.random.default_rng(11).normal(0.0, 1.0, n)), p, {"note": "test_fleet_mission"})
    return p


def _fleet_yaml(tmp_path: Path, theta: Path, **extra) -> Path:
    doc = {"theta": str(theta), "field": str(FIELD), "start": "same", "time_limit": 120, "sim": {"time_scale": 20.0},
           "planner": {"method": "policy"}}  # compared with the core's policy team; --method overrides
    for k, v in extra.items():
        if isinstance(v, dict):
            doc.setdefault(k, {}).update(v)
        else:
            doc[k] = v
    p = tmp_path / "fleet.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def _run(env, tmp_path: Path, *args: str, timeout: float = 150) -> tuple[subprocess.CompletedProcess, dict]:
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "asv_sampling.cli.fleet_mission", *args, "--out", str(out)],
                       env=env, cwd=tmp_path, capture_output=True, text=True, timeout=timeout)
    report = json.loads((out / "report.json").read_text()) if (out / "report.json").exists() else {}
    return r, report


def _check_report_shape(report: dict, n_boats: int) -> None:
    assert report["grid_shape"] == [40, 40] and report["gamma"] == 0.99
    assert len(report["boats"]) == n_boats
    for b in report["boats"]:
        assert len(b["visited"]) == len(b["sampled_at"]) and b["sampled_at"][0] == 0.0
        assert all(t1 > t0 for t0, t1 in zip(b["sampled_at"], b["sampled_at"][1:], strict=False))
        v = np.asarray(b["visited"])
        assert np.abs(np.diff(v, axis=0)).sum(axis=1).max() == 1  # 4-connected moves, one cell per sample
    for key in ("discounted_reward", "total_reward", "overlap", "messages", "bytes"):
        assert key in report["team"]


@pytest.mark.timeout(150)
def test_three_boats_no_comms_reproduce_the_core_exactly(ros_env, tmp_path, theta_file):
    from asv_sampling.fleet.bag import read_bag

    cfg = _fleet_yaml(tmp_path, theta_file)
    r, report = _run(ros_env, tmp_path, "--config", str(cfg), "--comm-range", "0", "--horizon", "25", "--seed", "5",
                     "--start", "random")
    assert r.returncode == 0, r.stdout + r.stderr
    assert report["complete"] and report["end_reason"] == "all boats finished"
    _check_report_shape(report, 3)
    grid = load_scoremap(FIELD)
    core = simulate_team(grid, "policy", 3, 25, "random", seed=5, comm_range=0.0, policy=load_theta(theta_file))
    assert report["starts"] == [list(s) for s in core.starts]
    for i in range(3):
        assert report["boats"][i]["visited"] == core.paths[i].tolist(), f"boat{i} path differs from the core"
    assert report["team"]["discounted_reward_index_rule"] == pytest.approx(core.metrics["discounted_reward"], rel=1e-12)
    assert report["team"]["total_reward"] == pytest.approx(core.metrics["total_reward"], rel=1e-12)
    assert report["team"]["overlap"] == pytest.approx(core.metrics["overlap"])
    assert report["team"]["messages"] == 0 == int(core.messages.sum())  # radios off: nothing sent, as the core
    out = tmp_path / "out"
    assert (out / "paths.png").stat().st_size > 1000 and (out / "rewards.png").stat().st_size > 1000
    bag = read_bag(out / "bag")
    assert len(bag["/boat0/pose"]) > 25 and bag["/boat0/pose"][0][1].header.frame_id == "map"
    statuses = [json.loads(m.data) for _, m in bag["/boat2/planner/status"]]
    assert statuses[-1]["state"] == "done" and statuses[-1]["visited"] == report["boats"][2]["visited"]
    assert "/clock" in bag and "/scoremap" in bag and len(bag["/boat1/waypoint"]) == 25
    assert all(code == 0 for code in report["exit_codes"].values()), report["exit_codes"]


@pytest.mark.timeout(240)
def test_coordinated_boats_from_one_dock_reproduce_the_core_exactly(ros_env, tmp_path, theta_file):
    """The coordinated method over ROS (three planners, one shared start, radios off) is the core's team."""
    cfg = _fleet_yaml(tmp_path, theta_file)
    r, report = _run(ros_env, tmp_path, "--config", str(cfg), "--comm-range", "0", "--horizon", "20", "--seed", "4",
                     "--start", "same", "--method", "coordinated")
    assert r.returncode == 0, r.stdout + r.stderr
    grid = load_scoremap(FIELD)
    core = simulate_team(grid, "coordinated", 3, 20, "same", seed=4, comm_range=0.0, policy=load_theta(theta_file))
    paper = simulate_team(grid, "policy", 3, 20, "same", seed=4, comm_range=0.0, policy=load_theta(theta_file))
    for i in range(3):
        assert report["boats"][i]["visited"] == core.paths[i].tolist(), f"boat{i} path differs from the core"
    assert report["team"]["discounted_reward_index_rule"] == pytest.approx(core.metrics["discounted_reward"], rel=1e-12)
    assert report["team"]["overlap"] <= paper.metrics["overlap"]  # from one dock the boats share the work


@pytest.mark.timeout(240)
def test_lookahead_boats_with_the_full_rollout_count_reproduce_the_core(ros_env, tmp_path, theta_file):
    """lookahead over ROS with ``decision_budget_ms: 0`` (never cut: the fixed count, as the core) is the core's
    team step for step; the report says no decision was cut."""
    from asv_sampling.core.lookahead import LookaheadConfig

    cfg = _fleet_yaml(tmp_path, theta_file, planner={"decision_budget_ms": 0.0})
    r, report = _run(ros_env, tmp_path, "--config", str(cfg), "--comm-range", "0", "--horizon", "15", "--seed", "2",
                     "--boats", "2", "--start", "same", "--method", "lookahead")
    assert r.returncode == 0, r.stdout + r.stderr
    grid = load_scoremap(FIELD)
    core = simulate_team(grid, "lookahead", 2, 15, "same", seed=2, comm_range=0.0, policy=load_theta(theta_file),
                         lookahead=LookaheadConfig())
    for i in range(2):
        assert report["boats"][i]["visited"] == core.paths[i].tolist(), f"boat{i} path differs from the core"
        assert (report["boats"][i]["decisions"], report["boats"][i]["decisions_cut"]) == (15, 0)
    assert report["team"]["discounted_reward_index_rule"] == pytest.approx(core.metrics["discounted_reward"], rel=1e-12)


@pytest.mark.timeout(150)
def test_three_boats_with_comms_within_tolerance_of_the_core(ros_env, tmp_path, theta_file):
    cfg = _fleet_yaml(tmp_path, theta_file)
    r, report = _run(ros_env, tmp_path, "--config", str(cfg), "--comm-range", "0.2", "--horizon", "40", "--seed", "3")
    assert r.returncode == 0, r.stdout + r.stderr
    _check_report_shape(report, 3)
    grid = load_scoremap(FIELD)
    core = simulate_team(grid, "policy", 3, 40, "same", seed=3, comm_range=0.2, policy=load_theta(theta_file))
    ros, sim = report["team"]["discounted_reward_index_rule"], core.metrics["discounted_reward"]
    assert abs(ros - sim) <= 0.2 * sim, f"ROS {ros:.3f} vs core {sim:.3f}"
    assert report["team"]["messages"] == int(core.messages.sum()) == 12
    assert report["team"]["deliveries"] > 0 and report["team"]["bytes"] > 0
    # the boats start together (all in range) and must have heard each other's first broadcasts
    assert all(b["received_messages"] > 0 for b in report["boats"])


@pytest.mark.timeout(150)
def test_boat_failure_and_message_loss_others_finish(ros_env, tmp_path, theta_file):
    cfg = _fleet_yaml(tmp_path, theta_file, comms={"silence_timeout": 15.0})
    r, report = _run(ros_env, tmp_path, "--config", str(cfg), "--horizon", "30", "--seed", "2", "--loss", "0.1",
                     "--comm-range", "1.0", "--comm-period", "3", "--fail-at", "boat1=25")
    assert r.returncode == 0, r.stdout + r.stderr
    assert report["complete"]
    b0, b1, b2 = report["boats"]
    assert b1["failed"] and "silent" in b1["reason"] and 2 <= len(b1["visited"]) < 31
    assert max(b1["sampled_at"]) <= 25.0
    assert len(b0["visited"]) == len(b2["visited"]) == 31 and b0["state"] == b2["state"] == "done"
    assert report["team"]["lost"] > 0  # 10 % of the deliveries dropped, mission still completes


@pytest.mark.timeout(150)
def test_every_boat_failing_is_not_complete_and_exits_nonzero(ros_env, tmp_path, theta_file):
    """All boats go silent (failure injected at 6 s): never 'complete', each failure named, non-zero exit."""
    cfg = _fleet_yaml(tmp_path, theta_file, comms={"silence_timeout": 4.0})
    fails = [a for i in range(3) for a in ("--fail-at", f"boat{i}=6")]
    r, report = _run(ros_env, tmp_path, "--config", str(cfg), "--horizon", "30", "--seed", "1", "--comm-range", "0",
                     "--no-bag", *fails)
    assert r.returncode == 1, r.stdout + r.stderr
    assert report["complete"] is False and report["end_reason"].startswith("all boats failed"), report["end_reason"]
    assert sorted(report["failures"]) == ["boat0", "boat1", "boat2"]
    for b in report["boats"]:
        assert b["failed"] and "silent" in b["reason"] and "silent" in report["failures"][b["name"]]
        assert 1 <= len(b["visited"]) < 31 and max(b["sampled_at"]) <= 6.0
        assert f"{b['name']} failed: " in r.stderr
    assert "mission not complete: all boats failed" in r.stderr


def _status_probe(ros_env, monkeypatch, name: str):
    """This test's own node on the mission's domain, keeping boat0's latest planner status in a dict."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR", "HOME"):
        monkeypatch.setenv(k, ros_env[k])
    ctx = Context()
    rclpy.init(args=[], context=ctx)
    node = Node(name, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    latest: dict = {}
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(String, "/boat0/planner/status", lambda m: latest.update(json.loads(m.data)), latched)
    return node, ex, latest


def _close_probe(node, ex) -> None:
    import rclpy

    ctx = node.context
    ex.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


@pytest.mark.timeout(150)
def test_ctrl_c_writes_a_partial_report(ros_env, tmp_path, theta_file, monkeypatch):
    cfg = _fleet_yaml(tmp_path, theta_file, sim={"time_scale": 10.0})
    out = tmp_path / "out"
    log = open(tmp_path / "fleet_mission.log", "w")  # noqa: SIM115 - the child owns it
    proc = spawn_module("asv_sampling.cli.fleet_mission", ["--config", str(cfg), "--horizon", "300", "--out", str(out)],
                        env=ros_env, stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path)
    node, ex, latest = _status_probe(ros_env, monkeypatch, "ctrl_c_probe")
    try:
        end = time.monotonic() + 90
        while latest.get("samples", 0) < 6:
            assert proc.poll() is None, (tmp_path / "fleet_mission.log").read_text()
            assert time.monotonic() < end, "boat0 never reached 6 samples"
            ex.spin_once(timeout_sec=0.1)
        proc.send_signal(signal.SIGINT)  # what Ctrl-C in a terminal delivers
        code = proc.wait(60)
    finally:
        _close_probe(node, ex)
        stop_process(proc)
    assert code == 130, (tmp_path / "fleet_mission.log").read_text()
    report = json.loads((out / "report.json").read_text())
    assert not report["complete"] and report["interrupted"]
    for b in report["boats"]:
        assert 6 <= len(b["visited"]) < 301 or b["name"] != "boat0"
        assert len(b["visited"]) == len(b["sampled_at"])
    assert (out / "bag" / "metadata.yaml").exists() and (out / "paths.png").exists()
    assert all(c is not None for c in report["exit_codes"].values())  # every child was stopped and reaped


@pytest.mark.timeout(150)
def test_operator_abort_ends_the_mission_with_a_report(ros_env, tmp_path, theta_file, monkeypatch):
    """``ros2 service call /fleet/abort std_srvs/srv/Trigger``: the mission ends now, every process stops cleanly,
    the report says why; fleet_mission exits 1 (not complete)."""
    from std_srvs.srv import Trigger

    cfg = _fleet_yaml(tmp_path, theta_file, sim={"time_scale": 10.0})
    out = tmp_path / "out"
    log = open(tmp_path / "fleet_mission.log", "w")  # noqa: SIM115 - the child owns it
    proc = spawn_module("asv_sampling.cli.fleet_mission", ["--config", str(cfg), "--horizon", "300", "--boats", "2",
                                                            "--no-bag", "--out", str(out)],
                        env=ros_env, stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path)
    node, ex, latest = _status_probe(ros_env, monkeypatch, "abort_probe")
    abort = node.create_client(Trigger, "/fleet/abort")
    try:
        end = time.monotonic() + 90
        while latest.get("samples", 0) < 4 or not abort.service_is_ready():
            assert proc.poll() is None, (tmp_path / "fleet_mission.log").read_text()
            assert time.monotonic() < end, "boat0 never reached 4 samples"
            ex.spin_once(timeout_sec=0.1)
        fut = call_idempotent(ex, abort, Trigger.Request(), end, "/fleet/abort", lambda: proc.poll() is None)
        if fut is not None:  # else the mission ended on the first request and its answer was lost
            assert fut.result().success, fut.result().message
        code = proc.wait(60)
    finally:
        _close_probe(node, ex)
        stop_process(proc)
    text = (tmp_path / "fleet_mission.log").read_text()
    assert code == 1, text
    report = json.loads((out / "report.json").read_text())
    assert report["end_reason"] == "aborted: operator request on /fleet/abort" and not report["complete"]
    assert not report["interrupted"] and 4 <= len(report["boats"][0]["visited"]) < 301
    assert all(c == 0 for c in report["exit_codes"].values()), report["exit_codes"]


@pytest.mark.timeout(180)
def test_truth_field_rehearsal_records_measured_values_in_report_bag_and_exports(ros_env, tmp_path, theta_file):
    """truth: a sensor_sim per boat measures a shifted truth; every sample carries its value (report, MCAP bag,
    samples.geojson) and the report scores the same visited cells on the prior and on the truth."""
    from asv_sampling.core.metrics import evaluate_paths
    from asv_sampling.core.truth import TruthSensor, truth_field
    from asv_sampling.fleet.bag import read_bag

    spec, noise = "shifted:15,10", 0.05
    cfg = _fleet_yaml(tmp_path, theta_file, n_boats=2, truth={"field": spec, "noise_std": noise})
    r, report = _run(ros_env, tmp_path, "--config", str(cfg), "--comm-range", "0", "--horizon", "12", "--seed", "6",
                     "--start", "random")
    assert r.returncode == 0, r.stdout + r.stderr
    assert report["complete"]
    grid = load_scoremap(FIELD)
    truth = truth_field(grid, spec, seed=6)
    for i, b in enumerate(report["boats"]):
        sensor = TruthSensor(truth, noise_std=noise, seed=6, boat_index=i)
        want = [sensor.measure(*grid.cell_center(tuple(c))) for c in b["visited"]]
        assert len(b["values"]) == len(b["visited"]) == 13 and None not in b["values"]
        assert b["values"] == pytest.approx(want, abs=1e-12), f"{b['name']}: values are not the truth at its cells"
    paths = [np.asarray(b["visited"]) for b in report["boats"]]
    assert report["team"]["discounted_reward_index_rule"] == pytest.approx(
        evaluate_paths(grid, paths, 0.99)["discounted_reward"])
    t = report["truth"]
    assert t["field"] == spec and t["noise_std"] == noise and t["seed"] == 6
    assert t["discounted_reward_index_rule"] == pytest.approx(evaluate_paths(truth, paths, 0.99)["discounted_reward"])
    assert t["discounted_reward"] != pytest.approx(report["team"]["discounted_reward"])  # a wrong prior shows
    assert f"truth-score reward {t['discounted_reward']:.3f}" in r.stdout and "prior-score reward" in r.stdout
    out = tmp_path / "out"
    assert list((out / "bag").glob("*.mcap")), "the bag is MCAP by default"
    bag = read_bag(out / "bag")  # rosbags reads the MCAP back, sensor readings included
    for i, b in enumerate(report["boats"]):
        readings = bag[f"/boat{i}/sensor"]
        assert len(readings) >= len(b["values"]) and readings[0][1].header.frame_id == "map"
        measured = {round(m.temperature, 12) for _, m in readings}
        assert {round(v, 12) for v in b["values"]} <= measured
        assert all(m.variance == pytest.approx(noise**2) for _, m in readings)
    features = json.loads((out / "samples.geojson").read_text())["features"]
    assert len(features) == 26 and all(f["properties"]["value"] is not None for f in features)


@pytest.mark.timeout(240)
def test_an_adaptive_rehearsal_on_a_shifted_truth_is_the_core_simulation(ros_env, tmp_path, theta_file):
    """`fleet_mission --truth shifted:15,10 --adaptive` with radios in range and no loss: the boats measure the truth,
    share their values at every broadcast instant and end on ``simulate_team``'s paths for the seed, each with
    the core boat's posterior (digest); the fleet's posterior map is the core's final map, written as GeoTIFFs in
    the map frame's CRS and PNGs next to the report."""
    from asv_sampling.core.adaptive import map_rmse
    from asv_sampling.core.geodesy import tangent_plane_crs
    from asv_sampling.core.truth import truth_field

    rasterio = pytest.importorskip("rasterio")
    spec, noise = "shifted:15,10", 0.05
    from asv_sampling.core.policy import default_theta_path

    theta = Path(default_theta_path())  # the trained θ: a random one dithers over a few cells, learning or not
    cfg = _fleet_yaml(tmp_path, theta, n_boats=2, truth={"noise_std": noise}, planner={"method": "coordinated"})
    r, report = _run(ros_env, tmp_path, "--config", str(cfg), "--truth", spec, "--adaptive", "--comm-range", "1",
                     "--comm-period", "5", "--horizon", "20", "--seed", "6", "--start", "same", timeout=200)
    assert r.returncode == 0, r.stdout + r.stderr
    assert report["complete"] and report["method"] == "adaptive:coordinated"
    grid = load_scoremap(FIELD)
    truth = truth_field(grid, spec, seed=6)
    core = simulate_team(grid, "adaptive:coordinated", 2, 20, "same", seed=6, comm_range=1.0, comm_period=5,
                         policy=load_theta(theta), truth=truth, noise_std=noise, keep_brains=True)
    prior_only = simulate_team(grid, "coordinated", 2, 20, "same", seed=6, comm_range=1.0, comm_period=5,
                               policy=load_theta(theta), truth=truth, noise_std=noise)
    assert any(not np.array_equal(a, b) for a, b in zip(core.paths, prior_only.paths, strict=True))  # it learns
    post = report["posterior"]
    for i, b in enumerate(report["boats"]):
        assert b["visited"] == core.paths[i].tolist(), f"boat{i} path differs from the core"
        assert post["boats"][b["name"]]["digest"] == f"{core.brains[i].posterior.digest:016x}", f"boat{i} posterior"
        assert post["boats"][b["name"]]["instants_cut"] == 0 == post["boats"][b["name"]]["readings_missed"]
    measured = [(c[0], c[1], v) for b in report["boats"] for c, v in zip(b["visited"], b["values"], strict=True)]
    assert sorted(measured) == sorted(core.observations)  # the very values the core's sensors gave
    assert report["team"]["messages"] == int(core.messages.sum()) == 8
    t = report["truth"]
    assert t["discounted_reward"] == pytest.approx(core.truth_metrics["discounted_reward"], rel=1e-12)
    assert t["map_rmse"] == pytest.approx(map_rmse(core.final_map, truth), rel=1e-9)
    assert post["measurements"] == 42 and f"fleet posterior of 42 measurements ({post['observations']} distinct)" in r.stdout
    out = tmp_path / "out"
    assert post["files"] == ["posterior_mean.tif", "posterior_std.tif", "posterior_mean.png", "posterior_std.png"]
    assert all((out / f).stat().st_size > 1000 for f in post["files"])
    with rasterio.open(out / "posterior_mean.tif") as ds:
        from pyproj import CRS

        assert CRS.from_wkt(ds.crs.to_wkt()) == CRS.from_proj4(tangent_plane_crs(*grid.geo_origin))
        assert ds.bounds.left == grid.origin[0] and ds.bounds.top == grid.origin[1] + grid.shape[0] * grid.resolution
        band = ds.read(1)[::-1]  # north up on disk, row 0 south in the grid
    assert np.allclose(band[grid.navigable], np.asarray(core.final_map)[grid.navigable], rtol=1e-6)


@pytest.mark.timeout(150)
def test_the_default_fleet_flies_a_users_own_georeferenced_field(ros_env, tmp_path):
    """A new user's first command, `fleet_mission --scoremap my_field.npz --boats 2 --horizon 15 --start
    "0,0;11,11"`, on their own 12x12 field: the default fleet's dock (the built-in field's ramp, off this field)
    is not used and not in the way; the mission completes and the GIS exports sit on the user's geo_origin."""
    nav = np.ones((12, 12), dtype=bool)
    nav[5:7, 5:7] = False  # an island mid-field
    np.savez(tmp_path / "my_field.npz", scores=np.random.default_rng(3).random((12, 12)), navigable=nav,
             resolution=np.float64(3.0), geo_origin=np.asarray([44.6488, -63.5752]))
    r, report = _run(ros_env, tmp_path, "--scoremap", "my_field.npz", "--boats", "2", "--horizon", "15",
                     "--start", "0,0;11,11", "--no-bag")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "warning" not in r.stderr, r.stderr
    assert report["complete"] and report["grid_shape"] == [12, 12] and report["starts"] == [[0, 0], [11, 11]]
    assert [len(b["visited"]) for b in report["boats"]] == [16, 16]
    points = json.loads((tmp_path / "out" / "samples.geojson").read_text())["features"]
    lon, lat = points[0]["geometry"]["coordinates"][:2]
    assert abs(lat - 44.6488) < 0.01 and abs(lon + 63.5752) < 0.01  # the user's field, not the built-in bay
