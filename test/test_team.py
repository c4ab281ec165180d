"""Team simulator: online brains, communication wiring, failures, starts, determinism, navigability."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.core.astar import astar
from asv_sampling.core.comms import encode_visits
from asv_sampling.core.features import Belief, FeatureLayout
from asv_sampling.core.fields import mixture_of_gaussians
from asv_sampling.core.grid import Grid
from asv_sampling.core.online import ShapingBrain
from asv_sampling.core.policy import Policy
from asv_sampling.core.team import TeamError, resolve_starts, simulate_team

METHODS = ("policy", "maxima", "random", "shaping")


def informed_policy(action_set: str = "four") -> Policy:
    """A hand-set θ that prefers moving towards the mass in each ring (no training needed for tests)."""
    layout = FeatureLayout()
    k = layout.n_features()
    if action_set == "four":
        theta = np.zeros((4, k))
        for a, d in enumerate((2, 0, 6, 4)):  # N, E, S, W as ring directions
            for lev in range(layout.levels):
                theta[a, lev * 16 + d] = 8.0 / (lev + 1)
    else:  # heading frame: entry 0 is the heading; actions turn left (+1), straight (0), right (-1)
        theta = np.zeros((3, k))
        for a, d in enumerate((1, 0, 7)):
            for lev in range(layout.levels):
                theta[a, lev * 16 + d] = 8.0 / (lev + 1)
    return Policy(layout, action_set, "per_action", theta.ravel())


@pytest.fixture(scope="module")
def field() -> Grid:
    return Grid(mixture_of_gaussians((24, 28), np.random.default_rng(11)))


@pytest.fixture(scope="module")
def lake() -> Grid:
    """A field with an island and a peninsula: land cells must never be entered."""
    rng = np.random.default_rng(4)
    nav = np.ones((20, 20), dtype=bool)
    nav[6:12, 6:12] = False
    nav[15, 0:14] = False
    return Grid(mixture_of_gaussians((20, 20), rng), nav)


# --- determinism and navigability ------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_result(field, method):
    kw = dict(seed=7, policy=informed_policy(), comm_range=0.3, comm_period=5, loss=0.3, gossip=True)
    a = simulate_team(field, method, 3, 40, "random", **kw)
    b = simulate_team(field, method, 3, 40, "random", **kw)
    assert all(np.array_equal(p, q) for p, q in zip(a.paths, b.paths, strict=True))
    assert a.messages.tolist() == b.messages.tolist() and a.bytes.tolist() == b.bytes.tolist()
    assert a.messages_lost.tolist() == b.messages_lost.tolist()
    assert a.metrics["discounted_reward"] == b.metrics["discounted_reward"]
    assert all(p.shape == (41, 2) for p in a.paths)


@pytest.mark.parametrize("method", ["policy", "random", "shaping"])
def test_different_seed_different_paths(field, method):
    a = simulate_team(field, method, 2, 30, "same", seed=1, policy=informed_policy())
    b = simulate_team(field, method, 2, 30, "same", seed=2, policy=informed_policy())
    assert not all(np.array_equal(p, q) for p, q in zip(a.paths, b.paths, strict=True))


@pytest.mark.parametrize(
    "method,action_set",
    [(m, "four") for m in METHODS] + [("policy", "heading3"), ("shaping", "heading3")],  # maxima, random: 4-conn
)
def test_boats_never_enter_land(lake, method, action_set):
    res = simulate_team(
        lake, method, 4, 120, "random", seed=3, policy=informed_policy(action_set), comm_range=0.2, comm_period=7
    )
    for p in res.paths:
        assert lake.navigable[p[:, 0], p[:, 1]].all()
        steps = np.abs(np.diff(p, axis=0))
        assert (steps.max(axis=1) <= 1).all()
        if action_set == "four":
            assert (steps.sum(axis=1) <= 1).all()


# --- the RNG contract the ROS planner relies on ------------------------------------------------------------


def test_policy_boat_replays_from_its_own_rng(field):
    pol = informed_policy()
    res = simulate_team(field, "policy", 3, 50, "corners", seed=21, policy=pol, comm_range=0.0)
    for i in range(3):
        rng = np.random.default_rng([21, i])
        belief = Belief(field, pol.layout)
        cell, heading = tuple(res.paths[i][0]), 0
        belief.zero(cell)
        replay = [cell]
        for _ in range(50):
            a = pol.act(belief, cell, heading, rng)
            if a is not None:
                cell, heading = pol.step(cell, heading, a)
                belief.zero(cell)
            replay.append(cell)
        assert np.array_equal(np.array(replay), res.paths[i])


def test_loss_draws_come_from_their_own_stream(field):
    # loss draws must not perturb the boats' own RNG streams
    a = simulate_team(field, "policy", 2, 40, "corners", seed=5, policy=informed_policy(), comm_range_m=0.0)
    b = simulate_team(field, "random", 2, 40, "corners", seed=5, comm_range=1.0, loss=0.9)
    c = simulate_team(field, "random", 2, 40, "corners", seed=5, comm_range=1.0, loss=0.0)
    assert all(np.array_equal(p, q) for p, q in zip(b.paths, c.paths, strict=True))  # random walk ignores belief
    assert a.messages.sum() == 0 and b.messages_lost.sum() > 0


# --- communication wiring ------------------------------------------------------------------------------------


def test_broadcast_every_k_and_heard_visits_are_zeroed(field):
    res = simulate_team(field, "random", 3, 35, "corners", seed=2, comm_period=10, keep_brains=True)
    assert res.messages.tolist() == [3, 3, 3]  # t = 10, 20, 30
    for i, p in enumerate(res.paths):
        expected = 0
        for seq, (lo, hi) in enumerate([(0, 10), (11, 20), (21, 30)]):
            expected += len(encode_visits(i, seq, list(dict.fromkeys(map(tuple, p[lo:hi + 1].tolist())))))
        assert res.bytes[i] == expected
    assert res.messages_received.tolist() == [6, 6, 6]
    values0 = res.brains[0].belief.values
    known = {tuple(c) for c in res.paths[0].tolist()}
    for j in (1, 2):
        heard = res.paths[j][:31]
        assert (values0[heard[:, 0], heard[:, 1]] == 0).all()
        known |= {tuple(c) for c in heard.tolist()}
    unheard = {tuple(c) for j in (1, 2) for c in res.paths[j][31:].tolist()} - known
    assert unheard and all(values0[c] > 0 for c in unheard)


def test_no_communication_means_no_zeroing(field):
    res = simulate_team(field, "random", 2, 30, "corners", seed=2, comm_range=0.0, keep_brains=True)
    own = {tuple(c) for c in res.paths[0].tolist()}
    other = [tuple(c) for c in res.paths[1].tolist() if tuple(c) not in own and field.scores[tuple(c)] > 0]
    assert other and all(res.brains[0].belief.values[c] > 0 for c in other)
    assert res.messages.sum() == 0


def test_range_gates_delivery_in_the_simulator():
    # D_max = 50 cells; boats stuck on one-cell islands 5 cells apart (3, 4): exactly at 10 % of D_max they hear each other
    nav = np.zeros((30, 40), dtype=bool)
    nav[10, 10] = nav[13, 14] = True
    g = Grid(np.ones((30, 40)), nav)
    starts = [(10, 10), (13, 14)]
    at = simulate_team(g, "random", 2, 10, starts, seed=0, comm_range=0.1, comm_period=5)
    beyond = simulate_team(g, "random", 2, 10, starts, seed=0, comm_range=0.0999, comm_period=5)
    assert at.messages_received.tolist() == [1, 1]  # only the start cell was ever new: one message each
    assert beyond.messages_received.tolist() == [0, 0] and beyond.messages.tolist() == [1, 1]


# --- failures --------------------------------------------------------------------------------------------------


def test_failed_boat_stops_and_its_unsent_visits_are_lost():
    g = Grid(np.ones((15, 15)))
    res = simulate_team(
        g, "policy", 2, 30, [(0, 0), (14, 14)], seed=9, comm_period=5, failures={1: 7}, keep_brains=True,
        policy=informed_policy(),
    )
    p1 = res.paths[1]
    assert (p1[7:] == p1[7]).all()
    assert res.messages[1] == 1  # broadcast at t=5 only
    sent = {tuple(c) for c in p1[:6].tolist()}
    assert res.lost_cells == {1: len({tuple(c) for c in p1[6:8].tolist()})}  # visits since the last broadcast
    unsent = {tuple(c) for c in p1[6:8].tolist()} - sent
    values0 = res.brains[0].belief.values
    own0 = {tuple(c) for c in res.paths[0].tolist()}
    assert all(values0[c] == 0 for c in sent)
    assert unsent - own0 and all(values0[c] > 0 for c in unsent - own0)
    assert res.metrics["per_boat_total"][1] == len({tuple(c) for c in p1[:8].tolist()})


def test_failure_at_a_broadcast_instant_loses_that_broadcast():
    g = Grid(np.ones((10, 10)))
    res = simulate_team(g, "random", 2, 20, "corners", seed=1, comm_period=5, failures=[(0, 10)])
    assert res.messages.tolist() == [1, 4]
    assert (res.paths[0][10:] == res.paths[0][10]).all()
    with pytest.raises(TeamError, match="failures: boat 5"):
        simulate_team(g, "random", 2, 5, "corners", seed=1, failures={5: 3})


# --- maxima search (the paper's baseline, claims only heard: maxima_paper; the coordinated one: test_coordination) -


def _corridor() -> Grid:
    s = np.zeros((1, 21))
    s[0, 20], s[0, 0] = 10.0, 9.0
    return Grid(s)


def test_maxima_claims_split_the_team():
    res = simulate_team(_corridor(), "maxima_paper", 2, 40, [(0, 10)], seed=0, comm_period=1)
    assert tuple(res.paths[0][10]) == (0, 20)  # boat 0 keeps the top maximum
    assert tuple(res.paths[1][1]) == (0, 11)  # boat 1 started for it too, then heard boat 0's claim ...
    assert tuple(res.paths[1][12]) == (0, 0)  # ... and took the second maximum
    assert res.metrics["discounted_reward"] == pytest.approx(10 * 0.99**10 + 9 * 0.99**12)
    assert (res.paths[0][10:] == (0, 20)).all() and (res.paths[1][12:] == (0, 0)).all()  # nothing left


def test_maxima_without_communication_chases_the_same_maximum():
    res = simulate_team(_corridor(), "maxima_paper", 2, 40, [(0, 10)], seed=0, comm_range=0.0)
    assert np.array_equal(res.paths[0], res.paths[1])
    assert tuple(res.paths[0][30]) == (0, 0)
    assert res.metrics["discounted_reward"] == pytest.approx(10 * 0.99**10 + 9 * 0.99**30)
    assert res.metrics["per_boat_total"] == [19.0, 0.0]


def test_maxima_follows_a_shortest_path_round_walls_and_ignores_unreachable_water():
    s = np.zeros((7, 9))
    s[0, 8] = 5.0
    s[3, 6] = 50.0  # in a pond nobody can reach
    nav = np.ones((7, 9), dtype=bool)
    nav[0:6, 3] = False  # a wall with a gap at the top row
    nav[2, 6] = nav[4, 6] = nav[3, 5] = nav[3, 7] = False
    g = Grid(s, nav)
    res = simulate_team(g, "maxima", 1, 30, [(0, 0)], seed=0)
    n = len(astar(g, (0, 0), (0, 8))) - 1
    assert n == 20  # up 6, across 4, down 6, across 4
    assert tuple(res.paths[0][n]) == (0, 8) and (res.paths[0][n:] == (0, 8)).all()
    assert res.metrics["total_reward"] == 5.0
    assert g.navigable[res.paths[0][:, 0], res.paths[0][:, 1]].all()


def test_maxima_retargets_when_the_target_is_zeroed_by_a_teammate():
    s = np.zeros((3, 15))
    s[0, 14], s[2, 14], s[0, 0] = 3.0, 2.5, 2.0
    g = Grid(s)
    # boat 1 sits next to the top maximum; boat 0 heads for it from afar, hears the visit and turns round
    res = simulate_team(g, "maxima_paper", 2, 30, [(0, 4), (0, 13)], seed=0, comm_period=2)
    assert [tuple(c) for c in res.paths[1][1:4].tolist()] == [(0, 14), (1, 14), (2, 14)]
    assert res.paths[0][:4].tolist() == [[0, 4], [0, 5], [0, 6], [0, 5]]  # heard at t=2, re-targets at t=3
    assert tuple(res.paths[0][8]) == (0, 0)
    assert res.metrics["total_reward"] == pytest.approx(7.5)


def test_maxima_survivor_takes_over_a_failed_boats_claim():
    res = simulate_team(_corridor(), "maxima_paper", 2, 40, [(0, 10)], seed=0, comm_period=1, failures={0: 3})
    # boat 0 claimed (0, 20) and died at t=3; its claim expires and boat 1 goes back for it after (0, 0)
    assert tuple(res.paths[1][12]) == (0, 0) and tuple(res.paths[1][32]) == (0, 20)
    assert res.metrics["per_boat_total"] == [0.0, 19.0]


# --- shaping (paper Eq. 6) ---------------------------------------------------------------------------------------


def test_shaping_weights_follow_eq6(field):
    pol = informed_policy()
    brain = ShapingBrain(field, 0, (0, 0), np.random.default_rng(0), pol, Belief(field, pol.layout),
                         {1: (0, 10), 2: (20, 0)})
    w = brain.weights()
    for cell in [(0, 0), (5, 5), (23, 27), (0, 10)]:
        num = np.hypot(cell[0] - 0, cell[1] - 10) + np.hypot(cell[0] - 20, cell[1] - 0)
        assert w[cell] == pytest.approx(num / max(np.hypot(*cell), 1.0))
    assert brain.belief.values.sum() == pytest.approx(brain.base.values.sum())
    lone = ShapingBrain(field, 0, (0, 0), np.random.default_rng(0), pol, Belief(field, pol.layout), {})
    assert (lone.weights() == 1).all()


def test_shaping_boats_learn_positions_from_broadcasts(field):
    res = simulate_team(field, "shaping", 3, 20, "corners", seed=4, policy=informed_policy(), comm_period=10,
                        keep_brains=True)
    b0 = res.brains[0]
    assert b0.others == {1: tuple(res.paths[1][20].tolist()), 2: tuple(res.paths[2][20].tolist())}
    heard = res.paths[1][:21]
    assert (b0.base.values[heard[:, 0], heard[:, 1]] == 0).all()
    assert (b0.belief.values[heard[:, 0], heard[:, 1]] == 0).all()
    assert res.bytes[0] > 0 and res.messages[0] == 2


# --- starts and input errors --------------------------------------------------------------------------------------


def test_resolve_starts(lake):
    same = resolve_starts(lake, "same", 2)[0]
    assert lake.is_navigable(same) and same == resolve_starts(lake, "same", 1)[0]
    d = [np.hypot(r - 9.5, c - 9.5) for r, c in lake.navigable_cells()]
    assert np.hypot(same[0] - 9.5, same[1] - 9.5) == pytest.approx(min(d))
    assert resolve_starts(lake, "corners", 5) == [(0, 0), (19, 19), (0, 19), (19, 0), (0, 0)]
    assert resolve_starts(lake, "3,4;5, 6", 2) == [(3, 4), (5, 6)]
    assert resolve_starts(lake, "3,4", 3) == [(3, 4)] * 3
    r1 = resolve_starts(lake, "random", 6, np.random.default_rng(1))
    assert r1 == resolve_starts(lake, "random", 6, np.random.default_rng(1))
    assert len(set(r1)) == 6 and all(lake.is_navigable(c) for c in r1)
    nav = np.ones((5, 5), dtype=bool)
    nav[0, 0] = False
    assert resolve_starts(Grid(np.ones((5, 5)), nav), "corners", 1) == [(0, 1)]


@pytest.mark.parametrize(
    "spec,match",
    [("middle", "not one of"), ("3;4", "ROW,COL"), ("a,b", "integers"), ("7,7", "not navigable"),
     ("99,0", "outside"), ("1,1;2,2;3,3", "3 cells given for 2 boats")],
)
def test_bad_starts_name_the_value(lake, spec, match):
    with pytest.raises(TeamError, match=match):
        resolve_starts(lake, spec, 2)


def test_bad_arguments(field):
    with pytest.raises(TeamError, match="method 'darp'"):
        simulate_team(field, "darp", 2, 10, seed=0)
    with pytest.raises(TeamError, match="seed"):
        simulate_team(field, "random", 2, 10, seed=-1)
    with pytest.raises(TeamError, match="comm_range"):
        simulate_team(field, "random", 2, 10, seed=0, comm_range=2.0)
    with pytest.raises(TeamError, match="loss"):
        simulate_team(field, "random", 2, 10, seed=0, loss=-0.5)
    with pytest.raises(TeamError, match="2 policies given for 3 boats"):
        simulate_team(field, "policy", 3, 10, seed=0, policy=[informed_policy()] * 2)


def test_per_boat_policies(field):
    walker = Policy(FeatureLayout(), "four", "per_action")  # θ = 0: a uniform walk
    res = simulate_team(field, "policy", 2, 60, "same", seed=3, policy=[informed_policy(), walker])
    solo = simulate_team(field, "policy", 1, 60, "same", seed=3, policy=informed_policy())
    assert np.array_equal(res.paths[0][:11], solo.paths[0][:11])  # boat 0 alone until the first broadcast
    assert res.metrics["per_boat_total"][0] > res.metrics["per_boat_total"][1]
