"""kinematic_sim: pure unicycle integration, and the node over real DDS (time scale, /clock, start cell, failure)."""

from __future__ import annotations

import math
import subprocess
import time

import numpy as np
import pytest

from asv_sampling.core.kinematics import BoatState, step_unicycle, wrap_angle
from asv_sampling.procs import stop_process


# --- pure kinematics ------------------------------------------------------------------------------------------
def test_reaches_waypoint_and_stops_on_it():
    s = BoatState(0.0, 0.0, 0.0)
    for _ in range(100):
        s = step_unicycle(s, (10.0, 5.0), 0.5, 2.0, 1.0, 0.01)
    assert (s.x, s.y) == (10.0, 5.0)
    assert step_unicycle(s, (10.0, 5.0), 1.0, 2.0, 1.0, 0.01) == s


def test_speed_and_turn_rate_limits():
    s = BoatState(0.0, 0.0, 0.0)
    target = (-20.0, 0.0)  # straight behind: must turn first, barely moving
    prev = s
    for _ in range(40):
        s = step_unicycle(prev, target, 0.25, 2.0, 0.5, 0.01)
        assert math.hypot(s.x - prev.x, s.y - prev.y) <= 2.0 * 0.25 + 1e-9
        assert abs(wrap_angle(s.yaw - prev.yaw)) <= 0.5 * 0.25 + 1e-9
        prev = s
    # a 180-degree turn at 0.5 rad/s takes ~6.3 s: after 10 s the boat points at the target and has made progress
    bearing = math.atan2(target[1] - s.y, target[0] - s.x)
    assert abs(wrap_angle(s.yaw - bearing)) < 0.05 and s.x < -1.0


def test_no_target_means_no_motion():
    s = BoatState(1.0, 2.0, 0.3)
    assert step_unicycle(s, None, 5.0, 2.0, 1.0, 0.01) == s


# --- the node -------------------------------------------------------------------------------------------------
rclpy = pytest.importorskip("rclpy")

from rosharness import Probe, map_pose, start_node  # noqa: E402

from asv_sampling.nodes.topics import latched_qos  # noqa: E402


class SimProbe(Probe):
    def __init__(self, monkeypatch, env: dict[str, str], ns: str = "/boat0") -> None:
        from geometry_msgs.msg import PoseStamped

        super().__init__(monkeypatch, env, "sim_probe")
        self.latched = latched_qos()
        self.PoseStamped = PoseStamped
        self.poses: list[tuple[float, object]] = []
        self.node.create_subscription(PoseStamped, f"{ns}/pose", lambda m: self.poses.append((time.monotonic(), m)),
                                      10)
        self.wp = self.node.create_publisher(PoseStamped, f"{ns}/waypoint", self.latched)

    def waypoint(self, x: float, y: float) -> None:
        self.wp.publish(map_pose(x, y))


@pytest.fixture
def probe(monkeypatch, ros_env):
    p = SimProbe(monkeypatch, ros_env)
    yield p
    p.close()


def _start(env, tmp_path, module: str, *params: str, ns: str = "/boat0", name: str = "sim") -> subprocess.Popen:
    return start_node(env, tmp_path / f"{name}.log", module, *params, ns=ns)


def _xy(m) -> tuple[float, float]:
    return (m.pose.position.x, m.pose.position.y)


@pytest.mark.timeout(60)
def test_time_scale_drive_to_waypoint_then_failure(probe, ros_env, tmp_path):
    """time_scale 20 without /clock: 20 m at 2 m/s (10 s simulated) takes ~0.5 s wall; fail_at silences the boat."""
    proc = _start(ros_env, tmp_path, "asv_sampling.nodes.kinematic_sim", "start_x:=1.0", "start_y:=2.0",
                  "time_scale:=20.0", "rate:=5.0", "max_speed:=2.0", "fail_at:=120.0")
    try:
        probe.spin_until(lambda: probe.poses, 20, "a first pose")
        first = probe.poses[-1][1]
        assert _xy(first) == (1.0, 2.0) and first.header.frame_id == "map"
        probe.spin_until(lambda: probe.node.count_subscribers("/boat0/waypoint") >= 1, 10, "waypoint match")
        probe.waypoint(21.0, 2.0)
        t0 = time.monotonic()
        probe.spin_until(lambda: _xy(probe.poses[-1][1]) == (21.0, 2.0), 15, "arrival at the waypoint")
        elapsed = time.monotonic() - t0
        assert 0.3 < elapsed < 5.0  # 10 simulated seconds at x20 (+ pose period, DDS)
        xs = [_xy(m)[0] for _, m in probe.poses]
        assert all(b >= a - 1e-9 for a, b in zip(xs, xs[1:], strict=False))  # straight east, never back
        probe.spin_until(lambda: time.monotonic() - probe.poses[-1][0] > 1.5, 15, "the boat to fall silent")
        n = len(probe.poses)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            probe.ex.spin_once(timeout_sec=0.05)
        assert len(probe.poses) == n  # silent for good after fail_at (120 s simulated = 6 s wall)
    finally:
        assert stop_process(proc) == 0


@pytest.mark.timeout(60)
def test_sim_time_stamps_and_start_cell_from_scoremap(probe, ros_env, tmp_path):
    """With use_sim_time and sim_clock x20 the stamps run ~20x wall; start_row/col place the boat on a cell."""
    from std_msgs.msg import Float64MultiArray

    from asv_sampling.core.grid import Grid
    from asv_sampling.nodes.conversions import grid_to_msg

    grid = Grid(np.ones((10, 12)), resolution=5.0, origin=(100.0, -50.0))
    pub = probe.node.create_publisher(Float64MultiArray, "/scoremap", probe.latched)
    pub.publish(grid_to_msg(grid))
    sim = _start(ros_env, tmp_path, "asv_sampling.nodes.kinematic_sim", "use_sim_time:=true", "start_row:=3",
                 "start_col:=4", "rate:=2.0")
    clock = _start(ros_env, tmp_path, "asv_sampling.nodes.sim_clock", "time_scale:=20.0", ns="", name="clock")
    try:
        probe.spin_until(lambda: len(probe.poses) >= 2, 30, "poses on sim time")
        assert _xy(probe.poses[-1][1]) == grid.cell_center((3, 4))
        # Over a window of ~4 wall seconds (80 simulated): a loaded machine delivers poses in bursts, and over a
        # short window (12 poses = 0.3 wall s) the burst alone can make the ratio anything.
        def stamp(m) -> float:
            return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec

        first = probe.poses[1]
        probe.spin_until(lambda: stamp(probe.poses[-1][1]) - stamp(first[1]) >= 80.0, 30, "80 simulated seconds")
        (w0, m0), (w1, m1) = first, probe.poses[-1]
        s0, s1 = stamp(m0), stamp(m1)
        ratio = (s1 - s0) / (w1 - w0)
        assert 10.0 < ratio < 30.0  # simulated seconds per wall second ~ time_scale
        assert s1 < 1e6  # sim time starts at 0, not at the epoch
    finally:
        assert stop_process(clock) == 0
        assert stop_process(sim) == 0


@pytest.mark.timeout(60)
def test_bad_parameter_refused_and_bad_waypoint_ignored(probe, ros_env, tmp_path):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    proc = _start(ros_env, tmp_path, "asv_sampling.nodes.kinematic_sim", "rate:=10.0")
    try:
        setc = probe.node.create_client(SetParameters, "/boat0/kinematic_sim/set_parameters")
        getc = probe.node.create_client(GetParameters, "/boat0/kinematic_sim/get_parameters")
        probe.spin_until(lambda: setc.service_is_ready() and getc.service_is_ready(), 20, "parameter services")

        def call(client, req):
            return probe.call(client, req, "a service reply")

        val = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-3.0)
        res = call(setc, SetParameters.Request(parameters=[Parameter(name="max_speed", value=val)])).results[0]
        assert not res.successful and "max_speed out of range Min: 0.0" in res.reason  # the declared range
        assert call(getc, GetParameters.Request(names=["max_speed"])).values[0].double_value == 2.0
        # a waypoint in another frame is refused: the boat stays put
        probe.spin_until(lambda: probe.node.count_subscribers("/boat0/waypoint") >= 1, 10, "waypoint match")
        m = probe.PoseStamped()
        m.header.frame_id = "odom"
        m.pose.position.x = 50.0
        probe.wp.publish(m)
        n = len(probe.poses)
        probe.spin_until(lambda: len(probe.poses) >= n + 10, 10, "10 more poses")
        assert _xy(probe.poses[-1][1]) == (0.0, 0.0)
    finally:
        assert stop_process(proc) == 0


@pytest.mark.timeout(60)
def test_help_without_ros():
    import sys

    for mod, param in (("kinematic_sim", "max_turn_rate"), ("sim_clock", "time_scale"), ("comms_emulator", "roster")):
        out = subprocess.run([sys.executable, "-m", f"asv_sampling.nodes.{mod}", "--help"],
                             capture_output=True, text=True, timeout=30)
        assert out.returncode == 0, out.stderr
        assert param in out.stdout and "usage:" in out.stdout
