"""comms_emulator over real DDS: relaying between processes, range gating end to end, junk rejection, parameters,
stats and markers.

The radio's behaviour itself (range boundary, liveness, loss order, latency, bandwidth, queue) is unit-tested on a
simulated clock in test_radio.py; here only what needs the node: the emulator runs as its own process
(procs.spawn_module) and this test process plays the boats with its own rclpy node on the test's ROS domain. Every
wait is on a condition (a message, a match, a counter, the emulator's clock), never on wall-clock spacing.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from asv_sampling.core.comms import decode_visits, encode_visits
from asv_sampling.procs import spawn_module, stop_process

rclpy = pytest.importorskip("rclpy")

from rosharness import Probe, map_pose  # noqa: E402

from asv_sampling.nodes.topics import latched_qos  # noqa: E402

BOATS = ("boat0", "boat1", "boat2")


class Harness(Probe):
    """A test-side node publishing boats' poses/visits and collecting visits_in and /comms/stats."""

    def __init__(self, monkeypatch, env: dict[str, str], boats=BOATS) -> None:
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String, UInt8MultiArray

        super().__init__(monkeypatch, env, "comms_test")
        latched = latched_qos()
        vq = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.UInt8MultiArray = UInt8MultiArray
        self.pose_pub = {b: self.node.create_publisher(PoseStamped, f"/{b}/pose", 10) for b in boats}
        self.out_pub = {b: self.node.create_publisher(UInt8MultiArray, f"/{b}/visits_out", vq) for b in boats}
        self.inbox: dict[str, list[bytes]] = {b: [] for b in boats}
        for b in boats:
            self.node.create_subscription(
                UInt8MultiArray, f"/{b}/visits_in", lambda m, b=b: self.inbox[b].append(bytes(m.data)), vq
            )
        self.stats: dict = {}
        self.node.create_subscription(String, "/comms/stats", self._on_stats, latched)

    def _on_stats(self, msg) -> None:
        self.stats = json.loads(msg.data)

    def counter(self, boat: str, name: str) -> int:
        return self.stats.get("boats", {}).get(boat, {}).get(name, 0)

    def wait_matched(self, boats=BOATS, timeout: float = 20.0) -> None:
        n = self.node
        self.spin_until(
            lambda: all(
                n.count_subscribers(f"/{b}/pose") >= 1
                and n.count_subscribers(f"/{b}/visits_out") >= 1
                and n.count_publishers(f"/{b}/visits_in") >= 1
                for b in boats
            ),
            timeout, "the emulator's subscriptions and publishers to match",
        )

    def pose(self, boat: str, x: float, y: float) -> None:
        self.pose_pub[boat].publish(map_pose(x, y))

    def send(self, boat: str, data: bytes) -> None:
        m = self.UInt8MultiArray()
        m.data = data
        self.out_pub[boat].publish(m)

    def place(self, positions: dict[str, tuple[float, float]], timeout: float = 10.0) -> None:
        """Publish poses until the emulator's stats list exactly these boats alive, at these positions."""
        want = sorted(positions)

        def alive() -> bool:
            for b, (x, y) in positions.items():
                self.pose(b, x, y)
            known = self.stats.get("positions", {})
            return sorted(self.stats.get("alive", [])) == want and all(
                known.get(b) == [x, y] for b, (x, y) in positions.items()
            )

        self.spin_until(alive, timeout, f"boats {want} alive in /comms/stats")


def start_emulator(env, tmp_path, *params: str) -> subprocess.Popen:
    args = ["--ros-args", "-p", "roster:=[boat0,boat1,boat2]", "-p", "stats_period:=0.1", "-p", "marker_rate:=5.0"]
    for p in params:
        args += ["-p", p]
    log = open(tmp_path / "comms_emulator.log", "w")  # noqa: SIM115 - the child owns it
    return spawn_module("asv_sampling.nodes.comms_emulator", args, env=env, stdout=log, stderr=subprocess.STDOUT)


@pytest.fixture
def harness(monkeypatch, ros_env):
    h = Harness(monkeypatch, ros_env)
    yield h
    h.close()


@pytest.mark.timeout(60)
def test_gating_in_range_once_out_of_range_nothing(harness, ros_env, tmp_path):
    """boat1 (5 m away) gets every broadcast exactly once, in order; boat2 (50 m) and the sender get nothing."""
    proc = start_emulator(ros_env, tmp_path, "comm_range_m:=10.0")
    try:
        h = harness
        h.wait_matched()
        h.place({"boat0": (0.0, 0.0), "boat1": (5.0, 0.0), "boat2": (50.0, 0.0)})
        sent = [encode_visits(0, seq, [(seq, 1), (seq, 2)]) for seq in range(5)]
        for data in sent:
            h.send("boat0", data)
        h.send("boat0", b"\x07junk")  # undecodable: dropped and counted
        h.spin_until(lambda: h.stats.get("boats", {}).get("boat0", {}).get("rejected") == 1, 10, "junk rejected")
        sentinel = encode_visits(0, 5, [(9, 9)])  # reliable DDS keeps order: a duplicate would arrive before it
        h.send("boat0", sentinel)
        h.spin_until(lambda: h.inbox["boat1"][-1:] == [sentinel], 10, "boat1 to receive the 6 messages")
        assert h.inbox["boat1"] == [*sent, sentinel]
        assert h.inbox["boat2"] == [] and h.inbox["boat0"] == []
        h.spin_until(lambda: h.counter("boat1", "received_messages") == 6, 10, "the stats to count 6 deliveries")
        st = h.stats["boats"]
        assert st["boat0"]["sent_messages"] == 6 and st["boat0"]["sent_bytes"] == sum(map(len, [*sent, sentinel]))
        assert st["boat2"]["out_of_range"] == 6 and st["boat2"]["received_messages"] == 0
        assert h.stats["totals"]["sent_messages"] == 6 and h.stats["totals"]["rejected"] == 1
        # move boat2 into range: now it hears boat1's broadcast (gate evaluated at that moment)
        h.place({"boat0": (0.0, 0.0), "boat1": (5.0, 0.0), "boat2": (14.0, 0.0)})
        msg = encode_visits(1, 0, [(3, 3)])
        h.send("boat1", msg)
        h.spin_until(lambda: h.inbox["boat2"] and h.inbox["boat0"], 10, "boat0 and boat2 to hear boat1")
        assert h.inbox["boat2"] == [msg] and decode_visits(h.inbox["boat0"][-1]).sender == 1
    finally:
        assert stop_process(proc) == 0


@pytest.mark.timeout(60)
def test_fraction_of_dmax_needs_scoremap_and_silent_boats_are_forgotten(harness, ros_env, tmp_path):
    """comm_range 0.2 x D_max from /scoremap (20x20 cells of 1 m: 5.66 m); a silent boat is forgotten."""
    from std_msgs.msg import Float64MultiArray

    from asv_sampling.core.grid import Grid
    from asv_sampling.nodes.conversions import grid_to_msg

    proc = start_emulator(ros_env, tmp_path, "comm_range:=0.2", "silence_timeout:=1.0")
    h = harness
    try:
        h.wait_matched()
        h.place({"boat0": (0.0, 0.0), "boat1": (5.0, 0.0), "boat2": (6.0, 0.0)})
        h.send("boat0", encode_visits(0, 0, [(1, 1)]))
        h.spin_until(lambda: h.stats["boats"]["boat0"].get("no_map") == 1, 10, "a no_map drop before /scoremap")
        latched = latched_qos()
        pub = h.node.create_publisher(Float64MultiArray, "/scoremap", latched)
        pub.publish(grid_to_msg(Grid(np.ones((20, 20)), resolution=1.0)))
        h.spin_until(lambda: h.stats.get("range_m") is not None, 10, "the emulator to get /scoremap")
        assert h.stats["range_m"] == pytest.approx(0.2 * np.hypot(20, 20))
        h.send("boat0", encode_visits(0, 1, [(1, 2)]))
        h.spin_until(lambda: len(h.inbox["boat1"]) == 1, 10, "boat1 (5 m < 5.66 m) to hear boat0")
        assert h.stats["boats"]["boat0"]["no_map"] == 1  # only the message sent before /scoremap
        h.spin_until(lambda: h.stats["boats"]["boat2"]["out_of_range"] == 1, 10, "boat2 (6 m) out of range")
        # boat1 falls silent: after 1 s it is forgotten and no longer relayed to

        def only_0_2() -> bool:
            h.pose("boat0", 0.0, 0.0)
            h.pose("boat2", 3.0, 0.0)
            return sorted(h.stats.get("alive", [])) == ["boat0", "boat2"]

        h.spin_until(only_0_2, 10, "boat1 to be forgotten")
        h.send("boat0", encode_visits(0, 2, [(1, 3)]))
        h.spin_until(lambda: h.counter("boat2", "received_messages") == 1, 10, "boat2 to hear boat0")
        # the same transmission decided boat1's fate: a forgotten boat is neither relayed to nor counted
        assert h.counter("boat1", "received_messages") == 1 and h.counter("boat1", "out_of_range") == 0
    finally:
        assert stop_process(proc) == 0


@pytest.mark.timeout(60)
def test_loss_follows_the_seed_parameter(harness, ros_env, tmp_path):
    """With loss 0.5 / seed 7 the deliveries are exactly those the seeded generator keeps."""
    proc = start_emulator(ros_env, tmp_path, "comm_range_m:=10.0", "loss_probability:=0.5", "seed:=7")
    h = harness
    try:
        h.wait_matched()
        h.place({"boat0": (0.0, 0.0), "boat1": (5.0, 0.0), "boat2": (500.0, 0.0)})
        n = 40
        keep = np.random.default_rng(7).random(n) >= 0.5  # one draw per in-range receiver (boat1 only)
        for seq in range(n):
            h.send("boat0", encode_visits(0, seq, [(seq, 0)]))
        h.spin_until(lambda: h.counter("boat1", "lost") + h.counter("boat1", "received_messages") == n, 15,
                     "all 40 deliveries decided")
        h.spin_until(lambda: len(h.inbox["boat1"]) == int(keep.sum()), 10, "the kept deliveries to arrive")
        assert [decode_visits(d).seq for d in h.inbox["boat1"]] == [i for i in range(n) if keep[i]]
        assert h.counter("boat1", "lost") == n - int(keep.sum())
    finally:
        assert stop_process(proc) == 0


@pytest.mark.timeout(60)
def test_node_clock_drives_latency_bandwidth_and_queue(harness, ros_env, tmp_path):
    """Under use_sim_time the test owns the emulator's clock: with it frozen nothing is due; each step delivers
    exactly the messages the radio schedules by then (64 B/s, 16 B: 0.25 s air time each, latency 0.5 s,
    queue_limit 2: seq 0 on air at once, 1..3 dropped, 4 and 5 queued)."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    from visualization_msgs.msg import MarkerArray

    proc = start_emulator(ros_env, tmp_path, "use_sim_time:=true", "comm_range_m:=10.0", "bandwidth:=64.0",
                          "queue_limit:=2", "latency:=0.5", "silence_timeout:=1000000.0")
    h = harness
    clock = h.node.create_publisher(Clock, "/clock", 10)
    stamps: list = []
    h.node.create_subscription(MarkerArray, "/fleet/markers", lambda m: stamps.append(m.markers[0].header.stamp), 10)

    def set_clock(sec: int, nanosec: int = 0) -> None:
        def seen() -> bool:
            clock.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))
            return bool(stamps) and (stamps[-1].sec, stamps[-1].nanosec) == (sec, nanosec)

        h.spin_until(seen, 10, f"the emulator's clock at {sec}.{nanosec:09d}")

    def delivered(k: int) -> int:
        h.spin_until(lambda: h.counter("boat1", "received_messages") >= k, 10, f"{k} deliveries")
        return h.counter("boat1", "received_messages")  # one snapshot: everything due by now was delivered

    try:
        h.wait_matched()
        h.place({"boat0": (0.0, 0.0), "boat1": (5.0, 0.0)})
        set_clock(100)
        msgs = [encode_visits(0, seq, [(r, r) for r in range(10)]) for seq in range(6)]
        assert {len(m) for m in msgs} == {16}
        for m in msgs:
            h.send("boat0", m)
        h.spin_until(lambda: h.counter("boat0", "sent_messages") == 6, 10, "6 messages accepted")
        assert h.counter("boat0", "dropped_queue") == 3 and h.counter("boat1", "received_messages") == 0
        set_clock(100, 800_000_000)  # seq 0 due at 100 + 0.25 + 0.5
        assert delivered(1) == 1
        set_clock(101, 50_000_000)  # seq 4: on air 100.25..100.5, due 101.0
        assert delivered(2) == 2
        set_clock(101, 300_000_000)  # seq 5: due 101.25
        assert delivered(3) == 3
        h.spin_until(lambda: len(h.inbox["boat1"]) == 3, 10, "the 3 deliveries to arrive")
        assert [decode_visits(d).seq for d in h.inbox["boat1"]] == [0, 4, 5]
    finally:
        assert stop_process(proc) == 0


@pytest.mark.timeout(60)
def test_bad_parameter_refused_old_value_kept(harness, ros_env, tmp_path):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    proc = start_emulator(ros_env, tmp_path, "loss_probability:=0.25")
    h = harness
    try:
        setc = h.node.create_client(SetParameters, "/comms_emulator/set_parameters")
        getc = h.node.create_client(GetParameters, "/comms_emulator/get_parameters")
        h.spin_until(lambda: setc.service_is_ready() and getc.service_is_ready(), 20, "parameter services")

        def call(client, req):
            return h.call(client, req, "a parameter service reply")

        def set_double(name: str, v: float):
            val = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)
            return call(setc, SetParameters.Request(parameters=[Parameter(name=name, value=val)])).results[0]

        bad = set_double("loss_probability", 1.5)
        assert not bad.successful and "loss_probability out of range Min: 0.0, Max: 1.0" in bad.reason  # declared range
        bad = call(setc, SetParameters.Request(parameters=[Parameter(
            name="roster", value=ParameterValue(type=ParameterType.PARAMETER_STRING_ARRAY,
                                                string_array_value=["boat0", "boat0"]))])).results[0]
        assert not bad.successful and "unique" in bad.reason
        got = call(getc, GetParameters.Request(names=["loss_probability", "roster"])).values
        assert got[0].double_value == 0.25 and list(got[1].string_array_value) == list(BOATS)
        assert set_double("loss_probability", 0.0).successful
    finally:
        assert stop_process(proc) == 0


@pytest.mark.timeout(30)
def test_bad_startup_parameter_exits_2_with_reason(ros_env, tmp_path):
    proc = spawn_module("asv_sampling.nodes.comms_emulator", ["--ros-args", "-p", "latency:=-1.0"], env=ros_env,
                        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = proc.communicate(timeout=25)
    assert proc.returncode == 2
    assert "latency" in err.decode() and "-1.0" in err.decode() and "Traceback" not in err.decode()


@pytest.mark.timeout(30)
def test_markers_published(harness, ros_env, tmp_path):
    from visualization_msgs.msg import MarkerArray

    proc = start_emulator(ros_env, tmp_path, "comm_range_m:=10.0")
    h = harness
    got: list = []
    h.node.create_subscription(MarkerArray, "/fleet/markers", got.append, 10)
    try:
        h.wait_matched()
        h.place({"boat0": (0.0, 0.0), "boat1": (3.0, 4.0)})
        h.spin_until(lambda: any(len(m.markers) >= 6 for m in got), 10, "markers for 2 boats")
        last = next(m for m in reversed(got) if len(m.markers) >= 6)
        by_ns = {(mk.ns, mk.id): mk for mk in last.markers}
        assert by_ns[("boats", 1)].pose.position.x == 3.0
        assert by_ns[("comm", 0)].scale.x == pytest.approx(20.0)
        assert all(mk.header.frame_id == "map" for mk in last.markers if mk.action == mk.ADD)
    finally:
        assert stop_process(proc) == 0
