"""Adaptive boats on an asynchronous radio, without ROS: BoatPlanners wired in one process by an event queue that
jitters travel times, reorders readings and poses, and delays messages (``core/adaptive_boat.py``'s rules).

What must hold: with every message delivered (however late, however reordered) the fleet's paths and every boat's
posterior equal ``simulate_team``'s for the seed, bit for bit; without the rendezvous they do not. A missing
reading or a silent teammate costs a bounded wait and is counted; a planner rebuilt from its journal mid-mission
(a crash) ends on the uninterrupted paths. The node-level tests over DDS are test_adaptive_ros_node.py and
test_adaptive_ros_fleet.py.
"""

from __future__ import annotations

import dataclasses
import heapq
from collections.abc import Callable

import numpy as np
import pytest

from asv_sampling.core.adaptive import AdaptiveSettings
from asv_sampling.core.adaptive_boat import message_instant, planner_method, posterior_path
from asv_sampling.core.boat_planner import BoatPlanner
from asv_sampling.core.comms import decode_visits, encode_visits
from asv_sampling.core.coordination import CoordinationSettings
from asv_sampling.core.fields import make_field
from asv_sampling.core.gp_ucb import GPUCBSettings
from asv_sampling.core.mission import MissionError
from asv_sampling.core.policy import load_theta
from asv_sampling.core.team import simulate_team
from asv_sampling.core.truth import TruthSensor, truth_field
from asv_sampling.nodes.planner_params import SPECS, adaptive_settings, planner_settings

SEED, NOISE, K, H = 4, 0.05, 5, 40
STARTS = [(12, 12)] * 3  # one dock


@pytest.fixture(scope="module")
def policy():
    return load_theta(None)


@pytest.fixture(scope="module")
def grid():
    return make_field("gauss_a", (24, 24), seed=3, resolution=5.0)


@pytest.fixture(scope="module")
def truth(grid):
    return truth_field(grid, "shifted:15,10", seed=SEED)


class _Out:
    """What one planner publishes, handed to the world."""

    def __init__(self, world: World, i: int) -> None:
        self.world, self.i, self.logs = world, i, []

    def publish_waypoint(self, cell, came_from) -> None:
        self.world.waypoint(self.i, cell)

    def publish_visits(self, data: bytes) -> None:
        self.world.send(self.i, data)

    def publish_path(self, now: bool) -> None:
        pass

    def publish_status(self) -> None:
        pass

    def log(self, level: str, text: str) -> None:
        self.logs.append((level, text))


class World:
    """Boats that take ``travel`` s per waypoint and report a pose every 0.5 s while they wait; each pose's
    reading (the keyed truth sensor, as sensor_sim) comes up to 0.5 s after it or just before it; every message
    reaches every teammate after ``delay(sender, receiver, rng)`` s. Event order is seeded (``jitter``)."""

    def __init__(self, grid, truth, policy, params: dict, *, jitter: int = 0, starts=STARTS,
                 delay: Callable | None = None, travel: tuple[float, float] = (1.0, 3.0), readings: bool = True,
                 journals=None):
        self.grid, self.truth, self.policy, self.rng = grid, truth, policy, np.random.default_rng(jitter)
        self.t, self.events, self.n = 0.0, [], 0
        self.delay = delay or (lambda i, j, rng: rng.uniform(0.1, 3.0))
        self.travel, self.readings, self.journals = travel, readings, journals
        n = len(starts)
        self.params = {s.name: s.default for s in SPECS} | dict(
            horizon=H, seed=SEED, comm_period=K, n_boats=n, arrival_radius=0.5,
            fleet_starts=";".join(f"{r},{c}" for r, c in starts)) | params
        self.sensors = [TruthSensor(truth, noise_std=NOISE, seed=SEED, boat_index=i) for i in range(n)]
        self.pos = [grid.cell_center(s) for s in starts]
        self.planners = [self._planner(i) for i in range(n)]
        self.lost_while_down = 0
        self.down: set[int] = set()
        for i in range(n):
            self._at(0.0, "pose", i)

    def _planner(self, i: int, restart: bool = False) -> BoatPlanner:
        extra = {"journal_path": str(self.journals / f"boat{i}.journal")} if self.journals is not None else {}
        p = BoatPlanner(planner_settings(self.params | {"boat_index": i, **extra}, f"boat{i}"), self.policy,
                        _Out(self, i))
        p.activate()
        if restart:  # a restarted node: its boat's pose may come before the map (the clock is then known)
            p.pose(self.pos[i], self.t)
        p.take_map(self.grid, 1)
        return p

    def _at(self, t: float, kind: str, *args) -> None:
        self.n += 1
        heapq.heappush(self.events, (t, self.n, kind, args))

    def waypoint(self, i: int, cell) -> None:
        self._at(self.t + self.rng.uniform(*self.travel), "arrive", i, cell)

    def send(self, i: int, data: bytes) -> None:
        for j in range(len(self.planners)):
            if j != i:
                self._at(self.t + self.delay(i, j, self.rng), "deliver", j, data)

    def crash(self, i: int, at: float) -> None:
        """Planner i is killed at time ``at`` and restarted from its journal at once (what arrives meanwhile: none)."""
        self._at(at, "crash", i)

    def run(self, until: float = 1e5) -> World:
        while self.events and self.t < until:
            self.t, _, kind, args = heapq.heappop(self.events)
            if kind == "arrive":
                i, cell = args
                self.pos[i] = self.grid.cell_center(cell)
                kind, args = "pose", (i,)
            if kind == "pose":
                self._pose(*args)
            elif kind == "reading":
                i, stamp, value = args
                self.planners[i].reading(stamp, value)
            elif kind == "deliver":
                j, data = args
                self.planners[j].hear(decode_visits(data))
            elif kind == "crash":
                (i,) = args
                self.planners[i] = self._planner(i, restart=True)  # the old one is gone with its memory
        return self

    def _pose(self, i: int) -> None:
        p, stamp = self.planners[i], self.t
        value = self.sensors[i].measure(*self.pos[i])
        if self.readings and self.rng.random() < 0.3:  # the reading overtakes its pose
            p.reading(stamp, value)
            p.pose(self.pos[i], stamp)
        else:
            p.pose(self.pos[i], stamp)
            if self.readings:
                self._at(self.t + self.rng.uniform(0.0, 0.5), "reading", i, stamp, value)
        if p.running:
            self._at(self.t + 0.5, "pose", i)

    # --- what came out -------------------------------------------------------------------------------------
    def paths(self) -> list[list[tuple[int, int]]]:
        return [p.mission.visited for p in self.planners]

    def digests(self) -> list[int]:
        return [p.mission.brain.posterior.digest for p in self.planners]

    def posterior_status(self) -> list[dict]:
        return [p.status()["posterior"] for p in self.planners]


def _core(grid, truth, policy, method: str, **kw):
    return simulate_team(grid, method, len(STARTS), H, STARTS, seed=SEED, comm_period=K, policy=policy, truth=truth,
                         noise_std=NOISE, keep_brains=True, **kw)


def _core_paths(core) -> list[list[tuple[int, int]]]:
    return [[tuple(c) for c in p.tolist()] for p in core.paths]


@pytest.mark.timeout(300)
@pytest.mark.parametrize("method", ["coordinated", "lookahead"])
def test_a_jittered_fleet_equals_the_core_paths_and_posteriors(grid, truth, policy, method):
    """Travel times, reading order and message delays (up to the travel time of a cell) vary with ``jitter``;
    a link 20 s slow makes the fast boats' next-period messages reach boat 0 before the slow one's (held)."""
    from asv_sampling.core import lookahead as _  # noqa: F401 - import cost outside the runs

    core = _core(grid, truth, policy, f"adaptive:{method}")
    want = _core_paths(core)
    digests = [b.posterior.digest for b in core.brains]
    slow_link = lambda i, j, rng: 20.0 if (i, j) == (2, 0) else rng.uniform(0.1, 1.0)  # noqa: E731
    for jitter, delay in ((0, None), (1, None), (2, slow_link)):
        w = World(grid, truth, policy, {"method": method, "adaptive": True, "decision_budget_ms": 0.0},
                  jitter=jitter, delay=delay).run()
        assert w.paths() == want, f"jitter {jitter}: the ROS-order fleet left the core's paths"
        assert w.digests() == digests, f"jitter {jitter}: posteriors differ from the core's boats'"
        st = w.posterior_status()
        assert [s["instants_cut"] for s in st] == [0, 0, 0] and [s["readings_missed"] for s in st] == [0, 0, 0]
        assert all(s["observations"] == core.brains[0].posterior.n for s in st)  # one dock, full range: all
    assert core.brains[0].posterior.n >= 3 * H  # the posterior holds the whole fleet's measurements


@pytest.mark.timeout(200)
def test_without_the_rendezvous_the_fleet_leaves_the_core(grid, truth, policy):
    """The same fleet with ``adaptive_sync_wait: 0`` syncs each instant with whatever has come: posteriors differ
    between boats, the team model mispredicts and corrects, and the paths leave the core's."""
    core = _core(grid, truth, policy, "adaptive:coordinated")
    w = World(grid, truth, policy, {"method": "coordinated", "adaptive": True, "adaptive_sync_wait": 0.0}).run()
    assert w.paths() != _core_paths(core)
    assert len(set(w.digests())) > 1
    assert sum(s["instants_cut"] for s in w.posterior_status()) > 0
    assert sum(p.mission.brain.corrections for p in w.planners) > 0


@pytest.mark.timeout(200)
def test_a_single_adaptive_boat_and_gp_ucb_with_radios_off_equal_the_core(grid, truth, policy):
    """Boats without instants (comm_period 0) sync per sample: their reading must come before their decision."""
    for method, core_method, extra in (("policy", "adaptive:policy", {"adaptive": True}),
                                       ("gp_ucb", "gp_ucb", {})):
        core = simulate_team(grid, core_method, 2, H, [(3, 3), (20, 20)], seed=SEED, comm_range=0.0, policy=policy,
                             truth=truth, noise_std=NOISE, keep_brains=True)
        w = World(grid, truth, policy, {"method": method, "comm_period": 0, **extra}, starts=[(3, 3), (20, 20)],
                  jitter=3).run()
        assert w.paths() == _core_paths(core), method
        assert w.digests() == [b.posterior.digest for b in core.brains], method


@pytest.mark.timeout(200)
def test_a_missing_reading_and_a_silent_teammate_cost_a_bounded_wait(grid, truth, policy):
    """No sensor at all: every sample waits sensor_timeout of mission time, then goes on without a value; boat 2's
    messages never reach boat 0: boat 0 waits adaptive_sync_wait at each instant, says so, until its team model
    declares boat 2 down; everyone finishes."""
    w = World(grid, truth, policy, {"method": "coordinated", "adaptive": True, "sensor_timeout": 2.0,
                                    "horizon": 12}, readings=False).run()
    assert all(p.mission.state == "done" and len(p.mission.visited) == 13 for p in w.planners)
    assert all(p.mission.values == [None] * 13 for p in w.planners)
    assert [s["readings_missed"] for s in w.posterior_status()] == [13, 13, 13]
    assert all(s["observations"] == 0 for s in w.posterior_status())
    assert any("no sensor reading for sample 0" in text for _, text in w.planners[0].out.logs)

    mute = lambda i, j, rng: 1e9 if (i, j) == (2, 0) else 0.5  # noqa: E731
    w = World(grid, truth, policy, {"method": "coordinated", "adaptive": True, "adaptive_sync_wait": 4.0,
                                    "horizon": 20}, delay=mute).run()
    st = w.posterior_status()
    assert all(p.mission.state == "done" for p in w.planners)
    # each instant until the team model declares the silent boat down (after `misses` silent instants)
    assert st[0]["instants_cut"] == CoordinationSettings().misses
    assert [j for j, _ in w.planners[0].mission.brain.declared] == [2]
    assert any("no message from boat(s) [2] within adaptive_sync_wait 4 s" in text for _, text in w.planners[0].out.logs)


@pytest.mark.timeout(300)
def test_a_planner_rebuilt_from_its_journal_ends_on_the_uninterrupted_paths(grid, truth, policy, tmp_path):
    """Boat 1 is killed and rebuilt from its journal at several moments of one mission (mid-transit, waiting for a
    reading, waiting at an instant): its posterior replays and the fleet ends on the core's paths."""
    core = _core(grid, truth, policy, "adaptive:coordinated")
    journals = tmp_path / "journal"
    w = World(grid, truth, policy, {"method": "coordinated", "adaptive": True}, jitter=5, journals=journals)
    for at in (7.3, 19.1, 33.9, 52.4, 61.0, 75.5):
        w.crash(1, at)
    w.run()
    assert w.paths() == _core_paths(core)
    assert w.digests() == [b.posterior.digest for b in core.brains]
    assert posterior_path(str(journals / "boat1.journal")).exists()  # each boat leaves its final posterior
    left = np.load(posterior_path(str(journals / "boat1.journal")))
    assert int(left["digest"]) == core.brains[1].posterior.digest
    np.testing.assert_allclose(left["mean"], core.brains[1].posterior.mean(), atol=1e-12)


def test_message_instants_and_holding_rules():
    assert message_instant(decode_visits(encode_visits(1, 0, [(1, 1)])), 5) is None  # v1: no step
    msg = decode_visits(encode_visits(1, 0, [(1, 1)], position=(1, 1), step=13))
    assert message_instant(msg, 5) == 10 and message_instant(msg, 0) is None


def test_adaptive_parameters_become_settings_and_bad_ones_are_refused(grid, policy):
    values = {s.name: s.default for s in SPECS}
    assert planner_settings(values, "b").adaptive is None
    s = planner_settings(values | {"adaptive": True, "method": "coordinated", "fleet_starts": "1,1;2,2",
                                   "adaptive_beta": 0.5, "adaptive_value_step": 0.125, "adaptive_first_fit": 20,
                                   "adaptive_max_shift_m": 40.0, "adaptive_sync_wait": 7.0}, "b")
    assert s.brain_method == "adaptive:coordinated" and s.sync_wait == 7.0
    assert s.adaptive == AdaptiveSettings(beta=0.5, value_exponent=-3, posterior=dataclasses.replace(
        AdaptiveSettings().posterior, first_fit=20, max_shift_m=40.0))
    assert adaptive_settings(values) == AdaptiveSettings()  # the table's defaults are the core's
    assert planner_settings(values | {"method": "gp_ucb"}, "b").gp_ucb == GPUCBSettings()
    assert s.method_options(grid).adaptive.beta == 0.5
    with pytest.raises(MissionError, match="adaptive: true needs method policy | coordinated"):
        planner_settings(values | {"adaptive": True, "method": "random"}, "b").check_roster()
    with pytest.raises(MissionError, match="gp_ucb always learns"):
        planner_method("gp_ucb", True)
    spec = {sp.name: sp for sp in SPECS}
    assert spec["adaptive_value_step"].validator(0.3) is not None and spec["adaptive_value_step"].validator(0.5) is None
    assert spec["adaptive_growth"].validator(1.0) is not None and spec["adaptive_first_fit"].validator(2) is not None
    assert spec["adaptive_sync"].validator("never") is not None and spec["adaptive_register"].validator("full") is None
    assert spec["method"].validator("gp_ucb") is None
