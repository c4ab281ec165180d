"""DARP division and spanning-tree coverage on small maps with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import label

from asv_sampling.core.baselines import BaselineError
from asv_sampling.core.baselines.coverage import coverage_tour, stc_cycles
from asv_sampling.core.baselines.darp import darp_partition, darp_seeds, plan_darp, plan_darp_with_division
from asv_sampling.core.grid import Grid

FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]])


def obstacle_map(n: int = 24) -> np.ndarray:
    nav = np.ones((n, n), dtype=bool)
    nav[4:16, 7:9] = False  # a wall
    nav[18:21, 3:20] = False  # a bar
    nav[10:13, 14:19] = False  # a block
    return nav


def assert_valid_division(grid: Grid, result, n_robots: int) -> None:
    a = result.assignment
    assert a.shape == grid.shape
    assert (a[~grid.navigable] == -1).all()
    # every navigable cell exactly once: one label in [0, K) each
    assert ((a[grid.navigable] >= 0) & (a[grid.navigable] < n_robots)).all()
    for i, s in enumerate(result.seeds):
        assert a[s] == i
        _, n = label(a == i, structure=FOUR)
        assert n == 1, f"region {i} has {n} parts"
    counts = np.bincount(a[a >= 0], minlength=n_robots)
    fair = grid.navigable.sum() / n_robots
    tol = result.stats["threshold"]
    assert result.stats["converged"]
    assert (np.abs(counts - fair) <= np.maximum(1.0, tol * fair)).all(), (counts, fair, tol)


def assert_valid_paths(grid: Grid, paths, starts, horizon: int) -> None:
    assert len(paths) == len(starts)
    for p, s in zip(paths, starts, strict=True):
        assert p.shape == (horizon + 1, 2) and np.issubdtype(p.dtype, np.integer)
        assert tuple(p[0]) == tuple(s)
        assert (np.abs(np.diff(p, axis=0)).sum(axis=1) <= 1).all()
        assert grid.navigable[p[:, 0], p[:, 1]].all()


def test_corridor_is_halved_exactly():
    grid = Grid(np.ones((1, 10)))
    res = darp_partition(grid, [(0, 0), (0, 9)], seed=0)
    assert res.assignment.tolist() == [[0] * 5 + [1] * 5]
    assert res.stats["converged"] and res.stats["imbalance"] == 0.0


def test_corner_robots_get_quadrants():
    grid = Grid(np.ones((8, 8)))
    res = darp_partition(grid, [(0, 0), (0, 7), (7, 0), (7, 7)], seed=0)
    a = res.assignment
    assert (a[:4, :4] == 0).all() and (a[:4, 4:] == 1).all() and (a[4:, :4] == 2).all() and (a[4:, 4:] == 3).all()


@pytest.mark.parametrize("k", [2, 3, 5, 8])
def test_open_map_connected_balanced_exact_cover(k):
    grid = Grid(np.ones((20, 20)))
    rng = np.random.default_rng(k)
    cells = grid.navigable_cells()
    starts = [tuple(int(v) for v in cells[j]) for j in rng.choice(len(cells), k, replace=False)]
    res = darp_partition(grid, starts, seed=k)
    assert_valid_division(grid, res, k)


@pytest.mark.parametrize("k", [2, 4, 6])
def test_obstacle_map_connected_balanced_exact_cover(k):
    grid = Grid(np.ones((24, 24)), obstacle_map())
    rng = np.random.default_rng(10 + k)
    cells = grid.navigable_cells()
    starts = [tuple(int(v) for v in cells[j]) for j in rng.choice(len(cells), k, replace=False)]
    res = darp_partition(grid, starts, seed=1)
    assert_valid_division(grid, res, k)


def test_coincident_starts_get_distinct_seeds_and_regions():
    grid = Grid(np.ones((16, 16)))
    starts = [(8, 8)] * 4
    seeds = darp_seeds(grid, starts)
    assert seeds[0] == (8, 8) and len(set(seeds)) == 4
    paths, res = plan_darp_with_division(grid, starts, 150, seed=0)
    assert_valid_division(grid, res, 4)
    assert_valid_paths(grid, paths, starts, 150)


def test_separate_water_bodies_use_per_component_shares():
    nav = np.ones((10, 21), dtype=bool)
    nav[:, 10] = False  # two lakes of 100 cells: one robot on the left, two on the right
    grid = Grid(np.ones(nav.shape), nav)
    res = darp_partition(grid, [(0, 0), (0, 20), (9, 20)], seed=0)
    assert res.stats["converged"]
    counts = np.bincount(res.assignment[res.assignment >= 0], minlength=3)
    assert counts[0] == 100 and abs(counts[1] - 50) <= 1 and abs(counts[2] - 50) <= 1
    assert res.stats["fair_share"] == [100.0, 50.0, 50.0]


def test_unreachable_water_is_left_unassigned():
    nav = np.ones((6, 13), dtype=bool)
    nav[:, 6] = False  # the right lake has no robot
    grid = Grid(np.ones(nav.shape), nav)
    res = darp_partition(grid, [(0, 0), (5, 5)], seed=0)
    assert (res.assignment[:, 7:] == -1).all()
    assert res.stats["unassigned_navigable"] == 36
    assert res.stats["converged"]


def test_bounded_iterations_fall_back_to_a_connected_division():
    grid = Grid(np.ones((16, 16)))
    starts = [(0, 0), (0, 1), (1, 0), (15, 15)]  # very unbalanced Voronoi start
    res = darp_partition(grid, starts, seed=0, max_iter=2, balance_tol=0.0)
    assert not res.stats["converged"]
    assert res.stats["method"] in ("darp-best-connected", "region-growing")
    assert res.stats["iterations"] == 2
    a = res.assignment
    assert (a >= 0).all()
    for i, s in enumerate(starts):
        assert a[s] == i
        assert label(a == i, structure=FOUR)[1] == 1


def test_darp_is_deterministic_given_seed():
    grid = Grid(np.random.default_rng(0).random((24, 24)), obstacle_map())
    starts = [(0, 0), (23, 23), (0, 23), (23, 0), (12, 12)]
    p1, r1 = plan_darp_with_division(grid, starts, 120, seed=7)
    p2, r2 = plan_darp_with_division(grid, starts, 120, seed=7)
    assert np.array_equal(r1.assignment, r2.assignment)
    assert all(np.array_equal(a, b) for a, b in zip(p1, p2, strict=True))
    assert r1.stats["iterations"] == r2.stats["iterations"]


def test_darp_paths_are_valid_and_cover_own_region():
    grid = Grid(np.ones((24, 24)), obstacle_map())
    starts = [(0, 0), (23, 23), (0, 23)]
    horizon = 2000
    paths, res = plan_darp_with_division(grid, starts, horizon, seed=0)
    assert_valid_paths(grid, paths, starts, horizon)
    for i, p in enumerate(paths):
        visited = np.zeros(grid.shape, dtype=bool)
        visited[p[:, 0], p[:, 1]] = True
        assert visited[res.assignment == i].all()
    short = plan_darp(grid, starts, 10, seed=0)
    assert all(np.array_equal(s, p[:11]) for s, p in zip(short, paths, strict=True))


def test_bad_input_names_the_argument():
    nav = np.ones((5, 5), dtype=bool)
    nav[2, 2] = False
    grid = Grid(np.ones((5, 5)), nav)
    with pytest.raises(BaselineError, match=r"starts\[1\] = \(2, 2\) is not a navigable"):
        plan_darp(grid, [(0, 0), (2, 2)], 10)
    with pytest.raises(BaselineError, match="horizon"):
        plan_darp(grid, [(0, 0)], -1)
    with pytest.raises(BaselineError, match="outside"):
        plan_darp(grid, [(0, 9)], 5)
    with pytest.raises(BaselineError, match="max_iter"):
        darp_partition(grid, [(0, 0)], max_iter=0)


# --- spanning-tree coverage ---------------------------------------------------------------------------------


def check_tour(region: np.ndarray, tour, entry) -> None:
    arr = np.array(tour)
    assert tuple(arr[0]) == tuple(entry)
    assert (np.abs(np.diff(arr, axis=0)).sum(axis=1) == 1).all()
    assert region[arr[:, 0], arr[:, 1]].all() or not region[tuple(entry)]
    visited = np.zeros(region.shape, dtype=bool)
    visited[arr[:, 0], arr[:, 1]] = True
    assert visited[region].all()


def test_stc_on_whole_blocks_visits_each_cell_once_and_closes():
    region = np.ones((6, 8), dtype=bool)
    grid = Grid(np.ones(region.shape))
    cycles = stc_cycles(region)
    assert len(cycles) == 1 and len(cycles[0]) == 48 and len(set(cycles[0])) == 48
    tour = coverage_tour(grid, region, (3, 5))
    check_tour(region, tour, (3, 5))
    assert len(tour) == 49 and tour[-1] == (3, 5)  # non-backtracking: every cell once, then back to the entry


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (5, 5), (7, 4), (9, 13)])
def test_stc_odd_and_thin_regions_are_complete(shape):
    region = np.ones(shape, dtype=bool)
    grid = Grid(np.ones(shape))
    for entry in [(0, 0), (shape[0] - 1, shape[1] - 1), (shape[0] // 2, shape[1] // 2)]:
        tour = coverage_tour(grid, region, entry)
        check_tour(region, tour, entry)
        assert tour[-1] == entry


def test_stc_random_regions_with_obstacles_are_complete():
    rng = np.random.default_rng(5)
    for trial in range(12):
        shape = (int(rng.integers(4, 20)), int(rng.integers(4, 20)))
        nav = rng.random(shape) > 0.2
        grid = Grid(np.ones(shape), nav)
        labels, n = label(nav, structure=FOUR)
        biggest = np.argmax(np.bincount(labels.ravel())[1:]) + 1
        region = labels == biggest
        cells = np.argwhere(region)
        entry = tuple(int(v) for v in cells[rng.integers(len(cells))])
        tour = coverage_tour(grid, region, entry)
        check_tour(region, tour, entry)
        assert tour[-1] == entry, trial


def test_coverage_reaches_detached_parts_through_other_water():
    grid = Grid(np.ones((6, 6)))
    region = np.zeros((6, 6), dtype=bool)
    region[:2, :2] = True
    region[4:, 4:] = True  # detached from the first block inside the region, reachable across open water
    tour = coverage_tour(grid, region, (0, 0))
    arr = np.array(tour)
    assert (np.abs(np.diff(arr, axis=0)).sum(axis=1) == 1).all()
    visited = np.zeros((6, 6), dtype=bool)
    visited[arr[:, 0], arr[:, 1]] = True
    assert visited[region].all()
