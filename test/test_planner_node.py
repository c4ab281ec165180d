"""The planner node over real DDS: a planner process, a test-side boat and scoremap in this process.

Each test starts ``python -m asv_sampling.nodes.planner`` as its own process on an isolated domain, drives it
with a boat that jumps to every waypoint it is given, and checks the visited path against the core's own
simulation of the same seed (``simulate_team``, method ``policy``, 1 boat), i.e. the ROS planner makes exactly
the decisions the core makes.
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
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosharness import ThreadedProbe, check_shipped_params  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String, UInt8MultiArray  # noqa: E402

from asv_sampling.core.comms import decode_visits, encode_visits  # noqa: E402
from asv_sampling.core.features import Belief, FeatureLayout  # noqa: E402
from asv_sampling.core.fields import mixture_of_gaussians  # noqa: E402
from asv_sampling.core.grid import Grid  # noqa: E402
from asv_sampling.core.journal import read_journal  # noqa: E402
from asv_sampling.core.policy import Policy, save_theta  # noqa: E402
from asv_sampling.nodes.conversions import bytes_msg, grid_to_msg, pose_stamped, sec_to_stamp  # noqa: E402
from asv_sampling.procs import spawn_module, stop_process  # noqa: E402

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
NS = "/boat0"
SEED = 5


# --- fixtures -----------------------------------------------------------------------------------------------
def make_grid(shape=(12, 12), seed=3) -> Grid:
    scores = mixture_of_gaussians(shape, np.random.default_rng(seed)) + 0.01
    nav = np.ones(shape, dtype=bool)
    nav[4:6, 7:9] = False  # an island the boat must plan around
    return Grid(scores, nav, resolution=2.0, origin=(-5.0, 3.0), geo_origin=(43.0, 5.0))


def make_theta(path: Path) -> Policy:
    """A hand-made rotation-shared θ: prefer moves towards nearby remaining mass (deterministic, seedless)."""
    layout = FeatureLayout()
    names = layout.feature_names()
    theta = np.zeros(layout.n_features())
    for name, w in (("mean[0].E", 12.0), ("mean[1].E", 4.0), ("mean[2].E", 2.0), ("valid[0].E", 1.0)):
        theta[names.index(name)] = w
    policy = Policy(layout, "four", "rotation_shared", theta)
    save_theta(policy, path, {"note": "test theta"})
    return policy


def core_path(grid, policy, start, horizon, seed, events=None, boat=0) -> list[tuple[int, int]]:
    """Replay of the boat's decisions; ``events[t]`` = callable(belief) -> belief applied before decision t."""
    belief = Belief(grid, policy.layout)
    rng = np.random.default_rng([seed, boat])
    cell, heading = start, 0
    events = events or {}
    if 0 in events:
        belief = events[0](belief)
    belief.zero(cell)
    path = [cell]
    for t in range(1, horizon + 1):
        if t in events:
            belief = events[t](belief)
        a = policy.act(belief, cell, heading, rng)
        assert a is not None
        cell, heading = policy.step(cell, heading, a)
        belief.zero(cell)
        path.append(cell)
    return path


def core_team_path(grid, policy, start, horizon, seed) -> list[tuple[int, int]]:
    from asv_sampling.core.team import simulate_team

    res = simulate_team(grid, "policy", 1, horizon, [start], seed=seed, comm_range=0.0, policy=policy)
    return [tuple(int(v) for v in c) for c in res.paths[0]]


class Harness(ThreadedProbe):
    """This process's side of the graph: scoremap publisher, a boat, listeners; spun on its own thread."""

    def __init__(self, domain_id: int, grid: Grid, start: tuple[int, int]) -> None:
        super().__init__(domain_id, "test_harness")
        self.grid = grid
        self.map_pub = self.node.create_publisher(Float64MultiArray, "/scoremap", LATCHED)
        self.pose_pub = self.node.create_publisher(PoseStamped, f"{NS}/pose", 10)
        self.visits_pub = self.node.create_publisher(UInt8MultiArray, f"{NS}/visits_in", RELIABLE)
        self.status: dict | None = None
        self.statuses = 0
        self.waypoints: list[tuple[float, float]] = []
        self.visits_out: list[bytes] = []
        self.path_msg: PathMsg | None = None
        self.node.create_subscription(String, f"{NS}/planner/status", self._on_status, LATCHED)
        self.node.create_subscription(PoseStamped, f"{NS}/waypoint", self._on_waypoint, LATCHED)
        self.visits_sub = self.node.create_subscription(UInt8MultiArray, f"{NS}/visits_out", self._on_visits, RELIABLE)
        self.node.create_subscription(PathMsg, f"{NS}/path", self._on_path, LATCHED)
        # the boat: silent until go(); then reports its position and jumps to each new waypoint, but never
        # past `limit` cells (start included), so a test can freeze the mission at an exact sample count
        self.pos = grid.cell_center(start)
        self.t = 1000.0
        self.started = False
        self.reached = 1
        self.limit: int | None = None
        self.pending: tuple[float, float] | None = None
        self.node.create_timer(0.02, self._tick)
        self.start_spinning()

    # callbacks (executor thread)
    def _on_status(self, msg: String) -> None:
        with self.lock:
            self.status = json.loads(msg.data)
            self.statuses += 1

    def _on_waypoint(self, msg: PoseStamped) -> None:
        with self.lock:
            wp = (msg.pose.position.x, msg.pose.position.y)
            self.waypoints.append(wp)
            self.pending = wp
        self._tick()

    def _on_visits(self, msg: UInt8MultiArray) -> None:
        with self.lock:
            self.visits_out.append(bytes(msg.data))

    def _on_path(self, msg: PathMsg) -> None:
        with self.lock:
            self.path_msg = msg

    def _tick(self) -> None:
        with self.lock:
            if not self.started:
                return
            if self.pending is not None and (self.limit is None or self.reached < self.limit):
                self.pos, self.pending = self.pending, None
                self.reached += 1
                self.t += 1.0
            pos, t = self.pos, self.t
        self.pose_pub.publish(pose_stamped(pos[0], pos[1], sec_to_stamp(t)))

    # test-thread helpers
    def timeout_detail(self) -> str:
        return f"; last status {self.status}"

    def wait_matched(self, timeout: float = 60.0) -> None:
        """The planner is up when it subscribes to our pose and scoremap and publishes status."""
        self.wait(
            lambda: self.pose_pub.get_subscription_count() > 0
            and self.map_pub.get_subscription_count() > 0
            and self.visits_pub.get_subscription_count() > 0
            and self.visits_sub.get_publisher_count() > 0
            and self.status is not None,
            timeout,
            "the planner to match",
        )

    def publish_map(self, grid: Grid, version: int) -> None:
        self.map_pub.publish(grid_to_msg(grid, version))

    def samples(self) -> int:
        return 0 if self.status is None else int(self.status["samples"])

    def go(self, until: int | None = None) -> None:
        """Start / resume the boat; with ``until`` it stops once the planner can have that many samples."""
        with self.lock:
            self.started, self.limit = True, until

    def run_until(self, n: int, timeout: float = 20.0) -> None:
        """Run the boat until the planner has ``n`` samples and has made its next decision (its waypoint heard
        too: status and waypoint are separate topics, either may arrive first); the boat holds."""
        self.go(until=n)
        self.wait(lambda: self.samples() == n and self.status["decisions"] >= n
                  and len(self.waypoints) >= self.status["decisions"], timeout, f"{n} samples")

@pytest.fixture
def env_harness(ros_env, ros_domain_id, monkeypatch):
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR", "RMW_IMPLEMENTATION", "HOME"):
        monkeypatch.setenv(key, ros_env[key])
    made: list[Harness] = []
    procs: list[subprocess.Popen] = []

    def make(grid: Grid, start) -> Harness:
        h = Harness(ros_domain_id, grid, start)
        made.append(h)
        return h

    yield make, procs
    for p in procs:
        stop_process(p, timeout=5.0)
    for h in made:
        h.close()


def start_planner(ros_env, procs, tmp_path: Path, theta: Path, name: str = "planner", **params) -> subprocess.Popen:
    params.setdefault("seed", SEED)
    args = ["--ros-args", "-r", f"__ns:={NS}", "-p", f"theta_file:={theta}"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    out = open(tmp_path / f"{name}.log", "wb")  # noqa: SIM115 - closed with the process
    p = spawn_module("asv_sampling.nodes.planner", args, env=ros_env, stdout=out, stderr=subprocess.STDOUT)
    procs.append(p)
    return p


def planner_log(tmp_path: Path, name: str = "planner") -> str:
    return (tmp_path / f"{name}.log").read_text(errors="replace")


# --- tests -----------------------------------------------------------------------------------------------------
@pytest.mark.timeout(150)
def test_invalid_theta_exits_with_reason(tmp_path, ros_env):
    bad = tmp_path / "bad_theta.yaml"
    good = make_theta(tmp_path / "good.yaml")
    text = (tmp_path / "good.yaml").read_text().replace(f"n_parameters: {good.n_parameters}", "n_parameters: 3")
    bad.write_text(text)
    for path, needle in ((bad, "n_parameters"), (tmp_path / "missing.yaml", "cannot read theta file")):
        proc = subprocess.run(
            [os.sys.executable, "-m", "asv_sampling.nodes.planner", "--ros-args", "-p", f"theta_file:={path}"],
            env=ros_env, capture_output=True, text=True, timeout=50,
        )
        assert proc.returncode == 2, proc.stderr
        assert str(path) in proc.stderr and needle in proc.stderr
        assert "Traceback" not in proc.stderr


@pytest.mark.timeout(150)
def test_bad_parameter_refused_at_start(tmp_path, ros_env):
    theta = tmp_path / "theta.yaml"
    make_theta(theta)
    proc = subprocess.run(
        [os.sys.executable, "-m", "asv_sampling.nodes.planner", "--ros-args", "-p", f"theta_file:={theta}",
         "-p", "arrival_radius:=-2.0"],
        env=ros_env, capture_output=True, text=True, timeout=50,
    )
    assert proc.returncode == 2
    assert "arrival_radius" in proc.stderr and "-2.0" in proc.stderr and "Traceback" not in proc.stderr
    proc = subprocess.run(
        [os.sys.executable, "-m", "asv_sampling.nodes.planner", "--ros-args", "-p", "journal_path:="],
        env=ros_env, capture_output=True, text=True, timeout=50,
    )
    assert proc.returncode == 2 and "invalid ROS arguments" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.timeout(180)
def test_mission_matches_core_simulation(tmp_path, ros_env, env_harness):
    make, procs = env_harness
    grid, start, horizon, k = make_grid(), (2, 3), 20, 5
    policy = make_theta(tmp_path / "theta.yaml")
    h = make(grid, start)
    h.publish_map(grid, 1)
    start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", horizon=horizon, comm_period=k,
                  arrival_radius=0.5)
    h.wait_matched()
    h.wait(lambda: h.status["map_version"] == 1, 20, "the scoremap")
    assert h.status["state"] == "running" and h.status["samples"] == 0
    # a pose in another frame is refused: it must not become the start cell
    h.pose_pub.publish(pose_stamped(*grid.cell_center((5, 5)), sec_to_stamp(0.0), frame_id="odom"))
    h.wait(lambda: h.status["refused"]["poses"] >= 1, 10, "the odom pose refusal")
    assert h.status["samples"] == 0
    h.go()
    h.wait(lambda: h.status["state"] == "done", 60, "the mission to finish")
    st = h.status
    visited = [tuple(c) for c in st["visited"]]
    expected = core_path(grid, policy, start, horizon, SEED)
    assert visited == expected
    assert visited == core_team_path(grid, policy, start, horizon, SEED)
    assert st["samples"] == horizon + 1 and st["decisions"] == horizon and st["reason"] == "horizon reached"
    assert all(grid.is_navigable(c) for c in visited)
    # sample times are the boat's pose stamps: one second per step
    assert st["sampled_at"] == [float(i) for i in range(horizon + 1)]
    # a broadcast every k samples carrying the visits since the last one (start cell in the first)
    h.wait(lambda: len(h.visits_out) == horizon // k, 10, "visits_out messages")
    msgs = [decode_visits(b) for b in h.visits_out]
    assert [m.sender for m in msgs] == [0] * (horizon // k) and [m.seq for m in msgs] == list(range(horizon // k))
    # each message lists a cell once (as the core's messages do), in first-visit order
    spans = [visited[0:k + 1]] + [visited[lo + 1:lo + k + 1] for lo in range(k, horizon, k)]
    assert [m.cells for m in msgs] == [list(dict.fromkeys(span)) for span in spans]
    # waypoints are the cell centres of path[1:], the Path message the visited cells
    assert h.waypoints == [grid.cell_center(c) for c in visited[1:]]
    h.wait(lambda: h.path_msg is not None and len(h.path_msg.poses) == horizon + 1, 10, "the path")
    assert [(p.pose.position.x, p.pose.position.y) for p in h.path_msg.poses] == [grid.cell_center(c) for c in visited]
    assert h.path_msg.header.frame_id == "map"
    assert st["decision_ms"]["max"] is not None and st["decision_ms"]["max"] < 1000.0
    print(f"decision latency in node: mean {st['decision_ms']['mean']:.3f} ms, max {st['decision_ms']['max']:.3f} ms")
    assert stop_process(procs[0]) == 0  # SIGINT: clean shutdown


@pytest.mark.timeout(150)
def test_a_boat_launched_off_the_field_is_sent_onto_it(tmp_path, ros_env, env_harness):
    """A boat whose first pose is west of the grid (a ramp ashore) gets the nearest navigable cell as its first
    waypoint; its mission starts there and is then the core's mission from that cell."""
    make, procs = env_harness
    grid, horizon = make_grid(), 8
    policy = make_theta(tmp_path / "theta.yaml")
    entry = (2, 0)
    h = make(grid, entry)
    h.pos = (grid.origin[0] - 7.0, grid.cell_center(entry)[1] + 0.3)  # 7 m west of the field's edge
    h.publish_map(grid, 1)
    start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", horizon=horizon, arrival_radius=0.5)
    h.wait_matched()
    h.wait(lambda: h.status["map_version"] == 1, 20, "the scoremap")
    h.go()
    h.wait(lambda: h.status["state"] == "done", 60, "the mission to finish")
    visited = [tuple(c) for c in h.status["visited"]]
    assert h.waypoints[0] == grid.cell_center(entry)  # onto the field first ...
    assert visited == core_path(grid, policy, entry, horizon, SEED)  # ... then the mission from where it entered
    assert "heading for the nearest navigable cell (2, 0)" in planner_log(tmp_path)
    assert stop_process(procs[0]) == 0


@pytest.mark.timeout(150)
def test_time_budget_ends_the_mission(tmp_path, ros_env, env_harness):
    make, procs = env_harness
    grid, start = make_grid(), (2, 3)
    policy = make_theta(tmp_path / "theta.yaml")
    h = make(grid, start)
    h.publish_map(grid, 1)
    start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", horizon=50, time_budget=5.5,
                  arrival_radius=0.5)
    h.wait_matched()
    h.wait(lambda: h.status["map_version"] == 1, 20, "the scoremap")
    h.go()
    h.wait(lambda: h.status["state"] == "done", 30, "the time budget")
    st = h.status
    # one second of pose time per step: the pose stamped 6 s after the start ends it before a 7th sample
    assert "time budget" in st["reason"] and st["samples"] == 6 and st["mission_time"] == 6.0
    assert [tuple(c) for c in st["visited"]] == core_path(grid, policy, start, 5, SEED)


def _bad_maps(grid: Grid) -> list[tuple[str, Float64MultiArray]]:
    wrong_size = grid_to_msg(grid, 7)
    wrong_size.data = wrong_size.data[:-3]
    nan = grid_to_msg(grid, 8)
    nan.data[8 + 5] = float("nan")
    neg = grid_to_msg(grid, 9)
    neg.data[8 + 7] = -1.0
    bad_dims = grid_to_msg(grid, 10)
    bad_dims.layout.dim = [MultiArrayDimension(label="rows", size=12, stride=12)]
    other_shape = grid_to_msg(Grid(np.ones((6, 6))), 11)  # valid, but not this mission's geometry
    return [("has 293 values", wrong_size), ("non-finite", nan), ("must be >= 0", neg),
            ("layout.dim must have 3", bad_dims), ("differs from the mission", other_shape)]


@pytest.mark.timeout(180)
def test_bad_scoremaps_refused_new_map_keeps_visited_zeroed(tmp_path, ros_env, env_harness):
    make, procs = env_harness
    grid, start, horizon = make_grid(), (9, 2), 16
    policy = make_theta(tmp_path / "theta.yaml")
    h = make(grid, start)
    h.publish_map(grid, 1)
    start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", horizon=horizon, arrival_radius=0.5)
    h.wait_matched()
    h.wait(lambda: h.status["map_version"] == 1, 20, "the scoremap")
    h.go()
    n = 5
    h.run_until(n)  # 5 samples taken, decision 5 made on map v1, the boat holds
    bad = _bad_maps(grid)
    for i, (_, msg) in enumerate(bad, start=1):
        h.map_pub.publish(msg)
        h.wait(lambda i=i: h.status["refused"]["scoremap"] == i, 10, f"refusal {i}")
    assert h.status["map_version"] == 1 and h.status["state"] == "running"
    # a valid same-geometry map mid-mission replaces the prior; visited cells stay zeroed
    new_scores = np.flipud(grid.scores).copy()
    grid2 = grid.with_scores(new_scores * grid.navigable)
    h.publish_map(grid2, 2)
    h.wait(lambda: h.status["map_version"] == 2, 10, "map v2")
    h.go()
    h.wait(lambda: h.status["state"] == "done", 60, "the mission to finish")
    visited = [tuple(c) for c in h.status["visited"]]

    def switch(_belief):
        b = Belief(grid2, policy.layout)
        b.zero_many(visited[: n + 1])
        return b

    expected = core_path(grid, policy, start, horizon, SEED, events={n + 1: switch})
    assert visited == expected
    log = planner_log(tmp_path)
    for needle, _ in bad:
        assert needle in log, needle


@pytest.mark.timeout(180)
def test_relayed_visits_zeroed_duplicates_and_junk_ignored(tmp_path, ros_env, env_harness):
    make, procs = env_harness
    grid, start, horizon = make_grid(), (2, 3), 18
    policy = make_theta(tmp_path / "theta.yaml")
    free_run = core_path(grid, policy, start, horizon, SEED)
    h = make(grid, start)
    h.publish_map(grid, 1)
    start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", horizon=horizon, comm_period=0,
                  n_boats=3, arrival_radius=0.5)
    h.wait_matched()
    h.wait(lambda: h.status["map_version"] == 1, 20, "the scoremap")
    # before the start: cells the boat would have gone to, heard from boat 1
    early = [c for c in free_run[3:7] if c != start]
    send = h.visits_pub.publish
    send(bytes_msg(encode_visits(1, 1, early)))
    send(bytes_msg(encode_visits(1, 1, early)))  # duplicate message
    send(bytes_msg(b"\x01\x00\xff"))  # truncated junk
    send(bytes_msg(b""))  # empty
    send(bytes_msg(encode_visits(0, 0, [(0, 0)])))  # own sender: ignored
    send(bytes_msg(encode_visits(7, 0, [(0, 1)])))  # boat 7 is not in a fleet of 3
    send(bytes_msg(encode_visits(2, 0, [(50, 50), (4, 7), (1, 1)])))  # off-map, island, fine
    h.wait(lambda: h.status["heard"] == len(set(early) | {(1, 1)}) and h.status["refused"]["cells"] == 2
           and h.status["refused"]["visits"] == 3, 15, "the relayed visits")
    h.go()
    n = 6
    h.run_until(n)
    # mid-mission: two cells ahead, heard in reordered messages (seq 5 before seq 4)
    path_now = [tuple(c) for c in h.status["visited"]]
    ahead = [c for c in core_path(grid, policy, start, horizon, SEED,
                                  events={0: lambda b: _zeroed(b, early + [(1, 1)])})[n + 2: n + 5]
             if c not in path_now]
    assert len(ahead) >= 2
    send(bytes_msg(encode_visits(2, 5, ahead[:1])))
    send(bytes_msg(encode_visits(2, 4, ahead[1:])))
    heard_total = len(set(early) | {(1, 1)} | set(ahead))
    h.wait(lambda: h.status["heard"] == heard_total, 10, "the mid-mission visits")
    h.go()
    h.wait(lambda: h.status["state"] == "done", 60, "the mission to finish")
    visited = [tuple(c) for c in h.status["visited"]]
    expected = core_path(grid, policy, start, horizon, SEED, events={
        0: lambda b: _zeroed(b, early + [(1, 1)]),
        n + 1: lambda b: _zeroed(b, ahead),
    })
    assert visited == expected
    assert visited != free_run
    # nothing heard was collected: the boat's gain equals the replay's, which had those cells zeroed
    assert all(c not in visited[: n + 1] for c in early)
    log = planner_log(tmp_path)
    assert "junk message" in log and "duplicate message" in log and "unknown boat 7" in log
    assert "outside the map or not navigable" in log


def _zeroed(belief, cells):
    belief.zero_many(cells)
    return belief


@pytest.mark.timeout(240)
def test_kill9_and_restart_resumes_without_resampling(tmp_path, ros_env, env_harness):
    make, procs = env_harness
    grid, start, horizon, k = make_grid(), (6, 1), 24, 4
    policy = make_theta(tmp_path / "theta.yaml")
    journal = tmp_path / "journal" / "boat0.jsonl"
    params = dict(horizon=horizon, comm_period=k, arrival_radius=0.5, journal_path=str(journal))
    h = make(grid, start)
    h.publish_map(grid, 1)
    p1 = start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", "planner1", **params)
    h.wait_matched()
    h.wait(lambda: h.status["map_version"] == 1, 20, "the scoremap")
    h.go()
    h.run_until(6)
    heard = [(11, 11), (10, 11)]
    h.visits_pub.publish(bytes_msg(encode_visits(1, 0, heard)))
    h.wait(lambda: h.status["heard"] == 2, 10, "heard cells")
    h.go()
    h.run_until(11)  # decision 11 made, the boat in transit to its waypoint
    before = [tuple(c) for c in h.status["visited"]]
    os.kill(p1.pid, signal.SIGKILL)
    p1.wait(10)
    with open(journal, "ab") as fh:  # as if it had died half-way through writing a record
        fh.write(b'{"kind":"sample","cell":[3,')
    n_msgs = len(h.visits_out)
    with h.lock:
        h.status = None
    start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", "planner2", **params)
    h.wait(lambda: h.status is not None and h.status["samples"] == 11 and h.status["decisions"] == 11, 90,
           "the restarted planner to resume")
    assert [tuple(c) for c in h.status["visited"]] == before and h.status["heard"] == 2
    h.go()
    h.wait(lambda: h.status["state"] == "done", 60, "the mission to finish")
    visited = [tuple(c) for c in h.status["visited"]]
    expected = core_path(grid, policy, start, horizon, SEED, events={7: lambda b: _zeroed(b, heard)})
    assert visited == expected
    assert h.status["decisions"] == horizon
    state, _ = read_journal(journal)
    assert state.visited == visited  # one record per sample: nothing sampled twice, nothing forgotten
    assert state.heard == heard
    # broadcasts continue with the next sequence number and carry every visit exactly once
    h.wait(lambda: len(h.visits_out) == horizon // k, 10, "all broadcasts")
    msgs = [decode_visits(b) for b in h.visits_out]
    assert [m.seq for m in msgs] == list(range(horizon // k)) and n_msgs == 11 // k
    # each message lists a cell once (as the core's messages do), in first-visit order
    spans = [visited[0:k + 1]] + [visited[lo + 1:lo + k + 1] for lo in range(k, horizon, k)]
    assert [m.cells for m in msgs] == [list(dict.fromkeys(span)) for span in spans]
    # a journal from another mission is refused with the reason
    p3 = start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", "planner3",
                       **{**params, "seed": SEED + 1})
    assert p3.wait(90) == 2
    assert "different mission: seed" in planner_log(tmp_path, "planner3")


@pytest.mark.timeout(240)
def test_a_broadcast_lost_in_a_crash_is_sent_after_the_restart(tmp_path, ros_env, env_harness):
    """Killed between journaling sample t (t % k == 0) and journaling its broadcast: the restart re-sends."""
    make, procs = env_harness
    grid, start, horizon, k = make_grid(), (6, 1), 12, 4
    make_theta(tmp_path / "theta.yaml")
    journal = tmp_path / "boat0.jsonl"
    params = dict(horizon=horizon, comm_period=k, arrival_radius=0.5, journal_path=str(journal))
    h = make(grid, start)
    h.publish_map(grid, 1)
    p1 = start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", "planner1", **params)
    h.wait_matched()
    h.wait(lambda: h.status["map_version"] == 1, 20, "the scoremap")
    h.run_until(9)  # samples t = 0..8: broadcasts seq 0 (t = 0..4) and seq 1 (t = 5..8)
    h.wait(lambda: len(h.visits_out) == 2, 10, "two broadcasts")
    os.kill(p1.pid, signal.SIGKILL)
    p1.wait(10)
    lines = journal.read_text().splitlines(keepends=True)
    last = max(i for i, line in enumerate(lines) if '"kind":"broadcast"' in line)
    journal.write_text("".join(lines[:last] + lines[last + 1:]))  # as if it died before journaling seq 1
    with h.lock:
        h.status = None
    start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", "planner2", **params)
    h.wait(lambda: h.status is not None and h.status["samples"] == 9, 90, "the restarted planner to resume")
    h.go()
    h.wait(lambda: h.status["state"] == "done", 60, "the mission to finish")
    visited = [tuple(c) for c in h.status["visited"]]
    h.wait(lambda: len(h.visits_out) == 4, 10, "the re-sent and the last broadcast")
    msgs = [decode_visits(b) for b in h.visits_out]
    assert [m.seq for m in msgs] == [0, 1, 1, 2]
    assert msgs[0].cells == visited[:5] and msgs[1].cells == visited[5:9]
    assert msgs[2].cells == visited[5:10] and msgs[3].cells == visited[10:13]  # nothing the others never got
    state, _ = read_journal(journal)
    assert state.broadcasts == 3 and state.visited == visited


@pytest.mark.timeout(180)
def test_heard_cells_journaled_before_the_first_sample_survive_a_restart(tmp_path, ros_env, env_harness):
    """A planner killed after journaling heard cells but before its first sample forgets none of them."""
    from asv_sampling.core.journal import Journal
    from asv_sampling.core.mission import policy_hash

    make, procs = env_harness
    grid, start = make_grid(), (6, 1)
    policy = make_theta(tmp_path / "theta.yaml")
    journal = tmp_path / "boat0.jsonl"
    heard = [(11, 11), (10, 11)]
    j, _ = Journal.open(journal, {"boat": 0, "seed": SEED, "grid_shape": list(grid.shape),
                                  "theta_hash": policy_hash(policy), "greedy": False, "name": "boat0"})
    j.record_heard(1, 0, heard)
    j.close()
    h = make(grid, start)
    h.publish_map(grid, 1)
    start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", horizon=5, journal_path=str(journal))
    h.wait_matched()
    h.wait(lambda: h.status["map_version"] == 1, 20, "the scoremap")
    h.run_until(1)
    assert h.status["heard"] == 2
    h.visits_pub.publish(bytes_msg(encode_visits(1, 0, [(9, 9)])))  # same (sender, seq): a duplicate
    h.visits_pub.publish(bytes_msg(encode_visits(1, 1, [(8, 8)])))
    h.wait(lambda: h.status["heard"] == 3, 10, "the fresh message only")
    state, _ = read_journal(journal)
    assert state.heard == [*heard, (8, 8)] and state.visited == [start]


def test_shipped_params_file_matches_the_declared_defaults(tmp_path, monkeypatch):
    """config/planner.yaml equals the code's defaults, and its node key reaches a namespaced planner."""
    from asv_sampling.nodes.planner import SPECS

    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "log"))
    check_shipped_params(tmp_path, "planner.yaml", "/**/planner", SPECS, "planner", ("horizon", 7), "/boat3")


def test_help_without_ros():
    out = subprocess.run([os.sys.executable, "-m", "asv_sampling.nodes.planner", "--help"], capture_output=True,
                         text=True, timeout=30)
    assert out.returncode == 0
    for name in ("boat_index", "theta_file", "horizon", "comm_period", "arrival_radius", "journal_path", "seed"):
        assert name in out.stdout


class ParkingHarness(Harness):
    """A boat that parks off-centre in each target cell, as an autopilot inside its WP_RADIUS does, optionally
    says it arrived (``waypoint_reached``), and measures ``value_of(cell)`` on ``sensor`` with every pose."""

    def __init__(self, domain_id: int, grid: Grid, start, offset: tuple[float, float]) -> None:
        from sensor_msgs.msg import Temperature

        self.offset, self.announce, self.poses = offset, False, 0
        self._Temperature = Temperature
        self.sensor_pub = None  # the base class starts the timer; publishers follow
        super().__init__(domain_id, grid, start)
        self.reached_pub = self.node.create_publisher(PoseStamped, f"{NS}/waypoint_reached", LATCHED)
        self.sensor_pub = self.node.create_publisher(Temperature, f"{NS}/sensor", 10)

    @staticmethod
    def value_of(cell) -> float:
        return 100.0 * cell[0] + cell[1]

    def _tick(self) -> None:
        if self.sensor_pub is None:
            return
        with self.lock:
            if not self.started:  # the sensor is on before the boat reports poses
                pos, t = self.pos, self.t
                self.sensor_pub.publish(self._Temperature(header=pose_stamped(*pos, sec_to_stamp(t)).header,
                                                          temperature=self.value_of(self.grid.cell_at(*pos))))
                return
            moved = self.pending
            if moved is not None:
                self.pos = (moved[0] + self.offset[0], moved[1] + self.offset[1])
                self.pending, self.t = None, self.t + 1.0
                self.target = moved
            pos, t, announce, target = self.pos, self.t, self.announce, getattr(self, "target", None)
            self.poses += 1
        cell = self.grid.cell_at(*pos)
        self.sensor_pub.publish(self._Temperature(header=pose_stamped(*pos, sec_to_stamp(t)).header,
                                                  temperature=self.value_of(cell)))
        self.pose_pub.publish(pose_stamped(pos[0], pos[1], sec_to_stamp(t)))
        if announce and target is not None:
            self.reached_pub.publish(pose_stamped(target[0], target[1], sec_to_stamp(t)))


@pytest.mark.timeout(180)
def test_autopilot_arrival_counts_off_centre_and_measurements_are_recorded(tmp_path, ros_env, ros_domain_id,
                                                                          env_harness, monkeypatch):
    """A boat parked 0.85 m off-centre (inside its cell, outside the 0.3 m radius) samples only once the
    autopilot says it arrived; each sample records the sensor value measured there."""
    _, procs = env_harness
    grid, start, horizon = make_grid(), (2, 3), 6
    policy = make_theta(tmp_path / "theta.yaml")
    h = ParkingHarness(ros_domain_id, grid, start, offset=(0.6, -0.6))
    try:
        h.publish_map(grid, 1)
        start_planner(ros_env, procs, tmp_path, tmp_path / "theta.yaml", horizon=horizon, arrival_radius=0.3)
        h.wait_matched()
        h.wait(lambda: h.status["map_version"] == 1, 20, "the scoremap")
        h.go()
        h.wait(lambda: h.status["samples"] == 1 and len(h.waypoints) == 1, 20, "the start sample and a waypoint")
        h.wait(lambda: h.poses > 40, 20, "poses parked off-centre")
        assert h.status["samples"] == 1  # within the cell but outside the planner's radius: no arrival yet
        with h.lock:
            h.announce = True
        h.wait(lambda: h.status["state"] == "done", 40, "the mission to finish")
        # the last sample's reading may come just after it (the first reading at or after the sample)
        h.wait(lambda: None not in h.status["values"], 20, "a value for every sample")
        visited = [tuple(c) for c in h.status["visited"]]
        assert visited == core_path(grid, policy, start, horizon, SEED)
        assert h.status["values"] == [h.value_of(c) for c in visited]
    finally:
        h.close()


@pytest.mark.timeout(240)
def test_lifecycle_pause_and_resume_keep_the_mission(tmp_path, ros_env, env_harness, monkeypatch):
    """Driven over lifecycle_msgs from this process: configure refuses a θ file that is not there (the node stays
    unconfigured and alive), then loads it; activate plans; deactivate mid-mission: no sample and no waypoint while
    the boat goes on to its target, status ``paused``; activate: the held target is sampled at once and the mission
    ends on exactly the uninterrupted path. /diagnostics says so at every step."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from rosharness import LifecycleDriver, diag_values

    make, procs = env_harness
    grid, start, horizon = make_grid(), (2, 3), 12
    theta = tmp_path / "theta.yaml"  # written only after the first configure
    h = make(grid, start)
    proc = start_planner(ros_env, procs, tmp_path, theta, horizon=horizon, arrival_radius=0.5, autostart="false")
    d = LifecycleDriver(ros_env, monkeypatch, f"{NS}/planner")
    try:
        assert d.state() == "unconfigured"
        assert not d.transition("configure")
        s = d.diag("unconfigured")
        assert s.level == DiagnosticStatus.ERROR and "cannot read theta file" in s.message and str(theta) in s.message
        assert d.state() == "unconfigured" and proc.poll() is None
        policy = make_theta(theta)
        assert d.transition("configure") and d.state() == "inactive"
        h.wait_matched()
        assert h.status["state"] == "waiting_scoremap" and h.status["lifecycle"] == "inactive"
        assert d.transition("activate") and d.state() == "active"
        h.publish_map(grid, 1)
        s = d.diag("active", lambda v: v["map_version"] == "1")
        assert s.level == DiagnosticStatus.WARN and s.message == "active: scoremap v1 accepted; waiting for /boat0/pose"

        h.run_until(4)  # start + 3 samples; the 4th target is published, the boat holds short of it
        n_waypoints = len(h.waypoints)
        assert d.transition("deactivate") and d.state() == "inactive"
        h.wait(lambda: h.status["state"] == "paused", 10, "the paused status")
        assert h.status["lifecycle"] == "inactive" and h.status["samples"] == 4
        h.go()  # the boat reaches its target and keeps reporting poses there: no sample, no decision while held
        d.diag("inactive")
        s = d.diag("inactive")  # a whole diagnostics period later
        assert h.samples() == 4 and len(h.waypoints) == n_waypoints
        assert s.level == DiagnosticStatus.WARN and s.message == f"inactive: paused: 4 of {horizon + 1} samples"
        assert d.transition("activate")
        h.wait(lambda: h.status["state"] == "done", 60, "the mission to finish after the resume")
        visited = [tuple(c) for c in h.status["visited"]]
        assert visited == core_path(grid, policy, start, horizon, SEED)  # the same samples as without the pause
        assert h.waypoints == [grid.cell_center(c) for c in visited[1:]]  # each target sent once
        s = d.diag("active", lambda v: v["state"] == "done")
        v = diag_values(s)
        assert s.level == DiagnosticStatus.OK and s.message == f"active: mission done (horizon reached): {horizon + 1} samples"
        assert v["samples"] == str(horizon + 1) and v["refused_poses"] == "0" and v["refused_visits"] == "0"
        assert v["decisions"] == str(horizon) and v["decisions_cut"] == "0"  # policy: no budget to cut
        assert 0.0 < float(v["decision_ms_mean"]) <= float(v["decision_ms_max"])
        assert d.transition("deactivate") and d.transition("cleanup") and d.state() == "unconfigured"
        h.wait(lambda: h.visits_sub.get_publisher_count() == 0, 10, "cleanup to drop the planner's topics")
    finally:
        d.close()
    assert stop_process(proc) == 0
    log = planner_log(tmp_path)
    assert "scoremap v1 12x12 accepted; waiting for /boat0/pose" in log and "Traceback" not in log
