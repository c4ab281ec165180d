"""Coordination of a fleet launched together (core.coordination): the team model, its corrections, and the
methods built on it (coordinated, maxima, the full-information references), all through simulate_team or
BoatMission — no ROS."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.core.brains import MethodError, MethodOptions, make_brain
from asv_sampling.core.comms import decode_visits
from asv_sampling.core.coordination import CoordinatedBrain, CoordinationSettings
from asv_sampling.core.fields import mixture_of_gaussians
from asv_sampling.core.grid import Grid
from asv_sampling.core.mission import BoatMission
from asv_sampling.core.policy import load_theta
from asv_sampling.core.team import simulate_team
from asv_sampling.core.team_model import Roster, TeamModel


@pytest.fixture(scope="module")
def theta():
    return load_theta(None)


@pytest.fixture(scope="module")
def field() -> Grid:
    rng = np.random.default_rng(8)
    return Grid(mixture_of_gaussians((30, 30), rng, n_components=6, width_range=(0.05, 0.15)))


def _same_paths(a, b) -> bool:
    return all(np.array_equal(p, q) for p, q in zip(a.paths, b.paths, strict=True))


# --- exact prediction ------------------------------------------------------------------------------------------


def test_coordinated_is_the_sequential_team_without_a_message(field, theta):
    seq = simulate_team(field, "sequential", 3, 60, "same", seed=4, policy=theta)
    for kw in (dict(comm_range=0.0), dict(comm_range=0.2, comm_period=10), dict(comm_range=None, comm_period=1)):
        co = simulate_team(field, "coordinated", 3, 60, "same", seed=4, policy=theta, **kw)
        assert _same_paths(co, seq), kw
    assert co.total_bytes > 0 and seq.total_bytes == 0  # the reference shares one model: it sends nothing


def test_tie_breaking_is_deterministic_and_splits_a_shared_start(field, theta):
    a = simulate_team(field, "coordinated", 2, 40, "same", seed=11, policy=theta, comm_range=0.0)
    b = simulate_team(field, "coordinated", 2, 40, "same", seed=11, policy=theta, comm_range=0.0)
    assert _same_paths(a, b)
    assert tuple(a.paths[0][0]) == tuple(a.paths[1][0])
    # boat 1 decides after seeing boat 0's move: it never steps where boat 0 just went, and the overlap is small
    assert all(tuple(a.paths[1][t]) != tuple(a.paths[0][t]) for t in range(1, 41))
    assert a.metrics["overlap"] < 0.1


def test_coordinated_beats_the_paper_policy_from_a_shared_start(field, theta):
    co, pol = [], []
    for seed in range(4):
        kw = dict(seed=seed, policy=theta, comm_range=0.2, comm_period=10)
        co.append(simulate_team(field, "coordinated", 3, 120, "same", **kw).metrics["discounted_reward"])
        pol.append(simulate_team(field, "policy", 3, 120, "same", **kw).metrics["discounted_reward"])
    assert np.mean(co) > 1.05 * np.mean(pol)


def test_message_loss_cannot_hurt_an_exact_model(field, theta):
    # only as evidence of failure could silence matter; with failure detection out of reach it cannot
    calm = CoordinationSettings(misses=1000)
    kw = dict(seed=2, policy=theta, comm_range=None, comm_period=5, coordination=calm)
    clean = simulate_team(field, "coordinated", 3, 80, "same", **kw)
    lossy = simulate_team(field, "coordinated", 3, 80, "same", loss=0.5, **kw)
    assert lossy.messages_lost.sum() > 0
    assert _same_paths(clean, lossy)
    # with the default rule, heavy loss may make a boat suspect a teammate; it recovers when it hears it again
    kw["coordination"] = None
    suspicious = simulate_team(field, "coordinated", 3, 80, "same", loss=0.5, keep_brains=True, **kw)
    brains = suspicious.brains
    assert any(b.declared for b in brains)
    assert all(not b.down for b in brains)  # everybody was heard again: nobody stays declared down
    pol = simulate_team(field, "policy", 3, 80, "same", loss=0.5, **kw)
    assert suspicious.metrics["discounted_reward"] > pol.metrics["discounted_reward"]


def test_maxima_split_the_maxima_from_the_first_step():
    s = np.zeros((1, 21))
    s[0, 20], s[0, 0] = 10.0, 9.0
    corridor = Grid(s)
    res = simulate_team(corridor, "maxima", 2, 40, [(0, 10)], seed=0, comm_range=0.0)
    assert tuple(res.paths[0][1]) == (0, 11) and tuple(res.paths[1][1]) == (0, 9)  # no message needed
    assert res.metrics["discounted_reward"] == pytest.approx(10 * 0.99**10 + 9 * 0.99**10)
    ref = simulate_team(corridor, "sequential_maxima", 2, 40, [(0, 10)], seed=0)
    assert _same_paths(res, ref)


def test_maxima_survivor_takes_over_a_failed_boats_maximum():
    s = np.zeros((1, 21))
    s[0, 20], s[0, 0] = 10.0, 9.0
    res = simulate_team(Grid(s), "maxima", 2, 60, [(0, 10)], seed=0, comm_period=1, failures={0: 3},
                        keep_brains=True)
    # boat 0 headed for (0, 20) and died at t=3; boat 1 hears nothing where it expects boat 0 and takes over
    assert tuple(res.paths[1][10]) == (0, 0) and (0, 20) in {tuple(c) for c in res.paths[1].tolist()}
    assert res.brains[1].declared and res.metrics["per_boat_total"] == [0.0, 19.0]


# --- degradation ------------------------------------------------------------------------------------------------


def test_a_failed_teammate_is_declared_down_and_its_claims_given_back(field, theta):
    kw = dict(seed=3, policy=theta, comm_range=None, comm_period=5, failures={0: 20}, keep_brains=True)
    co = simulate_team(field, "coordinated", 2, 120, "same", **kw)
    survivor: CoordinatedBrain = co.brains[1]
    assert [j for j, _ in survivor.declared] == [0]
    step = survivor.declared[0][1]
    assert 20 < step <= 20 + 5 * (survivor.settings.misses + 2)  # within a few silent instants
    model = survivor.model
    assert not model.alive[0] and not model.pending[0] and model.claims.min() >= 0
    # every cell boat 0 was predicted to visit after its last report but never did has its value back
    visited = {tuple(c) for p in co.paths for c in p.tolist()}
    for cell in model.paths[0][21:]:
        if cell is not None and cell not in visited and not model.cleared[cell]:
            assert model.belief.value(cell) == pytest.approx(field.scores[cell])
    silent = simulate_team(field, "coordinated", 2, 120, "same", **{**kw, "comm_range": 0.0})
    assert co.metrics["discounted_reward"] > silent.metrics["discounted_reward"]  # detection paid off


def test_a_teammate_off_the_model_is_corrected_from_its_report(field, theta):
    roster = Roster(((15, 15), (15, 15)), seed=5)
    opts = MethodOptions(coordination=CoordinationSettings(comm_range_cells=100.0, comm_period=1))
    a = BoatMission.with_method("coordinated", field, 0, roster, theta, opts, comm_period=1)
    b = BoatMission.with_method("coordinated", field, 1, roster, theta, opts, comm_period=1)
    a.start((15, 15))
    b.start((15, 15))
    for t in range(1, 4):
        for m in (a, b):
            m.decide()
            m.sample(None, t)
    # boat 0 is pushed off its plan (a ROS boat blown sideways): it samples a cell its model did not choose
    brain_b: CoordinatedBrain = b.brain
    a.decide()
    predicted = a.target
    off = next(c for c in ((a.cell[0] + dr, a.cell[1] + dc) for dr, dc in ((1, 0), (0, 1), (-1, 0), (0, -1)))
               if c != predicted and field.is_navigable(c))
    a.sample(off, 4)
    b.decide()
    b.sample(None, 4)
    msg = decode_visits(a.broadcast(4))
    assert (msg.version, msg.step, msg.position) == (2, 4, off)
    before = brain_b.corrections
    b.hear(msg)
    assert brain_b.corrections == before + 1
    model = brain_b.model
    assert model.paths[0][4] == off and tuple(model.cells[0]) == off and model.cleared[off]
    assert predicted not in model.pending[0].values()
    # the re-anchored stream is the teammate's own: the next prediction is what boat 0 decides itself
    assert model.brains[0].rng.bit_generator.state == a.brain.rng.bit_generator.state


def test_a_corrected_lookahead_teammate_keeps_the_plan_it_announced(field, theta):
    from asv_sampling.core.lookahead import LookaheadConfig

    roster = Roster(((15, 15), (15, 15)), seed=5)
    opts = MethodOptions(horizon=30, lookahead=LookaheadConfig(depth=10, rollouts=0, branches=2, targets=2),
                         coordination=CoordinationSettings(comm_range_cells=100.0, comm_period=1))
    a, b = (BoatMission.with_method("lookahead", field, i, roster, theta, opts, comm_period=1) for i in (0, 1))
    a.start((15, 15))
    b.start((15, 15))
    a.decide()
    off = next(c for c in ((16, 15), (15, 16), (14, 15), (15, 14)) if c != a.target)
    a.sample(off, 1)  # pushed off its plan
    a.decide()  # it plans afresh from where it is
    msg = decode_visits(a.broadcast(1))
    plan = a.brain.own.plan
    assert plan and msg.intents == tuple(plan[:4])
    b.hear(msg)  # from ahead of b's model: judged when b's model reaches step 1, i.e. when b decides it
    b.decide()
    mate = b.brain.model.brains[0]
    assert b.brain.corrections == 1
    assert mate.cell == off and mate.plan == list(msg.intents)


def test_reports_from_a_plain_teammate_are_facts(field, theta):
    roster = Roster(((3, 3), (20, 20)), seed=1)
    b = BoatMission.with_method("coordinated", field, 1, roster, theta)
    b.start((20, 20))
    from asv_sampling.core.comms import encode_visits

    b.hear(decode_visits(encode_visits(0, 0, [(5, 5), (5, 6)])))
    model = b.brain.model
    assert model.cleared[5, 5] and model.cleared[5, 6] and model.belief.value((5, 6)) == 0.0


def test_asynchronous_boats_reproduce_the_simulation(field, theta):
    """Boats stepping at their own pace, messages arriving late and out of order: the fleet still follows
    the exact model (the ROS situation)."""
    k, horizon, seed = 3, 40, 9
    ref = simulate_team(field, "coordinated", k, horizon, "same", seed=seed, policy=theta, comm_range=0.0)
    start = tuple(int(x) for x in ref.starts[0])
    roster = Roster((start,) * k, seed)
    # lag: a teammate may run this many steps behind before its silence counts (the node sizes it to the fleet)
    opts = MethodOptions(horizon=horizon, coordination=CoordinationSettings(comm_range_cells=1e9, comm_period=3, lag=60))
    missions = [BoatMission.with_method("coordinated", field, i, roster, theta, opts, comm_period=3)
                for i in range(k)]
    for m in missions:
        m.start(start)
    rng = np.random.default_rng(0)
    in_flight: list[tuple[float, int, bytes]] = []
    now = 0.0
    while any(len(m.visited) <= horizon for m in missions):
        now += 1.0
        i = int(rng.integers(k))  # a random boat makes progress
        m = missions[i]
        if len(m.visited) <= horizon:
            if m.decide() is not None:
                m.sample(None, now)
                data = m.broadcast()
                if data is not None:
                    in_flight.extend((now + float(rng.uniform(0, 30)), j, data) for j in range(k) if j != i)
        due = [x for x in in_flight if x[0] <= now]
        in_flight = [x for x in in_flight if x[0] > now]
        for _, j, data in sorted(due, key=lambda x: -x[0]):  # newest first: out of order
            missions[j].hear(decode_visits(data))
    for i, m in enumerate(missions):
        assert m.visited == [tuple(int(x) for x in c) for c in ref.paths[i].tolist()]
        assert m.brain.corrections == 0


def test_resumed_coordinated_boat_rebuilds_its_model(field, theta, tmp_path):
    roster = Roster(((15, 15), (15, 15)), seed=2)
    ref = simulate_team(field, "coordinated", 2, 30, [(15, 15)], seed=2, policy=theta, comm_range=0.0)
    m = BoatMission.with_method("coordinated", field, 1, roster, theta)
    header = m.journal_header(2, theta, False, "boat1")
    m.open_journal(str(tmp_path / "j.jsonl"), header)
    m.start((15, 15))
    for t in range(1, 15):
        m.decide()
        m.sample(None, t)
    again = BoatMission.with_method("coordinated", field, 1, roster, theta)
    assert again.resume_journal(str(tmp_path / "j.jsonl"), header)
    for t in range(15, 31):
        again.decide()
        again.sample(None, t)
    assert again.visited == [tuple(int(x) for x in c) for c in ref.paths[1].tolist()]


# --- the factory ------------------------------------------------------------------------------------------------


def test_references_need_the_whole_team(field, theta):
    with pytest.raises(MethodError, match="reference"):
        make_brain("sequential", field, 0, Roster(((1, 1),), 0), theta)
    with pytest.raises(MethodError, match="not one of"):
        make_brain("telepathy", field, 0, Roster(((1, 1),), 0), theta)
    with pytest.raises(MethodError, match="needs a policy"):
        make_brain("coordinated", field, 0, Roster(((1, 1),), 0), None)


def test_stream_of_a_teammate_after_n_decisions(field, theta):
    model = TeamModel(field, Roster(((1, 1), (2, 2)), 7), "policy", [theta, theta])
    rng = np.random.default_rng([7, 1])
    rng.random(13)
    assert model.stream(1, 13).random() == rng.random()


def test_a_large_lookahead_fleet_is_predicted_exactly_by_every_planner(theta):
    """Fleets beyond ``SMALL_FLEET`` replan every few steps and roll out their nearest teammates only: still a
    deterministic function of the model, so boats each running their own model (the ROS planners, no shared
    memo) follow the simulation's paths with no correction."""
    from asv_sampling.core.lookahead import LookaheadConfig

    grid = Grid(mixture_of_gaussians((20, 20), np.random.default_rng(4), n_components=6, width_range=(0.05, 0.15)))
    k, horizon, seed = 6, 16, 3
    cfg = LookaheadConfig(depth=12, rollouts=1, branches=2, targets=2)
    assert cfg.for_fleet(k).replan > 1 and cfg.for_fleet(k).mates < k - 1
    ref = simulate_team(grid, "lookahead", k, horizon, "same", seed=seed, policy=theta, comm_range=None,
                        comm_period=4, lookahead=cfg, keep_brains=True)
    assert all(b.corrections == 0 for b in ref.brains)
    start = tuple(int(x) for x in ref.starts[0])
    opts = MethodOptions(horizon=horizon, lookahead=cfg,
                         coordination=CoordinationSettings(comm_range_cells=0.0, comm_period=4))
    for i in (0, k - 1):
        m = BoatMission.with_method("lookahead", grid, i, Roster((start,) * k, seed), theta, opts)
        m.start(start)
        while len(m.visited) <= horizon and m.decide() is not None:
            m.sample()
        assert m.visited == [tuple(int(x) for x in c) for c in ref.paths[i].tolist()]
