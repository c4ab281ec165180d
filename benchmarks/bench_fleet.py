"""Fleet figures: default-mission wall time, a 10-boat 300-step mission, CPU/memory per planner, relay latency.

    .venv/bin/python benchmarks/bench_fleet.py [--quick] [--domain 88]
    .venv/bin/python benchmarks/bench_fleet.py --quick --lookahead [--time-scale 2] [--lookahead-size 256]

Prints one line per figure. Missions run through the real fleet_mission runner (every node its own process);
CPU and RSS of each process are read from /proc while it runs. Relay latency: 10 fake boats in this process
publish visits (all in range) through a real comms_emulator process; latency is publish -> visits_in receipt,
compared with a direct DDS publish -> subscribe on the same machine (the ratio is the emulator's cost).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

TICK = os.sysconf("SC_CLK_TCK")


def _proc_sample(pid: int) -> tuple[float, float] | None:
    """(cpu seconds, RSS MiB) of a live process."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        cpu = (int(stat[11]) + int(stat[12])) / TICK
        rss = next(int(ln.split()[1]) for ln in Path(f"/proc/{pid}/status").read_text().splitlines()
                   if ln.startswith("VmRSS:")) / 1024.0
        return cpu, rss
    except (OSError, StopIteration, IndexError):
        return None


def run_mission(label: str, overrides: dict, out: Path, method: str | None = None) -> None:
    import dataclasses

    from asv_sampling.fleet.loading import load_fleet
    from asv_sampling.fleet.placement import load_field, with_starts
    from asv_sampling.fleet.runner import MissionRunner

    fleet = load_fleet(None, overrides)
    if method is not None:
        fleet = dataclasses.replace(fleet, planner={**fleet.planner, "method": method})
    grid = load_field(fleet)
    fleet = with_starts(fleet, grid)
    runner = MissionRunner(fleet, grid, out, log=lambda s: None)
    usage: dict[str, tuple[float, float]] = {}
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            for r in list(runner.running):
                s = _proc_sample(r.proc.pid)
                if s is not None:
                    cpu, rss = s
                    old = usage.get(r.spec.key, (0.0, 0.0))
                    usage[r.spec.key] = (max(old[0], cpu), max(old[1], rss))
            done.wait(0.25)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    t0 = time.monotonic()
    report = runner.run()
    wall = time.monotonic() - t0
    done.set()
    th.join()
    steps = [len(b["visited"]) - 1 for b in report["boats"]]
    print(f"{label}: wall {wall:.1f} s (start-up {wall - report['mission_wall_s']:.1f} s, mission "
          f"{report['mission_wall_s']:.1f} s wall = {report['mission_time_s']:.0f} s simulated), "
          f"{len(steps)} boats, steps min/max {min(steps)}/{max(steps)}, complete={report['complete']}, "
          f"team discounted reward {report['team']['discounted_reward']:.3f}")
    cut = [int(b.get("decisions_cut", 0)) for b in report["boats"]]
    dec = [int(b.get("decisions", 0)) for b in report["boats"]]
    if any(cut) or method == "lookahead":
        print(f"{label}: decisions cut by the budget {sum(cut)} of {sum(dec)} ({100 * sum(cut) / max(sum(dec), 1):.1f} "
              f"%; per boat max {max(cut)}), re-targeted {sum(int(b.get('retargets', 0)) for b in report['boats'])}")
    mission_s = max(report["mission_wall_s"], 1e-9)
    planners = [(k, v) for k, v in usage.items() if k.endswith("_planner")]
    if planners:
        cpu = np.array([v[0] for _, v in planners])
        rss = np.array([v[1] for _, v in planners])
        print(f"{label}: per planner process CPU {cpu.mean():.1f} s total (mean; max {cpu.max():.1f}) = "
              f"{100 * cpu.mean() / wall:.0f} % of a core over the run; peak RSS mean {rss.mean():.0f} MiB "
              f"(max {rss.max():.0f} MiB)")
    for name in ("comms_emulator", "sim_clock", "scoremap_publisher", "boat0_kinematic_sim"):
        if name in usage:
            c, m = usage[name]
            print(f"{label}: {name} CPU {c:.1f} s, peak RSS {m:.0f} MiB")
    print(f"{label}: mission speed-up {report['mission_time_s'] / mission_s:.1f}x real time")


def relay_latency(n_boats: int, n_rounds: int, env: dict[str, str]) -> None:
    """Median / p99 of publish -> visits_in through comms_emulator, vs a direct publish -> subscribe."""
    import subprocess

    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt8MultiArray

    from asv_sampling.core.comms import decode_visits, encode_visits
    from asv_sampling.procs import spawn_module, stop_process

    boats = [f"boat{i}" for i in range(n_boats)]
    roster = "[" + ",".join(boats) + "]"
    proc = spawn_module("asv_sampling.nodes.comms_emulator",
                        ["--ros-args", "-p", f"roster:={roster}", "-p", "comm_range_m:=1000.0",
                         "-p", "marker_rate:=1.0"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        os.environ[k] = env[k]
    rclpy.init()
    node = Node("relay_bench")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    vq = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    sent: dict[tuple[int, int], float] = {}
    lat: list[float] = []
    direct: list[float] = []

    def on_in(msg) -> None:
        now = time.perf_counter()
        v = decode_visits(bytes(msg.data))
        lat.append(now - sent[(v.sender, v.seq)])

    pose_pubs = [node.create_publisher(PoseStamped, f"/{b}/pose", 10) for b in boats]
    out_pubs = [node.create_publisher(UInt8MultiArray, f"/{b}/visits_out", vq) for b in boats]
    for b in boats:
        node.create_subscription(UInt8MultiArray, f"/{b}/visits_in", on_in, vq)
    dpub = node.create_publisher(UInt8MultiArray, "/bench/direct", vq)
    dsent: dict[int, float] = {}
    node.create_subscription(UInt8MultiArray, "/bench/direct",
                             lambda m: direct.append(time.perf_counter() - dsent[decode_visits(bytes(m.data)).seq]),
                             vq)

    def spin_until(cond, timeout: float) -> None:
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)

    try:
        spin_until(lambda: all(node.count_publishers(f"/{b}/visits_in") >= 1 and
                               node.count_subscribers(f"/{b}/visits_out") >= 1 for b in boats), 30)
        for _ in range(20):  # poses so every boat is alive and in range
            for i, p in enumerate(pose_pubs):
                m = PoseStamped()
                m.header.frame_id = "map"
                m.pose.position.x = float(i)
                p.publish(m)
            spin_until(lambda: False, 0.05)
        cells = [(r, r % 7) for r in range(10)]  # a typical 10-sample broadcast
        expected = 0
        for seq in range(n_rounds):
            for i, p in enumerate(out_pubs):
                data = encode_visits(i, seq, cells)
                sent[(i, seq)] = time.perf_counter()
                m = UInt8MultiArray()
                m.data = data
                p.publish(m)
                expected += n_boats - 1
            dsent[seq] = time.perf_counter()
            m = UInt8MultiArray()
            m.data = encode_visits(0, seq, cells)
            dpub.publish(m)
            spin_until(lambda e=expected, s=seq: len(lat) >= e and len(direct) > s, 5)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown()
        stop_process(proc)
    a = np.array(lat) * 1e3
    d = np.array(direct) * 1e3
    print(f"relay latency ({n_boats} boats, {n_rounds} rounds of {n_boats} broadcasts, {len(a)} deliveries): "
          f"median {np.median(a):.2f} ms, p99 {np.percentile(a, 99):.2f} ms; direct DDS median {np.median(d):.2f} ms, "
          f"p99 {np.percentile(d, 99):.2f} ms; ratio (median) {np.median(a) / np.median(d):.1f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the 10-boat 300-step mission")
    ap.add_argument("--domain", type=int, default=88)
    ap.add_argument("--rounds", type=int, default=30)
    ap.add_argument("--lookahead", action="store_true",
                    help="also a 10-boat lookahead mission from one dock on a held-out MoG field")
    ap.add_argument("--lookahead-size", type=int, default=256, help="its field side in cells (256)")
    ap.add_argument("--lookahead-horizon", type=int, default=200, help="its horizon (200)")
    ap.add_argument("--time-scale", type=float, default=2.0, help="its simulated seconds per wall second (2)")
    args = ap.parse_args()
    from asv_sampling.procs import ros_env

    tmp = Path(tempfile.mkdtemp(prefix="bench_fleet_"))
    env = ros_env(domain_id=args.domain, log_dir=tmp / "ros_log")
    for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        os.environ[k] = env[k]
    print(f"bench_fleet: {os.cpu_count()} CPUs, outputs in {tmp}")
    run_mission("default mission (3 boats, 80 steps, 20 % range, x10)", {}, tmp / "default")
    if not args.quick:
        run_mission("10-boat 300-step mission (x20)", {"boats": 10, "horizon": 300, "time_scale": 20.0,
                                                       "start": "random", "time_limit": 900.0}, tmp / "ten")
    if args.lookahead:
        from asv_sampling.experiments.families import family_field

        grid = family_field("mog", args.lookahead_size, 0)
        field = tmp / "mog.npz"
        np.savez(field, scores=grid.scores, resolution=5.0, geo_origin=np.array([13.19, -59.64]))
        mid = args.lookahead_size // 2
        run_mission(f"10-boat lookahead mission from one dock ({args.lookahead_size}^2, H {args.lookahead_horizon}, "
                    f"x{args.time_scale:g})",
                    {"boats": 10, "horizon": args.lookahead_horizon, "time_scale": args.time_scale, "dock": f"{mid},{mid}",
                     "time_limit": 1800.0, "scoremap": str(field), "comm_range": 0.2}, tmp / "ten_lookahead",
                    method="lookahead")
    relay_latency(10, args.rounds, env)


if __name__ == "__main__":
    main()
