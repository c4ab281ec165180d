"""Mission protocol over real loopback sockets: upload to the boat simulator, then AUTO visits the waypoints in order."""

from __future__ import annotations

import math
import threading
import time

import pytest

from asv_sampling.core.geodesy import enu_to_geodetic, geodetic_to_enu
from asv_sampling.core.missionfiles import read_wpl, write_wpl
from asv_sampling.mavlink.boat_sim import MODE_AUTO, BoatSimConfig, BoatSimServer
from asv_sampling.mavlink.client import MavlinkClient, ModeChangeRefused, mavlink
from asv_sampling.mavlink.mission import (
    MissionItem,
    MissionUploadError,
    upload_waypoints,
    waypoint_items,
)

LAT0, LON0 = 13.19, -59.64


def fast_cfg(**kw) -> BoatSimConfig:
    base = dict(lat=LAT0, lon=LON0, speedup=10.0, init_s=1.0, mode_change_s=2.0, gps_fix_s=3.0, ready_s=4.0,
                cruise_speed=3.0, junk=False, flicker=False)
    base.update(kw)
    return BoatSimConfig(**base)


@pytest.fixture
def boat():
    srv = BoatSimServer(fast_cfg(), tcp_port=0).start()
    c = MavlinkClient(srv.connection_string)
    try:
        c.connect(10.0)
        c.wait_ready(20.0)
        yield srv, c
    finally:
        c.close()
        srv.stop()


@pytest.mark.timeout(60)
def test_upload_wpl_file_and_fly_it_in_auto(boat, tmp_path) -> None:
    srv, c = boat
    with pytest.raises(ModeChangeRefused):  # ArduPilot refuses AUTO without a mission
        c.set_mode("AUTO", timeout_s=1.0, retries=1)
    square = [(25.0, 0.0), (25.0, 25.0), (0.0, 25.0), (-10.0, 5.0)]
    write_wpl(tmp_path / "boat0.waypoints", [enu_to_geodetic(x, y, LAT0, LON0) for x, y in square], (LAT0, LON0))
    home, wps = read_wpl(tmp_path / "boat0.waypoints")
    link = upload_waypoints(c, wps, home)
    assert link is c.mission()  # one MissionLink per client
    stored = srv.sim.mission.items
    assert len(stored) == len(wps) + 1 and srv.sim.mission.uploads == 1
    for it, (lat, lon) in zip(stored[1:], wps, strict=True):
        assert it.command == mavlink.MAV_CMD_NAV_WAYPOINT
        assert abs(it.lat - lat) < 1e-7 and abs(it.lon - lon) < 1e-7  # degE7 on the wire
    positions = {}

    def at_reach(msg) -> None:
        if msg.get_type() == "MISSION_ITEM_REACHED":
            positions[int(msg.seq)] = geodetic_to_enu(srv.sim.lat, srv.sim.lon, LAT0, LON0)

    c.add_listener(at_reach)
    link.start()
    assert srv.sim.mode == MODE_AUTO and srv.sim.armed
    reached = link.wait_reached(len(wps), timeout_s=40.0)
    assert reached == [1, 2, 3, 4]  # every waypoint, in order, once
    for seq, (x, y) in enumerate(square, start=1):
        bx, by = positions[seq]
        assert math.hypot(bx - x, by - y) <= srv.sim.cfg.wp_radius + 0.5
    assert srv.sim.mission.complete
    deadline = time.monotonic() + 5.0  # the text follows MISSION_ITEM_REACHED on the wire
    while "Mission Complete" not in c.statustexts():
        assert time.monotonic() < deadline, c.statustexts()
        time.sleep(0.02)


@pytest.mark.timeout(60)
def test_upload_survives_lost_messages_and_reports_refusals(boat) -> None:
    srv, c = boat
    link = c.mission()
    # the vehicle loses every other request's answer: drop the first copy of items 1 and 3 on their way in
    dropped: set[int] = set()
    handle = srv.sim.mission.handle

    def lossy(msg, t):
        if msg.get_type() == "MISSION_ITEM_INT" and msg.seq in (1, 3) and msg.seq not in dropped:
            dropped.add(msg.seq)
            return True
        return handle(msg, t)

    srv.sim.mission.handle = lossy
    items = waypoint_items([(LAT0 + 1e-4 * k, LON0) for k in range(1, 5)])
    link.upload(items, item_timeout_s=0.5)
    assert dropped == {1, 3} and len(srv.sim.mission.items) == 5
    assert srv.sim.mission.requests_sent > 5  # the vehicle re-asked for the lost items
    srv.sim.mission.handle = handle
    bad = items[:2] + [MissionItem(mavlink.MAV_CMD_NAV_LOITER_TURNS, LAT0, LON0)]
    with pytest.raises(MissionUploadError, match=r"after item 2 of 3: MISSION_ACK MAV_MISSION_UNSUPPORTED"):
        link.upload(bad)
    assert len(srv.sim.mission.items) == 5  # a refused upload leaves the old mission
    with pytest.raises(MissionUploadError, match="is not \\(lat, lon\\) degrees"):
        waypoint_items([(95.0, 0.0)])


@pytest.mark.timeout(30)
def test_silent_vehicle_is_a_clear_error(boat) -> None:
    srv, c = boat
    srv.sim.mission.handle = lambda msg, t: True  # swallows everything
    with pytest.raises(MissionUploadError, match="no MISSION_REQUEST for item 0 after MISSION_COUNT"):
        c.mission().upload(waypoint_items([(LAT0, LON0)]), item_timeout_s=0.2, retries=2)


@pytest.mark.timeout(90)
def test_upload_mission_cli_flies_a_plan_file(tmp_path, capsys) -> None:
    """plan file -> upload_mission --start --wait against the simulator: every waypoint reached, boat left in AUTO."""
    from asv_sampling.cli.upload_mission import main
    from asv_sampling.core.missionfiles import MissionPlan, write_plan

    # speedup 5: the sim's 8 s stalled-upload timeout and 5 s GCS failsafe stay >= 1 s of wall time on a loaded machine
    srv = BoatSimServer(fast_cfg(speedup=5.0), tcp_port=0).start()
    try:
        wps = [enu_to_geodetic(x, y, LAT0, LON0) for x, y in [(15.0, 0.0), (15.0, 15.0), (0.0, 15.0)]]
        fence = [enu_to_geodetic(x, y, LAT0, LON0) for x, y in [(-5.0, -5.0), (25.0, -5.0), (25.0, 25.0), (-5.0, 25.0)]]
        keep = [enu_to_geodetic(x, y, LAT0, LON0) for x, y in [(5.0, 5.0), (10.0, 5.0), (7.0, 10.0)]]
        write_plan(tmp_path / "boat0.plan", MissionPlan(wps, (LAT0, LON0), fence=[fence], keep_out=[keep]))
        assert main([str(tmp_path / "boat0.plan"), "--connection", srv.connection_string, "--fence",
                     str(tmp_path / "boat0.plan"), "--start", "--wait"]) == 0
        assert srv.sim.mission.reached == [1, 2, 3] and srv.sim.mode == MODE_AUTO
        stored = srv.sim.fence.items  # the autopilot's geofence: 4 inclusion vertices, 3 exclusion vertices
        assert [it.command for it in stored] == [5001] * 4 + [5002] * 3
        assert [it.params[0] for it in stored] == [4.0] * 4 + [3.0] * 3
        for it, (lat, lon) in zip(stored, fence + keep, strict=True):
            assert abs(it.lat - lat) < 1e-7 and abs(it.lon - lon) < 1e-7
        assert len(srv.sim.mission.items) == 4  # the fence upload left the mission alone
        assert "reached waypoint 3 of 3" in capsys.readouterr().out
        assert main([str(tmp_path / "none.plan"), "--connection", srv.connection_string]) == 2
        assert "plan file does not exist" in capsys.readouterr().err
    finally:
        srv.stop()


def _boot_on(srv: BoatSimServer, pred, until: float | None = None, seen: list | None = None) -> None:
    """Once ``pred()`` holds (an event, not a wall-clock window), let the held boot go on to ``until`` (None: to
    the end); ``seen`` gets the NO_SPACE count at that moment."""
    def run() -> None:
        deadline = time.monotonic() + 30.0
        while not pred() and time.monotonic() < deadline:
            time.sleep(0.02)
        if seen is not None:
            seen.append(srv.sim.mission.refused_no_space)
        srv.sim.boot_until = until

    threading.Thread(target=run, daemon=True).start()


def _heard_for(srv: BoatSimServer, autopilot_s: float):
    """A predicate: the vehicle has heard our ground station for ``autopilot_s`` of its time."""
    first: list[float] = []

    def pred() -> bool:
        if srv.sim.last_gcs_heartbeat is not None and not first:
            first.append(srv.sim_time())
        return bool(first) and srv.sim_time() > first[0] + autopilot_s

    return pred


@pytest.mark.timeout(60)
def test_upload_to_a_vehicle_still_initialising_waits_and_retries_no_space() -> None:
    """ArduPilot answers MISSION_COUNT with NO_SPACE ("Only 0 items are supported") until AP_Mission::init() at the
    end of its boot. Held INITIALISING the upload waits for the boot; with the mode believed but the storage not yet
    up (mission_init_s after init_s) the NO_SPACE answers are asked again until the vehicle takes the mission."""
    srv = BoatSimServer(fast_cfg(mission_init_s=3.0), tcp_port=0)
    srv.sim.boot_until = 0.5  # INITIALISING (init_s 1.0)
    srv.start()
    c = MavlinkClient(srv.connection_string)
    try:
        c.connect(10.0)
        items = waypoint_items([(LAT0 + 1e-4 * k, LON0) for k in range(1, 4)])
        # held INITIALISING for 2 autopilot s of the upload: it waits and sends nothing; then the boot goes on to
        # MANUAL (the mode believed) with the storage still not initialised (3.0), until it refused twice
        seen: list[int] = []
        _boot_on(srv, _heard_for(srv, 2.0), until=2.0, seen=seen)
        _boot_on(srv, lambda: srv.sim.boot_until == 2.0 and srv.sim.mission.refused_no_space >= 2)
        c.mission().upload(items, boot_timeout_s=40.0)
        assert seen == [0]  # nothing asked of an INITIALISING vehicle
        assert srv.sim.mission.refused_no_space >= 2 and srv.sim.mission.uploads == 1
        assert len(srv.sim.mission.items) == 4
        assert "Only 0 items are supported" in c.statustexts()
    finally:
        c.close()
        srv.stop()


@pytest.mark.timeout(60)
def test_a_vehicle_that_never_boots_and_a_mission_too_long_are_clear_errors(boat) -> None:
    srv = BoatSimServer(fast_cfg(mission_init_s=3.0), tcp_port=0)
    srv.sim.boot_until = 2.0  # booted (MANUAL), mission storage never initialised
    srv.start()
    c = MavlinkClient(srv.connection_string)
    try:
        c.connect(10.0)
        with pytest.raises(MissionUploadError, match=r"before any item: MISSION_ACK MAV_MISSION_NO_SPACE \d+ times "
                           r"in .* while it was still initialising \(boot_timeout_s 3\); vehicle said: .*Only 0 items "
                           r"are supported"):
            c.mission().upload(waypoint_items([(LAT0, LON0)]), boot_timeout_s=3.0)
    finally:
        c.close()
        srv.stop()
    srv, c = boat  # booted, storage up: a mission longer than the storage fails at once, not retried
    t0 = time.monotonic()
    with pytest.raises(MissionUploadError, match="before any item: MISSION_ACK MAV_MISSION_NO_SPACE; vehicle said: "
                       ".*Only 700 items are supported"):
        c.mission().upload(waypoint_items([(LAT0, LON0)] * 701))
    assert srv.sim.mission.refused_no_space == 1 and time.monotonic() - t0 < 5.0


@pytest.mark.timeout(90)
def test_upload_mission_cli_right_after_the_vehicle_starts(tmp_path, capsys) -> None:
    """The issue: upload_mission --start --wait at a freshly booted vehicle failed at once with NO_SPACE; now it
    waits for the boot, uploads, arms in AUTO and reaches every waypoint."""
    from asv_sampling.cli.upload_mission import main
    from asv_sampling.core.missionfiles import write_wpl

    srv = BoatSimServer(fast_cfg(speedup=5.0), tcp_port=0)
    srv.sim.boot_until = 0.5  # INITIALISING until the CLI's ground station has been heard for 2 autopilot s
    srv.start()
    try:
        _boot_on(srv, _heard_for(srv, 2.0))
        wps = [enu_to_geodetic(x, y, LAT0, LON0) for x, y in [(15.0, 0.0), (15.0, 15.0)]]
        write_wpl(tmp_path / "boat0.waypoints", wps, (LAT0, LON0))
        assert main([str(tmp_path / "boat0.waypoints"), "--connection", srv.connection_string, "--start",
                     "--wait"]) == 0
        assert srv.sim.mission.reached == [1, 2] and srv.sim.mode == MODE_AUTO
        assert "reached waypoint 2 of 2" in capsys.readouterr().out
    finally:
        srv.stop()
