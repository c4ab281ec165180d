"""Two adaptive planner processes over real DDS: a test-side fleet (boats that jump to their waypoints, a keyed truth
sensor per boat, a radio that relays each boat's visits_out to the other's visits_in), one planner killed with
SIGKILL mid-mission and restarted from its journal.

What must hold: the two boats end on ``simulate_team``'s paths for the seed (adaptive:coordinated, one dock,
unlimited range) and each planner's posterior has the core boat's digest, although planner 1 died while waiting
for a sample's reading and resumed from its journal; /diagnostics shows the posterior's update cost beside the
decision latency. The same rules without ROS, under many more orders of events: test_adaptive_ros_rules.py.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosharness import ThreadedProbe, diag_values  # noqa: E402
from std_msgs.msg import Float64MultiArray, String, UInt8MultiArray  # noqa: E402

from asv_sampling.core.fields import make_field  # noqa: E402
from asv_sampling.core.policy import load_theta  # noqa: E402
from asv_sampling.core.team import simulate_team  # noqa: E402
from asv_sampling.core.truth import TruthSensor, truth_field  # noqa: E402
from asv_sampling.nodes.conversions import grid_to_msg, pose_stamped, sec_to_stamp  # noqa: E402
from asv_sampling.procs import spawn_module, stop_process  # noqa: E402

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
SEED, NOISE, H, K, N = 6, 0.05, 20, 4, 2
START = (8, 8)


class Fleet(ThreadedProbe):
    """Two boats, their sensors and their radio, on one clock that moves 1 s per jump (so a frozen fleet stops
    time, and a restarted planner finds its sample's moment where it left it)."""

    def __init__(self, domain_id: int, grid, truth) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import Temperature

        super().__init__(domain_id, "adaptive_fleet")
        self.grid, self._Temperature = grid, Temperature
        self.sensors = [TruthSensor(truth, noise_std=NOISE, seed=SEED, boat_index=i) for i in range(N)]
        self.map_pub = self.node.create_publisher(Float64MultiArray, "/scoremap", LATCHED)
        self.pose_pubs = [self.node.create_publisher(PoseStamped, f"/boat{i}/pose", 10) for i in range(N)]
        self.sensor_pubs = [self.node.create_publisher(Temperature, f"/boat{i}/sensor", 10) for i in range(N)]
        self.visit_pubs = [self.node.create_publisher(UInt8MultiArray, f"/boat{i}/visits_in", RELIABLE)
                           for i in range(N)]
        self.status: list[dict | None] = [None] * N
        self.diag: dict[str, dict[str, str]] = {}
        self.pos = [grid.cell_center(START)] * N
        self.pending: list[tuple[float, float] | None] = [None] * N
        self.samples = [1] * N  # the start cell counts: a jump makes a sample
        self.limit: list[int | None] = [None] * N
        self.muted = [False] * N
        self.t, self.ticks, self.running = 100.0, 0, False
        for i in range(N):
            self.node.create_subscription(String, f"/boat{i}/planner/status", lambda m, i=i: self._on_status(i, m),
                                          LATCHED)
            self.node.create_subscription(PoseStamped, f"/boat{i}/waypoint", lambda m, i=i: self._on_waypoint(i, m),
                                          LATCHED)
            self.node.create_subscription(UInt8MultiArray, f"/boat{i}/visits_out",
                                          lambda m, i=i: self._relay(i, m), RELIABLE)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        self.node.create_timer(0.02, self._tick)
        self.start_spinning()

    def _on_status(self, i: int, msg: String) -> None:
        with self.lock:
            self.status[i] = json.loads(msg.data)

    def _on_diag(self, msg) -> None:
        with self.lock:
            for s in msg.status:
                self.diag[s.name] = diag_values(s)

    def _on_waypoint(self, i: int, msg: PoseStamped) -> None:
        with self.lock:
            self.pending[i] = (msg.pose.position.x, msg.pose.position.y)

    def _relay(self, i: int, msg: UInt8MultiArray) -> None:
        """The radio: unlimited range, no loss, in order."""
        for j in range(N):
            if j != i:
                self.visit_pubs[j].publish(msg)

    def _tick(self) -> None:
        out = []
        with self.lock:
            if not self.running:
                return
            self.ticks += 1
            for i in range(N):
                if self.pending[i] is not None and (self.limit[i] is None or self.samples[i] < self.limit[i]):
                    self.pos[i], self.pending[i] = self.pending[i], None
                    self.samples[i] += 1
                    self.t += 1.0
            for i in range(N):
                out.append((i, self.pos[i], self.t, self.muted[i]))
        for i, pos, t, muted in out:
            stamp = sec_to_stamp(t)
            reading = self._Temperature(header=pose_stamped(*pos, stamp).header,
                                        temperature=float(self.sensors[i].measure(*pos)))
            first = self.ticks % 2 == 0  # the reading comes before its pose on every other tick
            if first and not muted:
                self.sensor_pubs[i].publish(reading)
            self.pose_pubs[i].publish(pose_stamped(pos[0], pos[1], stamp))
            if not first and not muted:
                self.sensor_pubs[i].publish(reading)

    def timeout_detail(self) -> str:
        return f"; statuses {[(s or {}).get('samples') for s in self.status]}, {[(s or {}).get('posterior') for s in self.status]}"


def _planner(ros_env, tmp_path: Path, i: int, theta: Path, name: str) -> subprocess.Popen:
    params = dict(boat_index=i, seed=SEED, horizon=H, comm_period=K, n_boats=N, arrival_radius=0.5,
                  method="coordinated", adaptive="true", fleet_starts=";".join(f"{START[0]},{START[1]}" for _ in range(N)),
                  sensor_timeout=30.0, adaptive_sync_wait=1000.0, journal_path=str(tmp_path / f"boat{i}.journal"),
                  theta_file=str(theta))
    args = ["--ros-args", "-r", f"__ns:=/boat{i}"] + [a for k, v in params.items() for a in ("-p", f"{k}:={v}")]
    log = open(tmp_path / f"{name}.log", "wb")  # noqa: SIM115 - closed with the process
    return spawn_module("asv_sampling.nodes.planner", args, env=ros_env, stdout=log, stderr=subprocess.STDOUT)


@pytest.mark.timeout(300)
def test_an_adaptive_planner_killed_while_awaiting_its_reading_resumes_the_core_mission(
        tmp_path, ros_env, ros_domain_id, monkeypatch):
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR", "RMW_IMPLEMENTATION", "HOME"):
        monkeypatch.setenv(key, ros_env[key])
    from asv_sampling.core.policy import default_theta_path

    grid = make_field("gauss_a", (16, 16), seed=3, resolution=5.0)
    truth = truth_field(grid, "shifted:10,5", seed=SEED)
    theta = Path(default_theta_path())
    core = simulate_team(grid, "adaptive:coordinated", N, H, [START] * N, seed=SEED, comm_period=K,
                         policy=load_theta(theta), truth=truth, noise_std=NOISE, keep_brains=True)
    procs: list[subprocess.Popen] = []
    fleet = Fleet(ros_domain_id, grid, truth)
    try:
        procs += [_planner(ros_env, tmp_path, i, theta, f"planner{i}") for i in range(N)]
        fleet.map_pub.publish(grid_to_msg(grid, 1))
        fleet.wait(lambda: all(s is not None and s["map_version"] == 1 for s in fleet.status)
                   and all(p.get_subscription_count() > 0 for p in fleet.visit_pubs + fleet.sensor_pubs), 90,
                   "both planners to take the map")
        s = 9  # freeze after sample 9 (not an instant: nothing is in flight); boat 1's sample 9 without a reading
        with fleet.lock:  # boat 1 held at s cells until it is muted: the jump to sample 9 waits for the test
            fleet.limit = [s + 1, s]
            fleet.running = True
        fleet.wait(lambda: fleet.samples[1] == s and fleet.pending[1] is not None, 60, "boat 1 heading for sample 9")
        with fleet.lock:
            fleet.muted[1] = True  # its reading at sample 9 never comes before the crash
            fleet.limit[1] = s + 1
        fleet.wait(lambda: fleet.status[0]["samples"] == s + 1 and fleet.status[0]["decisions"] == s + 1
                   and fleet.status[1]["samples"] == s + 1 and fleet.status[1]["posterior"]["waiting"] == "reading",
                   60, "boat 0 decided sample 10, boat 1 waiting for its reading")
        assert fleet.status[1]["values"][-1] is None and fleet.status[1]["decisions"] == s  # no decision yet
        os.kill(procs[1].pid, signal.SIGKILL)
        procs[1].wait(10)
        with fleet.lock:
            fleet.status[1] = None
        procs.append(_planner(ros_env, tmp_path, 1, theta, "planner1b"))
        fleet.wait(lambda: fleet.status[1] is not None and fleet.status[1]["samples"] == s + 1
                   and fleet.status[1]["posterior"]["waiting"] == "reading", 90, "the restarted planner to resume")
        with fleet.lock:
            fleet.muted[1] = False  # the sensor again: the first reading in the same cell is the sample's
            fleet.limit = [None, None]
        fleet.wait(lambda: all(st["state"] == "done" for st in fleet.status), 120, "the mission to finish")
        for i in range(N):
            st = fleet.status[i]
            assert [tuple(c) for c in st["visited"]] == [tuple(c) for c in core.paths[i].tolist()], f"boat{i} path"
            assert st["posterior"]["digest"] == f"{core.brains[i].posterior.digest:016x}", f"boat{i} posterior"
            assert st["posterior"]["instants_cut"] == 0 and st["posterior"]["readings_missed"] == 0
            assert None not in st["values"]
        sensor = TruthSensor(truth, noise_std=NOISE, seed=SEED, boat_index=1)  # the resumed sample 9 too
        assert fleet.status[1]["values"] == [sensor.at(tuple(c)) for c in fleet.status[1]["visited"]]
        fleet.wait(lambda: "/boat0/planner" in fleet.diag and fleet.diag["/boat0/planner"].get("state") == "done",
                   20, "/diagnostics of the finished boat 0")
        d = fleet.diag["/boat0/planner"]
        assert int(d["posterior_observations"]) == core.brains[0].posterior.n
        assert 0.0 < float(d["posterior_instant_ms_mean"]) <= float(d["posterior_instant_ms_max"])
        assert float(d["decision_ms_mean"]) > 0.0 and d["posterior_sample_ms_last"] != ""
        left = np.load(tmp_path / "boat1.posterior.npz")  # each planner leaves its final posterior by its journal
        assert int(left["digest"]) == core.brains[1].posterior.digest
        assert "resumed journal" in (tmp_path / "planner1b.log").read_text()
    finally:
        for p in procs:
            stop_process(p, timeout=5.0)
        fleet.close()
