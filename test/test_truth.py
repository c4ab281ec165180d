"""Truth field and simulated sensor: specs, alignment by map coordinates, keyed noise (same seed, same value)."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.core.fields import demo_bay
from asv_sampling.core.grid import Grid
from asv_sampling.core.scoremaps import save_npz
from asv_sampling.core.truth import TruthError, TruthSensor, check_truth_spec, truth_field


def test_specs_build_distinct_truths_on_the_prior_geometry(tmp_path):
    prior = demo_bay()
    same = truth_field(prior, "prior")
    assert np.array_equal(same.scores, prior.scores)
    shifted = truth_field(prior, "shifted:10,-5")  # 2 cells east, 1 south at 5 m
    assert np.array_equal(shifted.scores[10, 12], prior.scores[11, 10])
    pert = truth_field(prior, "perturbed:0.3", seed=4)
    assert not np.array_equal(pert.scores, prior.scores) and (pert.scores >= 0).all()
    assert np.array_equal(pert.scores, truth_field(prior, "perturbed:0.3", seed=4).scores)
    other = truth_field(prior, "gauss_a", seed=1)
    for g in (shifted, pert, other):
        assert g.shape == prior.shape and np.array_equal(g.navigable, prior.navigable) and g.geo_origin == prior.geo_origin
        assert np.all(g.scores[~prior.navigable] == 0)


def test_truth_file_is_read_through_map_coordinates(tmp_path):
    prior = Grid(np.ones((10, 10)), resolution=2.0, origin=(0.0, 0.0))
    fine = np.arange(400, dtype=float).reshape(20, 20)  # 1 m cells over the same 20 m square
    save_npz(Grid(fine, resolution=1.0), tmp_path / "truth.npz")
    t = truth_field(prior, str(tmp_path / "truth.npz"))
    assert t.scores[3, 4] == fine[7, 9]  # prior cell centre (9, 7) m falls in the fine cell (row 7, col 9)


def test_sensor_noise_is_keyed_and_land_reads_nothing():
    truth = truth_field(demo_bay(), "prior")
    a = TruthSensor(truth, noise_std=0.1, seed=3, boat_index=1)
    b = TruthSensor(truth, noise_std=0.1, seed=3, boat_index=1)
    c = TruthSensor(truth, noise_std=0.1, seed=3, boat_index=2)
    x, y = truth.cell_center((5, 5))
    assert a.measure(x, y) == b.measure(x + 1.0, y - 1.0) == a.measure(x, y)  # same cell, same draw
    assert a.measure(x, y) != c.measure(x, y)
    assert a.measure(x, y) != truth.scores[5, 5]
    vals = [a.measure(*truth.cell_center((int(r), int(col)))) - truth.scores[r, col] for r, col in truth.navigable_cells()]
    assert abs(np.std(vals) - 0.1) < 0.01
    land = tuple(np.argwhere(~truth.navigable)[0])
    assert a.measure(*truth.cell_center(land)) is None and a.measure(-100.0, -100.0) is None
    assert TruthSensor(truth).measure(x, y) == truth.scores[5, 5]


def test_bad_specs_are_clear_errors(tmp_path):
    with pytest.raises(TruthError, match="'shifted:1' needs 2 number"):
        check_truth_spec("shifted:1")
    with pytest.raises(TruthError, match="strength must be in"):
        check_truth_spec("perturbed:2")
    with pytest.raises(TruthError, match="is not a file, 'prior'"):
        check_truth_spec("nonsense")
    with pytest.raises(TruthError, match="none.tif: truth file does not exist"):
        check_truth_spec(str(tmp_path / "none.tif"))
    with pytest.raises(TruthError, match="noise_std"):
        TruthSensor(demo_bay(), noise_std=-1.0)


def test_report_scores_the_same_cells_on_the_prior_and_the_truth():
    from asv_sampling.core.metrics import evaluate_paths
    from asv_sampling.fleet.report import build_report, summary_line

    prior = Grid(np.arange(1, 17, dtype=float).reshape(4, 4), resolution=5.0)
    truth = truth_field(prior, "shifted:5,0")
    visited = [[[0, 0], [0, 1], [1, 1]], [[2, 2], [2, 3]]]
    boats = [{"name": f"boat{i}", "visited": v, "sampled_at": list(range(len(v)))} for i, v in enumerate(visited)]
    r = build_report(prior, 0.9, boats, {}, truth=truth, truth_info={"field": "shifted:5,0", "noise_std": 0.0})
    mp = evaluate_paths(prior, [np.array(v) for v in visited], 0.9)
    mt = evaluate_paths(truth, [np.array(v) for v in visited], 0.9)
    assert r["team"]["discounted_reward"] == mp["discounted_reward"]
    assert r["truth"]["discounted_reward"] == mt["discounted_reward"] != mp["discounted_reward"]
    assert r["truth"]["prior_discounted_reward"] == mp["discounted_reward"] and r["truth"]["field"] == "shifted:5,0"
    assert [b["truth_discounted_reward"] for b in r["boats"]] == mt["per_boat_discounted"]
    r.update({"complete": True, "wall_time_s": 1.0})
    line = summary_line(r)
    assert f"prior-score reward {mp['discounted_reward']:.3f}" in line
    assert f"truth-score reward {mt['discounted_reward']:.3f}" in line
    assert "truth" not in build_report(prior, 0.9, boats, {})
