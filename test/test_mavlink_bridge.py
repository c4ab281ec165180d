"""mavlink_bridge over real DDS and a real MAVLink socket to the Rover-like simulator (in this process)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from asv_sampling.core.geodesy import enu_to_geodetic, geodetic_to_enu
from asv_sampling.core.grid import Grid
from asv_sampling.mavlink.boat_sim import MODE_GUIDED, MODE_HOLD, BoatSimConfig, BoatSimServer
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
    """Test-side node: publishes /scoremap, waypoints and planner/status; collects boat0's pose, fix, state, arrivals."""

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
        self.status_pub = self.node.create_publisher(String, "/boat0/planner/status", latched)
        self.poses: list[tuple[float, float, float]] = []
        self.fixes: list = []
        self.reached: list[tuple[float, float]] = []
        self.state: dict = {}
        self.node.create_subscription(PoseStamped, "/boat0/pose", self._on_pose, 10)
        self.node.create_subscription(NavSatFix, "/boat0/fix", self.fixes.append, 10)
        self.node.create_subscription(String, "/boat0/vehicle_state", self._on_state, latched)
        self.node.create_subscription(PoseStamped, "/boat0/waypoint_reached", self._on_reached, latched)

    def _on_pose(self, m) -> None:
        assert m.header.frame_id == "map"
        self.poses.append((time.monotonic(), m.pose.position.x, m.pose.position.y))

    def _on_reached(self, m) -> None:
        assert m.header.frame_id == "map" and (m.header.stamp.sec or m.header.stamp.nanosec)
        self.reached.append((m.pose.position.x, m.pose.position.y))

    def _on_state(self, m) -> None:
        self.state = json.loads(m.data)

    def timeout_detail(self) -> str:
        return f"; state {self.state}"

    def waypoint(self, x: float, y: float) -> None:
        self.wp_pub.publish(map_pose(x, y))

    def planner_state(self, state: str) -> None:
        from std_msgs.msg import String

        self.status_pub.publish(String(data=json.dumps({"state": state, "visited": []})))


@pytest.fixture
def harness(monkeypatch, ros_env):
    h = Harness(monkeypatch, ros_env)
    yield h
    h.close()


def start_bridge(env, tmp_path, port: int, *params: str) -> subprocess.Popen:
    return start_node(env, tmp_path / "mavlink_bridge.log", "asv_sampling.nodes.mavlink_bridge", "boat_index:=0",
                      f"connection:=tcp:127.0.0.1:{port}", "arrival_radius:=3.0", "auto_arm:=true",
                      "fence_margin:=1.0", "require_signing:=false", *params, ns="/boat0")


def sim_at(x: float, y: float, wire: list, boot_until: float | None = None, **kw) -> BoatSimServer:
    lat, lon = enu_to_geodetic(x, y, LAT0, LON0)
    cfg = dict(lat=lat, lon=lon, speedup=10.0, init_s=1.0, mode_change_s=2.0, gps_fix_s=4.0, ready_s=6.0,
               cruise_speed=3.0)
    cfg.update(kw)
    srv = BoatSimServer(
        BoatSimConfig(**cfg), tcp_port=0,
        on_receive=lambda t, m: wire.append(m) if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT" else None,
    )
    srv.sim.boot_until = boot_until
    return srv.start()


def bridge_log(tmp_path) -> str:
    return (tmp_path / "mavlink_bridge.log").read_text()


@pytest.mark.timeout(90)
def test_waypoint_reached_once_fence_refuses_loiter_at_end(harness, ros_env, tmp_path) -> None:
    wire: list = []
    # Rover defaults (WP_RADIUS 2, LOIT_RADIUS 2); EKF held at first; no GCS failsafe, to see the mode at exit.
    srv = sim_at(12.5, 12.5, wire, boot_until=5.0, fs_gcs_enable=0)
    proc = start_bridge(ros_env, tmp_path, srv.port)
    h = harness
    try:
        # Before its EKF has a position the vehicle streams lat = lon = 0: seen, and none of it became a pose.
        h.spin_until(lambda: "GLOBAL_POSITION_INT 0, 0" in bridge_log(tmp_path), 30.0, "the pre-EKF zero position")
        h.spin_for(0.5)
        assert not h.poses and not h.fixes
        srv.sim.boot_until = None
        h.spin_until(lambda: h.state.get("armed") and h.state.get("mode") == "GUIDED", 30.0, "GUIDED and armed")
        h.spin_until(lambda: len(h.poses) > 3, 10.0, "poses")
        assert all(abs(x - 12.5) < 0.05 and abs(y - 12.5) < 0.05 for _, x, y in h.poses)
        assert all(abs(f.latitude - LAT0) < 0.01 for f in h.fixes)
        h.spin_until(lambda: h.state.get("wp_radius") == 2.0 and h.state.get("loit_radius") == 2.0, 10.0,
                     "WP_RADIUS and LOIT_RADIUS read from the vehicle")

        goal = (42.5, 27.5)  # a navigable cell centre
        h.waypoint(*goal)
        glat, glon = enu_to_geodetic(*goal, LAT0, LON0)
        h.spin_until(lambda: h.reached, 30.0, "waypoint_reached")
        assert h.reached == [goal]  # the map target itself, as the planner sent it
        h.spin_until(lambda: h.state.get("reached") is True, 5.0, "reached in vehicle_state")
        assert len(srv.sim.arrivals) == 1 and srv.sim.arrivals[0][1] <= 2.0  # declared within WP_RADIUS
        assert len(wire) == 1 and abs(wire[0].lat_int - glat * 1e7) <= 1 and abs(wire[0].lon_int - glon * 1e7) <= 1
        assert wire[0].type_mask == 0x0DF8 and wire[0].coordinate_frame == 6

        # Outside the (margin-shrunk) bounds, and on the island: refused, never on the wire. The same waypoint
        # again is not re-sent either (it would move Rover's loiter point to the boat), nor is anything re-sent
        # while the boat loiters: exactly one target on the wire.
        for bad in ((59.5, 30.0), (-3.0, 10.0), (32.5, 32.5)):
            refused = h.state.get("waypoints_refused", 0)
            h.waypoint(*bad)
            h.spin_until(lambda r=refused: h.state.get("waypoints_refused", 0) > r, 5.0, f"refusal of {bad}")
        h.waypoint(*goal)
        t_sim = srv.sim_time()
        h.spin_until(lambda: srv.sim_time() > t_sim + 5.0, 10.0, "5 autopilot s of loitering")
        assert len(wire) == 1 and h.reached == [goal]
        assert srv.sim.target is not None and abs(srv.sim.target[0] - glat) < 2e-7

        h.planner_state("done")  # end_action loiter (default): stays in GUIDED, nothing sent
        h.spin_until(lambda: h.state.get("end_action_done") is True, 10.0, "end_action done")
        assert h.state["mission"] == "done" and h.state["mode"] == "GUIDED" and len(wire) == 1
    finally:
        rc = stop_process(proc)
        srv_mode = srv.sim.mode
        srv.stop()
    assert rc == 0
    assert srv_mode == MODE_GUIDED  # loiter: no HOLD at exit, which would set the boat adrift
    log = bridge_log(tmp_path)
    assert "listener failed" not in log and "Traceback" not in log
    assert "link closed: mission done, end_action loiter done; boat left in GUIDED" in log


@pytest.mark.timeout(90)
def test_end_action_hold_drifts_and_exit_says_so(harness, ros_env, tmp_path) -> None:
    wire: list = []
    srv = sim_at(27.5, 27.5, wire, drift_speed=0.5, drift_dir_deg=0.0)  # 0.5 m/s northwards
    proc = start_bridge(ros_env, tmp_path, srv.port, "end_action:=hold")
    h = harness
    try:
        h.spin_until(lambda: h.state.get("armed") and h.state.get("mode") == "GUIDED", 30.0, "GUIDED and armed")
        h.waypoint(37.5, 27.5)
        h.spin_until(lambda: h.reached, 30.0, "waypoint_reached")
        h.planner_state("failed")
        h.spin_until(lambda: h.state.get("end_action_done") is True, 10.0, "end_action done")
        assert srv.sim.mode == MODE_HOLD
        y0 = h.poses[-1][2]
        h.spin_until(lambda: h.poses[-1][2] > y0 + 2.0, 20.0, "the boat drifting north in HOLD (motors off)")
    finally:
        rc = stop_process(proc)
        srv.stop()
    assert rc == 0
    log = bridge_log(tmp_path)
    assert "end_action hold: HOLD confirmed" in log
    assert "link closed: mission failed, end_action hold done; boat left in HOLD" in log


@pytest.mark.timeout(90)
def test_arrival_outside_the_target_cell_drives_through_it(harness, ros_env, tmp_path) -> None:
    """Real SITL: a target within WP_RADIUS of the boat is "reached" at once and the boat loiters where it is, here
    in its own cell, so the planner (which samples only inside the target cell) would wait for good. Still outside
    3 autopilot s later, the bridge sends a point past the target, in line, and the boat crosses the target cell."""
    wire: list = []
    srv = sim_at(27.5, 12.5, wire, wp_radius=5.5, fs_gcs_enable=0, heading_deg=270.0)  # cell (2, 5), facing west
    proc = start_bridge(ros_env, tmp_path, srv.port, "arrival_radius:=1.0")
    h = harness
    try:
        h.spin_until(lambda: h.state.get("armed") and h.state.get("wp_radius") == 5.5, 30.0, "armed, WP_RADIUS read")
        goal = (32.5, 12.5)  # the next cell's centre, 5 m astern: within WP_RADIUS
        h.waypoint(*goal)
        h.spin_until(lambda: h.reached, 30.0, "waypoint_reached")
        h.spin_until(lambda: srv.sim.arrivals, 10.0, "the autopilot's own arrival")
        assert h.reached == [goal] and srv.sim.arrivals[0][1] > 2.5  # declared from outside the target cell
        def through() -> bool:  # WP_RADIUS + 0.5 m past the target, in line from the boat
            return any(abs(x - 38.5) < 0.5 and abs(y - 12.5) < 1.0 for x, y in
                       (geodetic_to_enu(m.lat_int * 1e-7, m.lon_int * 1e-7, LAT0, LON0) for m in wire))

        h.spin_until(through, 10.0, "the drive-through point on the wire")
        h.spin_until(lambda: any(30.0 <= x < 35.0 and 10.0 <= y < 15.0 for _, x, y in h.poses), 30.0,
                     "a pose inside the target cell")
        assert h.reached == [goal]  # the arrival at the drive-through point is not the planner's
    finally:
        rc = stop_process(proc)
        srv.stop()
    assert rc == 0
    assert "outside its cell: driving through it to (38." in bridge_log(tmp_path)


@pytest.mark.timeout(90)
def test_under_sim_time_no_target_goes_out_before_the_clock_starts(harness, ros_env, tmp_path) -> None:
    """fleet_mission holds /clock at 0 until the whole graph matched. An autopilot moves in its own time, so a
    target sent before that could let a quick boat finish while a slow planner is still starting (seen: the
    mission then never started). The bridge keeps the waypoint until /clock runs, then sends it once."""
    from rosgraph_msgs.msg import Clock

    wire: list = []
    srv = sim_at(12.5, 12.5, wire, fs_gcs_enable=0)
    proc = start_bridge(ros_env, tmp_path, srv.port, "use_sim_time:=true")
    h = harness
    clock = h.node.create_publisher(Clock, "/clock", 10)
    try:
        h.spin_until(lambda: h.state.get("armed") and h.state.get("mode") == "GUIDED", 30.0, "GUIDED and armed")
        h.spin_until(lambda: clock.get_subscription_count() > 0, 10.0, "the bridge on /clock")
        clock.publish(Clock())  # held at 0
        h.waypoint(42.5, 27.5)
        t_sim = srv.sim_time()
        h.spin_until(lambda: srv.sim_time() > t_sim + 20.0, 10.0, "20 autopilot s with /clock at 0")
        assert not wire and not h.reached  # nothing went out, the boat still at its start
        msg = Clock()
        msg.clock.sec = 1
        clock.publish(msg)  # the mission starts
        h.spin_until(lambda: h.reached, 30.0, "waypoint_reached once /clock runs")
        assert len(wire) == 1 and h.reached == [(42.5, 27.5)]
    finally:
        rc = stop_process(proc)
        srv.stop()
    assert rc == 0
    assert "waypoint (42.50, 27.50) held: use_sim_time and /clock still at 0" in bridge_log(tmp_path)


def test_help_and_bad_parameter(ros_env) -> None:
    out = subprocess.run([sys.executable, "-m", "asv_sampling.nodes.mavlink_bridge", "--help"], capture_output=True,
                         text=True, env=ros_env, timeout=30)
    assert out.returncode == 0 and "fence_margin" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "asv_sampling.nodes.mavlink_bridge", "--ros-args", "-p",
                          "connection:=bogus"], capture_output=True, text=True, env=ros_env, timeout=30)
    assert bad.returncode == 2 and "bogus" in bad.stderr and "Traceback" not in bad.stderr


def fence_file(tmp_path, x0: float, x1: float, y0: float, y1: float):
    """A GeoJSON fence polygon over map x in [x0, x1], y in [y0, y1] (lon/lat, RFC 7946 order)."""
    ring = [list(reversed(enu_to_geodetic(x, y, LAT0, LON0))) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
    p = tmp_path / "fence.geojson"
    p.write_text(json.dumps({"type": "Polygon", "coordinates": [ring + [ring[0]]]}))
    return p


@pytest.mark.timeout(90)
def test_fence_polygon_refuses_waypoints_outside_it(harness, ros_env, tmp_path) -> None:
    """The survey polygon (west half of the grid) fences the autopilot: a navigable cell east of it is refused."""
    wire: list = []
    srv = sim_at(12.5, 12.5, wire)
    proc = start_bridge(ros_env, tmp_path, srv.port, f"fence:={fence_file(tmp_path, -1.0, 30.0, -1.0, 61.0)}",
                        "upload_fence:=true")
    h = harness
    try:
        h.spin_until(lambda: h.state.get("armed") and h.state.get("mode") == "GUIDED", 30.0, "GUIDED and armed")
        h.waypoint(42.5, 27.5)  # inside the grid, navigable, outside the polygon
        h.spin_until(lambda: h.state.get("waypoints_refused", 0) == 1, 5.0, "refusal outside the polygon")
        h.waypoint(22.5, 27.5)  # inside
        h.spin_until(lambda: h.reached, 30.0, "waypoint_reached inside the fence")
        assert h.reached == [(22.5, 27.5)] and len(wire) == 1  # only the target inside ever reached the wire
        # ... and the autopilot holds the same polygon as its own geofence (4 inclusion vertices)
        h.spin_until(lambda: len(srv.sim.fence.items) == 4, 10.0, "the geofence upload")
        fence_lat_lon = sorted((round(it.lat, 6), round(it.lon, 6)) for it in srv.sim.fence.items)
        want = sorted((round(la, 6), round(lo, 6)) for la, lo in (enu_to_geodetic(x, y, LAT0, LON0) for x, y in
                                                                  ((-1.0, -1.0), (30.0, -1.0), (30.0, 61.0), (-1.0, 61.0))))
        assert fence_lat_lon == want
    finally:
        rc = stop_process(proc)
        srv.stop()
    assert rc == 0
    assert "outside the fence polygon of" in bridge_log(tmp_path)
    bad = subprocess.run([sys.executable, "-m", "asv_sampling.nodes.mavlink_bridge", "--ros-args", "-p",
                          f"fence:={tmp_path / 'nope.geojson'}"], capture_output=True, text=True, env=ros_env,
                         timeout=30)
    assert bad.returncode == 2 and "fence" in bad.stderr and "nope.geojson" in bad.stderr
    assert "Traceback" not in bad.stderr


@pytest.mark.timeout(180)
def test_lifecycle_configure_watches_deactivate_holds_activate_resumes(harness, ros_env, tmp_path, monkeypatch) -> None:
    """Driven over lifecycle_msgs from this process against the MAVLink boat simulator: nothing is opened before
    configure; configure opens the link and only watches (poses, no arming, a waypoint is held); activate engages
    and forwards it; deactivate mid-leg puts the boat in HOLD and forwards nothing; activate sends the held target
    again and the boat gets there; after the mission's end_action (loiter) a deactivate leaves the boat in GUIDED."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from rosharness import LifecycleDriver, diag_values

    wire: list = []
    srv = sim_at(12.5, 12.5, wire, speedup=2.0)  # slow enough to stop the boat mid-leg
    proc = start_bridge(ros_env, tmp_path, srv.port, "autostart:=false")
    d = LifecycleDriver(ros_env, monkeypatch, "/boat0/mavlink_bridge")
    h = harness
    try:
        assert d.state() == "unconfigured"
        assert d.diag("unconfigured").level == DiagnosticStatus.WARN
        assert srv.sim.last_gcs_heartbeat is None  # no link before configure

        assert d.transition("configure") and d.state() == "inactive"
        s = d.diag("inactive", lambda v: v["position_valid"] == "true")
        v = diag_values(s)
        assert s.level == DiagnosticStatus.WARN and s.message.endswith("; holding, not forwarding")
        assert v["link_up"] == "true" and v["armed"] == "false" and int(v["fix_type"]) >= 3
        h.spin_until(lambda: len(h.poses) > 3, 20.0, "poses while inactive")
        goal = (42.5, 27.5)
        h.waypoint(*goal)
        h.spin_until(lambda: h.state.get("pending") is True, 10.0, "the waypoint held while inactive")
        assert wire == [] and not srv.sim.armed and srv.sim.mode != MODE_GUIDED  # watched, not commanded

        assert d.transition("activate")
        h.spin_until(lambda: h.reached == [goal], 60.0, "the held waypoint reached after activate")
        s = d.diag("active", lambda v: v["mode"] == "GUIDED")
        assert s.level == DiagnosticStatus.OK and s.message.startswith("active: GUIDED, armed, GPS fix "), s.message
        assert len(wire) == 1

        far = (12.5, 52.5)  # 40 m away
        h.waypoint(*far)
        h.spin_until(lambda: len(wire) == 2, 10.0, "the second target on the wire")
        assert d.transition("deactivate")
        h.spin_until(lambda: srv.sim.mode == MODE_HOLD, 20.0, "HOLD on the simulator after deactivate")
        s = d.diag("inactive", lambda v: v["mode"] == "HOLD")
        assert s.message.startswith("inactive: HOLD, armed") and h.reached == [goal]  # stopped short of it
        d.diag("inactive")  # a whole diagnostics period: nothing forwarded meanwhile
        assert len(wire) == 2 and srv.sim.mode == MODE_HOLD

        assert d.transition("activate")
        h.spin_until(lambda: h.reached == [goal, far], 60.0, "the held target reached after the resume")
        flat, flon = enu_to_geodetic(*far, LAT0, LON0)
        assert len(wire) == 3 and abs(wire[2].lat_int - flat * 1e7) <= 1 and abs(wire[2].lon_int - flon * 1e7) <= 1

        h.planner_state("done")  # end_action loiter: the boat stays in GUIDED; a deactivate must not set it adrift
        h.spin_until(lambda: h.state.get("end_action_done") is True, 10.0, "end_action done")
        assert d.transition("deactivate")
        h.spin_until(lambda: h.state.get("active") is False, 10.0, "the bridge inactive")
        d.diag("inactive")
        assert srv.sim.mode == MODE_GUIDED
        assert d.transition("cleanup") and d.state() == "unconfigured"
    finally:
        d.close()
        rc = stop_process(proc)
        srv.stop()
    assert rc == 0
    log = bridge_log(tmp_path)
    assert "inactive: HOLD confirmed" in log and "Traceback" not in log and "listener failed" not in log
    assert "link closed: mission done, end_action loiter done; boat left in GUIDED" in log
