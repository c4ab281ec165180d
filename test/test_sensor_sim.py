"""sensor_sim over real DDS: a pose in, the truth value (plus keyed noise) out on /<boat>/sensor."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from asv_sampling.procs import spawn_module, stop_process

rclpy = pytest.importorskip("rclpy")

from rosharness import Probe, diag_values, map_pose  # noqa: E402

from asv_sampling.nodes import topics  # noqa: E402


@pytest.mark.timeout(60)
def test_measures_the_truth_at_each_pose(monkeypatch, ros_env, tmp_path):
    from sensor_msgs.msg import Temperature
    from std_msgs.msg import Float64MultiArray

    from asv_sampling.core.fields import demo_bay
    from asv_sampling.core.truth import TruthSensor, truth_field
    from asv_sampling.nodes.conversions import grid_to_msg

    prior = demo_bay()
    probe = Probe(monkeypatch, ros_env, "sensor_probe")
    from diagnostic_msgs.msg import DiagnosticArray

    got: list = []
    diags: list = []
    probe.node.create_subscription(Temperature, "/boat1/sensor", got.append, topics.sensor_qos())
    probe.node.create_subscription(DiagnosticArray, "/diagnostics",
                                   lambda m: diags.extend(st for st in m.status if st.name == "/boat1/sensor_sim"), 10)
    pose_pub = probe.node.create_publisher(type(map_pose(0, 0)), "/boat1/pose", topics.pose_qos())
    map_pub = probe.node.create_publisher(Float64MultiArray, topics.SCOREMAP, topics.latched_qos())
    map_pub.publish(grid_to_msg(prior))
    log = open(tmp_path / "sensor.log", "w")  # noqa: SIM115 - the child owns it
    proc = spawn_module("asv_sampling.nodes.sensor_sim", ["--ros-args", "-r", "__ns:=/boat1", "-p", "boat_index:=1",
                        "-p", "seed:=7", "-p", "truth:=shifted:10,0", "-p", "noise_std:=0.05"], env=ros_env,
                        stdout=log, stderr=subprocess.STDOUT)
    try:
        probe.spin_until(lambda: probe.node.count_subscribers("/boat1/pose") >= 1, 20, "sensor_sim subscribing poses")
        want = TruthSensor(truth_field(prior, "shifted:10,0", seed=7), noise_std=0.05, seed=7, boat_index=1)
        cells = [(5, 5), (20, 10), (30, 30)]

        def pose(cell, stamp: int):
            m = map_pose(*prior.cell_center(cell))
            m.header.stamp.sec = stamp  # the sensor copies the pose's stamp: it tells the answers apart
            return m

        def answer(stamp: int):
            return next((m for m in got if m.header.stamp.sec == stamp), None)

        # the node builds its truth once the latched scoremap arrives: resend the first pose until answered
        probe.spin_until(lambda: pose_pub.publish(pose(cells[0], 1)) or answer(1), 20, "a first measurement")
        for k, cell in enumerate(cells, start=1):
            if k > 1:
                pose_pub.publish(pose(cell, k))
                probe.spin_until(lambda k=k: answer(k), 10, f"a measurement at {cell}")
            m = answer(k)
            assert m.temperature == pytest.approx(want.measure(*prior.cell_center(cell)), abs=1e-12)
            assert m.header.frame_id == "map" and m.variance == pytest.approx(0.0025)
        r, c = np.argwhere(~prior.navigable)[0]  # a pose over land gives no measurement
        pose_pub.publish(pose((int(r), int(c)), 50))
        pose_pub.publish(pose(cells[0], 51))
        probe.spin_until(lambda: answer(51), 10, "the measurement after the land pose")
        assert answer(50) is None
        # /diagnostics: OK, naming the truth field, counting the readings sent (4 answered poses at least)
        probe.spin_until(lambda: diags and int(diag_values(diags[-1]).get("readings", 0)) >= 4, 10,
                         "sensor_sim diagnostics with the readings")
        assert diags[-1].level == b"\x00" and "shifted" in diags[-1].message, diags[-1]
    finally:
        assert stop_process(proc) == 0
        probe.close()


def test_help_and_bad_truth_exit_cleanly(ros_env, tmp_path):
    out = subprocess.run([sys.executable, "-m", "asv_sampling.nodes.sensor_sim", "--help"], capture_output=True,
                         text=True, timeout=30)
    assert out.returncode == 0 and "noise_std" in out.stdout
    out = subprocess.run([sys.executable, "-m", "asv_sampling.nodes.sensor_sim", "--ros-args", "-p",
                          f"truth:={tmp_path}/none.tif"], capture_output=True, text=True, timeout=60, env=ros_env)
    assert out.returncode == 2 and "truth file does not exist" in out.stderr and "Traceback" not in out.stderr


def test_shipped_params_file_matches_the_declared_defaults(tmp_path, monkeypatch):
    """config/sensor_sim.yaml equals the code's defaults, and its node key reaches a namespaced sensor_sim."""
    from rosharness import check_shipped_params

    from asv_sampling.nodes.sensor_sim import SPECS

    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "log"))
    check_shipped_params(tmp_path, "sensor_sim.yaml", "/**/sensor_sim", SPECS, "sensor_sim", ("noise_std", 0.5), "/boat2")
