"""MAVLink client against the Rover-like simulator over real loopback sockets (no ROS).

Timing: the tests meet the vehicle's boot phases by holding them (``BoatSim.boot_until``) instead of racing
them in wall time, and give the GCS failsafe seconds of wall-clock slack, so a loaded machine slows them down
without failing them. Timeouts below are bounds on waiting for an event, never windows.
"""

from __future__ import annotations

import math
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
from asv_sampling.mavlink.protocol import mavutil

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
        wait_until(lambda: False in lost, 2.0, "the link listener told")  # called just after the state changed
        assert "connection closed by the vehicle" in c.link_down_reason  # TCP EOF: lost at once, not after 1 s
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
        with pytest.raises(ConnectionFailed, match="refused for another key's signature"):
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


# ----- arrival, loiter and re-sends as Rover does them (mode_guided.cpp, AR_WPNav.cpp, mode_loiter.cpp) -----------
def engaged(srv: BoatSimServer, **kw) -> MavlinkClient:
    c = MavlinkClient(srv.connection_string, **kw)
    c.connect(5.0)
    c.engage(ready_timeout_s=10.0)
    return c


def sim_distance(a: tuple[float, float], b: tuple[float, float]) -> float:
    x, y = geodetic_to_enu(a[0], a[1], b[0], b[1])
    return math.hypot(x, y)


@pytest.mark.timeout(40)
def test_arrival_is_declared_within_wp_radius_then_loiter_without_resends(server) -> None:
    srv = server(fast_cfg(drift_speed=0.3, drift_dir_deg=45.0))  # Rover's WP_RADIUS 2, LOIT_RADIUS 2; some wind
    c = engaged(srv)
    try:
        wait_until(lambda: c.state().wp_radius == 2.0 and c.state().loit_radius == 2.0, 5.0, "WP/LOIT_RADIUS read")
        target = enu_to_geodetic(30.0, 10.0, LAT0, LON0)
        c.set_target(*target)
        ts = c.wait_reached(20.0)
        assert ts.reached_by in ("MISSION_ITEM_REACHED", "NAV_CONTROLLER_OUTPUT") and ts.confirmed
        wait_until(lambda: srv.sim.arrivals, 5.0, "the autopilot's arrival")  # NAV_CONTROLLER_OUTPUT may be first
        assert len(srv.sim.arrivals) == 1 and srv.sim.arrivals[0][1] <= 2.0  # the autopilot's own rule
        # The boat loiters at its stopping point, not at the target, and drifts freely inside LOIT_RADIUS.
        wait_until(lambda: srv.sim.loiter_point is not None, 5.0, "loiter")
        loiter = srv.sim.loiter_point
        assert sim_distance(loiter, target) > 0.05
        t0, worst = srv.sim.t, 0.0
        while srv.sim.t < t0 + 20.0:  # 20 autopilot s of loitering in the wind
            worst = max(worst, sim_distance((srv.sim.lat, srv.sim.lon), loiter))
            time.sleep(0.02)
        assert 0.5 < worst < 2.0 + 1.0, worst  # pushed about, brought back past LOIT_RADIUS
        assert len(srv.sim.received) == 1  # the target went out once: no periodic re-sends
        assert c.target_status().resends == 0
    finally:
        c.close()


@pytest.mark.timeout(40)
def test_a_resent_target_counts_as_reached_at_once_and_moves_the_loiter_point(server) -> None:
    srv = server(fast_cfg(drift_speed=0.3, drift_dir_deg=90.0))  # a cross-wind
    c = engaged(srv)
    try:
        target = enu_to_geodetic(0.0, 20.0, LAT0, LON0)
        c.set_target(*target)
        c.wait_reached(20.0)
        # The client may count the arrival by distance (within WP_RADIUS) a tick before the autopilot's own
        # reached_destination, which also waits for the input shaping to finish: wait for the loiter to start.
        wait_until(lambda: srv.sim.loiter_point is not None, 5.0, "the autopilot loitering")
        first = srv.sim.loiter_point
        def drifted() -> bool:  # motors idle, pushed off the loiter point, still within WP_RADIUS of the target
            here = (srv.sim.lat, srv.sim.lon)
            return srv.sim.speed < 0.05 and sim_distance(here, first) > 1.0 and sim_distance(here, target) < 1.8

        wait_until(drifted, 10.0, "drift inside LOIT_RADIUS")
        here, t_send = (srv.sim.lat, srv.sim.lon), srv.sim.t
        # What a periodic re-send does on real Rover: the new leg starts where the boat is, within WP_RADIUS of
        # the target, so it is reached at once and the loiter point follows the boat.
        c._send("set_position_target_global_int_send", 0, 1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                POSITION_TYPE_MASK, int(round(target[0] * 1e7)), int(round(target[1] * 1e7)), 0.0,
                0, 0, 0, 0, 0, 0, 0, 0)
        wait_until(lambda: len(srv.sim.arrivals) == 2, 5.0, "the re-sent target reached")
        assert srv.sim.arrivals[1][0] - t_send < 2.0  # autopilot s: at once
        # Re-anchored at the boat's stopping point, not at the target: re-sending never brings the boat closer.
        assert sim_distance(srv.sim.loiter_point, target) > 0.5
        assert sim_distance(srv.sim.loiter_point, here) < 2.0
    finally:
        c.close()


@pytest.mark.timeout(30)
def test_no_position_before_the_ekf_has_one(server) -> None:
    srv = server(boot_until=5.0)  # ready_s 6: streams flow, the EKF has no position
    c = MavlinkClient(srv.connection_string)
    try:
        c.connect(5.0)
        wait_until(lambda: c.state().position_stamp is not None, 5.0, "GLOBAL_POSITION_INT")
        st = c.state()
        assert not st.position_valid and st.lat is None and st.lon is None  # the lat = lon = 0 was not taken
        srv.sim.boot_until = None
        wait_until(lambda: c.state().position_valid, 10.0, "a real position")
        assert abs(c.state().lat - LAT0) < 1e-6 and abs(c.state().lon - LON0) < 1e-6
    finally:
        c.close()


@pytest.mark.timeout(40)
def test_resent_only_when_the_autopilot_lost_the_target(server) -> None:
    srv = server()
    c = engaged(srv)
    other = mavutil.mavlink_connection(srv.connection_string, source_system=254, source_component=190)
    try:
        target = enu_to_geodetic(60.0, 0.0, LAT0, LON0)
        c.set_target(*target)
        c.wait_target_echo(5.0)
        # Another ground station redirects the boat: the echo names its point, so the target is sent again.
        elsewhere = enu_to_geodetic(0.0, 60.0, LAT0, LON0)
        other.mav.set_position_target_global_int_send(0, 1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                      POSITION_TYPE_MASK, int(elsewhere[0] * 1e7),
                                                      int(elsewhere[1] * 1e7), 0.0, 0, 0, 0, 0, 0, 0, 0, 0)
        wait_until(lambda: c.target_status().resends >= 1, 10.0, "a re-send after the foreign target")
        assert "reports target" in c.target_status().last_resend
        wait_until(lambda: srv.sim.target is not None and abs(srv.sim.target[0] - target[0]) < 2e-7, 5.0, "ours back")
        # A mode change drops the target (GUIDED restarts with a loiter): back in GUIDED, it is sent again.
        n = c.target_status().resends
        c.set_mode("HOLD")
        c.set_mode("GUIDED")
        wait_until(lambda: c.target_status().resends > n, 5.0, "a re-send after GUIDED re-entry")
        assert "back in GUIDED" in c.target_status().last_resend
        wait_until(lambda: srv.sim.target is not None and abs(srv.sim.target[0] - target[0]) < 2e-7, 5.0, "ours again")
    finally:
        other.close()
        c.close()


@pytest.mark.timeout(40)
def test_watchdog_reissues_once_then_reports_stuck(server) -> None:
    srv = server(fast_cfg(cruise_speed=1.0, drift_speed=1.5, drift_dir_deg=180.0))  # a current stronger than the boat
    c = engaged(srv, progress_timeout_s=3.0)
    try:
        c.set_target(*enu_to_geodetic(0.0, 40.0, LAT0, LON0))  # straight into the current
        wait_until(lambda: c.target_status().stuck, 20.0, "stuck")
        ts = c.target_status()
        assert ts.resends == 1 and "no progress" in ts.last_resend and not ts.reached
    finally:
        c.close()


@pytest.mark.timeout(60)
def test_stalled_autopilot_rejoins_without_a_resend(tmp_path) -> None:
    """SIGSTOP / SIGCONT of the simulator process: the link is lost and re-established, the vehicle kept GUIDED and
    its target, so nothing is re-sent (a re-send to a loitering boat would move its loiter point)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.Popen([sys.executable, "-m", "asv_sampling.cli.mavlink_boat_sim", "--port", "0", "--speedup",
                             "10", "--ready-time", "6", "--lat", str(LAT0), "--lon", str(LON0)],
                            stdout=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert "listening on tcp:" in line, line
        c = MavlinkClient(line.strip().rsplit(" ", 1)[-1], link_timeout_s=1.0, reconnect_period_s=0.2)
        links: list[bool] = []
        c.add_link_listener(links.append)
        try:
            c.connect(5.0)
            c.engage(ready_timeout_s=20.0)
            target = enu_to_geodetic(0.0, 60.0, LAT0, LON0)
            c.set_target(*target)
            c.wait_target_echo(5.0)
            sent = c.target_sent_count
            proc.send_signal(19)  # SIGSTOP
            wait_until(lambda: not c.state().link_up, 10.0, "link loss")
            proc.send_signal(18)  # SIGCONT
            wait_until(lambda: c.state().link_up and c.state().mode == MODE_GUIDED, 10.0, "link back, GUIDED")
            c.wait_reached(30.0)
            assert links[:2] == [True, False] and links[-1] is True
            assert c.target_sent_count == sent and c.target_status().resends == 0
        finally:
            c.close()
    finally:
        proc.send_signal(18)
        proc.send_signal(2)
        assert proc.wait(10) == 0


@pytest.mark.timeout(40)
def test_rtl_drives_home_and_loiters_there_hold_drifts(server) -> None:
    srv = server(fast_cfg(drift_speed=0.3, drift_dir_deg=90.0))
    c = engaged(srv)
    try:
        c.set_target(*enu_to_geodetic(25.0, 0.0, LAT0, LON0))
        c.wait_reached(20.0)
        c.set_mode("RTL")  # end_action rtl
        wait_until(lambda: "Reached destination" in c.statustexts(), 20.0, "RTL at home")
        t0, worst = srv.sim.t, 0.0
        while srv.sim.t < t0 + 40.0:  # loitering at home holds the boat there against the wind (HOLD: 12 m off)
            worst = max(worst, sim_distance((srv.sim.lat, srv.sim.lon), (LAT0, LON0)))
            time.sleep(0.02)
        assert worst < 7.0, worst
        c.set_mode("HOLD")  # end_action hold: motors off, the cross-wind takes the boat away
        t1, x1 = srv.sim.t, geodetic_to_enu(srv.sim.lat, srv.sim.lon, LAT0, LON0)[0]
        wait_until(lambda: srv.sim.t > t1 + 20.0, 20.0, "20 autopilot s in HOLD")
        assert geodetic_to_enu(srv.sim.lat, srv.sim.lon, LAT0, LON0)[0] - x1 > 0.3 * 20.0 * 0.8
    finally:
        c.close()


# ----- what real SITL showed (issue 10): the pre-fix GPS glitch, stream requests lost while initialising ----------
@pytest.mark.timeout(40)
def test_a_fix_below_3d_never_becomes_a_position(server) -> None:
    """SITL sends one GPS_RAW_INT with fix_type 1 ~70 km off just before its fix; a GPS that drops below 3D leaves
    GLOBAL_POSITION_INT running on the EKF's dead reckoning. Neither is a position."""
    srv = server(boot_until=3.9)  # gps_fix_s 4.0: held inside the second before the fix, where the glitch comes
    c = MavlinkClient(srv.connection_string)
    gps: list = []
    positions: list = []
    c.add_listener(lambda m: gps.append(m) if m.get_type() == "GPS_RAW_INT" else
                   positions.append(m) if m.get_type() == "GLOBAL_POSITION_INT" else None)
    try:
        c.connect(5.0)
        wait_until(lambda: any(m.fix_type == 1 and m.lat != 0 for m in gps), 10.0, "the pre-fix glitch")
        glitch = next(m for m in gps if m.fix_type == 1 and m.lat != 0)
        assert sim_distance((glitch.lat * 1e-7, glitch.lon * 1e-7), (LAT0, LON0)) > 60_000.0
        assert c.state().lat is None and not c.state().position_valid
        srv.sim.boot_until = None
        st = c.wait_ready(15.0)
        wait_until(lambda: c.state().position_valid, 5.0, "a real position")
        assert sim_distance((c.state().lat, c.state().lon), (LAT0, LON0)) < 1.0 and st.fix_type >= 3
        # The GPS loses its fix: the autopilot keeps streaming an (EKF) position, which is not taken.
        srv.sim.gps_outage = True
        wait_until(lambda: c.state().fix_type == 1, 10.0, "fix_type 1 reported")
        n = len(positions)
        wait_until(lambda: len(positions) > n + 3, 10.0, "positions during the outage")
        assert all(m.lat != 0 for m in positions[n:])  # the vehicle did send positions...
        assert not c.state().position_valid  # ...and none of them counts
        srv.sim.gps_outage = False
        wait_until(lambda: c.state().position_valid, 10.0, "positions again after the fix")
    finally:
        c.close()


@pytest.mark.timeout(40)
def test_stream_requests_lost_while_initialising_are_sent_again(server) -> None:
    """Requests ACKed and dropped by an initialising autopilot (default rates 1 Hz, as SITL) are sent again after
    the first believed heartbeat; a stream turned down later (another GCS) is noticed and asked for again."""
    srv = server(fast_cfg(default_stream_hz=1.0), boot_until=0.6)  # held INITIALISING (init_s 1.0)
    c = MavlinkClient(srv.connection_string, position_rate_hz=5.0)
    other = None
    try:
        c.connect(5.0)
        wait_until(lambda: srv.sim.streams_lost >= 7, 10.0, "the first requests ACKed and lost")
        assert srv.sim.intervals[33] == pytest.approx(1.0)  # GLOBAL_POSITION_INT still at its default
        srv.sim.boot_until = None
        wait_until(lambda: c.state().mode is not None, 10.0, "boot finished")
        wait_until(lambda: srv.sim.intervals.get(33) == pytest.approx(0.2), 10.0, "5 Hz positions after boot")
        wait_until(lambda: c.short_streams() == [], 10.0, "every stream at its asked rate")
        # Another ground station turns positions down to 1 Hz: the client sees the rate fall and asks again.
        other = mavutil.mavlink_connection(srv.connection_string, source_system=254, source_component=190)
        other.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 33, 1e6, 0, 0, 0, 0, 0)
        wait_until(lambda: srv.sim.intervals.get(33) == pytest.approx(1.0), 10.0, "the foreign request applied")
        wait_until(lambda: srv.sim.intervals.get(33) == pytest.approx(0.2), 15.0, "5 Hz asked for again")
    finally:
        if other is not None:
            other.close()
        c.close()


def test_sim_finish_line_arrival_with_s_curves() -> None:
    """GUID_OPTIONS bit 6 (S-curves): a boat past the finish line through the destination has arrived even outside
    WP_RADIUS (AR_WPNav); without the bit it has not. The simulator stepped directly: deterministic."""
    from asv_sampling.mavlink.boat_sim import BoatSim

    def run(guid_options: int) -> tuple[BoatSim, list]:
        out: list = []
        sim = BoatSim(BoatSimConfig(lat=LAT0, lon=LON0, wp_radius=0.5, guid_options=guid_options, ready_s=6.0,
                                    gps_fix_s=4.0, fs_gcs_enable=0), out.append)
        sim.advance(7.0)
        assert sim.set_mode(MODE_GUIDED) and sim.arm()
        goal = enu_to_geodetic(0.0, 20.0, LAT0, LON0)
        sim.handle(sim.mav.set_position_target_global_int_encode(
            0, 1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_TYPE_MASK, int(round(goal[0] * 1e7)),
            int(round(goal[1] * 1e7)), 0.0, 0, 0, 0, 0, 0, 0, 0, 0))
        while sim.shaped != sim.target and sim.t < 30.0:  # the shaped target gets there well before the boat
            sim.advance(sim.t + 0.05)
        assert sim.shaped == sim.target
        assert not sim.reached and sim_distance((sim.lat, sim.lon), goal) > 1.0  # short of it, outside WP_RADIUS
        # The boat, stopped, 1 m past the line through the destination and 1.2 m to the side of it.
        sim.lat, sim.lon = enu_to_geodetic(1.2, 21.0, LAT0, LON0)
        sim.speed, sim.heading = 0.0, 0.0
        sim.advance(sim.t + 0.05)
        return sim, [m for m in out if m.get_type() == "MISSION_ITEM_REACHED"]

    sim, reached = run(64)
    assert sim.reached and len(reached) == 1 and reached[0].seq == 0
    assert len(sim.arrivals) == 1 and sim.arrivals[0][1] > 1.5  # outside WP_RADIUS 0.5: the finish line did it
    assert sim.loiter_point is not None  # and it loiters where it stopped
    sim, reached = run(0)
    assert not sim.reached and not reached and not sim.arrivals  # input shaping: WP_RADIUS only
