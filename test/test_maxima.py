"""Maxima search as good as it honestly can be (issue 20): nearest of equal maxima, the best shortest path,
legs planned again when a teammate takes a cell of them; the literal ``maxima_paper`` kept as published."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from asv_sampling.core.astar import UNREACHED, astar, best_shortest_path, distances
from asv_sampling.core.grid import Grid
from asv_sampling.core.online import MaximaBrain, PaperMaximaBrain, components
from asv_sampling.core.team import simulate_team


def _brain(grid: Grid, start, cls=MaximaBrain) -> MaximaBrain:
    labels = components(grid)
    return cls(grid, 0, start, labels == labels[start])


def _shortest_paths(nav: np.ndarray, s, g, d: int):
    """Every shortest path from s to g (cells after s), by brute force."""
    moves = ((1, 0), (0, 1), (-1, 0), (0, -1))
    for seq in itertools.product(range(4), repeat=d):
        c, out = s, []
        for a in seq:
            c = (c[0] + moves[a][0], c[1] + moves[a][1])
            if not (0 <= c[0] < nav.shape[0] and 0 <= c[1] < nav.shape[1] and nav[c]):
                break
            out.append(c)
        else:
            if c == g:
                yield out


def test_best_shortest_path_is_the_best_of_all_shortest_paths_by_brute_force():
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(60):
        h, w = (int(x) for x in rng.integers(2, 6, 2))
        nav = rng.random((h, w)) > 0.2
        values = rng.random((h, w)) * nav
        grid = Grid(values, nav)
        cells = [tuple(int(x) for x in c) for c in np.argwhere(nav)]
        s, g = cells[int(rng.integers(len(cells)))], cells[int(rng.integers(len(cells)))]
        ref = astar(grid, s, g)
        got = best_shortest_path(grid, values, s, g, 0.9)
        if ref is None:
            assert got is None
            continue
        d = len(ref) - 1
        assert len(got) == d and (d == 0 or got[-1] == g)
        worth = [sum(0.9 ** (k + 1) * values[c] for k, c in enumerate(p)) for p in _shortest_paths(nav, s, g, d)]
        assert sum(0.9 ** (k + 1) * values[c] for k, c in enumerate(got)) == pytest.approx(max(worth))
        assert distances(grid, s)[g] == d
        checked += 1
    assert checked > 30
    assert distances(Grid(np.ones((1, 3)), np.array([[True, False, True]])), (0, 0))[0, 2] == UNREACHED


def test_maxima_takes_the_nearest_of_equal_maxima_the_paper_variant_the_first_row_major():
    s = np.zeros((5, 21))
    s[2, 2] = s[2, 16] = s[4, 10] = 5.0  # equal maxima 8, 6 and 2 moves away (row-major first: (2, 2))
    g = Grid(s)
    res = simulate_team(g, "maxima", 1, 60, [(2, 10)], seed=0)
    order = [tuple(c) for c in res.paths[0].tolist() if s[tuple(c)] > 0]
    assert order[:3] == [(4, 10), (2, 16), (2, 2)]  # nearest first, each time from where the boat is
    paper = simulate_team(g, "maxima_paper", 1, 60, [(2, 10)], seed=0)
    assert [tuple(c) for c in paper.paths[0].tolist() if s[tuple(c)] > 0][0] == (2, 2)
    assert res.metrics["discounted_reward"] > paper.metrics["discounted_reward"]


def test_maxima_ties_at_the_same_distance_go_to_the_first_row_major_cell():
    s = np.zeros((5, 5))
    s[0, 2] = s[4, 2] = s[2, 0] = 1.0  # all two moves from the centre
    brain = _brain(Grid(s), (2, 2))
    brain.propose()
    assert brain.target == (0, 2)


def test_maxima_leg_collects_the_most_of_all_shortest_paths():
    s = np.zeros((6, 6))
    s[5, 5] = 10.0
    s[0, 4] = s[1, 5] = 2.0  # along the bottom row then up the east side
    s[3, 0] = s[4, 1] = 1.9  # up the west side then along the top
    g = Grid(s)
    brain = _brain(g, (0, 0))
    assert brain.propose() == ((0, 1), 0)
    assert brain.target == (5, 5) and (0, 4) in brain.plan and (1, 5) in brain.plan and len(brain.plan) == 10
    res = simulate_team(g, "maxima", 1, 10, [(0, 0)], seed=0)
    best = max(sum(0.99 ** (k + 1) * s[c] for k, c in enumerate(p)) for p in _shortest_paths(g.navigable, (0, 0),
                                                                                            (5, 5), 10))
    assert res.metrics["discounted_reward"] == pytest.approx(best)


def test_maxima_plans_its_leg_again_when_a_teammate_takes_a_cell_of_it():
    s = np.zeros((6, 6))
    s[5, 5] = 10.0
    s[0, 4] = s[1, 5] = 2.0
    s[3, 0] = s[4, 1] = 1.9
    brain = _brain(Grid(s), (0, 0))
    brain.propose()
    assert (0, 4) in brain.plan
    brain.hear_all(np.array([[0, 4]]), [])  # a teammate sampled it: the east route is worth less now
    assert brain.propose() == ((1, 0), 0)
    assert brain.target == (5, 5) and (3, 0) in brain.plan and (4, 1) in brain.plan
    paper = _brain(Grid(s), (0, 0), PaperMaximaBrain)
    paper.propose()
    plan = list(paper.plan)
    paper.hear_all(np.array([plan[2]]), [])
    paper.propose()
    assert paper.plan == plan  # the literal variant keeps its A* leg


def test_maxima_retargets_as_soon_as_its_target_is_heard_sampled():
    s = np.zeros((3, 9))
    s[0, 8], s[2, 0] = 5.0, 4.0
    brain = _brain(Grid(s), (1, 4))
    brain.propose()
    assert brain.target == (0, 8)
    brain.hear_all(np.array([[0, 8]]), [])
    brain.propose()
    assert brain.target == (2, 0) and brain.plan[-1] == (2, 0)


def test_maxima_beats_the_literal_variant_on_a_field_and_sequential_maxima_agrees():
    from asv_sampling.core.fields import mixture_of_gaussians

    g = Grid(mixture_of_gaussians((24, 24), np.random.default_rng(3), n_components=6))
    kw = dict(seed=0, comm_range=None, comm_period=1)
    honest = simulate_team(g, "maxima", 2, 80, "same", **kw).metrics["discounted_reward"]
    paper = simulate_team(g, "maxima_paper", 2, 80, "same", **kw).metrics["discounted_reward"]
    seq = simulate_team(g, "sequential_maxima", 2, 80, "same", seed=0).metrics["discounted_reward"]
    assert honest > paper and seq == pytest.approx(honest)
