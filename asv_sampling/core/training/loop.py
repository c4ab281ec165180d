"""The training loop: G(PO)MDP / PGT policy-gradient ascent on θ (paper Eq. 5) over random training batches.

The gradient is

    ∇J ≈ 1/m Σ_i Σ_t ∇ log π(a_t|s_t) (Σ_{j>t} r_j − b_t),

where ``r_j`` is the discounted score collected on entering the cell at step j and the baseline ``b_t`` is the
observed average return-to-go at step t of the rollouts that share the same field and start (the "observed
average return" baseline of the paper, taken per start state so field-to-field variation cancels).

θ starts at zero, or (``init="greedy"``) at a softmax form of one-step greedy (weight ``init_scale`` on the
ring-0 contrast of the block each action enters) that training then improves; Adam (default) or SGD, with an
optional linear learning-rate decay to ``lr_final * lr``. Validation is on a fixed seeded set of fields
(independent of the training seed) with exponential γ = 0.99 discounting, i.e. the evaluation metric.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..policy import Policy
from .batches import batch_gradient, random_starts, random_training_fields, run_batch
from .checkpoints import load_checkpoint, save_checkpoint
from .config import TrainConfig, TrainingError, discount_weights
from .evaluation import ValidationSet
from .optimizer import OptimizerState, greedy_init

CURVE_FIELDS = ("iteration", "env_steps", "train_return", "val_return", "val_return_greedy", "elapsed_s")


@dataclass
class TrainResult:
    policy: Policy
    curve: list[dict] = field(default_factory=list)
    env_steps: int = 0
    rollout_seconds: float = 0.0

    @property
    def steps_per_second(self) -> float:
        return self.env_steps / self.rollout_seconds if self.rollout_seconds > 0 else float("nan")


def train(
    cfg: TrainConfig,
    *,
    checkpoint: str | Path | None = None,
    checkpoint_every: int = 50,
    resume: bool = False,
    progress: bool = True,
    curve_csv: str | Path | None = None,
    on_eval: Callable[[dict], None] | None = None,
) -> TrainResult:
    """Train θ from zero (or resume from ``checkpoint``); returns the final policy and the training curve."""
    cfg.validate()
    policy = Policy(cfg.layout(), cfg.action_set, cfg.parametrization)
    if cfg.init == "greedy":
        policy.theta = greedy_init(policy, cfg.init_scale)
    opt = OptimizerState(cfg.optimizer, cfg.lr, np.zeros(policy.n_parameters), np.zeros(policy.n_parameters))
    rng = np.random.default_rng(cfg.seed)
    disc = discount_weights(cfg.discount, cfg.horizon, cfg.gamma, cfg.kappa)
    val = ValidationSet.make(cfg)
    start_it, env_steps, curve = 0, 0, []
    ckpt = Path(checkpoint) if checkpoint is not None else None
    if resume:
        if ckpt is None or not ckpt.exists():
            raise TrainingError(f"--resume: checkpoint {ckpt} does not exist")
        data = load_checkpoint(ckpt, cfg)
        policy.theta = data["theta"]
        opt.m, opt.v, opt.t = data["opt_m"], data["opt_v"], int(data["opt_t"])
        rng.bit_generator.state = json.loads(str(data["rng_state"]))
        start_it = int(data["iteration"])
        curve = json.loads(str(data["curve"]))
        env_steps = int(data.get("env_steps", 0))
    result = TrainResult(policy, curve, env_steps)
    t_start = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.iterations, initial=min(start_it, cfg.iterations), desc="train_policy",
                   unit="it", dynamic_ncols=True)
    m = cfg.fields_per_batch * cfg.rollouts_per_field
    train_ret = float("nan")
    try:
        for it in range(start_it, cfg.iterations):
            fields, navs = random_training_fields(cfg, rng, cfg.fields_per_batch)
            starts, heads = random_starts(navs, rng)
            uniforms = rng.random((m, cfg.horizon))
            t0 = time.perf_counter()
            batch = run_batch(policy, fields, navs, starts, heads, cfg.rollouts_per_field, uniforms, disc)
            grad = batch_gradient(policy, batch)
            result.rollout_seconds += time.perf_counter() - t0
            result.env_steps += m * cfg.horizon
            frac = it / max(cfg.iterations - 1, 1)
            opt.lr = cfg.lr * (1.0 - (1.0 - cfg.lr_final) * frac)
            policy.theta = opt.step(policy.theta, grad)
            train_ret = float(batch.returns.mean())
            done = it + 1
            if done % cfg.eval_every == 0 or done == cfg.iterations:
                row = {
                    "iteration": done,
                    "env_steps": result.env_steps,
                    "train_return": train_ret,
                    "val_return": val.evaluate(policy),
                    "val_return_greedy": val.evaluate(policy, greedy=True),
                    "elapsed_s": round(time.perf_counter() - t_start, 3),
                }
                result.curve.append(row)
                if curve_csv is not None:
                    write_curve_csv(result.curve, curve_csv)
                if on_eval is not None:
                    on_eval(row)
                if bar is not None:
                    bar.set_postfix(val=f"{row['val_return']:.2f}", greedy=f"{row['val_return_greedy']:.2f}")
            if ckpt is not None and (done % checkpoint_every == 0 or done == cfg.iterations):
                save_checkpoint(ckpt, cfg, done, policy, opt, rng, result.curve, result.env_steps)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return result


def write_curve_csv(curve: list[dict], path: str | Path) -> None:
    """The training curve as CSV (rewritten at every evaluation, so an interrupted run keeps its curve)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=CURVE_FIELDS)
        w.writeheader()
        for row in curve:
            w.writerow({k: row.get(k) for k in CURVE_FIELDS})

