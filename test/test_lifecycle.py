"""ManagedNode (nodes/lifecycle.py) and /diagnostics, driven from another process over the lifecycle_msgs services.

A probe node in its own process loads a file on configure (refusing a bad one with its reason, staying
unconfigured), publishes a counter while active, holds while inactive and releases on cleanup; this test process
drives ``change_state`` / ``get_state`` over real DDS and reads /diagnostics.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from rosharness import LifecycleDriver, diag_values

PROBE = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from asv_sampling.nodes.diagnostics import Health
    from asv_sampling.nodes.lifecycle import ManagedNode
    from asv_sampling.nodes.params import ParamSpec, node_main
    from std_msgs.msg import Int32

    SPECS = (ParamSpec("path", "", "a file holding an integer"),)

    class Probe(ManagedNode):
        def __init__(self):
            super().__init__("lc_probe", SPECS)
            self.value = None
            self.timer = None
            self.pub = self.create_publisher(Int32, "lc_probe/count", 10)
            self.autostart()

        def load(self):
            text = Path(self.params["path"]).read_text()
            try:
                self.value = int(text)
            except ValueError:
                raise ValueError(f"{self.params['path']}: not an integer: {text.strip()!r}") from None

        def start(self):
            self.timer = self.create_timer(0.05, self.tick)

        def tick(self):
            self.value += 1
            self.pub.publish(Int32(data=self.value))

        def hold(self):
            self.destroy_timer(self.timer)
            self.timer = None

        def release(self):
            self.value = None

        def health(self):
            return Health("ok", "counting" if self.timer else "holding", {"value": self.value})

    sys.exit(node_main(None, "lc_probe", "probe", SPECS, Probe))
    """
)


class Driver(LifecycleDriver):
    """The generic lifecycle driver plus the probe's counter and its ``path`` parameter."""

    def __init__(self, env: dict, monkeypatch, target: str = "/lc_probe") -> None:
        from rcl_interfaces.srv import SetParameters
        from std_msgs.msg import Int32

        super().__init__(env, monkeypatch, target)
        self.setp = self.node.create_client(SetParameters, f"{target}/set_parameters")
        self.counts: list[int] = []
        self.node.create_subscription(Int32, "/lc_probe/count", lambda m: self.counts.append(m.data), 10)

    def set_path(self, path: Path) -> None:
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        p = Parameter(name="path", value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(path)))
        assert self.call(self.setp, SetParameters.Request(parameters=[p])).results[0].successful


@pytest.mark.timeout(120)
def test_lifecycle_transitions_over_services_and_diagnostics(ros_env, tmp_path, monkeypatch) -> None:
    from diagnostic_msgs.msg import DiagnosticStatus

    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    bad, good = tmp_path / "bad.txt", tmp_path / "good.txt"
    bad.write_text("eleven\n")
    good.write_text("100\n")
    log = open(tmp_path / "probe.log", "w")  # noqa: SIM115 - the child owns it
    proc = subprocess.Popen([sys.executable, str(script), "--ros-args", "-p", "autostart:=false",
                             "-p", f"path:={bad}"], env=ros_env, stdout=log, stderr=subprocess.STDOUT)
    log.close()
    d = Driver(ros_env, monkeypatch)
    try:
        assert d.state() == "unconfigured"
        s = d.diag("unconfigured")
        assert s.level == DiagnosticStatus.WARN and s.hardware_id == "fleet"
        # a bad file: configure refused with the reason, the node stays unconfigured and alive
        assert not d.transition("configure")
        assert d.state() == "unconfigured" and proc.poll() is None
        s = d.diag("unconfigured")
        assert s.level == DiagnosticStatus.ERROR and "not an integer: 'eleven'" in s.message
        d.set_path(good)
        assert d.transition("configure") and d.state() == "inactive"
        assert d.transition("activate") and d.state() == "active"
        d.until(lambda: len(d.counts) >= 3, "the counter while active")
        assert d.counts[0] == 101
        s = d.diag("active")
        assert s.level == DiagnosticStatus.OK and s.message == "active: counting" and int(diag_values(s)["value"]) > 100
        assert d.transition("deactivate") and d.state() == "inactive"
        s = d.diag("inactive")  # a whole diagnostics period later: the counter held meanwhile
        held = list(d.counts)
        d.diag("inactive")
        assert d.counts == held and s.message == "inactive: holding"
        assert d.transition("activate")  # resumes from the held value
        n = len(d.counts)
        d.until(lambda: len(d.counts) > n, "the counter after resume")
        assert d.counts[n] == held[-1] + 1
        assert d.transition("deactivate") and d.transition("cleanup") and d.state() == "unconfigured"
        assert diag_values(d.diag("unconfigured")).get("value") is None  # released: no values while unconfigured
    finally:
        d.close()
        proc.send_signal(2)
        code = proc.wait(30)
    assert code == 0, (tmp_path / "probe.log").read_text()


@pytest.mark.timeout(60)
def test_autostart_with_a_bad_file_exits_2_with_the_reason_once(ros_env, tmp_path) -> None:
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    bad = tmp_path / "bad.txt"
    bad.write_text("x")
    r = subprocess.run([sys.executable, str(script), "--ros-args", "-p", f"path:={bad}"], env=ros_env,
                       capture_output=True, text=True, timeout=45)
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"lc_probe: error: configure refused: {bad}: not an integer: 'x'" in r.stderr
    assert r.stderr.count("lc_probe: error:") == 1


@pytest.mark.timeout(90)
def test_comms_emulator_diagnostics_say_who_is_heard(ros_env, tmp_path, monkeypatch) -> None:
    """/diagnostics of a real node: the emulator warns about a rostered boat it does not hear, until it does."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import PoseStamped

    log = open(tmp_path / "emu.log", "w")  # noqa: SIM115 - the child owns it
    proc = subprocess.Popen([sys.executable, "-m", "asv_sampling.nodes.comms_emulator", "--ros-args",
                             "-p", "roster:=[boat0, boat1]"], env=ros_env, stdout=log, stderr=subprocess.STDOUT)
    log.close()
    d = Driver(ros_env, monkeypatch)
    seen: list = []
    d.node.create_subscription(DiagnosticArray, "/diagnostics",
                               lambda m: seen.extend(s for s in m.status if s.name == "/comms_emulator"), 10)
    pose_pub = d.node.create_publisher(PoseStamped, "/boat0/pose", 10)
    try:
        d.until(lambda: bool(seen), "the emulator's /diagnostics")
        s = seen[-1]
        assert s.level == DiagnosticStatus.WARN and "not hearing boat0, boat1" in s.message
        assert s.hardware_id == "fleet" and diag_values(s)["sent_messages"] == "0" and diag_values(s)["alive"] == "none"

        def heard_boat0() -> bool:
            msg = PoseStamped()
            msg.header.frame_id = "map"
            msg.header.stamp = d.node.get_clock().now().to_msg()
            pose_pub.publish(msg)
            return bool(seen) and diag_values(seen[-1])["alive"] == "boat0"

        d.until(heard_boat0, "boat0 heard in /diagnostics")
        assert seen[-1].level == DiagnosticStatus.WARN and seen[-1].message == "relaying; not hearing boat1"
    finally:
        d.close()
        proc.send_signal(2)
        code = proc.wait(30)
    assert code == 0, (tmp_path / "emu.log").read_text()


@pytest.mark.timeout(120)
def test_sim_clock_deactivate_holds_the_fleets_time_and_activate_resumes_it(ros_env, tmp_path, monkeypatch) -> None:
    """The real sim_clock as a lifecycle node: nothing on /clock until activated; deactivate freezes mission time
    (every sim-time node holds), activate continues from the held time, never backwards."""
    from rosgraph_msgs.msg import Clock

    log = open(tmp_path / "clock.log", "w")  # noqa: SIM115 - the child owns it
    proc = subprocess.Popen([sys.executable, "-m", "asv_sampling.nodes.sim_clock", "--ros-args",
                             "-p", "autostart:=false", "-p", "time_scale:=5.0"],
                            env=ros_env, stdout=log, stderr=subprocess.STDOUT)
    log.close()
    d = Driver(ros_env, monkeypatch, "/sim_clock")
    ticks: list[float] = []
    d.node.create_subscription(Clock, "/clock", lambda m: ticks.append(m.clock.sec + 1e-9 * m.clock.nanosec), 10)
    try:
        assert d.state() == "unconfigured"
        assert d.transition("configure") and d.state() == "inactive"
        d.diag("inactive")
        assert ticks == []  # configured, not active: no time yet
        assert d.transition("activate")
        d.until(lambda: bool(ticks) and ticks[-1] > 1.0, "simulated time running")
        assert d.transition("deactivate") and d.state() == "inactive"
        s = d.diag("inactive")
        held = float(diag_values(s)["time_s"])
        n = len(ticks)
        d.diag("inactive")  # a whole diagnostics period later
        assert len(ticks) <= n + 1 and float(diag_values(d.diag("inactive"))["time_s"]) == held
        assert d.transition("activate")
        d.until(lambda: len(ticks) > n + 3, "time again after activate")
        resumed = ticks[n + 1:]
        assert min(resumed) >= held - 1e-6 and all(b >= a for a, b in zip(resumed, resumed[1:], strict=False))
        assert min(resumed) < held + 2.0  # continues from the held time (5 x wall, not the time it was held)
        s = d.diag("active")
        assert s.message == "active: running" and diag_values(s)["time_scale"] == "5"
    finally:
        d.close()
        proc.send_signal(2)
        code = proc.wait(30)
    assert code == 0, (tmp_path / "clock.log").read_text()
