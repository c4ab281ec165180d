"""First-visit reward accounting, discounting, overlap and repeat visits on the true field."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.core.grid import Grid
from asv_sampling.core.metrics import (
    MetricsError,
    evaluate_paths,
    evaluate_paths_by_time,
    exponential_discount,
    hyperbolic_discount,
)


def _grid() -> Grid:
    # scores[r, c] = 10 * r + c + 1 on a 4x4 map: every cell distinct and positive
    return Grid(np.arange(16, dtype=float).reshape(4, 4) + 1 + 9 * np.arange(4)[:, None])


def P(*cells) -> np.ndarray:
    return np.array(cells, dtype=np.int64)


def random_walks(rng: np.random.Generator, k: int, size: int, steps: int) -> list[np.ndarray]:
    """``k`` 4-connected random walks of ``steps`` moves on a ``size`` x ``size`` map."""
    paths = []
    for _ in range(k):
        cell = rng.integers(0, size, 2)
        p = [cell.copy()]
        for _ in range(steps):
            cell = np.clip(cell + [(1, 0), (0, 1), (-1, 0), (0, -1)][rng.integers(4)], 0, size - 1)
            p.append(cell.copy())
        paths.append(np.array(p))
    return paths


def test_single_path_discounted_by_index_start_included():
    g = _grid()
    m = evaluate_paths(g, [P((0, 0), (0, 1), (1, 1))], gamma=0.5)
    s = g.scores
    assert m["total_reward"] == pytest.approx(s[0, 0] + s[0, 1] + s[1, 1])
    assert m["discounted_reward"] == pytest.approx(s[0, 0] + 0.5 * s[0, 1] + 0.25 * s[1, 1])
    assert m["reward_curve"].tolist() == pytest.approx(
        [s[0, 0], s[0, 0] + 0.5 * s[0, 1], m["discounted_reward"]]
    )
    assert m["overlap"] == 0.0 and m["repeat_visits"] == 0


def test_first_entry_pays_later_entries_pay_nothing():
    g = _grid()
    s = g.scores
    # boat 1 enters (1,1) at t=1; boat 0 enters it at t=2 and gets nothing for it, although its index is lower
    a = P((0, 0), (0, 1), (1, 1))
    b = P((2, 1), (1, 1), (1, 2))
    m = evaluate_paths(g, [a, b], gamma=0.9)
    assert m["per_boat_total"] == pytest.approx([s[0, 0] + s[0, 1], s[2, 1] + s[1, 1] + s[1, 2]])
    assert m["per_boat_discounted"][0] == pytest.approx(s[0, 0] + 0.9 * s[0, 1])
    assert m["per_boat_discounted"][1] == pytest.approx(s[2, 1] + 0.9 * s[1, 1] + 0.81 * s[1, 2])
    assert m["repeat_visits"] == 1
    assert m["overlap"] == pytest.approx(1 / 5)  # (1,1) of 5 distinct cells
    assert m["n_distinct_cells"] == 5


def test_per_sample_gains_follow_the_first_visit_rule():
    g = _grid()
    s = g.scores
    # boat 1 takes (1,1) at t=1; boat 0 re-enters it at t=2 (pays 0) and then stays (pays 0); paths differ in length
    a = P((0, 0), (0, 1), (1, 1), (1, 1))
    b = P((2, 1), (1, 1), (1, 2))
    m = evaluate_paths(g, [a, b], gamma=0.9)
    gains = m["per_sample_discounted"]
    assert [len(x) for x in gains] == [4, 3]
    assert gains[0].tolist() == pytest.approx([s[0, 0], 0.9 * s[0, 1], 0.0, 0.0])
    assert gains[1].tolist() == pytest.approx([s[2, 1], 0.9 * s[1, 1], 0.81 * s[1, 2]])
    assert [x.sum() for x in gains] == pytest.approx(m["per_boat_discounted"])


def test_same_index_tie_goes_to_the_lower_boat_index():
    g = _grid()
    s = g.scores
    a = P((0, 0), (0, 1))
    b = P((1, 1), (0, 1))
    m = evaluate_paths(g, [a, b], gamma=1.0)
    assert m["per_boat_total"] == pytest.approx([s[0, 0] + s[0, 1], s[1, 1]])
    m2 = evaluate_paths(g, [b, a], gamma=1.0)  # swap the boats: the other one is now first
    assert m2["per_boat_total"] == pytest.approx([s[1, 1] + s[0, 1], s[0, 0]])
    assert m["total_reward"] == pytest.approx(m2["total_reward"])


def test_common_start_pays_once():
    g = _grid()
    m = evaluate_paths(g, [P((1, 1), (1, 2)), P((1, 1), (2, 1))], gamma=1.0)
    assert m["per_boat_total"][1] == pytest.approx(g.scores[2, 1])
    assert m["repeat_visits"] == 1  # boat 1's start: an entry into a cell boat 0 entered at the same index
    assert m["overlap"] == pytest.approx(1 / 3)


def test_staying_is_not_a_repeat_but_coming_back_is():
    g = _grid()
    stay = P((0, 0), (0, 1), (0, 1), (0, 1))  # a stuck or failed boat
    back = P((0, 0), (0, 1), (0, 0), (0, 1))
    ms, mb = evaluate_paths(g, [stay]), evaluate_paths(g, [back])
    assert ms["repeat_visits"] == 0 and mb["repeat_visits"] == 2
    assert ms["total_reward"] == mb["total_reward"] == pytest.approx(g.scores[0, 0] + g.scores[0, 1])
    assert ms["overlap"] == 0.0  # self-overlap is not team overlap


def test_gamma_one_makes_discounted_equal_total_and_curve_monotone():
    rng = np.random.default_rng(3)
    g = Grid(rng.random((12, 12)))
    paths = random_walks(rng, 3, 12, 30)
    m1 = evaluate_paths(g, paths, gamma=1.0)
    assert m1["discounted_reward"] == pytest.approx(m1["total_reward"])
    visited = {tuple(c) for p in paths for c in p}
    assert m1["total_reward"] == pytest.approx(sum(g.scores[c] for c in visited))
    m = evaluate_paths(g, paths)
    assert np.all(np.diff(m["reward_curve"]) >= 0)
    assert m["reward_curve"][-1] == pytest.approx(m["discounted_reward"])
    assert sum(m["per_boat_discounted"]) == pytest.approx(m["discounted_reward"])
    assert len(m["reward_curve"]) == 31


def test_paths_of_different_lengths_and_custom_discount():
    g = _grid()
    s = g.scores
    w = hyperbolic_discount(3, 0.5)
    assert w.tolist() == pytest.approx([1.0, 1 / 1.5, 1 / 2.0])
    m = evaluate_paths(g, [P((0, 0), (0, 1), (0, 2)), P((3, 3))], discount=w)
    assert m["discounted_reward"] == pytest.approx(s[0, 0] + s[3, 3] + s[0, 1] / 1.5 + s[0, 2] / 2)
    assert exponential_discount(4, 0.5).tolist() == [1, 0.5, 0.25, 0.125]
    with pytest.raises(MetricsError, match="at least 3 weights"):
        evaluate_paths(g, [P((0, 0), (0, 1), (0, 2))], discount=[1.0])
    with pytest.raises(MetricsError, match="gamma"):
        exponential_discount(3, 1.5)


def test_bad_paths_are_refused_with_boat_and_index():
    nav = np.ones((4, 4), dtype=bool)
    nav[2, 2] = False
    g = Grid(np.ones((4, 4)), nav)
    with pytest.raises(MetricsError, match=r"boat 1 index 2 cell \(2, 2\) is not navigable"):
        evaluate_paths(g, [P((0, 0)), P((2, 0), (2, 1), (2, 2))])
    with pytest.raises(MetricsError, match="outside"):
        evaluate_paths(g, [P((0, 0), (-1, 0))])
    with pytest.raises(MetricsError, match="jumps"):
        evaluate_paths(g, [P((0, 0), (0, 2))])
    assert evaluate_paths(g, [P((0, 0), (0, 2))], check_moves=False)["total_reward"] == 2.0
    with pytest.raises(MetricsError, match="shape"):
        evaluate_paths(g, [np.zeros((3, 3), dtype=int)])
    with pytest.raises(MetricsError, match="no paths"):
        evaluate_paths(g, [])
    assert evaluate_paths(g, [P((0, 0), (1, 1))])["total_reward"] == 2.0  # diagonal (heading3) is a move


# --- the mission-time rule (boats on separate computers, not in lock-step) ------------------------------------------


def test_mission_time_rule_credits_who_was_really_first_discounted_by_its_own_index():
    g = _grid()
    s = g.scores
    # boat 1 held at its start for 60 s, then reached (1,1) at index 2 (t = 70 s); boat 0 got there at index 3
    # (t = 30 s): the index rule pays boat 1 (index 2 < 3), the mission-time rule boat 0, at its own index 3
    b = P((3, 1), (2, 1), (1, 1))
    ta, tb = [0, 10, 20, 25, 30, 40], [0, 65, 70]
    a = P((0, 0), (0, 1), (0, 2), (1, 2), (1, 1), (1, 0))
    by_index = evaluate_paths(g, [a, b], gamma=0.5)
    by_time = evaluate_paths_by_time(g, [a, b], [ta, tb], gamma=0.5, tolerance=3.0)
    assert by_index["per_sample_discounted"][1][2] == pytest.approx(0.25 * s[1, 1])
    assert by_index["per_sample_discounted"][0][4] == 0.0
    assert by_time["per_sample_discounted"][1][2] == 0.0
    assert by_time["per_sample_discounted"][0][4] == pytest.approx(0.5**4 * s[1, 1])
    assert by_time["discounted_reward"] == pytest.approx(by_index["discounted_reward"] - (0.25 - 0.5**4) * s[1, 1])
    assert by_time["discounted_reward"] < by_index["discounted_reward"]  # the index rule is the optimistic one
    for key in ("total_reward", "overlap", "repeat_visits", "n_distinct_cells"):
        assert by_time[key] == pytest.approx(by_index[key]), key  # who is paid changes, not what is paid
    assert by_time["reward_curve"][-1] == pytest.approx(by_time["discounted_reward"])
    assert by_time["near_ties"] == 0


def test_mission_time_near_ties_fall_back_to_the_index_rule():
    g = _grid()
    s = g.scores
    a = P((0, 0), (0, 1), (1, 1))  # boat 0 enters (1,1) at index 2, t = 20.0
    b = P((2, 1), (1, 1))  # boat 1 enters it at index 1, t = 21.5: later, but within a 2 s clock tolerance
    ta, tb = [0, 10, 20.0], [0, 21.5]
    exact = evaluate_paths_by_time(g, [a, b], [ta, tb], gamma=0.9, tolerance=0.0)
    tied = evaluate_paths_by_time(g, [a, b], [ta, tb], gamma=0.9, tolerance=2.0)
    assert exact["per_sample_discounted"][0][2] == pytest.approx(0.81 * s[1, 1])  # by time: boat 0
    assert tied["per_sample_discounted"][1][1] == pytest.approx(0.9 * s[1, 1])  # near-tie: the lower index
    assert (exact["near_ties"], tied["near_ties"]) == (0, 1)
    assert tied["discounted_reward"] == evaluate_paths(g, [a, b], gamma=0.9)["discounted_reward"]
    # same time, same index: the lower boat index, as in the simulator
    c, d = P((3, 3), (2, 3)), P((3, 2), (2, 3))
    m = evaluate_paths_by_time(g, [c, d], [[0, 5], [0, 5]], gamma=1.0)
    assert m["per_boat_total"] == pytest.approx([s[3, 3] + s[2, 3], s[3, 2]])


def test_mission_time_rule_in_lock_step_is_the_index_rule():
    rng = np.random.default_rng(8)
    g = Grid(rng.random((10, 10)))
    paths = random_walks(rng, 3, 10, 40)
    m = evaluate_paths(g, paths)
    lock_step = evaluate_paths_by_time(g, paths, [2.5 * np.arange(41)] * 3, tolerance=0.5)
    assert lock_step["discounted_reward"] == m["discounted_reward"]
    assert lock_step["per_boat_discounted"] == m["per_boat_discounted"]
    drift = [np.cumsum(rng.uniform(1.0, 4.0, 41)) for _ in range(3)]  # the same paths, boats at their own pace
    free = evaluate_paths_by_time(g, paths, drift, tolerance=0.5)
    assert free["discounted_reward"] <= m["discounted_reward"]
    assert free["total_reward"] == pytest.approx(m["total_reward"])
    assert evaluate_paths_by_time(g, paths, drift, tolerance=np.inf)["discounted_reward"] == m["discounted_reward"]


def test_mission_time_rule_refuses_bad_times():
    g = _grid()
    a = P((0, 0), (0, 1))
    with pytest.raises(MetricsError, match="boat 0 has 1 times for 2 path indices"):
        evaluate_paths_by_time(g, [a], [[0.0]])
    with pytest.raises(MetricsError, match=r"boat 1 time goes back at index 1 \(5 s -> 4 s\)"):
        evaluate_paths_by_time(g, [a, a], [[0, 1], [5, 4]])
    with pytest.raises(MetricsError, match="boat 0 index 1 time is not finite"):
        evaluate_paths_by_time(g, [a], [[0, float("nan")]])
    with pytest.raises(MetricsError, match="tolerance must be >= 0"):
        evaluate_paths_by_time(g, [a], [[0, 1]], tolerance=-1)
    with pytest.raises(MetricsError, match="1 time lists for 2 paths"):
        evaluate_paths_by_time(g, [a, a], [[0, 1]])
