"""The offline plan search (baselines.plan_search): a feasible team from the seeds' starts, certified by
metrics.evaluate_paths, never below its seeds, reproducible, and between the MILP optimum's reach and the bound."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.core.baselines import BaselineError
from asv_sampling.core.baselines.lagrangian import lagrangian_bound
from asv_sampling.core.baselines.optimum import exact_optimum
from asv_sampling.core.baselines.plan_search import search_team
from asv_sampling.core.fields import mixture_of_gaussians
from asv_sampling.core.grid import Grid
from asv_sampling.core.metrics import evaluate_paths

MOVES = ((1, 0), (0, 1), (-1, 0), (0, -1))


def random_walk(grid: Grid, start, horizon: int, rng: np.random.Generator, stay: float = 0.1) -> np.ndarray:
    """A legal four-move walk with occasional waits: a poor but valid seed team member."""
    path = [tuple(start)]
    for _ in range(horizon):
        r, c = path[-1]
        options = [(r + dr, c + dc) for dr, dc in MOVES if grid.is_navigable((r + dr, c + dc))]
        path.append((r, c) if not options or rng.random() < stay else options[int(rng.integers(len(options)))])
    return np.array(path, dtype=np.int64)


def field_with_land(n: int, seed: int) -> Grid:
    rng = np.random.default_rng(seed)
    nav = np.ones((n, n), dtype=bool)
    nav[2: n - 3, n // 2] = False  # a jetty the walks must go round
    nav[n - 4, 1: n // 2] = False
    return Grid(mixture_of_gaussians((n, n), rng, n_components=3, width_range=(0.05, 0.3)), nav)


def team_of_walks(grid: Grid, starts, horizon: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_walk(grid, s, horizon, rng) for s in starts]


def assert_feasible(grid: Grid, paths, starts, horizon: int) -> None:
    assert len(paths) == len(starts)
    for p, s in zip(paths, starts, strict=True):
        assert p.shape == (horizon + 1, 2) and np.issubdtype(p.dtype, np.integer)
        assert tuple(p[0]) == tuple(s)
        assert (np.abs(np.diff(p, axis=0)).sum(axis=1) <= 1).all()  # four moves or a wait
        assert grid.navigable[p[:, 0], p[:, 1]].all()


def test_search_returns_a_feasible_certified_team_never_below_its_seeds():
    grid = field_with_land(14, 3)
    starts, horizon = [(0, 0), (0, 0)], 40
    seeds = [team_of_walks(grid, starts, horizon, s) for s in (1, 2)]
    seed_values = [evaluate_paths(grid, t, 0.97)["discounted_reward"] for t in seeds]
    res = search_team(grid, seeds, 0.97, iterations=300, seed=0)
    assert_feasible(grid, res.paths, starts, horizon)
    assert res.reward == pytest.approx(evaluate_paths(grid, res.paths, 0.97)["discounted_reward"], rel=1e-12)
    assert res.seed_rewards == pytest.approx(seed_values, rel=1e-12)
    assert res.reward >= max(seed_values)
    assert res.reward > 1.2 * max(seed_values)  # random walks are easy to improve on
    assert res.iterations == 300 and 0 < res.accepted <= res.iterations
    assert [r for _, r in res.history] == sorted(r for _, r in res.history)
    assert res.paths[res.best_seed] is not None and 0 <= res.best_seed < len(seeds)


def test_search_is_deterministic_for_a_seed_and_keeps_a_good_seed_team():
    grid = field_with_land(12, 5)
    starts, horizon = [(6, 2), (6, 2)], 30
    seeds = [team_of_walks(grid, starts, horizon, 7)]
    a = search_team(grid, seeds, iterations=200, seed=4, temperature=0.001)
    b = search_team(grid, seeds, iterations=200, seed=4, temperature=0.001)
    assert a.reward == b.reward and all((p == q).all() for p, q in zip(a.paths, b.paths, strict=True))
    again = search_team(grid, [a.paths], iterations=50, seed=1)  # a searched team as the seed: never worse
    assert again.reward >= a.reward - 1e-12 and again.seed_rewards[0] == pytest.approx(a.reward, rel=1e-12)
    zero = search_team(grid, seeds, iterations=0)
    assert zero.iterations == 0 and zero.reward == pytest.approx(zero.seed_rewards[0], rel=1e-12)
    for horizon in (0, 1, 2, 5):  # short horizons: every window shape clipped to the walk
        waiting = [np.array([starts[0]] * (horizon + 1))] * 2
        short = search_team(grid, [waiting], iterations=100)
        assert_feasible(grid, short.paths, starts, horizon)
        assert short.reward > short.seed_rewards[0] or horizon == 0


def test_search_approaches_the_milp_optimum_and_stays_under_the_bound():
    for n, seed in ((5, 1), (5, 2), (6, 2)):  # instances HiGHS solves in ~0.1 s
        rng = np.random.default_rng([20, 21, n, seed])
        grid = Grid(mixture_of_gaussians((n, n), rng, n_components=3, width_range=(0.05, 0.3)))
        starts, horizon = [(n // 2, n // 2)] * 2, 8
        opt = exact_optimum(grid, starts, horizon, 0.99, time_limit=30)
        lag = lagrangian_bound(grid, starts, horizon, 0.99)
        seeds = [team_of_walks(grid, starts, horizon, s) for s in (seed, seed + 10)]
        res = search_team(grid, seeds, 0.99, iterations=2000, seed=seed, temperature=0.003)
        assert_feasible(grid, res.paths, starts, horizon)
        assert opt.status == "optimal"
        assert res.reward <= opt.value + 1e-9  # a feasible team: never above the optimum
        assert res.reward <= lag.bound
        assert res.reward >= 0.98 * opt.value, (seed, res.reward, opt.value)
        assert res.reward >= 1.1 * max(res.seed_rewards)


def test_search_moves_eight_and_without_waits():
    grid = field_with_land(10, 9)
    starts, horizon = [(0, 0)], 20
    seeds = [team_of_walks(grid, starts, horizon, 3)]
    eight = search_team(grid, seeds, iterations=150, moves="eight")
    four = search_team(grid, seeds, iterations=150)
    assert (np.abs(np.diff(eight.paths[0], axis=0)).max(axis=1) <= 1).all()
    assert eight.reward >= eight.seed_rewards[0] and four.reward >= four.seed_rewards[0]
    rng = np.random.default_rng(0)
    moving = [random_walk(grid, starts[0], horizon, rng, stay=0.0)]
    res = search_team(grid, [moving], iterations=150, waits=False)
    assert (np.abs(np.diff(res.paths[0], axis=0)).sum(axis=1) == 1).all()


def test_search_refuses_bad_input_naming_the_argument():
    grid = field_with_land(8, 1)
    team = team_of_walks(grid, [(0, 0), (0, 0)], 6, 0)
    jump = [p.copy() for p in team]
    jump[1][3] = jump[1][2] + np.array([2, 0])
    other = team_of_walks(grid, [(0, 1), (0, 0)], 6, 0)
    cases = [
        (dict(teams=[]), "teams is empty"),
        (dict(teams=[jump]), r"teams\[0\]\[1\] index 3"),
        (dict(teams=[team, other]), r"teams\[1\] has starts"),
        (dict(teams=[team], iterations=-1), "iterations"),
        (dict(teams=[team], seed=1.5), "seed"),
        (dict(teams=[team], gamma=0.0), "gamma"),
        (dict(teams=[team], moves="knight"), "moves"),
        (dict(teams=[team], time_limit=0), "time_limit"),
        (dict(teams=[team], temperature=-1.0), "temperature"),
        (dict(teams=[[team[0].astype(float)]]), "integer"),
        (dict(teams=[[np.array([[3, 4], [3, 5]])]]), "not navigable"),
        (dict(teams=[[team[0], team[1][:4]]]), "one horizon"),
    ]
    for kw, msg in cases:
        with pytest.raises(BaselineError, match=msg):
            search_team(grid, **kw)


def test_the_exchange_moves_a_team_no_single_boat_window_can_improve(monkeypatch):
    """Two boats from one dock, each one's walk the best answer to the other's (lookahead's team on this field,
    0.957 of the optimum): only the compound exchange (two boats trading cells) improves it."""
    from asv_sampling.core.baselines import plan_search

    rng = np.random.default_rng([880_008, 21, 6, 0])  # the first 6x6 instance of bench_bound.py --parts exact
    grid = Grid(mixture_of_gaussians((6, 6), rng, n_components=3, width_range=(0.05, 0.3)))
    team = [np.array([[2, 2], [1, 2], [1, 3], [1, 4], [1, 5], [0, 5], [0, 4], [0, 3], [0, 2], [0, 1], [1, 1]]),
            np.array([[2, 2], [2, 3], [2, 4], [2, 5], [3, 5], [4, 5], [5, 5], [5, 4], [5, 3], [5, 2], [5, 1]])]
    monkeypatch.setattr(plan_search, "SHAPE_WEIGHTS", (0.6, 0.1, 0.3, 0.0))
    alone = search_team(grid, [team], iterations=1500, seed=0)
    monkeypatch.undo()
    both = search_team(grid, [team], iterations=1500, seed=0)
    assert alone.reward == pytest.approx(alone.seed_rewards[0], rel=1e-12)  # an equilibrium of single windows
    assert both.reward > 1.03 * both.seed_rewards[0]
