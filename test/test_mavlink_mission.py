"""Mission protocol over real loopback sockets: upload to the boat simulator, then AUTO visits the waypoints in order."""

from __future__ import annotations

import math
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
