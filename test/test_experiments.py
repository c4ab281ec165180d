"""run_experiments: summary schema and reward conventions, seeding across worker counts, CLI errors."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from asv_sampling.cli.run_experiments import main
from asv_sampling.core.grid import Grid
from asv_sampling.core.metrics import evaluate_paths
from asv_sampling.experiments.runner import aggregate, derive_seed, mean_sem

SUMMARY_KEYS = ("discounted_reward_mean", "discounted_reward_sem", "total_reward_mean", "overlap_mean",
                "messages_mean", "fraction_of_bound_mean", "first_trial_discounted_reward", "first_trial_paths")


def _field(path: Path, scale: float = 1.0, shape: tuple[int, int] = (14, 12)) -> np.ndarray:
    """An uneven two-hotspot field with a dead corner, saved as .npy (scores as the user gives them)."""
    r, c = np.mgrid[0 : shape[0], 0 : shape[1]].astype(float)
    f = 3.0 * np.exp(-((r - 3) ** 2 + (c - 8) ** 2) / 6.0) + 1.5 * np.exp(-((r - 10) ** 2 + (c - 3) ** 2) / 4.0)
    f[0:2, 0:2] = 0.0
    f = f * scale
    np.save(path, f)
    return f


@pytest.fixture(scope="module")
def theta(tmp_path_factory) -> str:
    """A fixed small θ written through the policy API: these tests check plumbing, not the shipped θ's skill."""
    from asv_sampling.core.features import FeatureLayout
    from asv_sampling.core.policy import Policy, save_theta

    pol = Policy(FeatureLayout("multires", 3), "four", "per_action")
    pol.theta = np.random.default_rng(5).normal(0.0, 0.5, size=np.shape(pol.theta))
    path = tmp_path_factory.mktemp("theta") / "theta.yaml"
    save_theta(pol, path, {"note": "test fixture"})
    return str(path)


def _compare(tmp_path: Path, name: str, scoremap: Path, *extra: str, methods: str = "policy,darp,maxima,lawnmower,random",
             workers: int = 1, theta: str | None = None) -> dict:
    out = tmp_path / name
    rc = main(["compare", "--scoremap", str(scoremap), "--robots", "2", "--horizon", "25", "--comm-range", "0.3",
               "--comm-period", "5", "--trials", "2", "--seed", "11", "--methods", methods, "--out", str(out),
               "--workers", str(workers), "--no-progress", *(["--theta", theta] if theta else []), *extra])
    assert rc == 0
    return json.loads((out / "summary.json").read_text())


@pytest.mark.timeout(120)
def test_compare_user_field_schema_and_conventions(tmp_path, theta):
    f = _field(tmp_path / "field.npy")
    s = _compare(tmp_path, "out", tmp_path / "field.npy", "--start", "random", theta=theta)
    grid = Grid(f)
    assert s["grid_shape"] == [14, 12]
    assert s["gamma"] == pytest.approx(0.99)
    assert s["bound"] > 0
    for arg in ("robots", "horizon", "comm_range", "comm_period", "trials", "seed", "start", "methods"):
        assert arg in s
    assert s["methods"] == ["policy", "darp", "maxima", "lawnmower", "random"]
    for m in s["methods"]:
        e = s[m]
        for k in SUMMARY_KEYS:
            assert k in e, (m, k)
        paths = [np.asarray(p) for p in e["first_trial_paths"]]
        assert len(paths) == 2 and all(p.shape == (26, 2) for p in paths)  # H+1 cells, start included
        again = evaluate_paths(grid, paths, 0.99)
        assert again["discounted_reward"] == pytest.approx(e["first_trial_discounted_reward"], rel=1e-12)
        assert 0.0 < e["fraction_of_bound_mean"] <= 1.0 + 1e-12
        assert e["discounted_reward_mean"] <= s["bound"] * (1 + 1e-12) or e["fraction_of_bound_mean"] <= 1.0
        assert e["discounted_reward_sem"] >= 0.0
    assert s["darp"]["messages_mean"] == 0 and s["lawnmower"]["messages_mean"] == 0
    assert s["policy"]["messages_mean"] > 0  # 30% of D_max reaches at least sometimes; period 5 over 25 steps
    with open(tmp_path / "out" / "trials.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 5
    assert all(float(r["fraction_of_bound"]) <= 1.0 + 1e-12 for r in rows)
    assert all(float(r["discounted_reward"]) <= float(r["bound"]) * (1 + 1e-12) for r in rows)
    for fig in ("compare_scoremap_curves.png", "compare_scoremap_paths.png"):
        assert (tmp_path / "out" / fig).stat().st_size > 1000


@pytest.mark.timeout(120)
def test_compare_scores_used_as_loaded(tmp_path):
    """Scaling the user's field scales the offline planners' rewards and the bound exactly: no hidden rescale."""
    _field(tmp_path / "a.npy")
    _field(tmp_path / "b.npy", scale=7.0)
    a = _compare(tmp_path, "a", tmp_path / "a.npy", "--start", "corners", methods="darp,lawnmower")
    b = _compare(tmp_path, "b", tmp_path / "b.npy", "--start", "corners", methods="darp,lawnmower")
    assert b["bound"] == pytest.approx(7.0 * a["bound"], rel=1e-12)
    for m in ("darp", "lawnmower"):
        assert b[m]["discounted_reward_mean"] == pytest.approx(7.0 * a[m]["discounted_reward_mean"], rel=1e-12)
        assert b[m]["fraction_of_bound_mean"] == pytest.approx(a[m]["fraction_of_bound_mean"], rel=1e-12)


def _strip(summary: dict) -> dict:
    for k in ("wall_time_s", "workers", "args", "figures"):
        summary.pop(k, None)
    return summary


@pytest.mark.timeout(180)
def test_same_results_on_one_and_two_workers(tmp_path, theta):
    _field(tmp_path / "f.npy")
    one = _compare(tmp_path, "w1", tmp_path / "f.npy", "--start", "random", methods="policy,maxima,random",
                   workers=1, theta=theta)
    two = _compare(tmp_path, "w2", tmp_path / "f.npy", "--start", "random", methods="policy,maxima,random",
                   workers=2, theta=theta)
    for s in (one, two):
        s.pop("out", None)
    assert json.dumps(_strip(one), sort_keys=True) == json.dumps(_strip(two), sort_keys=True)
    other = _compare(tmp_path, "s2", tmp_path / "f.npy", "--start", "random", "--seed", "12",
                     methods="policy,maxima,random", theta=theta)
    assert other["policy"]["first_trial_paths"] != one["policy"]["first_trial_paths"]


@pytest.mark.timeout(120)
def test_comm_sweep_quick_outputs(tmp_path, theta):
    out = tmp_path / "sweep"
    rc = main(["comm-sweep", "--quick", "--size", "16", "--horizon", "30", "--trials", "2", "--distributions",
               "gauss_a", "--starts", "same", "--ranges", "0,1", "--workers", "1", "--no-progress", "--out", str(out),
               "--theta", theta])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["ranges"] == [0.0, 1.0]
    by_range = {a["comm_range"]: a for a in s["average"]}
    assert by_range[0.0]["messages_mean"] == 0  # range 0: nobody hears anybody
    assert by_range[1.0]["messages_mean"] > 0
    assert by_range[0.0]["n"] == 2 and by_range[1.0]["n"] == 2
    for name in ("trials.csv", "average.csv", "by_distribution.csv", "comm_sweep_reward.png",
                 "comm_sweep_overlap.png", "comm_sweep_average.png", "comm_sweep_paths.png"):
        assert (out / name).stat().st_size > 0, name
    assert "reward_gain_reached_at_30pct" in s["claims"]


@pytest.mark.timeout(180)
def test_compare_with_loss_failure_and_the_coordination_methods(tmp_path, theta):
    _field(tmp_path / "f.npy")
    s = _compare(tmp_path, "lf", tmp_path / "f.npy", "--start", "same", "--loss", "0.3", "--fail-at", "10",
                 methods="policy,coordinated,greedy,maxima_paper,darp", theta=theta)
    assert s["methods"] == ["policy", "coordinated", "greedy", "maxima_paper", "darp"]
    with open(tmp_path / "lf" / "trials.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["fail_step"] for r in rows} == {"10"}
    assert {r["loss"] for r in rows if r["method"] != "darp"} == {"0.3"}
    for m in ("policy", "coordinated", "darp"):
        boat0 = np.asarray(s[m]["first_trial_paths"][0])
        assert (boat0[10:] == boat0[10]).all(), m  # boat 0 stops after step 10


@pytest.mark.timeout(240)
def test_coordination_suite_quick(tmp_path, theta):
    out = tmp_path / "coord"
    rc = main(["coordination", "--quick", "--size", "14", "--horizon", "25", "--trials", "2", "--distributions",
               "gauss_a", "--team-sizes", "2", "--ranges", "0,1", "--periods", "5", "--starts", "same",
               "--methods", "policy,coordinated,greedy", "--workers", "1", "--no-progress", "--out", str(out),
               "--theta", theta])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    silent, full = s["results"]["same|K=2|period=5|range=0"], s["results"]["same|K=2|period=5|range=1"]
    assert set(silent) == {"policy", "coordinated", "greedy"}
    # an exact team model needs no message: coordinated is the same with the radio off or everywhere
    assert silent["coordinated"]["mean"] == full["coordinated"]["mean"]
    assert silent["coordinated"]["bytes"] == 0 < full["coordinated"]["bytes"]
    assert silent["greedy"]["bytes"] == full["greedy"]["bytes"] == 0  # a full-information reference
    for name in ("trials.csv", "by_config.csv", "by_distribution.csv", "coordination_period5.png"):
        assert (out / name).stat().st_size > 0, name


def _err(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_cli_errors_one_line_exit_2(tmp_path, capsys, theta):
    _field(tmp_path / "f.npy")
    base = ["compare", "--scoremap", str(tmp_path / "f.npy"), "--out", str(tmp_path / "o"), "--trials", "1",
            "--horizon", "5", "--workers", "1", "--no-progress"]
    assert "unknown method 'dijkstra'" in _err(capsys, [*base, "--methods", "policy,dijkstra"])
    assert "--start" in _err(capsys, [*base, "--start", "middle"])
    assert "--start" in _err(capsys, [*base, "--start", "1,x"])
    assert "outside" in _err(capsys, [*base, "--start", "3,4;99,1"])
    assert "[0, 1]" in _err(capsys, [*base, "--comm-range", "1.5"])
    assert "[0, 1]" in _err(capsys, [*base, "--comm-range", "-0.1"])
    (tmp_path / "junk.npy").write_bytes(b"not a numpy file at all")
    msg = _err(capsys, ["compare", "--scoremap", str(tmp_path / "junk.npy"), "--out", str(tmp_path / "o")])
    assert "junk.npy" in msg
    assert "no such file" in _err(capsys, ["compare", "--scoremap", str(tmp_path / "missing.npy"), "--out", "x"])
    bad = tmp_path / "neg.npy"
    np.save(bad, -np.ones((5, 5)))
    assert "neg.npy" in _err(capsys, ["compare", "--scoremap", str(bad), "--out", str(tmp_path / "o")])
    assert "theta" in _err(capsys, [*base, "--theta", str(tmp_path / "nope.yaml")])
    bad_theta = tmp_path / "bad_theta.yaml"
    bad_theta.write_text(Path(theta).read_text().replace("format_version: 1", "format_version: 99"))
    assert "bad_theta.yaml" in _err(capsys, [*base, "--theta", str(bad_theta)])
    assert "unknown distribution 'nowhere'" in _err(capsys, ["comm-sweep", "--quick", "--distributions", "nowhere",
                                                             "--out", str(tmp_path / "o"), "--theta", theta])
    assert not (tmp_path / "o" / "summary.json").exists()


def test_help_is_fast_and_light():
    code = ("import sys\nfrom asv_sampling.cli.run_experiments import main\n"
            "try:\n    main(['compare', '--help'])\nexcept SystemExit as e:\n    assert e.code == 0\n"
            "heavy = [m for m in ('numpy', 'matplotlib', 'numba', 'rclpy', 'scipy') if m in sys.modules]\n"
            "print('HEAVY', heavy)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "--scoremap" in res.stdout and "HEAVY []" in res.stdout


def test_seed_derivation_and_stats():
    assert derive_seed(3, "a", 1) == derive_seed(3, "a", 1)
    assert len({derive_seed(3, "a", 1), derive_seed(4, "a", 1), derive_seed(3, "b", 1), derive_seed(3, "a", 2)}) == 4
    m, s = mean_sem([1.0, 2.0, 3.0, 6.0])
    assert m == pytest.approx(3.0) and s == pytest.approx(np.std([1, 2, 3, 6], ddof=1) / 2.0)
    assert mean_sem([5.0]) == (5.0, 0.0)
    rows = [{"g": "x", "discounted_reward": 1.0}, {"g": "y", "discounted_reward": 3.0},
            {"g": "x", "discounted_reward": 2.0}]
    agg = aggregate(rows, ["g"], metrics=("discounted_reward",))
    assert [a["g"] for a in agg] == ["x", "y"] and agg[0]["n"] == 2
    assert agg[0]["discounted_reward_mean"] == pytest.approx(1.5)
