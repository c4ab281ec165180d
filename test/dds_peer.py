"""A DDS endpoint for the network-namespace experiments: run in a testbed host, it reports what it does as JSON lines.

Why a program of its own: each testbed host is a separate process tree (``ip netns exec``), so the publisher and
the subscriber of an experiment are child processes; they tell the test what happened (matches, every message
sent and received with its wall-clock times: the namespaces share one clock, so ``t - sent`` is the one-way
latency) on stdout, and :class:`Peer` collects those lines on the test's side.

Roles (``python test/dds_peer.py ROLE [options]``):

- ``pub``: after ``--wait-subs`` matched subscriptions, publishes ``--count`` messages (0: until stopped) of
  ``--size`` bytes on ``--topic`` at ``--rate`` Hz (std_msgs/UInt8MultiArray, what the visit broadcasts are);
  the payload starts with the sequence number and the send time. With ``--wait-go`` it also waits for a line
  ``go`` on stdin (:meth:`Peer.go`): the test says when the *subscriber* has matched too (a best-effort reader
  drops what comes from a writer it has not discovered yet, so a writer-side match alone loses the first ones).
- ``sub``: subscribes ``--topic`` and reports every message.
- ``idle``: only the endpoints (``--endpoints``), no traffic: what a participant costs the link by itself.

Every role also makes ``--endpoints`` extra endpoints (half publishers, half subscriptions on topics of their own)
so a participant can look like a boat's node; ``--param-services`` keeps rclpy's parameter services (12 more
endpoints per node, as every project node has). Events: ``{"ev": "ready"}``, ``{"ev": "matched", "n": N}``
(DDS matches of the main endpoint, from the matched-event callback), ``{"ev": "sent", "seq": i, "t": ...}``,
``{"ev": "recv", "seq": i, "sent": ..., "t": ...}``, ``{"ev": "done", "sent": N}``.
"""

from __future__ import annotations

import argparse
import json
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

HEADER = struct.Struct("<Qd")  # sequence number, send time (time.time())
SCRIPT = Path(__file__).resolve()


# --- the test's side ----------------------------------------------------------------------------------------
class Peer:
    """A dds_peer child (started by :meth:`start` in a testbed host) and the events it has printed so far."""

    def __init__(self, proc: subprocess.Popen, name: str) -> None:
        self.proc, self.name = proc, name
        self.events: list[dict[str, Any]] = []
        self.lines: list[str] = []  # anything that was not an event (logs, tracebacks), for failure messages
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    @classmethod
    def start(cls, testbed: Any, host: str, role: str, env: Mapping[str, str], *args: str) -> Peer:
        proc = testbed.popen(host, [sys.executable, str(SCRIPT), role, "--name", f"{role}_{host}", *args], env,
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             bufsize=1)
        return cls(proc, f"{role}@{host}")

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                ev = json.loads(line)
            except ValueError:
                ev = None
            with self.lock:
                if isinstance(ev, dict) and "ev" in ev:
                    self.events.append(ev)
                else:
                    self.lines.append(line.rstrip())

    def go(self) -> None:
        """Let a ``pub --wait-go`` start publishing (e.g. once its subscriber has matched too)."""
        assert self.proc.stdin is not None
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()

    def of(self, kind: str) -> list[dict[str, Any]]:
        with self.lock:
            return [e for e in self.events if e["ev"] == kind]

    def matched(self) -> int:
        """Current DDS matches of the main endpoint (0 before any)."""
        m = self.of("matched")
        return m[-1]["n"] if m else 0

    def received(self) -> list[dict[str, Any]]:
        return self.of("recv")

    def wait(self, cond: Callable[[], bool], timeout: float, what: str) -> float:
        """Wait (bounded) until ``cond()``; returns the wall time it became true. Fails with the child's output."""
        end = time.monotonic() + timeout
        while not cond():
            if self.proc.poll() is not None and not cond():
                raise AssertionError(f"{self.name} exited ({self.proc.returncode}) before {what}:\n{self.tail()}")
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what} ({self.name}):\n{self.tail()}")
            time.sleep(0.02)
        return time.time()

    def tail(self, n: int = 20) -> str:
        with self.lock:
            return "\n".join(self.lines[-n:])


def start_pair(testbed: Any, env: Mapping[str, str], reliability: str, topic: str, *args: str,
               pub: str = "b0", sub: str = "b1") -> tuple[Peer, Peer]:
    """A publisher on host ``pub`` and a subscriber on ``sub`` (``args``: options of both); the publisher waits for
    :func:`go_when_matched`."""
    s = Peer.start(testbed, sub, "sub", env, "--topic", topic, "--reliability", reliability, *args)
    p = Peer.start(testbed, pub, "pub", env, "--topic", topic, "--reliability", reliability, "--wait-go", *args)
    return p, s


def go_when_matched(pair: tuple[Peer, Peer], timeout: float = 60.0) -> float:
    """Wait until both ends have matched, then let the publisher go; returns when the reader matched (wall time).

    Why both: a best-effort reader drops what comes from a writer it has not discovered yet, and under loss the
    reader may learn of the writer seconds after the writer learnt of it."""
    p, s = pair
    p.wait(lambda: p.matched() >= 1, timeout, "the writer's match")
    t = s.wait(lambda: s.matched() >= 1, timeout, "the reader's match")
    p.go()
    return t


def seqs(sub: Peer) -> set[int]:
    """The sequence numbers a subscriber got."""
    return {e["seq"] for e in sub.received()}


def latencies_ms(sub: Peer) -> list[float]:
    """One-way latency of every message a subscriber got, in order of arrival (ms)."""
    return [1000.0 * (e["t"] - e["sent"]) for e in sub.received()]


# --- the child -------------------------------------------------------------------------------------------------
def _emit(**ev: Any) -> None:
    sys.stdout.write(json.dumps(ev) + "\n")
    sys.stdout.flush()


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="dds_peer", description=__doc__.splitlines()[0])
    ap.add_argument("role", choices=("pub", "sub", "idle"))
    ap.add_argument("--name", default="dds_peer")
    ap.add_argument("--topic", default="/fleet/visits")
    ap.add_argument("--reliability", choices=("reliable", "best_effort"), default="reliable")
    ap.add_argument("--depth", type=int, default=10)
    ap.add_argument("--rate", type=float, default=10.0, help="messages per second (pub)")
    ap.add_argument("--count", type=int, default=0, help="messages to publish, 0 = until stopped (pub)")
    ap.add_argument("--size", type=int, default=100, help="payload bytes (pub, >= 16)")
    ap.add_argument("--wait-subs", type=int, default=1, help="matched subscriptions before publishing (pub)")
    ap.add_argument("--wait-go", action="store_true", help="also wait for a line 'go' on stdin (pub)")
    ap.add_argument("--endpoints", type=int, default=0, help="extra endpoints, half publishers, half subscriptions")
    ap.add_argument("--param-services", action="store_true", help="keep rclpy's parameter services")
    ap.add_argument("--duration", type=float, default=0.0, help="exit after this many seconds (0 = until stopped)")
    return ap.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    a = _parse(sys.argv[1:] if argv is None else argv)
    import rclpy
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt8MultiArray

    rclpy.init()
    node = rclpy.create_node(a.name, start_parameter_services=a.param_services)
    qos = QoSProfile(depth=a.depth, reliability=ReliabilityPolicy.RELIABLE if a.reliability == "reliable"
                     else ReliabilityPolicy.BEST_EFFORT)
    for i in range(a.endpoints):
        topic = f"/{a.name}/extra{i}"
        if i % 2 == 0:
            node.create_publisher(UInt8MultiArray, topic, 10)
        else:
            node.create_subscription(UInt8MultiArray, topic, lambda _m: None, 10)

    def on_match(info: Any) -> None:
        _emit(ev="matched", n=int(info.current_count), t=time.time())

    state = {"seq": 0, "matched_once": False}
    go = threading.Event()
    if a.wait_go:
        threading.Thread(target=lambda: go.set() if sys.stdin.readline().strip() == "go" else None,
                         daemon=True).start()
    else:
        go.set()
    if a.role == "pub":
        pub = node.create_publisher(UInt8MultiArray, a.topic, qos,
                                    event_callbacks=PublisherEventCallbacks(matched=on_match))
        pad = b"\0" * max(0, a.size - HEADER.size)

        def tick() -> None:
            if not state["matched_once"]:
                if pub.get_subscription_count() < a.wait_subs or not go.is_set():
                    return
                state["matched_once"] = True
            if a.count and state["seq"] >= a.count:
                return
            now = time.time()
            pub.publish(UInt8MultiArray(data=HEADER.pack(state["seq"], now) + pad))
            _emit(ev="sent", seq=state["seq"], t=now)
            state["seq"] += 1

        node.create_timer(1.0 / a.rate, tick)
    elif a.role == "sub":
        def on_msg(msg: Any) -> None:
            seq, sent = HEADER.unpack_from(bytes(msg.data[:HEADER.size]))
            _emit(ev="recv", seq=seq, sent=sent, t=time.time())

        node.create_subscription(UInt8MultiArray, a.topic, on_msg, qos,
                                 event_callbacks=SubscriptionEventCallbacks(matched=on_match))
    _emit(ev="ready", t=time.time())
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    end = time.monotonic() + a.duration if a.duration > 0 else None
    try:
        while rclpy.ok() and (end is None or time.monotonic() < end):
            ex.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        _emit(ev="done", sent=state["seq"])
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
