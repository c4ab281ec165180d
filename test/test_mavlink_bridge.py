"""mavlink_bridge over real DDS and a real MAVLink socket to the Rover-like simulator (in this process)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from asv_sampling.core.geodesy import enu_to_geodetic
from asv_sampling.core.grid import Grid
from asv_sampling.mavlink.boat_sim import MODE_HOLD, BoatSimConfig, BoatSimServer
from asv_sampling.procs import stop_process

rclpy = pytest.importorskip("rclpy")

from rosharness import Probe, map_pose, start_node  # noqa: E402

from asv_sampling.nodes.topics import latched_qos  # noqa: E402

LAT0, LON0 = 43.7, 7.42
RES = 5.0  # metres per cell; a 12 x 12 grid, 60 m square, origin at (0, 0)


def field() -> Grid:
    scores = np.ones((12, 12))
    nav = np.ones((12, 12), dtype=bool)
    nav[6, 6] = False  # an island
    return Grid(scores, nav, resolution=RES, origin=(0.0, 0.0), geo_origin=(LAT0, LON0))


class Harness(Probe):
    """Test-side node: publishes /scoremap and waypoints, collects pose and vehicle_state of boat0."""

    def __init__(self, monkeypatch, env: dict[str, str]) -> None:
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import NavSatFix
        from std_msgs.msg import Float64MultiArray, String

        from asv_sampling.nodes.conversions import grid_to_msg

        super().__init__(monkeypatch, env, "bridge_test")
        latched = latched_qos()
        self.map_pub = self.node.create_publisher(Float64MultiArray, "/scoremap", latched)
        self.map_pub.publish(grid_to_msg(field(), version=1))
        self.wp_pub = self.node.create_publisher(PoseStamped, "/boat0/waypoint", latched)
        self.poses: list[tuple[float, float, float]] = []
        self.fixes: list = []
        self.state: dict = {}
        self.node.create_subscription(PoseStamped, "/boat0/pose", self._on_pose, 10)
        self.node.create_subscription(NavSatFix, "/boat0/fix", self.fixes.append, 10)
        self.node.create_subscription(String, "/boat0/vehicle_state", self._on_state, latched)

    def _on_pose(self, m) -> None:
        assert m.header.frame_id == "map"
        self.poses.append((time.monotonic(), m.pose.position.x, m.pose.position.y))

    def _on_state(self, m) -> None:
        self.state = json.loads(m.data)

    def timeout_detail(self) -> str:
        return f"; state {self.state}"

    def waypoint(self, x: float, y: float) -> None:
        self.wp_pub.publish(map_pose(x, y))


@pytest.fixture
def harness(monkeypatch, ros_env):
    h = Harness(monkeypatch, ros_env)
    yield h
    h.close()


def start_bridge(env, tmp_path, port: int, *params: str) -> subprocess.Popen:
    return start_node(env, tmp_path / "mavlink_bridge.log", "asv_sampling.nodes.mavlink_bridge", "boat_index:=0",
                      f"connection:=tcp:127.0.0.1:{port}", "arrival_radius:=3.0", "auto_arm:=true",
                      "fence_margin:=1.0", *params, ns="/boat0")


@pytest.mark.timeout(60)
def test_waypoint_reaches_sim_pose_returns_fence_refuses(harness, ros_env, tmp_path) -> None:
    wire: list = []
    start_lat, start_lon = enu_to_geodetic(12.5, 12.5, LAT0, LON0)
    srv = BoatSimServer(
        BoatSimConfig(lat=start_lat, lon=start_lon, speedup=10.0, init_s=1.0, mode_change_s=2.0, gps_fix_s=4.0,
                      ready_s=6.0, cruise_speed=3.0),
        tcp_port=0,
        on_receive=lambda t, m: wire.append(m) if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT" else None,
    ).start()
    proc = start_bridge(ros_env, tmp_path, srv.port)
    h = harness
    try:
        h.spin_until(lambda: h.state.get("armed") and h.state.get("mode") == "GUIDED", 30.0, "GUIDED and armed")
        # Telemetry comes back as a map-frame pose at the boat's start (12.5, 12.5).
        h.spin_until(lambda: len(h.poses) > 3, 10.0, "poses")
        _, x, y = h.poses[-1]
        assert abs(x - 12.5) < 0.05 and abs(y - 12.5) < 0.05
        assert h.fixes and abs(h.fixes[-1].latitude - start_lat) < 1e-6

        goal = (42.5, 27.5)  # a navigable cell centre
        h.waypoint(*goal)
        glat, glon = enu_to_geodetic(*goal, LAT0, LON0)
        h.spin_until(lambda: any(abs(m.lat_int - glat * 1e7) <= 1 and abs(m.lon_int - glon * 1e7) <= 1
                                 for m in wire), 5.0, "the target on the wire")
        assert all(m.type_mask == 0x0DF8 and m.coordinate_frame == 6 for m in wire)
        h.spin_until(lambda: math.hypot(h.poses[-1][1] - goal[0], h.poses[-1][2] - goal[1]) < 3.5, 20.0,
                     "the boat at the goal in the map frame")
        h.spin_until(lambda: h.state.get("at_target") is True, 5.0, "at_target in vehicle_state")

        # Outside the (margin-shrunk) bounds, and on the island: refused, never on the wire.
        for bad in ((59.5, 30.0), (-3.0, 10.0), (32.5, 32.5)):
            refused = h.state.get("waypoints_refused", 0)
            h.waypoint(*bad)
            h.spin_until(lambda r=refused: h.state.get("waypoints_refused", 0) > r, 5.0, f"refusal of {bad}")
        n_before = len(wire)
        h.spin_for(1.0)  # re-sends of the last good target continue, nothing else
        assert len(wire) > n_before
        assert all(abs(m.lat_int - glat * 1e7) <= 1 and abs(m.lon_int - glon * 1e7) <= 1 for m in wire[-5:])
        assert srv.sim.target is not None and abs(srv.sim.target[0] - glat) < 2e-7
    finally:
        rc = stop_process(proc)
        srv_mode = srv.sim.mode
        srv.stop()
    assert rc == 0
    assert srv_mode == MODE_HOLD  # clean SIGINT put the boat in HOLD


def test_help_and_bad_parameter(ros_env) -> None:
    out = subprocess.run([sys.executable, "-m", "asv_sampling.nodes.mavlink_bridge", "--help"], capture_output=True,
                         text=True, env=ros_env, timeout=30)
    assert out.returncode == 0 and "fence_margin" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "asv_sampling.nodes.mavlink_bridge", "--ros-args", "-p",
                          "connection:=bogus"], capture_output=True, text=True, env=ros_env, timeout=30)
    assert bad.returncode == 2 and "bogus" in bad.stderr and "Traceback" not in bad.stderr
