"""run_experiments compare --bound lagrangian --optimum: the tighter bound and the exact optimum per instance."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from asv_sampling.cli.run_experiments import main


@pytest.mark.timeout(300)
def test_compare_reports_the_lagrangian_bound_the_optimum_and_fractions(tmp_path):
    r, c = np.mgrid[0:6, 0:6].astype(float)
    field = 2.0 * np.exp(-((r - 1) ** 2 + (c - 4) ** 2) / 2.0) + np.exp(-((r - 4) ** 2 + (c - 1) ** 2) / 3.0)
    np.save(tmp_path / "f.npy", field)
    out = tmp_path / "out"
    rc = main(["compare", "--scoremap", str(tmp_path / "f.npy"), "--robots", "2", "--horizon", "8",
               "--trials", "2", "--seed", "3", "--start", "same", "--methods", "maxima,maxima_paper,darp",
               "--bound", "lagrangian", "--optimum", "--optimum-time-limit", "30", "--out", str(out),
               "--workers", "1", "--no-progress"])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["bound_kind"] == "lagrangian"
    opt = s["optimum"]
    assert opt["instances"] == 1 and opt["solved"] == 1 and opt["mip_gap_max"] == pytest.approx(0.0, abs=1e-6)
    assert s["bound"] >= opt["value_mean"] - 1e-9  # valid: never below the optimum
    assert s["bound"] <= s["bound_first_trial"] + 1e-12
    for m in ("maxima", "maxima_paper", "darp"):
        assert s[m]["discounted_reward_mean"] <= opt["value_mean"] + 1e-9
        assert 0 < s[m]["fraction_of_optimum_mean"] <= 1 + 1e-9
        assert s[m]["fraction_of_bound_mean"] <= s[m]["fraction_of_optimum_mean"] + 1e-12
    with open(out / "trials.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6
    for row in rows:
        assert float(row["bound"]) <= float(row["bound_relaxation"]) * (1 + 1e-8)
        assert float(row["discounted_reward"]) <= float(row["optimum"]) + 1e-9 <= float(row["bound"]) + 2e-9
        assert row["optimum_status"] == "optimal"
    assert s["bound_over_best_method"] >= 1.0 - 1e-9


def test_compare_refuses_a_bad_optimum_time_limit(tmp_path, capsys):
    np.save(tmp_path / "f.npy", np.ones((4, 4)))
    with pytest.raises(SystemExit) as exc:
        main(["compare", "--scoremap", str(tmp_path / "f.npy"), "--horizon", "4", "--trials", "1", "--methods",
              "darp", "--optimum", "--optimum-time-limit", "0", "--out", str(tmp_path / "o"), "--workers", "1",
              "--no-progress"])
    assert exc.value.code == 2
    assert not (tmp_path / "o" / "trials.csv").exists()  # refused before any trial ran
    assert "--optimum-time-limit" in capsys.readouterr().err
