"""Lawnmower, the upper bounds (assignment relaxation, Lagrangian), the exact optimum (MILP) and Savitzky-Golay
smoothing, on small maps with known answers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from asv_sampling.core.baselines import BaselineError
from asv_sampling.core.baselines.bound import bound_curve, bound_curves, upper_bound
from asv_sampling.core.baselines.darp import plan_darp
from asv_sampling.core.baselines.lagrangian import _Problem, lagrangian_bound, relaxed_walks
from asv_sampling.core.baselines.lawnmower import lawnmower_strips, plan_lawnmower
from asv_sampling.core.baselines.optimum import exact_optimum
from asv_sampling.core.baselines.smoothing import segment_clear, smooth_path
from asv_sampling.core.fields import mixture_of_gaussians
from asv_sampling.core.grid import Grid

MOVES = ((1, 0), (0, 1), (-1, 0), (0, -1))


def first_visit_curve(grid: Grid, paths, gamma: float) -> np.ndarray:
    """Cumulative discounted team reward per index, the contract's accounting (independent of metrics.py)."""
    horizon = len(paths[0]) - 1
    seen: set[tuple[int, int]] = set()
    curve = np.zeros(horizon + 1)
    total = 0.0
    for t in range(horizon + 1):
        for p in paths:  # lower boat index first at the same index
            cell = (int(p[t][0]), int(p[t][1]))
            if cell not in seen:
                seen.add(cell)
                total += gamma**t * grid.scores[cell]
        curve[t] = total
    return curve


def random_walk(grid: Grid, start, horizon: int, rng: np.random.Generator) -> np.ndarray:
    path = [tuple(start)]
    for _ in range(horizon):
        r, c = path[-1]
        options = [(r + dr, c + dc) for dr, dc in MOVES if grid.is_navigable((r + dr, c + dc))]
        path.append(options[int(rng.integers(len(options)))] if options else (r, c))
    return np.array(path)


def obstacle_map(n: int = 20) -> np.ndarray:
    nav = np.ones((n, n), dtype=bool)
    nav[3:14, 6] = False
    nav[15, 2:17] = False
    nav[8:11, 11:15] = False
    return nav


def assert_valid_paths(grid: Grid, paths, starts, horizon: int) -> None:
    for p, s in zip(paths, starts, strict=True):
        assert p.shape == (horizon + 1, 2)
        assert tuple(p[0]) == tuple(s)
        assert (np.abs(np.diff(p, axis=0)).sum(axis=1) <= 1).all()
        assert grid.navigable[p[:, 0], p[:, 1]].all()


# --- lawnmower ----------------------------------------------------------------------------------------------


def test_lawnmower_known_sweep():
    grid = Grid(np.ones((4, 4)))
    paths = plan_lawnmower(grid, [(0, 0), (0, 3)], 10)
    assert paths[0].tolist() == [[0, 0], [1, 0], [2, 0], [3, 0], [3, 1], [2, 1], [1, 1], [0, 1]] + [[0, 1]] * 3
    # boat 1 starts at the corner of its strip (cols 2-3) nearest to it
    assert paths[1][:8].tolist() == [[0, 3], [1, 3], [2, 3], [3, 3], [3, 2], [2, 2], [1, 2], [0, 2]]


@pytest.mark.parametrize("orientation", ["vertical", "horizontal"])
def test_lawnmower_strips_partition_navigable_cells_evenly(orientation):
    grid = Grid(np.ones((20, 20)), obstacle_map())
    strips, used = lawnmower_strips(grid, 3, orientation)
    assert used == orientation
    cells = [c for lanes in strips for lane in lanes for c in lane]
    assert len(cells) == len(set(cells)) == int(grid.navigable.sum())
    sizes = [sum(len(lane) for lane in lanes) for lanes in strips]
    assert max(sizes) - min(sizes) <= 1


def test_lawnmower_covers_each_strip_around_obstacles():
    grid = Grid(np.ones((20, 20)), obstacle_map())
    starts = [(19, 0), (0, 19), (0, 0)]
    horizon = 1500
    paths = plan_lawnmower(grid, starts, horizon)
    assert_valid_paths(grid, paths, starts, horizon)
    strips, _ = lawnmower_strips(grid, 3, "auto")
    order = sorted(range(3), key=lambda i: starts[i][1])
    for s, boat in enumerate(order):
        visited = {tuple(c) for c in paths[boat].tolist()}
        assert {c for lane in strips[s] for c in lane} <= visited


def test_lawnmower_is_deterministic_and_validates():
    grid = Grid(np.ones((10, 12)), obstacle_map()[:10, :12])
    a = plan_lawnmower(grid, [(0, 0), (9, 10)], 60)
    b = plan_lawnmower(grid, [(0, 0), (9, 10)], 60)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    with pytest.raises(BaselineError, match="orientation"):
        plan_lawnmower(grid, [(0, 0)], 5, orientation="diagonal")


# --- upper bound --------------------------------------------------------------------------------------------


def test_bound_known_corridor_is_tight():
    grid = Grid(np.array([[0.0, 1.0, 2.0, 3.0, 4.0]]))
    assert upper_bound(grid, [(0, 0)], 4, gamma=1.0) == pytest.approx(10.0)
    assert upper_bound(grid, [(0, 0)], 4, gamma=0.5) == pytest.approx(0.5 + 0.5 + 0.375 + 0.25)
    curve = bound_curve(grid, [(0, 0)], 4, gamma=1.0)
    assert curve.tolist() == [0.0, 1.0, 3.0, 6.0, 10.0]


def test_bound_beats_the_naive_index_order_greedy():
    # [Y=9, boat0, X=10, boat1]: the feasible team collects 19 at t=1; "boat 0 takes the best first" gives 10.
    grid = Grid(np.array([[9.0, 0.0, 10.0, 0.0]]))
    paths = [np.array([[0, 1], [0, 0]]), np.array([[0, 3], [0, 2]])]
    feasible = first_visit_curve(grid, paths, 0.9)[-1]
    assert feasible == pytest.approx(0.9 * 19)
    assert upper_bound(grid, [(0, 1), (0, 3)], 1, gamma=0.9) >= feasible - 1e-12


def test_bound_equals_brute_force_optimum_for_one_boat():
    rng = np.random.default_rng(2)
    for _ in range(3):
        grid = Grid(rng.random((3, 3)))
        horizon = 4
        best = 0.0
        for moves in itertools.product(range(4), repeat=horizon):
            cell = (1, 1)
            path = [cell]
            ok = True
            for m in moves:
                cell = (cell[0] + MOVES[m][0], cell[1] + MOVES[m][1])
                if not grid.in_bounds(cell):
                    ok = False
                    break
                path.append(cell)
            if ok:
                best = max(best, first_visit_curve(grid, [np.array(path)], 0.9)[-1])
        bound = upper_bound(grid, [(1, 1)], horizon, gamma=0.9)
        assert bound >= best - 1e-12
        assert bound <= best * 1.5  # a relaxation, yet not a vacuous one


def all_paths(grid: Grid, start, horizon: int, waits: bool = False, kings: bool = False) -> list[np.ndarray]:
    """Every path of four-connected moves (with waits, and diagonal moves when ``kings``)."""
    steps = ([(0, 0)] if waits else []) + list(MOVES) + ([(1, 1), (1, -1), (-1, 1), (-1, -1)] if kings else [])
    out = []
    for seq in itertools.product(steps, repeat=horizon):
        path = [tuple(start)]
        for dr, dc in seq:
            cell = (path[-1][0] + dr, path[-1][1] + dc)
            if not grid.is_navigable(cell):
                break
            path.append(cell)
        if len(path) == horizon + 1:
            out.append(np.array(path))
    return out


def test_bound_covers_brute_force_two_boat_optimum():
    rng = np.random.default_rng(9)
    nav = np.ones((3, 4), dtype=bool)
    nav[1, 2] = False
    for starts in ([(0, 0), (2, 3)], [(1, 1), (1, 1)], [(0, 1), (0, 3)]):
        grid = Grid(rng.random((3, 4)) * rng.integers(0, 2, (3, 4)), nav)
        horizon = 3
        p0, p1 = all_paths(grid, starts[0], horizon), all_paths(grid, starts[1], horizon)
        best = max(first_visit_curve(grid, [a, b], 0.9)[-1] for a in p0 for b in p1)
        assert upper_bound(grid, starts, horizon, gamma=0.9) >= best - 1e-12


@pytest.mark.parametrize("trial", range(4))
def test_bound_never_exceeded_by_random_walks_lawnmower_darp(trial):
    rng = np.random.default_rng(100 + trial)
    nav = obstacle_map() if trial % 2 else np.ones((20, 20), dtype=bool)
    scores = rng.random((20, 20)) ** 3 * (rng.random((20, 20)) < 0.5)
    grid = Grid(scores, nav)
    cells = grid.navigable_cells()
    k = 2 + trial
    starts = [tuple(int(v) for v in cells[j]) for j in rng.choice(len(cells), k, replace=False)]
    if trial == 3:
        starts = [starts[0]] * k  # all boats at one cell
    horizon = 60
    gamma = 0.97
    bound = bound_curve(grid, starts, horizon, gamma)
    assert np.all(np.diff(bound) >= -1e-12)
    teams = [[random_walk(grid, s, horizon, rng) for s in starts] for _ in range(20)]
    teams.append(plan_lawnmower(grid, starts, horizon))
    teams.append(plan_darp(grid, starts, horizon, seed=trial))
    for paths in teams:
        assert_valid_paths(grid, paths, starts, horizon)
        curve = first_visit_curve(grid, paths, gamma)
        assert np.all(curve <= bound + 1e-9)
    parts = bound_curves(grid, starts, horizon, gamma)
    assert bound[-1] == pytest.approx(min(parts["pooled"][-1], parts["per_boat"][-1]))


def test_bound_validates_gamma():
    grid = Grid(np.ones((3, 3)))
    with pytest.raises(BaselineError, match="gamma"):
        upper_bound(grid, [(0, 0)], 3, gamma=1.5)


# --- smoothing ----------------------------------------------------------------------------------------------


def dense_clear(grid: Grid, p, q, n: int = 400) -> bool:
    """Independent check by fine sampling: every sampled point is in a navigable cell."""
    for s in np.linspace(0.0, 1.0, n):
        cell = grid.cell_at(p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1]))
        if cell is None or not grid.navigable[cell]:
            return False
    return True


def test_segment_clear_known_cases():
    nav = np.ones((3, 3), dtype=bool)
    nav[1, 1] = False
    grid = Grid(np.ones((3, 3)), nav, resolution=2.0, origin=(10.0, -4.0))
    c = grid.cell_center
    assert segment_clear(grid, np.array(c((0, 0))), np.array(c((0, 2))))
    assert not segment_clear(grid, np.array(c((0, 1))), np.array(c((2, 1))))
    # passes exactly through the corner of the blocked cell: refused (conservative)
    assert not segment_clear(grid, np.array(c((0, 0))), np.array(c((2, 2))))
    assert not segment_clear(grid, np.array(c((0, 0))), np.array([9.0, -3.0]))  # leaves the map


def test_smoothing_never_crosses_obstacles_and_keeps_ends():
    grid = Grid(np.ones((20, 20)), obstacle_map(), resolution=5.0, origin=(100.0, 200.0))
    starts = [(0, 0), (19, 19), (0, 19)]
    for paths in (plan_darp(grid, starts, 300, seed=0), plan_lawnmower(grid, starts, 300)):
        for p in paths:
            for max_wp in (None, 40):
                wps = smooth_path(grid, p, window=9, polyorder=2, max_waypoints=max_wp)
                assert wps.shape[1] == 2
                assert np.allclose(wps[0], grid.cell_center(tuple(p[0])))
                assert np.allclose(wps[-1], grid.cell_center(tuple(p[-1])))
                if max_wp is not None:
                    assert len(wps) <= max_wp
                for a, b in zip(wps[:-1], wps[1:], strict=True):
                    assert segment_clear(grid, a, b)
                    assert dense_clear(grid, a, b)


def test_smoothing_rounds_open_corners_but_not_around_obstacles():
    nav = np.ones((12, 12), dtype=bool)
    nav[1:12, 1:11] = False  # an L-shaped 1-cell channel: col 0 and row 0 and col 11
    grid = Grid(np.ones((12, 12)), nav)
    path = np.array([[r, 0] for r in range(11, -1, -1)] + [[0, c] for c in range(1, 12)])
    wps = smooth_path(grid, path, window=7, polyorder=2)
    for a, b in zip(wps[:-1], wps[1:], strict=True):
        assert dense_clear(grid, a, b)
    open_grid = Grid(np.ones((12, 12)))
    smoothed = smooth_path(open_grid, path, window=7, polyorder=2)
    raw = np.array([open_grid.cell_center(tuple(c)) for c in path])
    assert not np.allclose(smoothed, raw)  # in open water the corner really is rounded


def test_smoothing_rejects_bad_input():
    nav = np.ones((4, 4), dtype=bool)
    nav[1, 1] = False
    grid = Grid(np.ones((4, 4)), nav)
    with pytest.raises(BaselineError, match="window"):
        smooth_path(grid, np.array([[0, 0], [0, 1]]), window=4)
    with pytest.raises(BaselineError, match=r"path\[1\] = \(1, 1\)"):
        smooth_path(grid, np.array([[0, 1], [1, 1]]))
    with pytest.raises(BaselineError, match="across a non-navigable"):
        smooth_path(grid, np.array([[1, 0], [1, 2]]))
    with pytest.raises(BaselineError, match="max_waypoints"):
        smooth_path(grid, np.array([[0, 0], [0, 1]]), max_waypoints=1)


# --- the Lagrangian bound and the exact optimum -----------------------------------------------------------------


def _tiny(seed: int, shape=(4, 4), land: bool = True) -> Grid:
    rng = np.random.default_rng(seed)
    nav = np.ones(shape, dtype=bool)
    if land:
        nav[1, 2] = False
    return Grid(rng.random(shape) ** 2 * (rng.random(shape) < 0.7), nav)


def test_optimum_equals_brute_force_and_the_bound_covers_it():
    for seed, starts, horizon in ((0, [(0, 0), (0, 0)], 3), (1, [(0, 0), (3, 3)], 3), (2, [(2, 1)], 5)):
        grid = _tiny(seed)
        teams = itertools.product(*[all_paths(grid, s, horizon) for s in starts])
        best = max(first_visit_curve(grid, list(team), 0.9)[-1] for team in teams)
        opt = exact_optimum(grid, starts, horizon, 0.9, waits=False, time_limit=20)
        assert opt.status == "optimal" and opt.value == pytest.approx(best)
        assert_valid_paths(grid, opt.paths, starts, horizon)
        assert first_visit_curve(grid, opt.paths, 0.9)[-1] == pytest.approx(opt.value)
        lag = lagrangian_bound(grid, starts, horizon, 0.9)
        waiting = exact_optimum(grid, starts, horizon, 0.9, time_limit=20)  # waits allowed: never worse
        assert waiting.status == "optimal" and waiting.value >= best - 1e-9
        assert lag.bound >= waiting.value - 1e-12
        assert lag.lagrangian <= lag.plain  # the memory programme only tightens the plain LP
        plain = lagrangian_bound(grid, starts, horizon, 0.9, memory=False)
        assert plain.lagrangian == lag.plain and plain.bound >= waiting.value - 1e-12


@pytest.mark.parametrize("seed", range(4))
def test_lagrangian_bound_is_valid_and_tighter_than_the_assignment_bound(seed):
    rng = np.random.default_rng(40 + seed)
    nav = np.ones((8, 8), dtype=bool)
    if seed % 2:
        nav[2:6, 3] = nav[5, 4:7] = False
    grid = Grid(mixture_of_gaussians((8, 8), rng, n_components=3), nav)
    cells = grid.navigable_cells()
    k = 1 + seed % 3
    starts = [tuple(int(x) for x in cells[int(rng.integers(len(cells)))])] * k if seed < 2 else \
        [tuple(int(x) for x in cells[j]) for j in rng.choice(len(cells), k, replace=False)]
    horizon = 10
    lag = lagrangian_bound(grid, starts, horizon, 0.95)
    opt = exact_optimum(grid, starts, horizon, 0.95, time_limit=10)
    assert opt.value <= opt.dual_bound + 1e-9 and opt.status in ("optimal", "time_limit")
    assert lag.bound >= opt.value - 1e-12  # a team (the optimum when HiGHS proved it) never beats the bound
    assert lag.lagrangian <= lag.relaxation * (1 + 1e-9) and lag.bound <= lag.relaxation * (1 + 1e-8)
    assert lag.lagrangian <= lag.plain
    teams = [[random_walk(grid, s, horizon, rng) for s in starts] for _ in range(30)]
    teams.append(plan_darp(grid, starts, horizon, seed=seed))
    for paths in teams:
        assert first_visit_curve(grid, paths, 0.95)[-1] <= lag.bound + 1e-12


def test_lagrangian_bound_covers_diagonal_walks_with_eight_moves():
    rng = np.random.default_rng(7)
    grid = Grid(rng.random((8, 8)) ** 3)
    lag = lagrangian_bound(grid, [(4, 4), (4, 4)], 10, 0.95, moves="eight")
    kings = ((1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))
    for _ in range(40):
        team = []
        for _b in range(2):
            p = [(4, 4)]
            for _t in range(10):
                opts = [(p[-1][0] + a, p[-1][1] + b) for a, b in kings if grid.in_bounds((p[-1][0] + a, p[-1][1] + b))]
                p.append(opts[int(rng.integers(len(opts)))])
            team.append(np.array(p))
        assert first_visit_curve(grid, team, 0.95)[-1] <= lag.bound + 1e-12
    assert np.isinf(lag.relaxation)  # the assignment bound counts four-connected moves: not used here


def relaxed_walk_value(prob: _Problem, start: int, lam: np.ndarray, memory: bool) -> float:
    """Brute force over every walk (waits included) of the relaxed subproblem: collect max(0, gamma**t v - lam) at
    each entry, except (``memory``) on stepping straight back to the cell the walk came from."""
    g = prob.graph
    wait = g.nbr.shape[1]
    best = -np.inf
    for seq in itertools.product(range(wait + 1), repeat=prob.horizon):
        c, prev, total = start, -1, 0.0
        for t, k in enumerate(seq, 1):
            if k == wait:
                continue
            if k >= g.deg[c]:
                break
            d = int(g.nbr[c, k])
            if not (memory and d == prev):
                total += max(0.0, prob.w[t] * prob.v[d] - lam[d])
            prev, c = c, d
        else:
            best = max(best, total)
    return best


@pytest.mark.parametrize("moves", ["four", "eight"])
def test_memory_programme_is_exact_and_valid_for_every_multiplier(moves):
    """The memory programme equals a brute force over the relaxed walks, never exceeds the plain one, and for
    every multiplier vector tried (zero, random, large, the search's) its L stays above the best team."""
    rng = np.random.default_rng(5 if moves == "four" else 6)
    grid = _tiny(3)
    start, horizon, gamma = (2, 1), 3 if moves == "eight" else 4, 0.9
    prob = _Problem(grid, [start, start], horizon, gamma, moves, True)
    s = int(prob.graph.index[start])
    paths = all_paths(grid, start, 3, waits=True, kings=moves == "eight")
    short = _Problem(grid, [start, start], 3, gamma, moves, True)
    best_team = max(first_visit_curve(grid, [a, b], gamma)[-1] for a, b in itertools.product(paths, repeat=2))
    searched = lagrangian_bound(grid, [start, start], 3, gamma, moves=moves).multipliers
    lams = [np.zeros(prob.m), rng.random(prob.m) * 0.3, rng.random(prob.m) * 2.0, np.full(prob.m, 0.05)]
    for lam in lams:
        mem, grad = prob.memory(lam)
        assert mem == pytest.approx(prob.const + lam.sum() + 2 * relaxed_walk_value(prob, s, lam, True))
        assert prob.hard(lam) == pytest.approx(prob.const + lam.sum() + 2 * relaxed_walk_value(prob, s, lam, False))
        assert mem <= prob.hard(lam) + 1e-12
        assert grad.max() <= 1.0 and np.allclose(grad, np.round(grad))  # 1 - 2 x (collections of the walk)
    for lam in lams[1:] + [searched]:
        assert short.memory(lam)[0] >= best_team - 1e-12


@pytest.mark.timeout(300)
def test_lagrangian_bound_covers_every_project_team():
    """The project's own teams (the shipped θ, one shared start) never beat the memory bound; nor the plain LP."""
    from asv_sampling.core.brains import ONLINE, REFERENCES
    from asv_sampling.core.policy import load_theta
    from asv_sampling.core.team import simulate_team

    grid = Grid(mixture_of_gaussians((10, 10), np.random.default_rng(12), n_components=3))
    horizon, theta = 14, load_theta(None)
    lag = lagrangian_bound(grid, [(5, 5), (5, 5)], horizon, 0.99, moves="eight")  # heading3 moves diagonally too
    four = lagrangian_bound(grid, [(5, 5), (5, 5)], horizon, 0.99)
    assert lag.lagrangian <= lag.plain
    for method in ONLINE + REFERENCES:
        run = simulate_team(grid, method, 2, horizon, [(5, 5), (5, 5)], seed=1, policy=theta)
        reward = run.metrics["discounted_reward"]
        assert reward <= lag.bound + 1e-12
        if (np.abs(np.diff(np.asarray(run.paths), axis=1)).sum(axis=2) <= 1).all():  # four-connected steps
            assert reward <= four.bound + 1e-12


def test_relaxed_walks_are_the_programme_s_argmax_and_show_what_it_collects_again():
    """The walks behind the bound: their parts add up to L, they are real walks, and ``again`` is exactly what
    they collect at cells they had already entered (the slack no team can have)."""
    grid = Grid(np.random.default_rng(3).random((7, 8)))
    starts, horizon, gamma = [(3, 3), (3, 3), (0, 0)], 12, 0.9
    lag = lagrangian_bound(grid, starts, horizon, gamma)
    walks = relaxed_walks(grid, starts, horizon, lag.multipliers, gamma)
    assert [(w.start, w.boats) for w in walks] == [((3, 3), 2), ((0, 0), 1)]
    const = grid.scores[3, 3] + grid.scores[0, 0]
    assert const + lag.multipliers.sum() + sum(w.boats * w.value for w in walks) == pytest.approx(
        lag.lagrangian, rel=1e-8)
    for w in walks:
        assert_valid_paths(grid, [w.path], [w.start], horizon)
        again = 0.0
        for t, cell, gain, again_here in w.collections:
            assert tuple(w.path[t]) == cell and gain > 0.0
            assert again_here == (cell in {tuple(c) for c in w.path[:t]})
            again += gain if again_here else 0.0
        assert w.again == pytest.approx(again)
    assert walks[0].again > 0.0  # this instance's relaxation loops: the bound pays for a cell twice
    with pytest.raises(BaselineError, match="multipliers must be 56"):
        relaxed_walks(grid, starts, horizon, lag.multipliers[:-1], gamma)
    negative = lag.multipliers.copy()
    negative[9] = -1.0
    with pytest.raises(BaselineError, match=r"1 are not, first at cell \(1, 1\): -1.0"):
        relaxed_walks(grid, starts, horizon, negative, gamma)


def test_lagrangian_and_optimum_refuse_bad_input():
    grid = _tiny(0)
    with pytest.raises(BaselineError, match="moves"):
        lagrangian_bound(grid, [(0, 0)], 3, moves="knight")
    with pytest.raises(BaselineError, match="gamma"):
        lagrangian_bound(grid, [(0, 0)], 3, gamma=1.5)
    with pytest.raises(BaselineError, match="max_variables"):
        exact_optimum(grid, [(0, 0)], 30, max_variables=100)
    with pytest.raises(BaselineError, match="not a navigable"):
        exact_optimum(grid, [(1, 2)], 3)
