"""Lookahead planning (core.lookahead): rollouts that leave the belief as they found it, reproducible
decisions, the anytime budget, and what lookahead sees that a one-step decision does not."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.core.features import Belief
from asv_sampling.core.fields import mixture_of_gaussians
from asv_sampling.core.grid import Grid
from asv_sampling.core.lookahead import LookaheadBrain, LookaheadConfig, LookaheadError, target_paths
from asv_sampling.core.policy import load_theta
from asv_sampling.core.team import simulate_team

SMALL = LookaheadConfig(depth=20, rollouts=1, branches=4, targets=4)


@pytest.fixture(scope="module")
def theta():
    return load_theta(None)


@pytest.fixture(scope="module")
def field() -> Grid:
    rng = np.random.default_rng(21)
    return Grid(mixture_of_gaussians((28, 28), rng, n_components=8, width_range=(0.03, 0.12)))


def _brain(grid, theta, cfg=SMALL, seed=0, start=(14, 14)) -> LookaheadBrain:
    b = LookaheadBrain(grid, 0, start, np.random.default_rng([seed, 0]), theta, Belief(grid, theta.layout), 0, config=cfg)
    b.sample(start, 0)
    return b


def test_rollouts_leave_the_belief_exactly_as_they_found_it(field, theta):
    b = _brain(field, theta)
    for _ in range(5):
        values, fen = b.belief.values.copy(), b.belief._fen.copy()
        move = b.propose()
        assert np.array_equal(b.belief.values, values) and np.array_equal(b.belief._fen, fen)
        b.sample(*move)


def test_a_fixed_rollout_count_is_reproducible_from_the_seed(field, theta):
    kw = dict(seed=5, policy=theta, comm_range=0.3, comm_period=5, lookahead=SMALL)
    a = simulate_team(field, "lookahead", 2, 40, "same", **kw)
    b = simulate_team(field, "lookahead", 2, 40, "same", **kw)
    assert all(np.array_equal(p, q) for p, q in zip(a.paths, b.paths, strict=True))
    c = simulate_team(field, "lookahead", 2, 40, "same", **{**kw, "seed": 6})
    assert not all(np.array_equal(p, q) for p, q in zip(a.paths, c.paths, strict=True))


def test_the_budget_cuts_candidates_but_never_the_draws(field, theta):
    full = _brain(field, theta, LookaheadConfig(depth=30, rollouts=3))
    cut = _brain(field, theta, LookaheadConfig(depth=30, rollouts=3, budget_ms=1e-6))
    mf, mc = full.propose(), cut.propose()
    assert mc is not None and field.is_navigable(mc[0])
    assert len(cut.last_scores) < len(full.last_scores)  # it stopped after the first chunk
    assert cut.rng.bit_generator.state == full.rng.bit_generator.state  # teammates can still replay it
    assert full.rng.bit_generator.state == _advanced(0, full.draws_per_decision())
    assert mf is not None
    assert (cut.decisions_cut, full.decisions_cut) == (1, 0)


def test_a_mission_counts_the_decisions_its_budget_cut(field, theta):
    """What the planner's status, /diagnostics and the report show: a cut decision may differ from the one the
    teammates predict, so a ROS mission that differs from the core's for its seed says why."""
    from asv_sampling.core.brains import MethodOptions, make_brain
    from asv_sampling.core.coordination import CoordinationSettings
    from asv_sampling.core.mission import BoatMission
    from asv_sampling.core.team_model import Roster

    roster = Roster(((14, 14),) * 2, 3)
    counts = []
    for budget in (None, 1e-6):
        opts = MethodOptions(horizon=12, lookahead=LookaheadConfig(depth=20, rollouts=1, budget_ms=budget),
                             coordination=CoordinationSettings(0.3 * field.d_max_cells, 5))
        m = BoatMission(field, make_brain("lookahead", field, 0, roster, theta, opts), keep_heard=False)
        m.start((14, 14))
        for _ in range(6):
            if m.decide() is not None:
                m.sample()
        st = m.status(0.99)
        counts.append((st["decisions"], st["decisions_cut"]))
    assert counts == [(6, 0), (6, 6)]


def _advanced(seed: int, draws: int) -> dict:
    rng = np.random.default_rng([seed, 0])
    rng.random(draws)
    return rng.bit_generator.state


def test_lookahead_walks_past_a_small_nearby_prize_to_a_big_one(theta):
    s = np.zeros((3, 40))
    s[:, 12:15] = 0.6  # a little to the west, right next to the start
    s[:, 20:35] = 1.0  # much more to the east, beyond four empty columns
    grid = Grid(s)
    probs = theta.probabilities(Belief(grid, theta.layout), (1, 15))
    assert probs[3] > 0.9  # the policy goes west, towards the nearby prize
    b = _brain(grid, theta, LookaheadConfig(depth=40, rollouts=2), start=(1, 15))
    move = b.propose()
    assert move[0] == (1, 16)  # lookahead goes east
    assert max(c for _, c in b.plan) >= 20


def test_target_paths_are_water_paths_to_mass():
    s = np.zeros((12, 12))
    s[10:12, 0:2] = 1.0  # behind a wall
    nav = np.ones((12, 12), dtype=bool)
    nav[6, 0:10] = False  # a wall with a gap at the east end
    g = Grid(s, nav)
    b = Belief(g)
    paths = np.zeros((3, 40, 2), dtype=np.int64)
    lens = np.zeros(3, dtype=np.int64)
    n = target_paths(b._prior_sat, b._fen, b._nav, 0, 0, False, 1, 1, 40, 0.99,
                     np.empty((12, 12), np.int64), np.empty((144, 2), np.int64), paths, lens)
    assert n >= 1
    path = [(0, 0)] + [tuple(c) for c in paths[0, : lens[0]].tolist()]
    assert all(abs(a[0] - b_[0]) + abs(a[1] - b_[1]) == 1 for a, b_ in zip(path, path[1:], strict=False))
    assert all(nav[c] for c in path)
    assert max(abs(path[-1][0] - 10.5), abs(path[-1][1] - 0.5)) <= 2  # it ends by the mass, round the wall


def test_a_lookahead_team_does_not_chase_one_hotspot(theta):
    s = np.zeros((9, 31))
    s[3:6, 0:4] = 1.0
    s[3:6, 27:31] = 1.0
    grid = Grid(s)
    res = simulate_team(grid, "lookahead", 2, 30, [(4, 15)], seed=1, policy=theta, comm_range=0.0,
                        lookahead=LookaheadConfig(depth=30, rollouts=1))
    cols = [int(p[20][1]) for p in res.paths]
    assert min(cols) < 8 and max(cols) > 22  # one boat each way
    assert res.metrics["total_reward"] == pytest.approx(24.0)


def test_config_is_checked():
    for bad in (dict(depth=-1), dict(rollouts=-1), dict(branches=1.5), dict(gamma=0.0), dict(budget_ms=0)):
        with pytest.raises(LookaheadError):
            LookaheadConfig(**bad)


def test_refine_finishes_a_cut_table_with_the_full_answer(field, theta):
    """A planner sends a cut decision's waypoint, then finishes the table: the final move, plan and random
    stream are those of the uncut decision (what teammates predict), whatever the budget cut."""
    full = _brain(field, theta, LookaheadConfig(depth=30, rollouts=3))
    cut = _brain(field, theta, LookaheadConfig(depth=30, rollouts=3, budget_ms=40.0))
    cut.clock = iter(range(0, 10**6, 1)).__next__  # a second per reading: every budget overruns at once
    for _ in range(6):
        mf, first = full.propose(), cut.propose()
        assert first is not None and field.is_navigable(first[0])
        assert cut.refine() == mf and cut.plan == full.plan and cut.refine() is None  # nothing left to finish
        assert cut.rng.bit_generator.state == full.rng.bit_generator.state
        full.sample(*mf)
        cut.sample(*mf)
    assert (cut.decisions_cut, full.decisions_cut) == (6, 0)


def test_a_replanning_boat_follows_its_plan_between_tables(field, theta):
    """``replan`` P: a full table at path indices t with (t + index) % P == 0 (or when the plan runs out or
    a planned cell was taken), the incumbent plan in between; the random stream moves on a block per decision
    either way, so a teammate's model stays in step."""
    b = _brain(field, theta, LookaheadConfig(depth=20, rollouts=1, branches=4, targets=4, replan=4))
    tables = []
    for _ in range(12):
        keeps = b.keeps_plan()
        planned = list(b.plan)
        move = b.propose()
        if keeps:
            assert move[0] == planned[0]
        tables.append(not keeps)
        b.sample(*move)
    assert tables[0] and sum(tables) <= 12 // 4 + 2 and not all(tables)
    assert b.rng.bit_generator.state == _advanced(0, 12 * b.draws_per_decision())
    while not b.keeps_plan():
        b.sample(*b.propose())
    prize = next(c for c in b.plan[:4] if b.belief.value(c) > 0)
    b.belief.zero(prize)  # somebody takes a cell the plan counted on: a new table at once
    assert not b.keeps_plan()


def test_fleet_sizing_keeps_small_fleets_and_bounds_large_ones():
    cfg = LookaheadConfig()
    assert (cfg.for_fleet(3).replan, cfg.for_fleet(3).mates) == (1, 0)  # unchanged: the full table every step
    big = cfg.for_fleet(20)
    assert big.replan > 1 and big.mates > 0
    assert LookaheadConfig(replan=1, mates=0).for_fleet(20) == LookaheadConfig(replan=1, mates=0)
    for bad in (dict(replan=0), dict(mates=-1), dict(replan=1.5)):
        with pytest.raises(LookaheadError, match=next(iter(bad))):
            LookaheadConfig(**bad)
