"""BoatPlanner, the planner node's logic without ROS: poses, arrivals, readings, maps and teammates in, waypoints,
broadcasts and status out (the node converts messages only; its DDS tests are test_planner_node.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from asv_sampling.core.boat_planner import BoatPlanner, PlannerSettings, same_geometry
from asv_sampling.core.comms import decode_visits, encode_visits
from asv_sampling.core.fields import make_field
from asv_sampling.core.grid import Grid
from asv_sampling.core.mission import MissionError
from asv_sampling.core.policy import load_theta
from asv_sampling.core.team import simulate_team
from asv_sampling.nodes.planner_params import SPECS, planner_settings

SEED = 4
DEFAULTS = planner_settings({s.name: s.default for s in SPECS}, "boat0")  # the parameter table's defaults


def settings(**changes) -> PlannerSettings:
    return dataclasses.replace(DEFAULTS, **{"seed": SEED, **changes})


class Recorder:
    """What the node would publish (``core.boat_planner.Outputs``)."""

    def __init__(self) -> None:
        self.waypoints: list[tuple[tuple[int, int], tuple[int, int] | None]] = []
        self.sent: list[bytes] = []
        self.paths: list[bool] = []
        self.statuses = 0
        self.logs: list[tuple[str, str]] = []

    def publish_waypoint(self, cell, came_from) -> None:
        self.waypoints.append((cell, came_from))

    def publish_visits(self, data: bytes) -> None:
        self.sent.append(data)

    def publish_path(self, now: bool) -> None:
        self.paths.append(now)

    def publish_status(self) -> None:
        self.statuses += 1

    def log(self, level: str, text: str) -> None:
        self.logs.append((level, text))

    @property
    def target(self) -> tuple[int, int]:
        return self.waypoints[-1][0]


@pytest.fixture(scope="module")
def policy():
    return load_theta(None)


@pytest.fixture(scope="module")
def grid() -> Grid:
    return make_field("gauss_a", (16, 16), seed=3, resolution=2.0)


def planner(policy, grid=None, **changes) -> tuple[BoatPlanner, Recorder]:
    rec = Recorder()
    p = BoatPlanner(settings(**changes), policy, rec)
    p.activate()
    if grid is not None:
        p.take_map(grid, 1)
    return p, rec


def centre(grid: Grid, cell) -> tuple[float, float]:
    return grid.cell_center(cell)


def test_poses_at_the_waypoints_reproduce_the_core_simulation(policy, grid):
    p, rec = planner(policy, grid, horizon=25, comm_period=5)
    start = (3, 4)
    p.pose(centre(grid, start), 0.0)
    t = 0.0
    while p.running:
        t += 1.0
        p.pose(centre(grid, rec.target), t)
    sim = simulate_team(grid, "policy", 1, 25, [start], seed=SEED, policy=policy, comm_range=0.0)
    assert p.mission.visited == [tuple(c) for c in sim.paths[0].tolist()]
    st = p.status()
    assert (st["state"], st["reason"], st["samples"]) == ("done", "horizon reached", 26)
    assert [decode_visits(d).seq for d in rec.sent] == [0, 1, 2, 3, 4]  # one message every 5 samples
    assert [w for w, _ in rec.waypoints] == p.mission.visited[1:]
    assert rec.waypoints[0][1] == start  # each waypoint faces away from the cell before it
    assert rec.paths[-1] is True and ("info", "mission done (horizon reached): 26 samples") in rec.logs


def test_a_boat_off_the_field_is_sent_to_the_nearest_navigable_cell_once(policy):
    nav = np.ones((8, 8), dtype=bool)
    nav[:, :3] = False  # land along the west edge
    land = Grid(np.where(nav, 1.0, 0.0), nav, resolution=1.0)
    p, rec = planner(policy, land, horizon=5)
    p.pose((1.5, 4.5), 0.0)  # cell (4, 1): land
    p.pose((1.6, 4.5), 0.5)
    assert rec.waypoints == [((4, 3), None)] and not p.mission.started
    assert sum("non-navigable cell (4, 1)" in text for _, text in rec.logs) == 1
    p.pose((-3.0, 4.5), 0.7)  # outside the field: the same entry, nothing new
    assert len(rec.waypoints) == 1
    p.pose((3.5, 4.5), 1.0)  # on the water: the mission starts where the boat is
    assert p.mission.visited == [(4, 3)] and len(rec.waypoints) == 2


def test_a_sample_needs_the_cell_and_the_radius_or_the_autopilot_arrival(policy, grid):
    p, rec = planner(policy, grid, horizon=10, arrival_radius=0.3, sensor_timeout=2.0)
    p.pose(centre(grid, (5, 5)), 0.0)
    target = rec.target
    x, y = centre(grid, target)
    p.pose((x + 0.8, y), 1.0)  # in the cell (2 m wide), 0.8 m from the centre: not arrived
    assert p.mission.visited == [(5, 5)]
    p.autopilot_arrived((x, y))  # the autopilot says it arrived there: the last pose is in the cell
    assert p.mission.visited == [(5, 5), target]
    assert p.reading(1.5, 7.25)  # the first reading within sensor_timeout is the sample's value
    assert not p.reading(1.6, 8.0)
    assert p.status()["values"] == [None, 7.25]


def test_a_held_planner_takes_poses_in_and_samples_on_activate(policy, grid):
    p, rec = planner(policy, grid, horizon=10)
    p.pose(centre(grid, (8, 8)), 0.0)
    target, decided = rec.target, len(rec.waypoints)
    p.active = False
    assert p.status()["state"] == "paused"
    p.pose(centre(grid, target), 1.0)
    assert p.mission.visited == [(8, 8)] and len(rec.waypoints) == decided
    p.activate()
    assert p.mission.visited == [(8, 8), target] and len(rec.waypoints) == decided + 1


def test_maps_of_another_geometry_are_refused_mid_mission_the_same_geometry_rebases(policy, grid):
    p, rec = planner(policy, grid, horizon=10)
    assert p.map_refusal(make_field("gauss_a", (16, 16), seed=3, resolution=1.0)) == ""  # not started yet
    p.pose(centre(grid, (8, 8)), 0.0)
    other = Grid(np.ones((10, 16)), resolution=2.0)
    assert "differs from the mission's (16, 16)" in p.map_refusal(other)
    target = rec.target
    nav = np.ones(grid.shape, dtype=bool)
    nav[target] = False
    p.take_map(Grid(np.where(nav, 1.0, 0.0), nav, resolution=2.0), 2)  # the target became land
    assert rec.target != target and p.map_version == 2
    assert any(level == "warning" and "not navigable in the new map" in text for level, text in rec.logs)
    assert p.mission.brain.belief.value((8, 8)) == 0.0  # the sampled start stays zero in the new prior


def test_visits_heard_before_the_map_and_unknown_senders(policy, grid):
    p, rec = planner(policy, None, horizon=10, n_boats=2)
    assert not p.hear(decode_visits(encode_visits(1, 0, [(2, 2)])))  # no mission yet: kept for the first map
    p.take_map(grid, 1)
    assert p.mission.heard == [(2, 2)]
    assert p.hear(decode_visits(encode_visits(5, 0, [(3, 3)])))
    assert p.refused["visits"] == 1 and p.mission.heard == [(2, 2)]
    assert p.hear(decode_visits(encode_visits(1, 1, [(99, 99)])))
    assert p.refused["cells"] == 1


def test_the_time_budget_ends_the_mission(policy, grid):
    p, rec = planner(policy, grid, horizon=50, time_budget=3.0)
    p.pose(centre(grid, (8, 8)), 10.0)
    p.pose(centre(grid, rec.target), 13.5)
    assert p.status()["state"] == "done" and p.status()["reason"] == "time budget 3 s reached"
    assert not p.running


def test_settings_roster_and_radio_range(policy, grid):
    with pytest.raises(MissionError, match="needs fleet_starts"):
        settings(method="coordinated").check_roster()
    with pytest.raises(MissionError, match="lists 2 boats but boat_index is 2"):
        settings(boat=2, fleet_starts=((1, 1), (2, 2))).check_roster()
    nav = np.ones(grid.shape, dtype=bool)
    nav[0, 0] = False
    land = Grid(np.where(nav, 1.0, 0.0), nav, resolution=2.0)
    with pytest.raises(MissionError, match=r"fleet_starts cell \(0, 0\) is not navigable"):
        settings(method="coordinated", fleet_starts=((0, 0), (3, 3))).roster(land)
    r = settings(boat=1, heading=3, seed=9, fleet_starts=((1, 1), (2, 2))).roster(grid)
    assert (r.starts, r.headings, r.seed) == (((1, 1), (2, 2)), (0, 3), 9)
    assert settings(boat=1).roster(grid).starts == ((0, 0), (0, 0))  # the policy never looks at them
    cells = [settings(comm_range=cr, comm_range_m=m).method_options(grid).coordination.comm_range_cells
             for cr, m in ((0.5, 10.0), (0.5, None), (None, None))]
    assert cells == [5.0, 0.5 * grid.d_max_cells, math.inf]  # metres win over the fraction
    assert settings(decision_budget_ms=None).method_options(grid).lookahead.budget_ms is None


def test_the_parameter_sentinels_become_settings():
    """-1 = unset range, 0 = the full rollout count, '' = no roster (nodes/planner_params.py)."""
    assert (DEFAULTS.comm_range, DEFAULTS.comm_range_m, DEFAULTS.fleet_starts) == (None, None, ())
    assert DEFAULTS.decision_budget_ms == 40.0 and DEFAULTS.horizon == 100 and DEFAULTS.name == "boat0"
    values = {s.name: s.default for s in SPECS} | {"comm_range": 0.3, "decision_budget_ms": 0.0,
                                                  "fleet_starts": "1,2; 3,4", "boat_index": 1, "initial_heading": 5}
    s = planner_settings(values, "boat1")
    assert (s.comm_range, s.decision_budget_ms, s.fleet_starts, s.boat, s.heading) == (0.3, None, ((1, 2), (3, 4)), 1, 5)


def test_same_geometry():
    g = Grid(np.ones((5, 7)), resolution=2.5, origin=(-10.0, 4.0))
    assert same_geometry(g, g.with_scores(np.ones(g.shape)))
    assert not same_geometry(g, Grid(np.ones(g.shape), resolution=1.0, origin=g.origin))
    assert not same_geometry(g, Grid(np.ones((5, 6)), resolution=2.5, origin=g.origin))


def test_health_says_what_the_planner_waits_for(policy, grid):
    p, rec = planner(policy, None, horizon=10)
    assert p.health("/boat0/pose")[:2] == ("warn", "waiting for /scoremap")
    p.take_map(grid, 3)
    assert p.health("/boat0/pose")[:2] == ("warn", "scoremap v3 accepted; waiting for /boat0/pose")
    p.pose(centre(grid, (8, 8)), 0.0)
    level, text, values = p.health("/boat0/pose")
    assert (level, text) == ("ok", "running: 1 of 11 samples")
    assert values["samples"] == 1 and values["refused_visits"] == 0 and values["decision_ms_last"] != ""
    p.fail("journal x: disk full")
    assert p.health("/boat0/pose")[:2] == ("error", "failed: journal x: disk full") and not p.running


def test_a_cut_decision_is_finished_after_its_waypoint_and_retargeted(policy):
    """The budget cuts every decision (an injected clock): the waypoint of the cut table goes out first, then the
    planner finishes the table and re-targets where the full answer differs, so the boat samples exactly what
    an uncut planner (and every teammate's model of it) samples; keeping the cut answers does not."""
    from asv_sampling.core.fields import mixture_of_gaussians

    grid = Grid(mixture_of_gaussians((24, 24), np.random.default_rng(3), n_components=10, width_range=(0.02, 0.1)),
                resolution=2.0)
    runs = {}
    for name, budget, retarget in (("full", 0.0, True), ("after", 40.0, True), ("before", 40.0, False)):
        p, rec = planner(policy, None, method="lookahead", fleet_starts=((12, 12),) * 2, boat=1, horizon=30,
                         decision_budget_ms=budget or None, retarget=retarget)
        p.take_map(grid, 1)
        p.mission.brain.own.clock = iter(range(10**6)).__next__  # a second per reading: every budget overruns
        p.pose(centre(grid, (12, 12)), 0.0)
        t = 0.0
        while p.running:
            t += 1.0
            p.pose(centre(grid, rec.target), t)
        runs[name] = (p.mission.visited, p.status(), len(rec.waypoints))
    full, after, before = runs["full"], runs["after"], runs["before"]
    assert full[1]["decisions_cut"] == 0 and after[1]["decisions_cut"] == after[1]["decisions"] == 30
    assert after[0] == full[0] and after[1]["retargets"] > 0
    assert after[2] == full[2] + after[1]["retargets"]  # one extra waypoint per re-target
    assert before[1]["retargets"] == 0 and before[0] != full[0]
