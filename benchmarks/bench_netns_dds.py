"""DDS between boats on a faulty link: figures for the radio budget of docs/DEPLOY.md (needs root, nft, tc).

Each experiment builds a testbed (test/netns.py: one network namespace per host, a bridge, real kernel faults),
runs test/dds_peer.py endpoints in the hosts and prints what it measured. Discovery is by unicast only
(multicast dropped by nft); Fast DDS on UDPv4 only.

Usage: python benchmarks/bench_netns_dds.py [EXPERIMENT ...] [--domain D]
  overhead   bytes a boat's participants put on the link: start-up burst and steady state, per discovery mode
Modes (MODES): static, mtu, radio, lean, localhost, server (--modes picks some).
  loss       delivered fraction and latency at 20 % loss, best-effort vs reliable; time to match
  rate       a 20 kbit/s link (tbf): time to match, latency of a 100-byte message, reliable throughput
  partition  a host cut off for 5 s and 30 s: when matching and flow resume, reliable vs best-effort
  late       a participant started 10 s after the others: time to match
  wire       IP bytes one message costs on the link (best effort vs reliable, 20 / 100 / 600 B)
  digest     bytes of today's incremental broadcast vs cumulative digests at 64x64 and 128x128 (no network)
Default: all of them (about 25 minutes).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

import netns  # noqa: E402
from dds_peer import Peer, go_when_matched, latencies_ms, seqs, start_pair  # noqa: E402

from asv_sampling.procs import ros_env  # noqa: E402

BOATS = ("b0", "b1", "b2")
HOSTS = (*BOATS, "shore")
RADIO = {"max_message_size": 1400, "announcement_s": 15, "lease_s": 60}
LEAN = {"max_message_size": 1400, "peers_range": 1, "announcement_s": 5, "lease_s": 30}
MODES = {  # discovery and transport settings compared; static peers = every host's address
    "static": "SUBNET + ROS_STATIC_PEERS, Fast DDS defaults (64 kB datagrams, announce 3 s, lease 20 s)",
    "mtu": "static + datagrams <= 1400 B (netns.radio_profile)",
    "radio": "mtu + announce every 15 s, lease 60 s",
    "lean": "mtu + one port probed per peer (maxInitialPeersRange 1: one fleet participant per computer), announce 5 s, lease 30 s",
    "localhost": "LOCALHOST + ROS_STATIC_PEERS (rmw_fastrtps: 32 ports probed per peer, shared memory added)",
    "server": "Fast DDS discovery server on the shore (ROS_DISCOVERY_SERVER), datagrams <= 1400 B",
}


SELECTED: set[str] = set(MODES)  # --modes


def _modes(*modes: str) -> list[str]:
    return [m for m in modes if m in SELECTED]


def env_for(tb: netns.Testbed, base: dict[str, str], mode: str, tmp: Path) -> dict[str, str]:
    """The ROS env of every host for a discovery ``mode`` (:data:`MODES`); ``server`` starts the server."""
    mtu = netns.radio_profile(tmp / "mtu.xml", max_message_size=RADIO["max_message_size"])
    if mode == "server":
        tb.discovery_server("shore", base)
        return netns.dds_env(base, server=tb.host("shore").address, profile=mtu)
    if mode == "localhost":
        return netns.dds_env(base, peers=tb.addresses(), discovery_range="LOCALHOST")
    profile = {"static": None, "mtu": mtu, "radio": netns.radio_profile(tmp / "radio.xml", **RADIO),
               "lean": netns.radio_profile(tmp / "lean.xml", **LEAN)}[mode]
    return netns.dds_env(base, peers=tb.addresses(), profile=profile)


def out_bytes(tb: netns.Testbed) -> dict[str, tuple[int, int]]:
    """(IP bytes, packets) each host has sent on its link so far (nft counter of what passed the loss rule)."""
    return {h: (c["pass_out_bytes"], c["pass_out_packets"]) for h in HOSTS for c in [tb.counters(h)]}


def heading(*lines: str) -> None:
    """An experiment's title (first line), notes and column header (last line)."""
    print("\n== " + "\n".join(lines[:-1]).replace("\n", "\n   "))
    print(lines[-1])


def pct(values: list[float], q: float) -> float:
    return statistics.quantiles(values, n=100, method="inclusive")[int(q) - 1] if len(values) > 1 else values[0]


def overhead(base: dict[str, str], tmp: Path) -> None:
    print("\n== overhead: 3 boats + shore (no participant on the shore but the server), no user traffic; IP bytes out")
    print("   P participants per boat with E extra endpoints each; 'params': rclpy's parameter services too")
    print(f"{'mode':<10} {'P x E':>7} {'params':>6} | {'first 10 s B':>12} {'steady B/s':>10} {'kbit/s':>6} "
          f"{'pkt/s':>5} | {'shore B/s':>9}")
    for mode in _modes("static", "radio", "lean", "localhost", "server"):
        # lean finds only participant 0 of each peer: one participant per computer
        for n_part, n_ep, params in ((1, 8, False),) + (((4, 8, True),) if mode != "lean" else ()):
            with netns.Testbed(HOSTS) as tb:
                env = env_for(tb, base, mode, tmp)
                c0 = out_bytes(tb)
                extra = ["--endpoints", str(n_ep)] + (["--param-services"] if params else [])
                peers = [Peer.start(tb, h, "idle", env, *extra) for h in BOATS for _ in range(n_part)]
                for p in peers:
                    p.wait(lambda p=p: bool(p.of("ready")), 60, "ready")
                time.sleep(10.0)
                c1 = out_bytes(tb)
                window = 30.0
                time.sleep(window)
                c2 = out_bytes(tb)
            boot = statistics.mean(c1[h][0] - c0[h][0] for h in BOATS)
            steady = statistics.mean(c2[h][0] - c1[h][0] for h in BOATS) / window
            pkts = statistics.mean(c2[h][1] - c1[h][1] for h in BOATS) / window
            shore = (c2["shore"][0] - c1["shore"][0]) / window
            print(f"{mode:<10} {n_part:>2} x {n_ep:<2} {str(params):>6} | {boot:>12.0f} {steady:>10.0f} "
                  f"{8 * steady / 1000:>6.1f} {pkts:>5.1f} | {shore:>9.0f}", flush=True)


def loss(base: dict[str, str], tmp: Path) -> None:
    heading("loss: b0 -> b1, 200 messages of 100 B at 10 Hz, depth 50 (5 s of history); frames dropped by nft",
            "'both': 20 % each way on b0 and b1 (36 % of b0 -> b1 frames lost); 'in': 20 % into b1 only",
            f"{'mode':<10} {'loss':<5} | {'match s':>7} | {'BE got':>6} {'REL got':>7} | "
            f"{'REL p50 ms':>10} {'p95':>6} {'max':>6}")
    for mode in _modes("static", "mtu", "radio", "server"):
        for where in ("both", "in"):
            with netns.Testbed(HOSTS) as tb:
                env = env_for(tb, base, mode, tmp)
                for h in ("b0", "b1") if where == "both" else ("b1",):
                    tb.set_loss(h, 20, where)
                t0 = time.time()
                args = ("--count", "200", "--rate", "10", "--depth", "50")
                be = start_pair(tb, env, "best_effort", "/be", *args)
                rel = start_pair(tb, env, "reliable", "/rel", *args)
                t_match = max(go_when_matched(pair, 120) for pair in (be, rel)) - t0
                for p, _ in (be, rel):
                    p.wait(lambda p=p: len(p.of("sent")) >= 200, 60, "200 sent")
                # reliable repairs come with the writer's heartbeats (Fast DDS: every 3 s): give it 5 periods;
                # a message overwritten in the writer's depth-50 history before it was repaired is gone for good
                end = time.monotonic() + 15.0
                while len(seqs(rel[1])) < 200 and time.monotonic() < end:
                    time.sleep(0.1)
                got_be, got_rel = len(seqs(be[1])), len(seqs(rel[1]))
                lat = latencies_ms(rel[1]) or [float("nan")]
            print(f"{mode:<10} {where:<5} | {t_match:>7.1f} | {got_be / 2:>5.0f}% {got_rel / 2:>6.0f}% | "
                  f"{pct(lat, 50):>10.0f} {pct(lat, 95):>6.0f} {max(lat):>6.0f}", flush=True)


def rate(base: dict[str, str], tmp: Path) -> None:
    heading("rate: every host's link 20 kbit/s each way (tbf, burst 1600 B, queue 2 s) from the start; a pub on b0,",
            "a sub on b1 (8 endpoints each), an idle participant on b2; then a 40 Hz reliable stream (4 kB/s offered)",
            f"{'mode':<10} | {'match s':>7} | {'1 Hz 100 B: p50 ms':>18} {'p95':>6} {'max':>6} | "
            f"{'40 Hz REL msg/s':>15} {'B/s':>6}")
    for mode in _modes("static", "mtu", "radio", "lean", "server"):
        with netns.Testbed(HOSTS) as tb:
            for h in HOSTS:
                tb.set_rate(h, 20)
            env = env_for(tb, base, mode, tmp)
            t0 = time.time()
            Peer.start(tb, "b2", "idle", env, "--endpoints", "8")
            slow = start_pair(tb, env, "reliable", "/slow", "--rate", "1", "--endpoints", "7")
            try:
                t_match = go_when_matched(slow, 180) - t0
            except AssertionError:
                print(f"{mode:<10} | no match in 180 s", flush=True)
                continue
            slow[1].wait(lambda s=slow[1]: len(s.received()) >= 40, 120, "40 messages")
            lat = latencies_ms(slow[1])[-30:]
            fast = start_pair(tb, env, "reliable", "/fast", "--rate", "40", "--depth", "50")
            try:
                go_when_matched(fast, 180)
                fast[1].wait(lambda s=fast[1]: len(s.received()) >= 20, 60, "the fast pair's first messages")
            except AssertionError:
                thr = float("nan")  # the fast pair never matched: discovery could not get through the full link
            else:
                n0, w = len(fast[1].received()), 20.0
                time.sleep(w)
                thr = (len(fast[1].received()) - n0) / w
        print(f"{mode:<10} | {t_match:>7.1f} | {pct(lat, 50):>18.0f} {pct(lat, 95):>6.0f} {max(lat):>6.0f} | "
              f"{thr:>15.1f} {thr * 100:>6.0f}", flush=True)


def partition(base: dict[str, str], tmp: Path) -> None:
    print("\n== partition: b1 (subscriber) cut off, then healed; 5 Hz, 100 B, depth 50 (10 s of history)")
    print(f"{'mode':<10} {'cut s':>5} {'qos':<12} | {'unmatched':>9} {'resume s':>8} | {'sent in cut':>11} "
          f"{'got of them':>11}")
    for mode in _modes("static", "radio"):
        for cut in (5.0, 30.0):
            with netns.Testbed(HOSTS) as tb:
                env = env_for(tb, base, mode, tmp)
                args = ("--rate", "5", "--depth", "50")
                pairs = {q: start_pair(tb, env, q, f"/{q}", *args) for q in ("best_effort", "reliable")}
                for pair in pairs.values():
                    go_when_matched(pair, 120)
                    pair[1].wait(lambda s=pair[1]: len(s.received()) >= 10, 60, "flow")
                t_cut = time.time()
                tb.partition("b1")
                time.sleep(cut)
                t_heal = time.time()
                tb.heal("b1")
                for _, s in pairs.values():
                    s.wait(lambda s=s, t=t_heal: any(e["t"] > t for e in s.received()), 120, "flow after the heal")
                time.sleep(5.0)  # repairs of the reliable backlog: the next heartbeats
                for q, (p, s) in pairs.items():
                    recv = s.received()
                    resume = min(e["t"] for e in recv if e["t"] > t_heal) - t_heal
                    during = {e["seq"] for e in p.of("sent") if t_cut < e["t"] < t_heal}
                    got = during & seqs(s)
                    unmatched = any(e["n"] == 0 and t_cut < e["t"] for e in s.of("matched"))
                    print(f"{mode:<10} {cut:>5.0f} {q:<12} | {str(unmatched):>9} {resume:>8.1f} | {len(during):>11} "
                          f"{len(got):>11}", flush=True)


def late(base: dict[str, str], tmp: Path) -> None:
    print("\n== late joiner: b0 pub and b1 sub matched; a subscriber on b2 starts 10 s later; loss on every boat")
    print(f"{'mode':<10} {'loss':>5} | {'late joiner: first message s':>28}")
    for mode in _modes("static", "radio", "lean", "server"):
        for loss_pct in (0, 20):
            with netns.Testbed(HOSTS) as tb:
                env = env_for(tb, base, mode, tmp)
                for h in BOATS:
                    tb.set_loss(h, loss_pct)
                pair = start_pair(tb, env, "reliable", "/late", "--rate", "2")
                go_when_matched(pair, 120)
                time.sleep(10.0)
                t0 = time.time()
                s2 = Peer.start(tb, "b2", "sub", env, "--topic", "/late")
                t = s2.wait(lambda s2=s2: len(s2.received()) >= 1, 120, "the late joiner's first message") - t0
            print(f"{mode:<10} {loss_pct:>4}% | {t:>28.1f}", flush=True)


def wire(base: dict[str, str], tmp: Path) -> None:
    print("\n== wire: IP bytes one message costs, b0 -> b1 only (static peers: the two), radio profile (announce every")
    print("   15 s, so little background); 50 Hz for 10 s minus 10 s idle; payload = --size bytes of UInt8MultiArray data")
    print(f"{'qos':<12} {'size':>5} | {'b0 out B/msg':>12} {'b1 out B/msg':>12}")
    for q in ("best_effort", "reliable"):
        for size in (20, 100, 600):
            with netns.Testbed(HOSTS) as tb:
                env = netns.dds_env(base, peers=tb.addresses(("b0", "b1")),
                                    profile=netns.radio_profile(tmp / "wire.xml", **RADIO))
                pair = start_pair(tb, env, q, "/w", "--rate", "50", "--size", str(size))
                pair[0].wait(lambda p=pair[0]: p.matched() >= 1, 120, "the writer's match")
                pair[1].wait(lambda s=pair[1]: s.matched() >= 1, 120, "the reader's match")
                time.sleep(5.0)  # discovery's first burst is over
                w = 10.0
                c0 = out_bytes(tb)
                time.sleep(w)
                c1 = out_bytes(tb)
                pair[0].go()
                pair[1].wait(lambda s=pair[1]: len(s.received()) >= 1, 30, "the first message")
                c2, n0 = out_bytes(tb), len(pair[1].received())
                time.sleep(w)
                c3, n = out_bytes(tb), len(pair[1].received()) - n0
            per = {h: ((c3[h][0] - c2[h][0]) - (c1[h][0] - c0[h][0])) / n for h in ("b0", "b1")}
            print(f"{q:<12} {size:>5} | {per['b0']:>12.0f} {per['b1']:>12.0f}", flush=True)


def digest(base: dict[str, str], tmp: Path) -> None:
    """Sizes of a boat's broadcast: today's increments vs a cumulative digest of every visited cell (no network)."""
    import zlib

    import numpy as np

    from asv_sampling.core.comms import encode_visits
    from asv_sampling.core.fields import make_field
    from asv_sampling.core.team import simulate_team

    def runs_bytes(bits: np.ndarray) -> int:  # run lengths of the row-major bitmap, LEB128 varints
        flat = bits.ravel().astype(np.int8)
        runs = np.diff(np.concatenate([[0], np.flatnonzero(np.diff(flat)) + 1, [flat.size]]))
        return 1 + sum((int(r).bit_length() + 6) // 7 or 1 for r in runs)

    print("\n== digest: 3 policy boats from one start, comm_period 10, field gauss_a (seed 1); bytes of the payload")
    print(f"{'map':>7} {'H':>4} | {'increment':>9} | {'visited':>7} {'own path':>8} {'all cells':>9} | "
          f"{'bitmap':>6} {'zlib':>5} {'runs':>5}")
    for side in (64, 128):
        for horizon in (100, 400):
            grid = make_field("gauss_a", (side, side), seed=1)
            r = simulate_team(grid, "policy", 3, horizon, "same", seed=0, comm_period=10)
            union = np.zeros((side, side), bool)
            own = []
            for path in r.paths:
                union[path[:, 0], path[:, 1]] = True
                own.append(list(dict.fromkeys(map(tuple, path.tolist()))))
            own_b = max(len(encode_visits(i, 0, c, position=c[-1])) for i, c in enumerate(own))
            all_b = len(encode_visits(0, 0, list(dict.fromkeys(c for o in own for c in o))))
            bitmap = np.packbits(union).tobytes()
            print(f"{side:>3}x{side:<3} {horizon:>4} | {r.total_bytes / r.total_messages:>9.0f} | {int(union.sum()):>7} "
                  f"{own_b:>8} {all_b:>9} | {len(bitmap):>6} {len(zlib.compress(bitmap, 9)):>5} "
                  f"{runs_bytes(union):>5}", flush=True)


EXPERIMENTS: dict[str, Callable[[dict[str, str], Path], None]] = {
    "overhead": overhead, "loss": loss, "rate": rate, "partition": partition, "late": late, "wire": wire,
    "digest": digest}
NO_NETWORK = ("digest",)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("experiments", nargs="*", metavar="EXPERIMENT", help=", ".join(EXPERIMENTS))
    ap.add_argument("--domain", type=int, default=210, help="ROS domain id of the endpoints (default 210)")
    ap.add_argument("--modes", default=",".join(MODES), help="comma-separated subset of the modes to run")
    a = ap.parse_args()
    SELECTED.clear()
    SELECTED.update(a.modes.split(","))
    if SELECTED - set(MODES):
        ap.error(f"unknown mode(s) {sorted(SELECTED - set(MODES))}; choose from {list(MODES)}")
    unknown = [e for e in a.experiments if e not in EXPERIMENTS]
    if unknown:
        ap.error(f"unknown experiment(s) {unknown}; choose from {list(EXPERIMENTS)}")
    chosen = a.experiments or list(EXPERIMENTS)
    reason = netns.unavailable_reason() if set(chosen) - set(NO_NETWORK) else None
    if reason:
        print(f"bench_netns_dds: {reason}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="bench_netns_") as d:
        tmp = Path(d)
        base = ros_env(domain_id=a.domain, log_dir=tmp / "ros_log", localhost_only=False)
        for name in chosen:
            t0 = time.monotonic()
            EXPERIMENTS[name](base, tmp)
            print(f"({name}: {time.monotonic() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
