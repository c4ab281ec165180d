"""Test-side ROS helpers shared by the node tests (imported as ``rosharness``: pytest puts test/ on sys.path).

Why one module: every node test needs the same in-process probe (its own rclpy Context on the test's domain, a
node, an executor, spin-until-condition with a bounded timeout, service calls) and the same check that a shipped
``config/*.yaml`` equals the code's declared defaults; written once they cannot drift apart.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rclpy

PROBE_ENV = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR", "HOME")
DOMAIN_SPAN = 40  # ids per suite, [base, base + 40): the layout is documented on conftest's ros_domain_id
MAX_DOMAIN_ID = 232  # Fast DDS: larger ids give invalid UDP ports


def domain_base() -> int:
    """ASV_TEST_DOMAIN_BASE (default 40), checked so the whole span stays a valid domain range."""
    raw = os.environ.get("ASV_TEST_DOMAIN_BASE", "40")
    try:
        base = int(raw)
    except ValueError:
        raise ValueError(f"ASV_TEST_DOMAIN_BASE must be an integer, got {raw!r}") from None
    if not 0 <= base <= MAX_DOMAIN_ID - DOMAIN_SPAN + 1:
        raise ValueError(f"ASV_TEST_DOMAIN_BASE={base}: must be 0..{MAX_DOMAIN_ID - DOMAIN_SPAN + 1} so that "
                         f"base + {DOMAIN_SPAN - 1} is a valid ROS domain id (<= {MAX_DOMAIN_ID})")
    return base


def private_domain_id() -> int:
    """The suite's id for in-process contexts that make no graph traffic (never a worker's block)."""
    return domain_base() + DOMAIN_SPAN - 1


def worker_block(worker: str, n_workers: int) -> range:
    """The ids of xdist worker ``worker`` ('gwK')'s block out of ``n_workers`` (conftest's ros_domain_id)."""
    k = int(worker.lstrip("gw") or "0")
    block = (DOMAIN_SPAN - 1) // max(1, n_workers)
    if block < 1 or not 0 <= k < max(1, n_workers):
        raise ValueError(f"{n_workers} xdist workers do not fit {DOMAIN_SPAN - 1} domain ids (worker {worker})")
    return range(domain_base() + k * block, domain_base() + (k + 1) * block)


def worker_domain_id(test_id: str, worker: str, n_workers: int) -> int:
    """The test's preferred id in the block of xdist worker ``worker`` out of ``n_workers``."""
    ids = worker_block(worker, n_workers)
    return ids[hashlib.sha1(test_id.encode()).digest()[0] % len(ids)]


LEASE_DIR = Path(tempfile.gettempdir()) / "asv_sampling_ros_domains"


class DomainLease:
    """A ROS domain id held for one test, machine-wide, by an exclusive lock on ``LEASE_DIR/<id>.lock``.

    Why: the layout keeps one suite's tests apart, but two suites on one machine with the same
    ASV_TEST_DOMAIN_BASE (two checkouts, a helper who did not set it) run the same test ids on the same domains.
    test_mavlink_bridge's lifecycle test and test_mavlink_fleet's mission hash to the same id in every layout
    (n = 1..4 workers), both run a /boat0/mavlink_bridge, and both failed in one loaded run: the lifecycle test
    read 'active' (another bridge, autostart true) under autostart:=false, and a fleet bridge that takes the
    other test's latched /scoremap and waypoint never finishes its mission. So a test
    takes its preferred id only when no other process on this machine holds it, else the next free id of its
    block (``ids``), waiting while every one is held. The lock dies with the holder, so a killed test frees its
    id; children never inherit it (the descriptor is not inheritable)."""

    def __init__(self, preferred: int, ids: Sequence[int], timeout: float = 300.0) -> None:
        LEASE_DIR.mkdir(parents=True, exist_ok=True)
        ids = list(ids)
        at = ids.index(preferred) if preferred in ids else 0
        order = [preferred] + [i for i in ids[at:] + ids[:at] if i != preferred]  # then the ids after it
        end = time.monotonic() + timeout
        while True:
            for domain in order:
                fd = os.open(LEASE_DIR / f"{domain}.lock", os.O_RDWR | os.O_CREAT, 0o666)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    os.close(fd)
                    continue
                self.domain_id, self._fd = domain, fd
                return
            if time.monotonic() > end:
                raise TimeoutError(f"every ROS domain id of {list(order)} held by other tests on this machine "
                                   f"for {timeout:g} s (locks in {LEASE_DIR})")
            time.sleep(0.2)  # a lock file cannot be waited on for 'any of these'; held ones free within a test

    def release(self) -> None:
        os.close(self._fd)  # closing drops the lock


class Probe:
    """A node in this process on the test's isolated domain (``env`` from the ``ros_env`` fixture), spun by hand."""

    def __init__(self, monkeypatch: Any, env: dict[str, str], name: str) -> None:
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        for k in PROBE_ENV:
            monkeypatch.setenv(k, env[k])
        self.ctx = Context()
        rclpy.init(args=[], context=self.ctx)
        self.node = Node(name, context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def timeout_detail(self) -> str:
        """Extra text for a timeout message (a subclass may add the state it has seen)."""
        return ""

    def spin_until(self, cond: Callable[[], bool], timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}{self.timeout_detail()}")
            self.ex.spin_once(timeout_sec=0.05)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)

    def call(self, client: Any, request: Any, what: str = "a service reply", timeout: float = 10.0) -> Any:
        """Call a service and spin until its reply (bounded)."""
        fut = client.call_async(request)
        self.spin_until(fut.done, timeout, what)
        return fut.result()

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


class ThreadedProbe:
    """A node in this process on ``domain_id`` spun on its own thread, for harnesses whose callbacks must keep
    running (publishing a boat's pose, answering waypoints) while the test thread waits.

    A subclass creates its publishers and subscriptions after ``super().__init__`` and then calls
    :meth:`start_spinning`; callbacks take ``self.lock`` around shared state, as :meth:`wait` does.
    """

    def __init__(self, domain_id: int, name: str) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.lock = threading.Lock()

    def start_spinning(self) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def timeout_detail(self) -> str:
        """Extra text for a timeout message (a subclass may add the state it has seen)."""
        return ""

    def wait(self, pred: Callable[[], bool], timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if pred():
                    return
            time.sleep(0.01)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}{self.timeout_detail()}")

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.ctx.try_shutdown()
        self.thread.join(timeout=2.0)


class LifecycleDriver:
    """A node in this process that drives another process's lifecycle node over the lifecycle_msgs services
    (``<target>/change_state``, ``<target>/get_state``) and collects its /diagnostics status, spun by hand."""

    TRANSITIONS = ("configure", "activate", "deactivate", "cleanup")

    def __init__(self, env: dict[str, str], monkeypatch: Any, target: str) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from lifecycle_msgs.srv import ChangeState, GetState
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        for k in PROBE_ENV:
            monkeypatch.setenv(k, env[k])
        self.ctx = Context()
        rclpy.init(args=[], context=self.ctx)
        self.node = Node("lc_driver", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.change = self.node.create_client(ChangeState, f"{target}/change_state")
        self.get = self.node.create_client(GetState, f"{target}/get_state")
        self.diags: list = []  # (publisher's wall time in ns, DiagnosticStatus) of the target
        self.node.create_subscription(DiagnosticArray, "/diagnostics",
                                      lambda m, info: self._on_diag(m, info, target), 10)

    def _on_diag(self, msg: Any, info: Any, target: str) -> None:
        self.diags.extend((info["source_timestamp"], s) for s in msg.status if s.name == target)

    def until(self, cond: Callable[[], bool], what: str, timeout: float = 60.0) -> None:
        end = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < end, f"timed out waiting for {what}"
            self.ex.spin_once(timeout_sec=0.05)

    def call(self, client: Any, request: Any) -> Any:
        self.until(lambda: client.service_is_ready(), f"service {client.srv_name}")
        fut = client.call_async(request)
        self.until(fut.done, f"reply of {client.srv_name}")
        return fut.result()

    def transition(self, label: str) -> bool:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        ids = dict(zip(self.TRANSITIONS, (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE,
                                          Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_CLEANUP),
                       strict=True))
        return bool(self.call(self.change, ChangeState.Request(transition=Transition(id=ids[label]))).success)

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState

        return self.call(self.get, GetState.Request()).current_state.label

    def diag(self, lifecycle: str, where: Callable[[dict[str, str]], bool] = lambda _v: True,
             timeout: float = 60.0) -> Any:
        """The first /diagnostics status of the target published after this call whose lifecycle value is
        ``lifecycle`` (and ``where`` holds on its values). By the publisher's send time: statuses that queued up
        while another executor was spun are older."""
        t0 = time.time_ns()

        def hits() -> list:
            return [s for t, s in self.diags if t >= t0 and diag_values(s).get("lifecycle") == lifecycle
                    and where(diag_values(s))]

        self.diags.clear()
        self.until(lambda: bool(hits()), f"/diagnostics saying {lifecycle}", timeout)
        return hits()[0]

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def call_idempotent(ex: Any, client: Any, request: Any, end: float, what: str,
                    going_on: Callable[[], bool] = lambda: True) -> Any:
    """Call a service whose request may be repeated; the future of the answer, or None if ``going_on`` turned
    false first. Why ask again (every 5 s until the monotonic deadline ``end``): a ready service may still drop
    the first answer, when the server's response writer matches our reader after the request went out (a DDS
    discovery race seen under load)."""
    fut = None
    while (fut is None or not fut.done()) and going_on():
        assert time.monotonic() < end, f"no reply from {what}"
        if fut is not None:
            client.remove_pending_request(fut)
        fut = client.call_async(request)
        ask_end = min(time.monotonic() + 5.0, end)
        while not fut.done() and time.monotonic() < ask_end:
            ex.spin_once(timeout_sec=0.1)
    return fut if fut is not None and fut.done() else None


def diag_values(status: Any) -> dict[str, str]:
    """A DiagnosticStatus's key/value pairs as a dict."""
    return {kv.key: kv.value for kv in status.values}


def start_node(env: dict[str, str], log: Path, module: str, *params: str, ns: str = "") -> subprocess.Popen:
    """``python -m <module>`` as its own process with ``-p NAME:=VALUE`` params, in namespace ``ns``; output to ``log``."""
    from asv_sampling.procs import spawn_module

    args = ["--ros-args", "-r", f"__ns:={ns}"] if ns else ["--ros-args"]
    for p in params:
        args += ["-p", p]
    out = open(log, "w")  # noqa: SIM115 - the child owns it
    return spawn_module(module, args, env=env, stdout=out, stderr=subprocess.STDOUT)


def map_pose(x: float, y: float) -> Any:
    """A PoseStamped in ``map`` at (x, y), yaw 0."""
    from asv_sampling.nodes.conversions import pose_stamped

    return pose_stamped(x, y)


def check_shipped_params(
    tmp_path: Path,
    config_file: str,
    node_key: str,
    specs: Sequence[Any],
    node_name: str,
    changed: tuple[str, Any],
    namespace: str | None = None,
) -> None:
    """``config/<config_file>`` under ``node_key`` equals the specs' defaults (less the per-boat ones), and a changed
    value reaches a node.

    The node is made in a private context (no graph traffic: :func:`private_domain_id`, ROS_LOG_DIR set by the
    caller).
    """
    import yaml

    from asv_sampling.nodes.params import PER_BOAT, declare_specs
    from asv_sampling.paths import share_path

    doc = yaml.safe_load(share_path("config", config_file).read_text())
    # per-boat values (boat_index) are never in a shared file: they are passed last, per boat
    assert doc[node_key]["ros__parameters"] == {s.name: s.default for s in specs if s.name not in PER_BOAT}
    key, value = changed
    doc[node_key]["ros__parameters"][key] = value
    path = tmp_path / f"changed_{config_file}"
    path.write_text(yaml.safe_dump(doc))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=["x", "--ros-args", "--params-file", str(path)], domain_id=private_domain_id())
    try:
        kwargs = {"namespace": namespace} if namespace else {}
        node = rclpy.create_node(node_name, context=ctx, **kwargs)
        assert declare_specs(node, specs)[key] == value
        node.destroy_node()
    finally:
        ctx.try_shutdown()
