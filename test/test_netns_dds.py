"""DDS between hosts on a faulty link: network namespaces joined by a bridge, faults made by the kernel (netns.py).

What a fleet on the water needs from the middleware, checked on real links: the faults are real (raw UDP sees
them), discovery works by unicast with multicast dropped (``ROS_STATIC_PEERS``), reliable QoS repairs what 20 %
loss drops and best effort does not, a 20 kbit/s link carries a small stream, a partition heals, and a late
joiner is found. Only robust facts are asserted (delivered at all, everything delivered where the writer's history
holds it, matched again after a heal); the figures (delivered fractions, latencies, times to resume) are printed
(``pytest -s``) and measured at length by benchmarks/bench_netns_dds.py. Every wait is on an event (a match, a
message), bounded; the only fixed waits are the partition itself and the late joiner's delay.

Needs root, ``ip``, ``tc`` and ``nft`` (CI installs nftables); skipped with the reason elsewhere.
"""

from __future__ import annotations

import os
import statistics
import sys
import textwrap
import time

import pytest

pytest.importorskip("rclpy")  # the endpoints (dds_peer.py) are rclpy nodes

import netns  # noqa: E402
from dds_peer import Peer, go_when_matched, latencies_ms, seqs, start_pair  # noqa: E402

HOSTS = ("b0", "b1", "b2", "shore")


testbed, bed = netns.module_fixtures(HOSTS)


@pytest.fixture
def env(bed, ros_env, tmp_path) -> dict[str, str]:
    """The ROS env of every host: static peers = every host, UDP datagrams no larger than one frame."""
    return _env(bed, ros_env, tmp_path)


def _env(bed: netns.Testbed, ros_env: dict[str, str], tmp_path, hosts=HOSTS) -> dict[str, str]:
    """Why the 1400-byte datagrams (netns.radio_profile): with Fast DDS's default 64 kB datagrams a reliable
    writer's repairs are fragmented, and at 20 % frame loss almost none of them arrives whole (the stream stalls)."""
    profile = netns.radio_profile(tmp_path / "radio.xml", max_message_size=1400)
    return netns.dds_env(ros_env, peers=bed.addresses(hosts), profile=profile)


# --- the faults themselves, seen by plain UDP ---------------------------------------------------------------
RECEIVER = textwrap.dedent("""
    import socket, struct, sys
    port, group = int(sys.argv[1]), sys.argv[2]
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("", port))
    if group != "-":
        s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(group) + socket.inet_aton(sys.argv[3]))
    print("ready", flush=True)
    s.settimeout(float(sys.argv[4]))
    n = 0
    try:
        while True:
            if s.recv(100) == b"end":
                break
            n += 1
    except socket.timeout:
        pass
    print(n, flush=True)
""")
SENDER = textwrap.dedent("""
    import socket, sys, time
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for i in range(int(sys.argv[3])):
        s.sendto(b"x" * 64, (sys.argv[1], int(sys.argv[2])))
        time.sleep(0.001)
    for i in range(10):  # the receiver stops at the first that arrives (or when idle)
        s.sendto(b"end", (sys.argv[1], int(sys.argv[2])))
        time.sleep(0.01)
""")


def _udp(bed: netns.Testbed, dst: str, n: int, group: str | None = None, idle: float = 1.0) -> int:
    """Send ``n`` datagrams b0 -> ``dst`` (its address, or multicast ``group``); how many arrived."""
    import subprocess

    port = 47000
    addr = bed.host(dst).address
    rx = bed.popen(dst, [sys.executable, "-c", RECEIVER, str(port), group or "-", addr, str(idle)], os.environ,
                   stdout=subprocess.PIPE, text=True)
    assert rx.stdout is not None and rx.stdout.readline().strip() == "ready"
    sent = bed.run("b0", [sys.executable, "-c", SENDER, group or addr, str(port), str(n)])
    assert sent.returncode == 0, sent.stderr
    out, _ = rx.communicate(timeout=30)
    return int(out.split()[-1])


@pytest.mark.timeout(60)
def test_faults_are_made_by_the_kernel(bed) -> None:
    n = 300
    assert _udp(bed, "b1", n) == n
    bed.set_loss("b0", 30, "out")
    got = _udp(bed, "b1", n)
    dropped = bed.counters("b0")["loss_out_packets"]
    print(f"\nUDP at 30 % loss out of b0: {got}/{n} arrived, nft dropped {dropped}")
    assert 0 < got < n and dropped >= n - got
    bed.set_loss("b0", 0)
    assert _udp(bed, "b1", n, group="239.255.0.1") == 0  # multicast dropped by nft
    assert bed.counters("b0")["mcast_out_packets"] >= n
    bed.set_multicast("b0", True)
    bed.set_multicast("b1", True)
    try:
        assert _udp(bed, "b1", n, group="239.255.0.1") == n  # the control: the link itself carries multicast
    finally:
        bed.set_multicast("b0", False)
        bed.set_multicast("b1", False)
    bed.partition("b1")
    assert _udp(bed, "b1", 50) == 0
    bed.heal("b1")
    assert _udp(bed, "b1", n) == n


# --- DDS ---------------------------------------------------------------------------------------------------------
@pytest.mark.timeout(90)
def test_hosts_discover_each_other_by_unicast_with_multicast_dropped(bed, env) -> None:
    before = {h: bed.counters(h)["mcast_out_packets"] for h in ("b0", "b1")}
    pair = start_pair(bed, env, "reliable", "/a", "--count", "20", "--rate", "20")
    t0 = time.time()
    t = go_when_matched(pair)
    p, s = pair
    s.wait(lambda: len(seqs(s)) == 20, 30, "20 messages")
    dropped = {h: bed.counters(h)["mcast_out_packets"] - before[h] for h in ("b0", "b1")}
    print(f"\nmatched {t - t0:.1f} s after start; multicast dropped: {dropped} packets; "
          f"latency p50 {statistics.median(latencies_ms(s)):.1f} ms")
    assert all(dropped.values())  # DDS tried multicast: none of it went over the link


@pytest.mark.timeout(120)
def test_reliable_repairs_20_percent_loss_best_effort_does_not(bed, env) -> None:
    # 20 % of what reaches b1 is lost: the simulator's per-delivery loss (core.radio). Not 20 % each way on both
    # hosts (36 % of b0 -> b1 frames): there a repair round needs three frames through (heartbeat, ACKNACK, repair),
    # and the last stragglers took up to 28 s in five runs (benchmarks/bench_netns_dds.py loss measures that case)
    bed.set_loss("b1", 20, "in")
    n = 100
    args = ("--count", str(n), "--rate", "20", "--depth", str(n))  # the writer's history holds the whole run
    be = start_pair(bed, env, "best_effort", "/be", *args)
    rel = start_pair(bed, env, "reliable", "/rel", *args)
    for pair in (be, rel):
        go_when_matched(pair, timeout=90)
    for p, _ in (be, rel):
        p.wait(lambda p=p: len(p.of("sent")) == n, 30, f"{n} messages sent")
    rel[1].wait(lambda: len(seqs(rel[1])) == n, 90, "every reliable message")
    got_be = len(seqs(be[1]))
    lat = latencies_ms(rel[1])
    print(f"\n20 % loss into b1: best effort got {got_be}/{n}, reliable {n}/{n} "
          f"(latency p50 {statistics.median(lat):.0f} ms, max {max(lat):.0f} ms); "
          f"nft dropped {bed.counters('b1')['loss_in_packets']} frames into b1")
    assert 0 < got_be < n


@pytest.mark.timeout(120)
def test_a_20_kbit_link_carries_a_slow_stream(bed, ros_env, tmp_path) -> None:
    env = _env(bed, ros_env, tmp_path, hosts=("b0", "b1"))  # only the two hosts that talk: discovery fits the link
    n = 10
    pair = start_pair(bed, env, "reliable", "/slow", "--count", str(n), "--rate", "2", "--size", "100")
    go_when_matched(pair)
    for h in ("b0", "b1"):
        bed.set_rate(h, 20)
    c0 = bed.counters("b0")
    t0 = time.time()
    p, s = pair
    s.wait(lambda: len(seqs(s)) == n, 90, f"{n} messages over 20 kbit/s")
    dt = time.time() - t0
    c1 = bed.counters("b0")
    lat = latencies_ms(s)
    print(f"\n20 kbit/s: {n} x 100 B at 2 Hz, latency p50 {statistics.median(lat):.0f} ms max {max(lat):.0f} ms; "
          f"b0 sent {(c1['pass_out_bytes'] - c0['pass_out_bytes']) / dt:.0f} B/s IP (capacity 2500), "
          f"tbf dropped {bed.qdisc_drops('b0')}")


@pytest.mark.timeout(120)
def test_a_partition_heals_and_reliable_delivers_what_was_sent_during_it(bed, env) -> None:
    args = ("--rate", "5", "--depth", "50")  # 10 s of history: more than the cut
    pairs = {q: start_pair(bed, env, q, f"/{q}", *args) for q in ("best_effort", "reliable")}
    for p, s in pairs.values():
        go_when_matched((p, s))
        s.wait(lambda s=s: len(s.received()) >= 5, 30, "flow before the cut")
    cut = 3.0
    t_cut = time.time()
    bed.partition("b1")
    time.sleep(cut)  # the fault itself lasts this long
    t_heal = time.time()
    bed.heal("b1")
    rel_p, rel_s = pairs["reliable"]
    for q, (_, s) in pairs.items():
        s.wait(lambda s=s: any(e["t"] > t_heal for e in s.received()), 60, f"{q} flow after the heal")
    during = {e["seq"] for e in rel_p.of("sent") if t_cut < e["t"] < t_heal}
    rel_s.wait(lambda: during <= seqs(rel_s), 60, "the reliable messages sent during the cut")
    first = {q: min(e["t"] for e in s.received() if e["t"] > t_heal) - t_heal for q, (_, s) in pairs.items()}
    be_got = len({e["seq"] for e in pairs["best_effort"][0].of("sent") if t_cut < e["t"] < t_heal}
                 & seqs(pairs["best_effort"][1]))
    print(f"\npartition {cut:.0f} s: first message after the heal: best effort {first['best_effort']:.1f} s, "
          f"reliable {first['reliable']:.1f} s; sent during the cut: reliable {len(during)} all delivered, "
          f"best effort {be_got} delivered")
    assert during  # the publisher kept publishing through the cut


@pytest.mark.timeout(90)
def test_a_late_joiner_discovers_the_others(bed, env) -> None:
    pair = start_pair(bed, env, "reliable", "/late", "--rate", "5")
    t_start = time.time()
    go_when_matched(pair)
    time.sleep(max(0.0, t_start + 5.0 - time.time()))  # the late joiner's delay: past everyone's first announcements
    t0 = time.time()
    late = Peer.start(bed, "b2", "sub", env, "--topic", "/late")
    t = late.wait(lambda: len(late.received()) >= 3, 60, "the late joiner's messages")
    print(f"\nlate joiner (started {t0 - t_start:.0f} s after the others): first messages {t - t0:.1f} s after its start")
