"""MAVLink client against the Rover-like simulator over real loopback sockets (no ROS).

Timing: the tests meet the vehicle's boot phases by holding them (``BoatSim.boot_until``) instead of racing
them in wall time, and give the GCS failsafe seconds of wall-clock slack, so a loaded machine slows them down
without failing them. Timeouts below are bounds on waiting for an event, never windows.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time

import pytest

from asv_sampling.core.geodesy import enu_to_geodetic, geodetic_to_enu
from asv_sampling.mavlink.boat_sim import MODE_GUIDED, MODE_HOLD, BoatSimConfig, BoatSimServer
from asv_sampling.mavlink.client import (
    POSITION_TYPE_MASK,
    ArmingRefused,
    ConnectionFailed,
    ConnectionStringError,
    MavlinkClient,
    ModeChangeRefused,
    SigningError,
    TargetRejected,
    load_signing_key,
    mavlink,
    parse_connection,
)

LAT0, LON0 = 43.7, 7.42


def fast_cfg(**kw) -> BoatSimConfig:
    """Fast boot at speedup 10; FS_GCS_TIMEOUT 5 s of *wall* time, so a starved test thread cannot trip it."""
    base = dict(lat=LAT0, lon=LON0, speedup=10.0, init_s=1.0, mode_change_s=2.0, gps_fix_s=4.0, ready_s=6.0,
                cruise_speed=3.0)
    base.update(kw)
    base.setdefault("fs_gcs_timeout", 5.0 * base["speedup"])
    return BoatSimConfig(**base)


def wait_until(pred, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def server():
    servers: list[BoatSimServer] = []

    def make(cfg: BoatSimConfig | None = None, port: int = 0, boot_until: float | None = None,
             on_receive=None) -> BoatSimServer:
        srv = BoatSimServer(cfg or fast_cfg(), tcp_port=port, on_receive=on_receive)
        srv.sim.boot_until = boot_until  # before start: the boot is held from its first step
        servers.append(srv.start())
        return srv

    yield make
    for s in servers:
        s.stop()


@pytest.mark.timeout(30)
def test_junk_ready_guided_arm_three_targets(server) -> None:
    srv = server(boot_until=0.6)  # held INITIALISING (init_s 1.0), after the flickering MANUAL heartbeat (0.5)
    c = MavlinkClient(srv.connection_string, arrival_radius=3.0)
    try:
        st = c.connect(5.0)
        assert st.mode is None  # INITIALISING heartbeats are not taken as state
        wait_until(lambda: c.state().junk_bytes > 0, 5.0, "SITL-style text on the wire")
        assert c.state().mode is None  # ... nor the flicker
        srv.sim.boot_until = None
        st = c.wait_ready(10.0)
        assert st.fix_type == 3 and st.home is not None and st.ekf_ok
        assert st.junk_bytes > 0  # SITL-style text was on the wire and was skipped
        c.set_mode("GUIDED")
        c.arm()
        assert c.state().mode == MODE_GUIDED and c.state().armed
        targets = [(40.0, 0.0), (40.0, 40.0), (0.0, 40.0)]
        for x, y in targets:
            lat, lon = enu_to_geodetic(x, y, LAT0, LON0)
            c.set_target(lat, lon)
            c.wait_target_echo(3.0)
            c.wait_arrival(15.0)
            bx, by = geodetic_to_enu(srv.sim.lat, srv.sim.lon, LAT0, LON0)
            assert abs(bx - x) < 3.5 and abs(by - y) < 3.5
        wire = [m for _, m in srv.sim.received]
        assert len(wire) >= 3
        assert all(m.type_mask == POSITION_TYPE_MASK for m in wire)
        assert all(m.coordinate_frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT for m in wire)
        assert srv.sim.intervals[33] <= 0.2  # GLOBAL_POSITION_INT requested at >= 5 Hz
        assert c.statustexts().count("GCS Failsafe") == 0
    finally:
        c.close()
    assert srv.sim.mode == MODE_HOLD  # a clean stop leaves the boat in HOLD


@pytest.mark.timeout(30)
def test_refusals_give_clear_errors(server) -> None:
    # Each refusal is met with the boot held in its phase: mode changes refused before 2.0, home unset before 3.5.
    srv = server(fast_cfg(speedup=1.0, init_s=0.5, mode_change_s=2.0, gps_fix_s=2.5, ready_s=3.5), boot_until=1.0)
    c = MavlinkClient(srv.connection_string)
    try:
        c.connect(5.0)
        with pytest.raises(ModeChangeRefused, match="Flight mode change failed"):
            c.set_mode("GUIDED", timeout_s=5.0, retries=1)  # refused at once: the timeout only bounds the wait
        srv.sim.boot_until = 2.6  # mode changes allowed, 3D fix, EKF not ready, no home
        wait_until(lambda: srv.sim.boot_t >= 2.6, 10.0, "mode changes allowed")
        c.set_mode("GUIDED", timeout_s=2.0)  # GUIDED allowed disarmed on a predicted position, as Rover
        with pytest.raises(ArmingRefused, match="PreArm: AHRS: waiting for home"):
            c.arm(timeout_s=5.0, retries=1)
        with pytest.raises(TargetRejected, match="disarmed"):
            c.set_target(LAT0, LON0)
        srv.sim.boot_until = None
        c.wait_ready(5.0)
        c.set_mode("HOLD", timeout_s=2.0)
        with pytest.raises(TargetRejected, match="not GUIDED"):
            c.set_target(LAT0 + 1e-4, LON0)
        # Sent anyway in HOLD: Rover ignores it silently and nothing is echoed.
        n = len(srv.sim.received)
        c._send("set_position_target_global_int_send", 0, 1, 1, 6, POSITION_TYPE_MASK, int(LAT0 * 1e7) + 1000,
                int(LON0 * 1e7), 0, 0, 0, 0, 0, 0, 0, 0, 0)
        wait_until(lambda: len(srv.sim.received) > n, 5.0, "the target at the vehicle")
        t_seen = srv.sim.t
        wait_until(lambda: srv.sim.t > t_seen, 5.0, "the vehicle's next step")  # it has handled the message
        assert srv.sim.target is None
        # In GUIDED a target that does not ignore acceleration is dropped with Rover's STATUSTEXT.
        c.set_mode("GUIDED", timeout_s=2.0)
        c._send("set_position_target_global_int_send", 0, 1, 1, 6, 0x0C38, int(LAT0 * 1e7) + 1000, int(LON0 * 1e7),
                0, 0, 0, 0, 0, 0, 0, 0, 0)
        wait_until(lambda: any("ACC_IGNORE" in t for t in c.statustexts()), 3.0, "ACC_IGNORE text")
        assert srv.sim.target is None
        with pytest.raises(ModeChangeRefused, match="unknown Rover mode"):
            c.set_mode("TAKEOFF")
    finally:
        c.close()


@pytest.mark.timeout(30)
def test_link_loss_and_recovery(server) -> None:
    srv = server()
    port = srv.port
    c = MavlinkClient(srv.connection_string, link_timeout_s=1.0, reconnect_period_s=0.2)
    lost: list[bool] = []
    c.add_link_listener(lost.append)
    try:
        c.connect(5.0)
        c.engage(ready_timeout_s=10.0)
        srv.stop()
        wait_until(lambda: not c.state().link_up, 4.0, "link loss detected")
        assert False in lost
        assert c.state().mode is None and not c.state().armed  # not believed across a possible reboot
        with pytest.raises(TargetRejected, match="link .* is down"):
            c.set_target(LAT0, LON0)
        srv2 = server(port=port)  # the vehicle reboots on the same port
        wait_until(lambda: c.state().link_up, 6.0, "reconnect")
        assert c.state().reconnects >= 1
        st = c.engage(ready_timeout_s=10.0)  # a rebooted vehicle has to be made ready again
        assert st.mode == MODE_GUIDED and st.armed
        lat, lon = enu_to_geodetic(15.0, 0.0, LAT0, LON0)
        c.set_target(lat, lon)
        c.wait_arrival(10.0)
        assert srv2.sim.received
    finally:
        c.close()


@pytest.mark.timeout(40)
def test_gcs_failsafe_only_without_heartbeat(server) -> None:
    """GCS heartbeats at 1 Hz of autopilot time keep the failsafe away; without them it fires, not earlier.

    FS_GCS_TIMEOUT is 20 autopilot s = 2 s wall at x10: slack for a starved machine. That heartbeats follow
    autopilot time (a client at 1 Hz wall would miss 9 of 10 autopilot seconds) is asserted on their spacing.
    """
    speedup, fs_gcs_timeout, fs_timeout = 10.0, 20.0, 1.5
    gcs_beats: list[float] = []
    srv = server(fast_cfg(speedup=speedup, fs_gcs_timeout=fs_gcs_timeout, fs_timeout=fs_timeout),
                 on_receive=lambda t, m: gcs_beats.append(t) if m.get_type() == "HEARTBEAT" else None)
    c = MavlinkClient(srv.connection_string)
    c.connect(5.0)
    c.engage(ready_timeout_s=10.0)
    t_engaged = srv.sim.t
    window = 2.0 * (fs_gcs_timeout + fs_timeout)
    wait_until(lambda: srv.sim.t > t_engaged + window, 30.0, f"{window:g} s of autopilot time")
    assert srv.sim.mode == MODE_GUIDED and not srv.sim.fs_triggered
    assert "GCS Failsafe" not in c.statustexts()
    spacing = [(b - a) * speedup for a, b in zip(gcs_beats, gcs_beats[1:], strict=False)]
    assert len(spacing) > 20 and 0.5 < statistics.median(spacing) < 2.0, spacing  # ~1 autopilot second
    c.close(hold=False)  # heartbeats stop, the boat is left in GUIDED
    wait_until(lambda: srv.sim.fs_triggered, 30.0, "GCS failsafe")
    t_failsafe = srv.sim.t  # read after the trigger: never earlier than it
    assert srv.sim.mode == MODE_HOLD
    # not before FS_GCS_TIMEOUT + FS_TIMEOUT after the last heartbeat the vehicle heard (its own clock)
    assert t_failsafe - srv.sim.last_gcs_heartbeat >= fs_gcs_timeout + fs_timeout


@pytest.mark.timeout(30)
def test_signing(server, tmp_path) -> None:
    key_file = tmp_path / "boat.key"
    key_file.write_text("correct horse battery staple\n")
    srv = server(fast_cfg(signing_key=load_signing_key(key_file), fs_gcs_enable=0))
    good = MavlinkClient(srv.connection_string, signing_key_file=str(key_file))
    try:
        good.connect(5.0)
        good.wait_ready(10.0)
        good.set_mode("GUIDED")
        assert srv.sim.mode == MODE_GUIDED
    finally:
        good.close(hold=False)
    wrong = tmp_path / "wrong.key"
    wrong.write_text("a" * 64)
    bad = MavlinkClient(srv.connection_string, signing_key_file=str(wrong))
    try:
        with pytest.raises(ConnectionFailed, match="signature"):
            bad.connect(1.5)
    finally:
        bad.close(hold=False)
    unsigned = MavlinkClient(srv.connection_string)
    try:
        unsigned.connect(3.0)  # a keyless parser accepts signed traffic, but the vehicle ignores ours
        with pytest.raises(ModeChangeRefused, match="no reply|never showed"):
            unsigned.set_mode("MANUAL", timeout_s=0.5, retries=1)
        assert srv.sim.mode == MODE_GUIDED
    finally:
        unsigned.close(hold=False)


def test_connection_strings_and_keys(tmp_path) -> None:
    assert parse_connection("tcp:127.0.0.1:5760") == ("tcp:127.0.0.1:5760", 57600)
    assert parse_connection("udpin:0.0.0.0:14550")[0] == "udpin:0.0.0.0:14550"
    assert parse_connection("/dev/ttyUSB0,57600") == ("/dev/ttyUSB0", 57600)
    assert parse_connection("/dev/ttyACM0", 115200) == ("/dev/ttyACM0", 115200)
    for bad in ("", "tcp:5760", "http://x", "/dev/ttyUSB0,fast"):
        with pytest.raises(ConnectionStringError):
            parse_connection(bad)
    raw = tmp_path / "raw.key"
    raw.write_bytes(bytes(range(32)))
    assert load_signing_key(raw) == bytes(range(32))
    hx = tmp_path / "hex.key"
    hx.write_text("00" * 32)
    assert load_signing_key(hx) == bytes(32)
    with pytest.raises(SigningError, match="missing.key"):
        load_signing_key(tmp_path / "missing.key")
    with pytest.raises(ConnectionFailed, match="cannot open"):
        MavlinkClient("tcp:127.0.0.1:1").connect(1.0)


@pytest.mark.timeout(30)
def test_cli_serves_and_stops_cleanly(tmp_path) -> None:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    bad = subprocess.run([sys.executable, "-m", "asv_sampling.cli.mavlink_boat_sim", "--speedup", "-1"],
                         capture_output=True, text=True, env=env, timeout=20)
    assert bad.returncode == 2 and "speedup" in bad.stderr and "Traceback" not in bad.stderr
    proc = subprocess.Popen([sys.executable, "-m", "asv_sampling.cli.mavlink_boat_sim", "--port", "0", "--speedup",
                             "20", "--ready-time", "6"], stdout=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert "listening on tcp:" in line, line
        conn = line.strip().rsplit(" ", 1)[-1]
        c = MavlinkClient(conn)
        try:
            c.connect(5.0)
            assert c.wait_ready(10.0).ready
        finally:
            c.close()
    finally:
        proc.send_signal(2)
        assert proc.wait(10) == 0
