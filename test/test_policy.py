"""Gibbs policy: masking, ∇log π vs finite differences, reproducible draws, symmetry, baselines."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.core.actions import step, valid_mask
from asv_sampling.core.features import Belief, FeatureLayout
from asv_sampling.core.grid import Grid
from asv_sampling.core.policy import GreedyPolicy, Policy, RandomWalkPolicy, ThetaError

COMBOS = [(a, p) for a in ("four", "heading3") for p in ("per_action", "rotation_shared")]


def _setup(seed=0, shape=(15, 12), layout=None):
    rng = np.random.default_rng(seed)
    nav = rng.random(shape) > 0.15
    grid = Grid(rng.random(shape) ** 2, nav)
    return rng, grid, Belief(grid, layout or FeatureLayout("multires", 3, contrast=True))


def _random_policy(rng, action_set, param, layout):
    p = Policy(layout, action_set, param)
    p.theta = rng.normal(0, 1.0, p.n_parameters)
    return p


@pytest.mark.parametrize("action_set,param", COMBOS)
def test_probabilities_mask_invalid_moves_and_sum_to_one(action_set, param):
    rng, grid, belief = _setup()
    pol = _random_policy(rng, action_set, param, belief.layout)
    for r, c in [(0, 0), (14, 11), (7, 0), (3, 5), (10, 10)]:
        if not grid.navigable[r, c]:
            continue
        for h in range(8):
            probs = pol.probabilities(belief, (r, c), h)
            valid = valid_mask(grid.navigable, action_set, (r, c), h)
            assert np.all(probs[~valid] == 0.0)
            if valid.any():
                assert probs.sum() == pytest.approx(1.0)
                assert np.all(probs[valid] > 0)
            else:
                assert pol.act(belief, (r, c), h, rng) is None


@pytest.mark.parametrize("action_set,param", COMBOS)
def test_grad_log_prob_matches_finite_differences(action_set, param):
    rng, grid, belief = _setup(1)
    belief.zero_many([(5, 5), (5, 6), (6, 6)])
    pol = _random_policy(rng, action_set, param, belief.layout)
    cell, heading = (6, 5), 3
    nav = grid.navigable
    for dr, dc in [(0, 0), (1, 0), (0, 1), (-1, 0), (0, -1), (1, 1)]:  # land may sit next to the test cell
        nav_ok = valid_mask(nav, action_set, (6 + dr, 5 + dc), heading)
        if grid.navigable[6 + dr, 5 + dc] and nav_ok.any():
            cell = (6 + dr, 5 + dc)
            break
    probs = pol.probabilities(belief, cell, heading)
    eps = 1e-6
    for a in np.flatnonzero(probs > 0):
        g = pol.grad_log_prob(belief, cell, heading, int(a))
        fd = np.empty_like(g)
        base = pol.theta.copy()
        for i in range(base.size):
            tp, tm = base.copy(), base.copy()
            tp[i] += eps
            tm[i] -= eps
            pol.theta = tp
            lp = np.log(pol.probabilities(belief, cell, heading)[a])
            pol.theta = tm
            lm = np.log(pol.probabilities(belief, cell, heading)[a])
            fd[i] = (lp - lm) / (2 * eps)
        pol.theta = base
        np.testing.assert_allclose(g, fd, atol=1e-6)


def test_act_draws_exactly_once_and_is_reproducible():
    rng, grid, belief = _setup(2)
    pol = _random_policy(rng, "four", "per_action", belief.layout)
    cell = (7, 6) if grid.navigable[7, 6] else tuple(grid.navigable_cells()[0])
    for greedy in (False, True):
        a = np.random.default_rng(42)
        b = np.random.default_rng(42)
        pol.act(belief, cell, 0, a, greedy=greedy)
        b.random()
        assert a.random() == b.random()
    seq1 = [pol.act(belief, cell, 0, np.random.default_rng(s)) for s in range(20)]
    seq2 = [pol.act(belief, cell, 0, np.random.default_rng(s)) for s in range(20)]
    assert seq1 == seq2


def test_sampling_frequencies_follow_probabilities_and_greedy_is_argmax():
    rng, grid, belief = _setup(3)
    pol = _random_policy(rng, "four", "per_action", belief.layout)
    cell = next(tuple(c) for c in grid.navigable_cells() if valid_mask(grid.navigable, "four", tuple(c), 0).sum() == 4)
    probs = pol.probabilities(belief, cell, 0)
    draws = np.array([pol.act(belief, cell, 0, rng) for _ in range(4000)])
    freq = np.bincount(draws, minlength=4) / draws.size
    np.testing.assert_allclose(freq, probs, atol=0.03)
    assert pol.act(belief, cell, 0, rng, greedy=True) == int(np.argmax(probs))


def test_rotation_shared_is_equivariant_under_a_quarter_turn():
    """Turning the map turns the policy: exact for rotation_shared with 90-degree rotations."""
    rng, grid, belief = _setup(4, shape=(11, 11))
    pol = _random_policy(rng, "four", "rotation_shared", belief.layout)
    rot = Grid(np.rot90(grid.scores), np.rot90(grid.navigable))  # (r, c) -> (W-1-c, r); (dr, dc) -> (-dc, dr)
    rbel = Belief(rot, belief.layout)
    moves = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    for r, c in [(5, 5), (2, 8), (0, 3), (10, 10)]:
        if not grid.navigable[r, c]:
            continue
        p = pol.probabilities(belief, (r, c), 0)
        q = pol.probabilities(rbel, (10 - c, r), 0)
        for a, (dr, dc) in enumerate(moves):
            np.testing.assert_allclose(q[moves.index((-dc, dr))], p[a], rtol=1e-9, atol=1e-12)


def test_step_conventions():
    pol4 = Policy(FeatureLayout("multires", 2), "four")
    assert pol4.step((3, 3), 0, 0) == ((4, 3), 2)  # N: +row, heading N
    assert pol4.step((3, 3), 0, 1) == ((3, 4), 0)  # E
    pol3 = Policy(FeatureLayout("multires", 2), "heading3")
    assert pol3.step((3, 3), 0, 0) == ((4, 4), 1)  # heading E, turn left -> NE
    assert pol3.step((3, 3), 0, 1) == ((3, 4), 0)
    assert pol3.step((3, 3), 0, 2) == ((2, 4), 7)  # turn right -> SE
    assert step("heading3", (0, 0), 7, 2) == ((-1, 0), 6)
    with pytest.raises(ValueError, match="heading"):
        pol3.step((3, 3), 9, 0)


def test_no_valid_move_returns_none_and_greedy_and_random_baselines():
    nav = np.zeros((5, 5), bool)
    nav[2, 2] = True
    grid = Grid(np.ones((5, 5)), nav)
    b = Belief(grid)
    rng = np.random.default_rng(0)
    for pol in (Policy(), RandomWalkPolicy(), GreedyPolicy()):
        assert pol.act(b, (2, 2), 0, rng) is None
    scores = np.zeros((5, 5))
    scores[3, 2] = 1.0  # north neighbour of the centre is the best
    g = Belief(Grid(scores))
    assert all(GreedyPolicy().act(g, (2, 2), 0, np.random.default_rng(s)) == 0 for s in range(10))
    walk = [RandomWalkPolicy().act(g, (2, 2), 0, np.random.default_rng(s)) for s in range(60)]
    assert set(walk) == {0, 1, 2, 3}


def test_policy_rejects_bad_theta_and_options():
    with pytest.raises(ThetaError, match="needs 99"):
        Policy(FeatureLayout("multires", 2), "heading3", "per_action", np.zeros(5))
    with pytest.raises(ThetaError, match="non-finite"):
        Policy(FeatureLayout("multires", 2), "four", "rotation_shared", np.full(33, np.nan))
    with pytest.raises(ValueError, match="action_set"):
        Policy(action_set="eight")
    with pytest.raises(ValueError, match="parametrization"):
        Policy(parametrization="shared")
