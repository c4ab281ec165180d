"""Adaptive boats in a team (core.adaptive, core.gp_ucb through simulate_team and BoatMission)."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.core.adaptive import AdaptiveBrain, AdaptiveError, AdaptiveSettings, quantise
from asv_sampling.core.brains import MethodOptions
from asv_sampling.core.comms import decode_visits
from asv_sampling.core.coordination import Roster
from asv_sampling.core.fields import make_field
from asv_sampling.core.mission import BoatMission
from asv_sampling.core.policy import load_theta
from asv_sampling.core.team import TeamError, simulate_team
from asv_sampling.core.truth import TruthSensor, truth_field


@pytest.fixture(scope="module")
def policy():
    return load_theta(None)


@pytest.fixture(scope="module")
def field():
    return make_field("gauss_a", (24, 24), 31, resolution=2.5)


@pytest.mark.timeout(300)
def test_boats_in_contact_hold_one_posterior_and_an_exact_model(field, policy):
    truth = truth_field(field, "shifted:10,5")
    kw = dict(seed=4, policy=policy, truth=truth, noise_std=0.05, keep_brains=True, comm_period=5)
    res = simulate_team(field, "adaptive:coordinated", 2, 40, "0,12", **kw)
    a, b = res.brains
    assert isinstance(a, AdaptiveBrain) and a.posterior.n > 20
    assert a.posterior.digest == b.posterior.digest
    assert np.array_equal(a.posterior.mean(), b.posterior.mean())
    assert a.inner.corrections == b.inner.corrections == 0  # every teammate predicted exactly
    again = simulate_team(field, "adaptive:coordinated", 2, 40, "0,12", **kw)
    assert all(np.array_equal(p, q) for p, q in zip(res.paths, again.paths, strict=True))  # same seed, same run
    assert res.total_bytes > simulate_team(field, "coordinated", 2, 40, "0,12", **kw).total_bytes  # values travel


@pytest.mark.timeout(300)
def test_adaptive_boats_find_a_shifted_field(field, policy):
    truth = truth_field(field, "shifted:15,0")
    kw = dict(seed=2, policy=policy, truth=truth, noise_std=0.02)
    plain = simulate_team(field, "coordinated", 2, 60, "0,12", **kw)
    learnt = simulate_team(field, "adaptive:coordinated", 2, 60, "0,12", **kw)
    oracle = simulate_team(truth, "coordinated", 2, 60, "0,12", **kw)
    gain = learnt.truth_metrics["discounted_reward"] - plain.truth_metrics["discounted_reward"]
    assert gain > 0.5 * (oracle.truth_metrics["discounted_reward"] - plain.truth_metrics["discounted_reward"]) > 0
    err = lambda m: float(np.sqrt(np.mean((m - truth.scores) ** 2)))  # noqa: E731
    assert err(learnt.final_map) < 0.3 * err(plain.final_map)  # the plain map is the prior itself
    assert plain.metrics["discounted_reward"] > plain.truth_metrics["discounted_reward"]  # the prior flatters it


@pytest.mark.timeout(300)
def test_gp_ucb_never_reads_the_prior(field):
    truth = truth_field(field, "reef", seed=3)
    other = make_field("diffusion", field.shape, 8, resolution=2.5)
    settings = AdaptiveSettings(value_exponent=-10)  # the quantum, the one thing it takes from the map, fixed
    kw = dict(seed=1, truth=truth, noise_std=0.02, adaptive=settings)
    a = simulate_team(field, "gp_ucb", 2, 40, "0,12", **kw)
    b = simulate_team(other, "gp_ucb", 2, 40, "0,12", **kw)
    assert all(np.array_equal(p, q) for p, q in zip(a.paths, b.paths, strict=True))
    assert len({tuple(p[-1]) for p in a.paths}) == 2  # from one dock, the two boats went separate ways


def test_adaptive_methods_need_measurements_and_valid_settings(field, policy):
    with pytest.raises(AdaptiveError, match="beta"):
        AdaptiveSettings(beta=-1)
    with pytest.raises(AdaptiveError, match="sync"):
        AdaptiveSettings(sync="sometimes")
    with pytest.raises(TeamError, match="truth"):
        simulate_team(field, "adaptive:policy", 1, 5, "0,12", seed=0, policy=policy,
                      truth=make_field("reef", (10, 10), 0))
    assert quantise(0.30001, -10) == round(0.30001 * 1024) / 1024


@pytest.mark.timeout(300)
def test_a_resumed_mission_rebuilds_the_same_posterior(tmp_path, field, policy):
    truth = truth_field(field, "missing:1,8", seed=2)
    roster = Roster(((0, 12), (0, 12)), 9)
    opts = MethodOptions(adaptive=AdaptiveSettings())
    sensors = [TruthSensor(truth, noise_std=0.05, seed=9, boat_index=j) for j in range(2)]

    def boat(j: int) -> BoatMission:
        return BoatMission.with_method("adaptive:policy", field, j, roster, policy, opts, comm_period=4, n_boats=2)

    a, b = boat(0), boat(1)
    header = a.journal_header(9, policy, False, "boat0")
    a.open_journal(str(tmp_path / "j.jsonl"), header)
    for m, s in ((a, sensors[0]), (b, sensors[1])):
        m.start((0, 12), 0.0, s.at((0, 12)))
    for t in range(1, 23):
        for m, s in ((a, sensors[0]), (b, sensors[1])):
            cell = m.decide()
            if cell is not None:
                m.sample(None, float(t), value=s.at(cell))
        msgs = [m.broadcast(t) for m in (a, b)]
        for m, data in zip((a, b), msgs[::-1], strict=True):
            if data is not None:
                msg = decode_visits(data)
                assert msg.version == 3 and any(v is not None for v in msg.values)
                m.hear(msg)
            if m.broadcast_due(t) or t % 4 == 0:
                m.at_broadcast_instant()
    a.journal.close()
    resumed = boat(0)
    assert resumed.resume_journal(str(tmp_path / "j.jsonl"), header)
    pa, pr = a.brain.posterior, resumed.brain.posterior
    assert pr.n == pa.n > 20 and pr.digest == pa.digest
    assert np.array_equal(pr.mean(), pa.mean())
    assert np.array_equal(resumed.brain.inner.belief.values, a.brain.inner.belief.values)
    assert resumed.decide() == a.decide()  # the same next move, from the same belief and random stream


@pytest.mark.timeout(300)
def test_compare_scores_every_method_on_the_truth(tmp_path, capsys):
    import json

    from asv_sampling.cli.run_experiments import main

    np.save(tmp_path / "f.npy", make_field("gauss_a", (16, 16), 5).scores)
    out = tmp_path / "c"
    base = ["compare", "--scoremap", str(tmp_path / "f.npy"), "--robots", "2", "--horizon", "30", "--trials", "2",
            "--start", "same", "--workers", "1", "--no-progress"]
    methods = "coordinated,adaptive:coordinated,oracle:coordinated,gp_ucb,lawnmower"
    assert main([*base, "--truth", "shifted:4,3", "--noise-std", "0.02", "--methods", methods, "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["truth"] == "shifted:4,3" and s["noise_std"] == 0.02
    for m in methods.split(","):
        for key in ("truth_discounted_reward_mean", "truth_discounted_reward_sem", "map_rmse_mean",
                    "discounted_reward_mean"):
            assert key in s[m], (m, key)
    assert s["oracle:coordinated"]["map_rmse_mean"] == 0.0  # it planned on the truth itself
    assert s["adaptive:coordinated"]["map_rmse_mean"] < s["coordinated"]["map_rmse_mean"]  # the prior's error
    # the prior score and the truth score differ once the prior is wrong
    assert s["coordinated"]["truth_discounted_reward_mean"] != s["coordinated"]["discounted_reward_mean"]
    with pytest.raises(SystemExit) as exc:
        main([*base, "--methods", "oracle:coordinated", "--out", str(tmp_path / "x")])
    assert exc.value.code == 2 and "--truth" in capsys.readouterr().err


@pytest.mark.timeout(300)
def test_adaptive_suite_quick(tmp_path):
    import json

    from asv_sampling.cli.run_experiments import main

    out = tmp_path / "a"
    rc = main(["adaptive", "--quick", "--size", "16", "--horizon", "30", "--distributions", "gauss_a",
               "--methods", "coordinated,adaptive:coordinated,oracle:coordinated,gp_ucb", "--workers", "1",
               "--no-progress", "--out", str(out)])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    res = s["results"]
    assert set(res) == {"correct|noise=0.02|K=2", "shifted15|noise=0.02|K=2"}
    assert set(res["shifted15|noise=0.02|K=2"]) == {"coordinated", "adaptive:coordinated", "oracle:coordinated",
                                                     "gp_ucb"}
    # on a correct prior the oracle is the method itself (not run twice)
    c = res["correct|noise=0.02|K=2"]
    assert c["oracle:coordinated"]["truth_mean"] == c["coordinated"]["truth_mean"]
    t = s["targets"]
    assert {"coordinated_gap_recovered", "coordinated_correct_prior_loss", "adaptive_coordinated_over_gp_ucb"} <= set(t)
    for name in ("trials.csv", "by_config.csv", "by_distribution.csv"):
        assert (out / name).stat().st_size > 0
