"""G(PO)MDP training: the batch kernel agrees with the public API, learning improves return, runs are
reproducible and resumable, the CLI writes what it promises and refuses bad options in one line."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from asv_sampling.core.features import Belief, FeatureLayout
from asv_sampling.core.grid import Grid
from asv_sampling.core.policy import Policy, load_theta
from asv_sampling.core.training import (
    TrainConfig,
    TrainingError,
    ValidationSet,
    batch_gradient,
    discount_weights,
    random_starts,
    random_training_fields,
    run_batch,
    train,
)

SMALL = dict(horizon=60, min_size=12, max_size=20, fields_per_batch=4, rollouts_per_field=8, eval_every=10,
             val_fields=6, val_size=16, val_rollouts=2, island_prob=0.3)


class _Replay:
    """Stands in for np.random.Generator: hands out pre-drawn uniforms, so the API replays a kernel rollout."""

    def __init__(self, u):
        self.u, self.i = u, 0

    def random(self):
        self.i += 1
        return float(self.u[self.i - 1])


@pytest.mark.parametrize("action_set,param", [("four", "per_action"), ("heading3", "rotation_shared")])
def test_batch_kernel_matches_public_api_and_gradient(action_set, param):
    cfg = TrainConfig(**SMALL)
    rng = np.random.default_rng(5)
    layout = FeatureLayout("multires", 3, contrast=True)
    pol = Policy(layout, action_set, param)
    pol.theta = rng.normal(0, 0.5, pol.n_parameters)
    fields, navs = random_training_fields(cfg, rng, 2, island_prob=1.0)
    starts, heads = random_starts(navs, rng)
    per, horizon = 3, 25
    uniforms = rng.random((2 * per, horizon))
    disc = discount_weights("hyperbolic", horizon, kappa=0.05)
    batch = run_batch(pol, fields, navs, starts, heads, per, uniforms, disc)
    grads, togo = [], np.zeros((2 * per, horizon))
    for i in range(2 * per):
        f = i // per
        belief = Belief(Grid(fields[f], navs[f]), layout)
        cell, h = tuple(starts[f]), int(heads[f])
        rewards = [disc[0] * belief.zero(cell)]
        replay = _Replay(uniforms[i])
        steps = []
        for t in range(horizon):
            a = pol.act(belief, cell, h, replay)
            assert (a if a is not None else -1) == batch.actions[i, t]
            if a is None:
                rewards.append(0.0)
                continue
            steps.append((t, pol.grad_log_prob(belief, cell, h, a)))
            cell, h = pol.step(cell, h, a)
            rewards.append(disc[t + 1] * belief.zero(cell))
        np.testing.assert_allclose(batch.rewards[i], rewards, rtol=1e-12, atol=1e-15)
        togo[i] = np.cumsum(np.asarray(rewards[1:])[::-1])[::-1]
        grads.append(steps)
    base = np.stack([togo[:per].mean(0), togo[per:].mean(0)])
    expect = np.zeros(pol.n_parameters)
    for i, steps in enumerate(grads):
        for t, g in steps:
            expect += g * (togo[i, t] - base[i // per, t])
    np.testing.assert_allclose(batch_gradient(pol, batch), expect / (2 * per), rtol=1e-8, atol=1e-10)


def test_training_improves_return_on_a_small_fixed_problem():
    cfg = TrainConfig(iterations=40, seed=3, lr=0.05, parametrization="rotation_shared", contrast=True, init="zero",
                      **SMALL)
    before = ValidationSet.make(cfg).evaluate(Policy(cfg.layout(), cfg.action_set, cfg.parametrization))
    res = train(cfg, progress=False)
    after = res.curve[-1]["val_return"]
    assert after > 1.25 * before, (before, after)
    assert res.env_steps == 40 * 32 * 60


def test_same_seed_same_theta_and_resume_reproduces_uninterrupted_run(tmp_path):
    cfg = TrainConfig(iterations=12, seed=8, **SMALL)
    full = train(cfg, progress=False, checkpoint=tmp_path / "a.npz", checkpoint_every=4)
    again = train(cfg, progress=False)
    assert np.array_equal(full.policy.theta, again.policy.theta)
    half = TrainConfig(iterations=6, seed=8, **SMALL)
    train(half, progress=False, checkpoint=tmp_path / "b.npz", checkpoint_every=3)
    resumed = train(cfg, progress=False, checkpoint=tmp_path / "b.npz", resume=True)
    assert np.array_equal(resumed.policy.theta, full.policy.theta)
    assert [r["iteration"] for r in resumed.curve] == [6, 10, 12]  # the shorter run validated at its end
    other = TrainConfig(iterations=12, seed=9, **SMALL)
    with pytest.raises(TrainingError, match="seed"):
        train(other, progress=False, checkpoint=tmp_path / "b.npz", resume=True)
    with pytest.raises(TrainingError, match="does not exist"):
        train(cfg, progress=False, checkpoint=tmp_path / "none.npz", resume=True)


def test_log_width_training_is_seeded_and_its_resume_refuses_another_width_distribution(tmp_path):
    cfg = TrainConfig(iterations=4, seed=3, width_dist="log", width_range=(0.01, 0.2), **SMALL)
    a = train(cfg, progress=False, checkpoint=tmp_path / "w.npz", checkpoint_every=2)
    b = train(cfg, progress=False)
    assert np.array_equal(a.policy.theta, b.policy.theta)
    uniform = TrainConfig(iterations=4, seed=3, width_range=(0.01, 0.2), **SMALL)
    assert not np.array_equal(train(uniform, progress=False).policy.theta, a.policy.theta)
    with pytest.raises(TrainingError, match="width_dist"):
        train(TrainConfig(iterations=6, seed=3, width_range=(0.01, 0.2), **SMALL), progress=False,
              checkpoint=tmp_path / "w.npz", resume=True)


def test_config_validation_names_the_option():
    for bad, name in [(dict(lr=-1.0), "lr"), (dict(discount="cosine"), "discount"),
                      (dict(width_dist="normal"), "width_dist"), (dict(width_range=(0.2, 0.1)), "width_range"),
                      (dict(rollouts_per_field=1), "rollouts_per_field"), (dict(min_size=50, max_size=40), "min_size")]:
        with pytest.raises(TrainingError, match=name):
            TrainConfig(**bad).validate()


def test_discount_weights():
    np.testing.assert_allclose(discount_weights("exponential", 3, gamma=0.5), [1, 0.5, 0.25, 0.125])
    np.testing.assert_allclose(discount_weights("hyperbolic", 2, kappa=1.0), [1, 0.5, 1 / 3])


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "asv_sampling.cli.train_policy", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.timeout(120)
def test_cli_writes_theta_curve_plot_checkpoint_and_refuses_bad_input(tmp_path):
    out = tmp_path / "t.yaml"
    args = ["--out", str(out), "--iterations", "4", "--seed", "2", "--horizon", "30", "--min-size", "10",
            "--max-size", "14", "--eval-every", "2", "--val-fields", "2", "--no-progress"]
    r = _cli(*args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    pol = load_theta(out)
    assert pol.metadata["command"] == "train_policy " + " ".join(args)
    assert pol.metadata["iterations"] == 4 and pol.metadata["seed"] == 2
    assert (tmp_path / "t.curve.csv").read_text().count("\n") == 3
    assert (tmp_path / "t.curve.png").stat().st_size > 1000
    assert (tmp_path / "t.ckpt.npz").exists()
    bad = _cli("--out", str(out), "--lr", "-2", "--no-progress", cwd=tmp_path)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "lr" in bad.stderr
    assert "Traceback" not in bad.stderr
    nores = _cli("--out", str(tmp_path / "other.yaml"), "--resume", "--no-progress", cwd=tmp_path)
    assert nores.returncode == 2 and "checkpoint" in nores.stderr and "Traceback" not in nores.stderr


@pytest.mark.parametrize("action_set,param", [("four", "per_action"), ("four", "rotation_shared"),
                                              ("heading3", "per_action"), ("heading3", "rotation_shared")])
def test_greedy_init_picks_the_best_neighbour(action_set, param):
    """The warm start really is one-step greedy in softmax form, for every action set and parametrisation."""
    from asv_sampling.core.policy import GreedyPolicy
    from asv_sampling.core.training import greedy_init

    rng = np.random.default_rng(11)
    grid = Grid(rng.random((12, 12)), rng.random((12, 12)) > 0.2)
    belief = Belief(grid, FeatureLayout("multires", 3, contrast=True))
    pol = Policy(belief.layout, action_set, param)
    pol.theta = greedy_init(pol, 1000.0)
    greedy = GreedyPolicy(action_set)
    checked = 0
    for r, c in grid.navigable_cells():
        for h in range(8):
            best = greedy.probabilities(belief, (r, c), h)
            if best.sum() == 0:
                continue
            a = pol.act(belief, (int(r), int(c)), h, rng, greedy=True)
            assert best[a] > 0, ((r, c), h)
            checked += 1
    assert checked > 300
