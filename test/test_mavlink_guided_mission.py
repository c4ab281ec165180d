"""GuidedMission (the bridge's logic) driven directly, without ROS, against the boat simulator over real sockets.

What the ROS bridge tests show through DDS is shown here at the object the per-boat bring-up reuses: watch
then drive, the fence, the clock hold, hold and release, end actions, the drive-through, what close says, and
the geofence upload waiting for a vehicle that is still initialising. Timeouts bound waits for events.
"""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from asv_sampling.core.geodesy import enu_to_geodetic, geodetic_to_enu
from asv_sampling.core.grid import Grid
from asv_sampling.mavlink.boat_sim import (
    MODE_GUIDED,
    MODE_HOLD,
    MODE_INITIALISING,
    BoatSimConfig,
    BoatSimServer,
)
from asv_sampling.mavlink.client import MavlinkClient
from asv_sampling.mavlink.guided_mission import Fix, GuidedEvents, GuidedMission, GuidedOptions

LAT0, LON0 = 43.7, 7.42
RES = 5.0  # a 12 x 12 grid of 5 m cells, origin (0, 0), an island at cell (6, 6)


def field(geo: tuple[float, float] | None = (LAT0, LON0)) -> Grid:
    nav = np.ones((12, 12), dtype=bool)
    nav[6, 6] = False
    return Grid(np.ones((12, 12)), nav, resolution=RES, origin=(0.0, 0.0), geo_origin=geo)


class Driver:
    """What a driver of the mission sees: its events, collected (the I/O and supervisor threads call them)."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.poses: list[tuple[float, float, float]] = []
        self.fixes: list[Fix] = []
        self.states: list[dict] = []
        self.reached: list[tuple[float, float]] = []

    def events(self) -> GuidedEvents:
        def add(to: list, item) -> None:
            with self.cond:
                to.append(item)
                self.cond.notify_all()

        def position(fix: Fix, pose) -> None:
            add(self.fixes, fix)
            if pose is not None:
                add(self.poses, pose)

        return GuidedEvents(position=position, state=lambda d: add(self.states, json.loads(json.dumps(d))),
                            reached=lambda x, y: add(self.reached, (x, y)))

    @property
    def state(self) -> dict:
        with self.cond:
            return self.states[-1] if self.states else {}

    def wait(self, pred, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        with self.cond:
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"timed out waiting for {what}; state {self.states[-1:]}")
                self.cond.wait(min(left, 0.05))


@pytest.fixture
def boat():
    """make(x, y, **sim options) -> (server, mission, driver, wire); everything closed at the end."""
    made: list[tuple[BoatSimServer, GuidedMission]] = []

    def make(x: float, y: float, *, boot_until: float | None = None, fence=None, clock=None, **kw):
        lat, lon = enu_to_geodetic(x, y, LAT0, LON0)
        sim_kw = dict(lat=lat, lon=lon, speedup=10.0, init_s=1.0, mode_change_s=2.0, gps_fix_s=4.0, ready_s=6.0,
                      cruise_speed=3.0, fs_gcs_timeout=50.0)
        opts = {k: kw.pop(k) for k in list(kw) if k in GuidedOptions.names()}
        sim_kw.update(kw)
        wire: list = []
        srv = BoatSimServer(BoatSimConfig(**sim_kw), tcp_port=0, on_receive=lambda t, m: wire.append(m) if
                            m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT" else None)
        srv.sim.boot_until = boot_until
        srv.start()
        driver = Driver()
        client = MavlinkClient(srv.connection_string, arrival_radius=3.0)
        opts.setdefault("require_signing", False)  # the simulator boats here run unsigned
        mission = GuidedMission(client, GuidedOptions(fence_margin=1.0, **opts), fence=fence, clock_started=clock,
                                events=driver.events())
        made.append((srv, mission))
        return srv, mission, driver, wire

    yield make
    for srv, mission in made:
        mission.close()
        srv.stop()


def on_wire(wire: list, x: float, y: float) -> bool:
    lat, lon = enu_to_geodetic(x, y, LAT0, LON0)
    return any(abs(m.lat_int - lat * 1e7) <= 1 and abs(m.lon_int - lon * 1e7) <= 1 for m in wire)


@pytest.mark.timeout(120)
def test_watch_then_drive_refuse_hold_resume_and_loiter_at_the_end(boat) -> None:
    srv, mission, d, wire = boat(12.5, 12.5)
    mission.waypoint(42.5, 27.5)  # before the grid: held, the fence is not known yet
    mission.open()
    d.wait(lambda: len(d.fixes) > 3, 30.0, "fixes while watching")
    assert not d.poses  # no geodetic origin yet (none given): it comes with the grid
    mission.set_grid(field(), "test grid")
    d.wait(lambda: len(d.poses) > 3, 10.0, "poses once the grid gave the origin")
    assert all(abs(x - 12.5) < 0.05 and abs(y - 12.5) < 0.05 for x, y, _ in d.poses)
    assert d.state["pending"] is True and d.state["active"] is False
    assert not wire and not srv.sim.armed and srv.sim.mode != MODE_GUIDED  # watched, not commanded
    assert all(abs(f.lat - LAT0) < 0.01 and f.fix_type >= 3 for f in d.fixes)

    mission.activate()
    d.wait(lambda: d.reached, 40.0, "the held waypoint reached after activate")
    assert d.reached == [(42.5, 27.5)] and len(wire) == 1 and srv.sim.mode == MODE_GUIDED and srv.sim.armed
    assert srv.sim.arrivals and srv.sim.arrivals[0][1] <= srv.sim.cfg.wp_radius  # the autopilot's arrival

    # Outside the margin-shrunk bounds, on the island, non-finite: refused, never on the wire; the same waypoint
    # again is not re-sent (it would move Rover's loiter point to the boat).
    for bad in ((59.5, 30.0), (-3.0, 10.0), (32.5, 32.5), (math.nan, 1.0)):
        refused = d.state["waypoints_refused"]
        mission.waypoint(*bad)
        d.wait(lambda r=refused: d.state["waypoints_refused"] > r, 5.0, f"refusal of {bad}")
    mission.waypoint(42.5, 27.5)
    assert len(wire) == 1

    far = (12.5, 52.5)
    mission.waypoint(*far)
    d.wait(lambda: len(wire) == 2, 10.0, "the second target on the wire")
    assert mission.deactivate() is True  # HOLD due
    d.wait(lambda: srv.sim.mode == MODE_HOLD, 20.0, "HOLD after deactivate")
    t_sim = srv.sim_time()
    d.wait(lambda: srv.sim_time() > t_sim + 3.0, 10.0, "3 autopilot s inactive")
    assert len(wire) == 2 and d.reached == [(42.5, 27.5)] and d.state["active"] is False
    assert mission.health()[1].endswith("; holding, not forwarding")

    mission.activate()
    d.wait(lambda: d.reached == [(42.5, 27.5), far], 60.0, "the held target reached after the resume")
    assert len(wire) == 3 and on_wire(wire[2:], *far)  # sent again: HOLD had dropped it
    assert mission.health() == ("ok", f"GUIDED, armed, GPS fix {d.state['fix_type']}")

    mission.planner_state("running")  # not the end
    mission.planner_state("done")  # end_action loiter (default): stays in GUIDED, nothing sent
    d.wait(lambda: d.state.get("end_action_done") is True, 10.0, "end_action done")
    assert d.state["mission"] == "done" and srv.sim.mode == MODE_GUIDED and len(wire) == 3
    assert mission.deactivate() is False  # end_action placed the boat: no HOLD
    outcome = mission.close()
    assert outcome.startswith("mission done, end_action loiter done; boat left in GUIDED loitering")
    assert srv.sim.mode == MODE_GUIDED and mission.close() == ""  # a second close does nothing


@pytest.mark.timeout(90)
def test_no_target_before_the_clock_starts_then_end_action_hold(boat) -> None:
    started = threading.Event()
    srv, mission, d, wire = boat(27.5, 27.5, clock=started.is_set, end_action="hold",
                                 clock_wait_reason="the fleet's clock is held")
    mission.set_grid(field(), "test grid")
    mission.open()
    mission.activate()
    d.wait(lambda: d.state.get("armed") and d.state.get("mode") == "GUIDED", 30.0, "GUIDED and armed")
    mission.waypoint(37.5, 27.5)
    t_sim = srv.sim_time()
    d.wait(lambda: srv.sim_time() > t_sim + 15.0, 10.0, "15 autopilot s with the clock held")
    assert not wire and not d.reached and d.state["pending"] is True
    started.set()
    d.wait(lambda: d.reached == [(37.5, 27.5)], 30.0, "waypoint_reached once the clock runs")
    assert len(wire) == 1
    mission.planner_state("failed")
    d.wait(lambda: d.state.get("end_action_done") is True, 10.0, "end_action hold done")
    assert srv.sim.mode == MODE_HOLD
    assert mission.close() == "mission failed, end_action hold done; boat left in HOLD"


@pytest.mark.timeout(90)
def test_arrival_outside_the_target_cell_drives_through_it(boat) -> None:
    """A target within WP_RADIUS is "reached" at once from the boat's own cell; 3 autopilot s later the mission
    sends a point past it, in line, and the boat crosses the target cell (once reported to the driver)."""
    srv, mission, d, wire = boat(27.5, 12.5, wp_radius=5.5, heading_deg=270.0, arrival_radius=1.0)
    mission.set_grid(field(), "test grid")
    mission.open()
    mission.activate()
    d.wait(lambda: d.state.get("armed") and d.state.get("wp_radius") == 5.5, 30.0, "armed, WP_RADIUS read")
    mission.waypoint(32.5, 12.5)  # the next cell's centre, 5 m astern
    d.wait(lambda: d.reached, 30.0, "the declared arrival")
    d.wait(lambda: srv.sim.arrivals, 10.0, "the autopilot's own arrival")  # the client may count it a tick earlier
    assert srv.sim.arrivals[0][1] > 2.5  # declared from outside the target cell
    d.wait(lambda: any(abs(x - 38.5) < 0.5 and abs(y - 12.5) < 1.0 for x, y in
                       (geodetic_to_enu(m.lat_int * 1e-7, m.lon_int * 1e-7, LAT0, LON0) for m in wire)),
           10.0, "the drive-through point (WP_RADIUS + 0.5 m past the target) on the wire")
    d.wait(lambda: any(30.0 <= x < 35.0 and 10.0 <= y < 15.0 for x, y, _ in d.poses), 30.0, "a pose in the cell")
    assert d.reached == [(32.5, 12.5)]  # the drive-through point's own arrival is not the planner's


@pytest.mark.timeout(90)
def test_geofence_waits_for_the_boot_and_the_polygon_fences_waypoints(boat, tmp_path) -> None:
    """A vehicle still INITIALISING refuses mission uploads (NO_SPACE); the geofence upload waits for its boot
    instead of failing, then the polygon both fences the waypoints and sits in the autopilot."""
    from asv_sampling.core.areas import WaypointFence

    ring = [list(reversed(enu_to_geodetic(x, y, LAT0, LON0))) for x, y in ((-1, -1), (30, -1), (30, 61), (-1, 61))]
    path = tmp_path / "fence.geojson"
    path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring + [ring[0]]]}))
    srv, mission, d, wire = boat(12.5, 12.5, boot_until=0.6, fence=WaypointFence(path), upload_fence=True)
    mission.set_grid(field(), "test grid")
    mission.open()
    mission.activate()
    d.wait(lambda: d.state.get("link_up"), 20.0, "the link")
    t_sim = srv.sim_time()
    d.wait(lambda: srv.sim_time() > t_sim + 3.0, 10.0, "3 autopilot s held INITIALISING")
    assert srv.sim.mode == MODE_INITIALISING and not srv.sim.fence.items
    srv.sim.boot_until = None
    d.wait(lambda: len(srv.sim.fence.items) == 4, 30.0, "the geofence upload after the boot")
    mission.waypoint(42.5, 27.5)  # in the grid, navigable, outside the polygon
    d.wait(lambda: d.state.get("waypoints_refused") == 1, 5.0, "the refusal outside the polygon")
    mission.waypoint(22.5, 27.5)
    d.wait(lambda: d.reached, 40.0, "the waypoint inside the polygon reached")
    assert d.reached == [(22.5, 27.5)] and len(wire) == 1


def test_options_are_checked_and_close_before_the_end_holds(boat) -> None:
    with pytest.raises(ValueError, match="end_action must be one of loiter, rtl, hold, got 'drift'"):
        GuidedOptions(end_action="drift").validate()
    with pytest.raises(ValueError, match="fence_margin must be a number >= 0"):
        GuidedOptions(fence_margin=-1.0).validate()
    srv, mission, d, _ = boat(12.5, 12.5)
    mission.set_grid(field(), "test grid")
    mission.open()
    mission.activate()
    d.wait(lambda: d.state.get("armed") and d.state.get("mode") == "GUIDED", 30.0, "GUIDED and armed")
    assert mission.close() == "boat in HOLD (confirmed by its heartbeat) (stopped before the mission was over)"
    assert srv.sim.mode == MODE_HOLD


@pytest.mark.timeout(60)
def test_an_unsigned_link_never_arms_unless_signing_is_off(boat, tmp_path) -> None:
    """require_signing (the default): a link without a key watches the boat but never arms it, and says why; over
    a signed link to a vehicle holding the key it arms, and the vehicle's refusals of a stranger are not ours."""
    srv, mission, d, wire = boat(12.5, 12.5, require_signing=True)
    mission.set_grid(field(), "test grid")
    mission.open()
    mission.activate()
    d.wait(lambda: d.state.get("arming_refused") is True and d.state.get("ready") is True, 30.0,
           "ready, arming refused")
    assert mission.health()[0] == "error" and "not signed" in mission.health()[1]
    mission.waypoint(42.5, 27.5)
    d.wait(lambda: srv.sim.t > srv.cfg.ready_s + 10.0, 10.0, "10 autopilot s after ready")
    assert not srv.sim.armed and not wire and d.state["signed"] is False

    key = bytes(range(32))
    key_file = tmp_path / "boat0.key"
    key_file.write_bytes(key)
    srv2 = BoatSimServer(BoatSimConfig(**{**srv.cfg.__dict__, "signing_key": key}), tcp_port=0).start()
    d2 = Driver()
    m2 = GuidedMission(MavlinkClient(srv2.connection_string, arrival_radius=3.0,
                                     signing_key_file=str(key_file)), GuidedOptions(fence_margin=1.0),
                       events=d2.events())
    try:
        m2.set_grid(field(), "test grid")
        m2.open()
        m2.activate()
        m2.waypoint(42.5, 27.5)
        d2.wait(lambda: d2.reached, 40.0, "the waypoint reached over the signed link")
        assert d2.state["signed"] is True and d2.state["arming_refused"] is False and srv2.sim.armed
        assert d2.state["signature_refused"] == 0 and srv2.signing.counts.unsigned == 0
    finally:
        m2.close()
        srv2.stop()
