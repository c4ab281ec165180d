"""MAVLink bridge figures: waypoint latency ROS -> wire, telemetry rate on ROS, geodesy error over the field.

Runs the Rover-like simulator in this process (its socket hook stamps each SET_POSITION_TARGET_GLOBAL_INT on
arrival with time.monotonic(), a system-wide clock) and the mavlink_bridge node as its own process over real
DDS; this process publishes waypoints on ROS and stamps them just before publish.

    .venv/bin/python benchmarks/bench_mavlink.py [--waypoints 60] [--speedup 1] [--domain 29]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from asv_sampling.core.geodesy import enu_to_geodetic, geodetic_to_enu  # noqa: E402


def vincenty(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """WGS-84 geodesic distance (Vincenty inverse), independent of the module measured."""
    a, f = 6378137.0, 1 / 298.257223563
    b = (1 - f) * a
    u1, u2 = math.atan((1 - f) * math.tan(math.radians(lat1))), math.atan((1 - f) * math.tan(math.radians(lat2)))
    big_l = lam = math.radians(lon2 - lon1)
    for _ in range(200):
        sl, cl = math.sin(lam), math.cos(lam)
        ss = math.hypot(math.cos(u2) * sl, math.cos(u1) * math.sin(u2) - math.sin(u1) * math.cos(u2) * cl)
        if ss == 0:
            return 0.0
        cs = math.sin(u1) * math.sin(u2) + math.cos(u1) * math.cos(u2) * cl
        sig = math.atan2(ss, cs)
        sa = math.cos(u1) * math.cos(u2) * sl / ss
        c2a = 1 - sa * sa
        c2m = cs - 2 * math.sin(u1) * math.sin(u2) / c2a if c2a else 0.0
        c = f / 16 * c2a * (4 + f * (4 - 3 * c2a))
        prev, lam = lam, big_l + (1 - c) * f * sa * (sig + c * ss * (c2m + c * cs * (-1 + 2 * c2m * c2m)))
        if abs(lam - prev) < 1e-14:
            break
    u = c2a * (a * a - b * b) / (b * b)
    aa = 1 + u / 16384 * (4096 + u * (-768 + u * (320 - 175 * u)))
    bb = u / 1024 * (256 + u * (-128 + u * (74 - 47 * u)))
    ds = bb * ss * (c2m + bb / 4 * (cs * (-1 + 2 * c2m * c2m) - bb / 6 * c2m * (-3 + 4 * ss * ss) * (-3 + 4 * c2m * c2m)))
    return b * aa * (sig - ds)


def geodesy_figures(lat0: float, lon0: float, half: float = 2500.0, n: int = 26) -> dict:
    g = np.linspace(-half, half, n)
    xs, ys = (a.ravel() for a in np.meshgrid(g, g))
    lat, lon = enu_to_geodetic(xs, ys, lat0, lon0)
    x2, y2 = geodetic_to_enu(lat, lon, lat0, lon0)
    worst, worst_flat = 0.0, 0.0
    for ax, ay in ((0.0, 0.0), (-half, -half)):
        alat, alon = enu_to_geodetic(ax, ay, lat0, lon0)
        for x, y, la, lo in zip(xs, ys, lat, lon, strict=True):
            ref = vincenty(alat, alon, la, lo)
            worst = max(worst, abs(math.hypot(x - ax, y - ay) - ref))
            fx = math.radians(lo - alon) * 6371000.0 * math.cos(math.radians(lat0))
            fy = math.radians(la - alat) * 6371000.0
            worst_flat = max(worst_flat, abs(math.hypot(fx, fy) - ref))
    return {"round_trip_max_m": float(np.max(np.hypot(x2 - xs, y2 - ys))), "distance_err_max_m": worst,
            "flat_earth_err_max_m": worst_flat}


def ros_figures(n_waypoints: int, speedup: float, domain: int) -> dict:
    from asv_sampling.mavlink.boat_sim import BoatSimConfig, BoatSimServer
    from asv_sampling.procs import ros_env, spawn_module, stop_process

    lat0, lon0 = 43.7, 7.42
    wire: list[tuple[float, int, int]] = []
    srv = BoatSimServer(
        BoatSimConfig(lat=lat0, lon=lon0, speedup=speedup, init_s=1.0, mode_change_s=1.5, gps_fix_s=2.0, ready_s=3.0),
        tcp_port=0,
        on_receive=lambda t, m: wire.append((t, m.lat_int, m.lon_int))
        if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT" else None,
    ).start()
    tmp = tempfile.mkdtemp(prefix="bench_mavlink_")
    env = ros_env(domain_id=domain, log_dir=Path(tmp) / "log")
    for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR", "HOME"):
        os.environ[k] = env[k]
    proc = spawn_module("asv_sampling.nodes.mavlink_bridge",
                        ["--ros-args", "-r", "__ns:=/boat0", "-p", f"connection:=tcp:127.0.0.1:{srv.port}",
                         "-p", f"geo_origin:={lat0}, {lon0}", "-p", "telemetry_rate:=5.0"],
                        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray, String

    from asv_sampling.core.grid import Grid
    from asv_sampling.nodes.conversions import grid_to_msg
    from asv_sampling.nodes.topics import latched_qos

    rclpy.init(args=[])
    node = Node("bench_mavlink")
    latched = latched_qos()
    grid = Grid(np.ones((40, 40)), resolution=5.0, origin=(-100.0, -100.0), geo_origin=(lat0, lon0))
    map_pub = node.create_publisher(Float64MultiArray, "/scoremap", latched)
    map_pub.publish(grid_to_msg(grid))
    wp_pub = node.create_publisher(PoseStamped, "/boat0/waypoint", latched)
    state: dict = {}
    poses: list[float] = []
    node.create_subscription(String, "/boat0/vehicle_state", lambda m: state.update(json.loads(m.data)), latched)
    node.create_subscription(PoseStamped, "/boat0/pose", lambda m: poses.append(time.monotonic()), 10)

    def spin_until(cond, timeout: float) -> None:
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise SystemExit(f"bench_mavlink: timed out; vehicle_state {state}")
            rclpy.spin_once(node, timeout_sec=0.02)

    try:
        spin_until(lambda: state.get("armed") and state.get("mode") == "GUIDED", 60.0)
        latencies = []
        rng = np.random.default_rng(0)
        for _ in range(n_waypoints):
            x, y = (float(v) for v in grid.cell_center((int(rng.integers(40)), int(rng.integers(40)))))
            lat, lon = enu_to_geodetic(x, y, lat0, lon0)
            want = (int(round(lat * 1e7)), int(round(lon * 1e7)))
            msg = PoseStamped()
            msg.header.frame_id = "map"
            msg.pose.position.x, msg.pose.position.y = x, y
            t0 = time.monotonic()
            wp_pub.publish(msg)
            spin_until(lambda w=want, t=t0: any(r[0] >= t and (r[1], r[2]) == w for r in wire), 10.0)
            t_wire = min(r[0] for r in wire if r[0] >= t0 and (r[1], r[2]) == want)
            latencies.append(t_wire - t0)
            end = time.monotonic() + 0.1
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.02)
        poses.clear()
        t_start = time.monotonic()
        while time.monotonic() - t_start < 5.0:
            rclpy.spin_once(node, timeout_sec=0.02)
        lat_ms = np.array(latencies) * 1000.0
        return {
            "waypoints": n_waypoints,
            "latency_median_ms": float(np.median(lat_ms)),
            "latency_p99_ms": float(np.percentile(lat_ms, 99)),
            "latency_max_ms": float(lat_ms.max()),
            "pose_rate_hz_wall": len(poses) / 5.0,
            "pose_rate_hz_autopilot": len(poses) / 5.0 / speedup,
            "speedup": speedup,
        }
    finally:
        stop_process(proc)
        srv.stop()
        node.destroy_node()
        rclpy.try_shutdown()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--waypoints", type=int, default=60)
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--domain", type=int, default=29)
    ap.add_argument("--lat", type=float, default=43.7)
    ap.add_argument("--lon", type=float, default=7.42)
    args = ap.parse_args()
    geo = geodesy_figures(args.lat, args.lon)
    print(f"geodesy over a 5 km x 5 km field at ({args.lat}, {args.lon}):")
    print(f"  map<->lat/lon round trip, max error: {geo['round_trip_max_m']:.2e} m")
    print(f"  map distance vs WGS-84 geodesic (Vincenty), max error: {geo['distance_err_max_m'] * 1000:.3f} mm")
    print(f"  (spherical flat-earth conversion for comparison: {geo['flat_earth_err_max_m']:.2f} m, "
          f"ratio {geo['flat_earth_err_max_m'] / geo['distance_err_max_m']:.0f}x worse)")
    r = ros_figures(args.waypoints, args.speedup, args.domain)
    print(f"waypoint published on ROS -> SET_POSITION_TARGET_GLOBAL_INT on the wire ({r['waypoints']} waypoints):")
    print(f"  median {r['latency_median_ms']:.2f} ms, p99 {r['latency_p99_ms']:.2f} ms, max {r['latency_max_ms']:.2f} ms")
    print(f"telemetry on ROS (/boat0/pose), requested 5 Hz of autopilot time at speedup {r['speedup']:g}:")
    print(f"  {r['pose_rate_hz_wall']:.2f} Hz wall = {r['pose_rate_hz_autopilot']:.2f} Hz autopilot "
          f"(ratio to requested {r['pose_rate_hz_autopilot'] / 5.0:.2f})")


if __name__ == "__main__":
    main()
