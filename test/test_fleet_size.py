"""How many boats a field needs (experiments/suites/fleet_size.py): run_experiments fleet-size and
plan_survey --fleet-sizes — team and per-boat reward against K with SE, and the knee by its stated rule."""

from __future__ import annotations

import json

import numpy as np
import pytest

from asv_sampling.cli import plan_survey
from asv_sampling.cli.run_experiments import main as run_experiments
from asv_sampling.experiments.suites.fleet_size import endurance_horizon, knee, parse_sizes


def test_the_knee_is_the_first_size_whose_next_boat_adds_less_than_the_share():
    sizes = [1, 2, 3, 4, 6]
    assert knee(sizes, [10.0, 19.0, 25.0, 26.0, 27.0], 0.1) == (3, True)  # +9 +6 (24 %) +1 (4 % < 10 %)
    assert knee(sizes, [10.0, 19.0, 25.0, 26.0, 27.0], 0.03) == (4, True)  # per added boat: +0.5 of 26
    assert knee(sizes, [1.0, 2.0, 3.0, 4.0, 6.0], 0.1) == (6, False)  # every boat adds a lot: not reached
    assert parse_sizes("1-4,6, 8") == [1, 2, 3, 4, 6, 8]
    for bad in ("0-3", "3-1", "x", ""):
        with pytest.raises(ValueError, match="--fleet-sizes"):
            parse_sizes(bad)


def test_endurance_is_hours_at_cruise_speed_in_cells():
    from asv_sampling.core.grid import Grid

    grid = Grid(np.ones((8, 8)), resolution=5.0)
    assert endurance_horizon(grid, 0.5, 2.0) == 720  # 1800 s * 2 m/s / 5 m


@pytest.mark.timeout(240)
def test_fleet_size_sweep_on_a_users_field(tmp_path):
    r, c = np.mgrid[0:20, 0:20].astype(float)
    field = sum(np.exp(-((r - a) ** 2 + (c - b) ** 2) / 5.0) for a, b in ((4, 4), (15, 5), (10, 16), (3, 15)))
    np.save(tmp_path / "f.npy", field)
    out = tmp_path / "fs"
    rc = run_experiments(["fleet-size", "--scoremap", str(tmp_path / "f.npy"), "--fleet-sizes", "1-4", "--trials", "3",
                          "--horizon", "30", "--start", "10,10", "--out", str(out), "--workers", "1", "--no-progress",
                          "--knee-share", "0.15"])
    assert rc == 0
    s = json.loads((out / "fleet_size.json").read_text())
    block = s["fields"]["scoremap"]
    tab = block["by_fleet_size"]
    assert [e["n_boats"] for e in tab] == [1, 2, 3, 4] and all(e["n"] == 3 for e in tab)
    for e in tab:
        assert e["total_reward_sem"] >= 0 and e["total_reward_per_boat_mean"] == pytest.approx(
            e["total_reward_mean"] / e["n_boats"])
    means = [e["total_reward_mean"] for e in tab]
    assert (block["knee"], block["knee_reached"]) == knee([1, 2, 3, 4], means, 0.15)
    assert tab[0]["total_reward_next_boat_share"] == pytest.approx((means[1] - means[0]) / means[0])
    assert "15%" in s["knee_rule"] and (out / "fleet_size_scoremap.png").stat().st_size > 0
    assert means[1] > means[0]  # a second boat from the dock collects more than one in 30 steps


@pytest.mark.timeout(240)
def test_plan_survey_sweeps_then_plans_the_knees_fleet(tmp_path, capsys):
    r, c = np.mgrid[0:16, 0:16].astype(float)
    np.save(tmp_path / "f.npy", np.exp(-((r - 4) ** 2 + (c - 11) ** 2) / 6.0) + np.exp(-((r - 12) ** 2 + c**2) / 8))
    rc = plan_survey.main([str(tmp_path / "f.npy"), "--out", str(tmp_path / "plan"), "--geo-origin", "13.19", "-59.64",
                           "--resolution", "5", "--method", "coordinated", "--starts", "8,8", "--fleet-sizes", "1-3",
                           "--trials", "2", "--endurance-h", "0.02", "--cruise-speed", "1.5", "--workers", "1"])
    assert rc == 0
    sweep = json.loads((tmp_path / "plan" / "fleet_size" / "fleet_size.json").read_text())
    k = sweep["fields"]["scoremap"]["knee"]
    assert sweep["fields"]["scoremap"]["horizon"] == 21  # 72 s at 1.5 m/s over 5 m cells
    plan = json.loads((tmp_path / "plan" / "plan.json").read_text())
    assert len(plan["boats"]) == k and plan["horizon"] == 21
    assert f"knee K = {k}" in capsys.readouterr().err
