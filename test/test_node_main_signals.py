"""node_main and the nodes' start-up guard: a SIGINT at any moment of a node's start-up ends it cleanly (exit 0,
no traceback), including mid-construction when rclpy has already shut the context down under the constructor."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

# The child sends itself SIGINT from inside the node's constructor, then makes the rcl call that fails on the dead
# context (what a Ctrl-C during a slow start-up does), so the test is deterministic.
CHILD = textwrap.dedent(
    """
    import os, signal, sys, time
    if sys.argv[1] == "ignored":
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # inherited by a background job: no KeyboardInterrupt at all
    from asv_sampling.nodes.params import ParamSpec, node_main

    def factory():
        from rclpy.node import Node
        node = Node("sigint_probe")
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.3)  # rclpy's handler shuts the context down meanwhile
        node.create_timer(0.1, lambda: None)  # RCLError: the given context is not valid
        node.create_publisher(__import__("std_msgs.msg").msg.String, "x", 1)
        return node

    sys.exit(node_main(None, "sigint_probe", "probe", (ParamSpec("a", 1, "a"),), factory))
    """
)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("sigint", ["ignored", "default"])
def test_sigint_during_construction_exits_cleanly(ros_env, tmp_path: Path, sigint: str) -> None:
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    r = subprocess.run([sys.executable, str(script), sigint], env=ros_env, capture_output=True, text=True,
                       timeout=45)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and "RCLError" not in r.stderr, r.stderr


@pytest.mark.timeout(60)
def test_real_error_while_context_alive_still_raises(ros_env, tmp_path: Path) -> None:
    """Only a dead context turns an exception into a clean exit: a bug in a running node keeps its traceback."""
    script = tmp_path / "bug.py"
    script.write_text(textwrap.dedent(
        """
        import sys
        from asv_sampling.nodes.params import node_main

        def factory():
            from rclpy.node import Node
            Node("bug_probe")
            raise RuntimeError("constructor bug")

        sys.exit(node_main(None, "bug_probe", "probe", (), factory))
        """
    ))
    r = subprocess.run([sys.executable, str(script)], env=ros_env, capture_output=True, text=True, timeout=45)
    assert r.returncode == 1 and "RuntimeError: constructor bug" in r.stderr, r.stdout + r.stderr


@pytest.mark.timeout(60)
@pytest.mark.parametrize("argv0", ["-m", "/opt/ws/install/asv_sampling/lib/asv_sampling/planner"])
def test_sigint_while_a_node_module_imports_exits_quietly(ros_env, argv0: str) -> None:
    """``python -m asv_sampling.nodes.X`` sets sys.argv[0] to '-m' while it imports the package, a console script
    (``ros2 run``) to its own path: SIGINT then exits 0 without a traceback (the real start spends ~1 s in imports
    before node_main)."""
    code = textwrap.dedent(
        f"""
        import os, signal, sys, time
        # a foreground start: SIGINT as Python sets it up (a suite run from a background job inherits it ignored)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        sys.argv[0] = {argv0!r}  # what the interpreter shows while the node's module is being imported
        import asv_sampling.nodes
        assert signal.getsignal(signal.SIGINT) is asv_sampling.nodes.quiet_sigint
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(2)
        print("not reached")
        """
    )
    r = subprocess.run([sys.executable, "-c", code], env=ros_env, capture_output=True, text=True, timeout=45)
    assert r.returncode == 0 and "not reached" not in r.stdout and "Traceback" not in r.stderr, r.stdout + r.stderr


def test_plain_import_leaves_sigint_alone() -> None:
    import asv_sampling.nodes as nodes

    assert signal.getsignal(signal.SIGINT) is not nodes.quiet_sigint


DOUBLE = textwrap.dedent(
    """
    import sys, time
    from asv_sampling.nodes.params import node_main

    JUNK = [{"i": [i]} for i in range(200000)]  # some garbage: interpreter finalization takes a while, as a node's

    def factory():
        from rclpy.node import Node

        class Probe(Node):
            def __init__(self):
                super().__init__("double_sigint_probe")
                self.create_timer(0.05, self.tick)
                self.told = False

            def tick(self):
                if not self.told:
                    self.told = True
                    print("ready", flush=True)

            def close(self):
                time.sleep(0.15)  # a node's own clean-up (final status, journal) takes time too

        return Probe()

    sys.exit(node_main(None, "double_sigint_probe", "probe", (), factory))
    """
)
GAPS = (0.0, 0.002, 0.01, 0.03, 0.06, 0.1, 0.15, 0.22, 0.3, 0.45, 0.6, 0.9, 1.3)


@pytest.mark.timeout(120)
def test_a_second_sigint_at_any_moment_of_the_clean_up_still_exits_0(ros_env, tmp_path: Path) -> None:
    """Terminal Ctrl-C under ``ros2 launch``: the process group gets SIGINT and launch forwards another; whatever
    the gap between the two (during the spin's end, close(), rclpy shutdown or interpreter finalization), exit 0."""
    import time

    script = tmp_path / "double.py"
    script.write_text(DOUBLE)
    procs = [subprocess.Popen([sys.executable, str(script)], env=ros_env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in GAPS]
    try:
        for p in procs:
            assert p.stdout.readline().strip() == "ready", p.stderr.read()
        for p, gap in zip(procs, GAPS, strict=True):
            p.send_signal(signal.SIGINT)
            time.sleep(gap)  # the gap under test, not a wait for a condition
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {gap: p.wait(60) for p, gap in zip(procs, GAPS, strict=True)}
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    assert all(c == 0 for c in codes.values()), {gap: c for gap, c in codes.items() if c != 0}
    for p in procs:
        err = p.stderr.read()
        assert "Traceback" not in err, err
