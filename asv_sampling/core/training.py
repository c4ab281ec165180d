"""Offline training of θ with the G(PO)MDP / PGT policy gradient (paper Eq. 5) on mixture-of-Gaussian fields.

Each iteration draws ``fields_per_batch`` random training fields (random map size, number of hotspots, widths,
weights, optional islands) and one random start cell and heading per field, and runs
``rollouts_per_field`` rollouts from each. The gradient is

    ∇J ≈ 1/m Σ_i Σ_t ∇ log π(a_t|s_t) (Σ_{j>t} r_j − b_t),

where ``r_j`` is the discounted score collected on entering the cell at step j and the baseline ``b_t`` is the
observed average return-to-go at step t of the rollouts that share the same field and start (the "observed
average return" baseline of the paper, taken per start state so field-to-field variation cancels). Rollouts run
in one numba kernel, parallel over the batch (``prange``) with pre-drawn uniforms from the seeded generator, so
a seed fixes the whole run, whatever the thread count.

θ starts at zero, or (``init="greedy"``) at a softmax form of one-step greedy (weight ``init_scale`` on the
ring-0 contrast of the block each action enters) that training then improves; Adam (default) or SGD, with an
optional linear learning-rate decay to ``lr_final * lr``.

Discounting: hyperbolic ``1/(1+κt)`` (default for training, as the paper) or exponential ``γ^t`` (the evaluation
metric). Validation is on a fixed seeded set of fields (independent of the training seed) with exponential
γ = 0.99 discounting, i.e. the evaluation metric.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numba import njit, prange

from .actions import ACTION_SET_CODES, FOUR_DIRECTIONS, HEADING_DC, HEADING_DR, n_actions
from .features import FeatureLayout, fen_add, ring_features
from .fields import mixture_of_gaussians
from .policy import Policy, action_geometry, choose, policy_probs

DISCOUNTS = ("hyperbolic", "exponential")
OPTIMIZERS = ("adam", "sgd")
INITS = ("zero", "greedy")
WIDTH_DISTS = ("uniform", "log")
VALIDATION_SEED = 20240611  # fixed: validation curves of different runs are comparable
CHECKPOINT_VERSION = 1


class TrainingError(ValueError):
    """Bad training configuration or checkpoint; the message names the option or file."""


@dataclass
class TrainConfig:
    """Everything that defines a training run (stored in the θ metadata and in checkpoints)."""

    iterations: int = 400
    seed: int = 0
    layout_kind: str = "multires"
    levels: int = 5
    contrast: bool = True
    action_set: str = "four"
    parametrization: str = "rotation_shared"
    horizon: int = 400
    fields_per_batch: int = 4
    rollouts_per_field: int = 8
    discount: str = "hyperbolic"
    kappa: float = 0.02
    gamma: float = 0.99
    optimizer: str = "adam"
    lr: float = 0.05
    lr_final: float = 1.0  # learning rate at the last iteration, as a fraction of lr (linear decay)
    min_size: int = 32
    max_size: int = 96
    min_components: int = 2
    max_components: int = 8
    width_range: tuple[float, float] = (0.04, 0.18)
    width_dist: str = "uniform"  # or "log": log-uniform widths in width_range
    island_prob: float = 0.25
    init: str = "greedy"
    init_scale: float = 20.0
    eval_every: int = 20
    val_fields: int = 16
    val_size: int = 64
    val_rollouts: int = 2

    def layout(self) -> FeatureLayout:
        return FeatureLayout(self.layout_kind, self.levels, self.contrast)

    def validate(self) -> None:
        def need(ok: bool, name: str, value: object, what: str) -> None:
            if not ok:
                raise TrainingError(f"option {name} = {value!r}: {what}")

        need(self.iterations >= 0, "iterations", self.iterations, "must be >= 0")
        need(self.horizon >= 1, "horizon", self.horizon, "must be >= 1")
        need(self.fields_per_batch >= 1, "fields_per_batch", self.fields_per_batch, "must be >= 1")
        need(self.rollouts_per_field >= 2, "rollouts_per_field", self.rollouts_per_field,
             "must be >= 2 (the baseline is their average)")
        need(self.discount in DISCOUNTS, "discount", self.discount, f"expected one of {DISCOUNTS}")
        need(self.kappa >= 0 and math.isfinite(self.kappa), "kappa", self.kappa, "must be finite and >= 0")
        need(0 < self.gamma <= 1, "gamma", self.gamma, "must be in (0, 1]")
        need(self.optimizer in OPTIMIZERS, "optimizer", self.optimizer, f"expected one of {OPTIMIZERS}")
        need(self.lr > 0 and math.isfinite(self.lr), "lr", self.lr, "must be a positive number")
        need(0 < self.lr_final <= 1, "lr_final", self.lr_final, "must be a fraction in (0, 1]")
        need(3 <= self.min_size <= self.max_size, "min_size/max_size", (self.min_size, self.max_size),
             "need 3 <= min_size <= max_size")
        need(1 <= self.min_components <= self.max_components, "min_components/max_components",
             (self.min_components, self.max_components), "need 1 <= min <= max")
        wr = tuple(self.width_range)
        need(len(wr) == 2 and all(math.isfinite(x) for x in wr) and 0 < wr[0] <= wr[1], "width_range",
             self.width_range, "need two finite numbers 0 < lo <= hi")
        need(self.width_dist in WIDTH_DISTS, "width_dist", self.width_dist, f"expected one of {WIDTH_DISTS}")
        need(0 <= self.island_prob <= 1, "island_prob", self.island_prob, "must be in [0, 1]")
        need(self.init in INITS, "init", self.init, f"expected one of {INITS}")
        need(math.isfinite(self.init_scale), "init_scale", self.init_scale, "must be finite")
        need(self.eval_every >= 1, "eval_every", self.eval_every, "must be >= 1")
        need(self.val_fields >= 1 and self.val_size >= 3, "val_fields/val_size",
             (self.val_fields, self.val_size), "need >= 1 field of >= 3 cells")
        try:
            Policy(self.layout(), self.action_set, self.parametrization)
        except ValueError as exc:
            raise TrainingError(f"option layout/action_set/parametrization: {exc}") from None

    def field_distribution(self) -> dict:
        return {
            "generator": "asv_sampling.core.fields.mixture_of_gaussians",
            "map_size": [self.min_size, self.max_size],
            "n_components": [self.min_components, self.max_components],
            "width_range": list(self.width_range),
            "width_dist": self.width_dist,
            "weight_range": [0.3, 1.0],
            "island_prob": self.island_prob,
            "start": "uniform random navigable cell and heading",
        }


def discount_weights(kind: str, horizon: int, gamma: float = 0.99, kappa: float = 0.02) -> np.ndarray:
    """Weight of the score collected at path index t = 0..horizon."""
    t = np.arange(horizon + 1, dtype=np.float64)
    if kind == "exponential":
        return gamma**t
    if kind == "hyperbolic":
        return 1.0 / (1.0 + kappa * t)
    raise TrainingError(f"option discount = {kind!r}: expected one of {DISCOUNTS}")


# ----------------------------------------------------------------------------------------- numba kernels
@njit(cache=True, parallel=True)
def rollout_batch(
    fields: np.ndarray,
    navs: np.ndarray,
    field_of: np.ndarray,
    starts: np.ndarray,
    headings: np.ndarray,
    theta: np.ndarray,
    perm: np.ndarray,
    action_set: int,
    shared: bool,
    levels: int,
    groups: int,
    uniforms: np.ndarray,
    disc: np.ndarray,
    greedy: bool,
    feats: np.ndarray,
    probs: np.ndarray,
    actions: np.ndarray,
    heads: np.ndarray,
    rewards: np.ndarray,
) -> None:
    """Run m single-boat episodes; record φ'_s, π, a, heading per step and the discounted reward per index.

    ``rewards[i, t]`` is the discounted score collected at path index t (t = 0 is the start cell). A boat with
    no valid move stays, and then stays forever (its state no longer changes): the rest is recorded as a = -1.
    """
    m = starts.shape[0]
    horizon = uniforms.shape[1]
    hh = fields.shape[1]
    ww = fields.shape[2]
    k = feats.shape[2]
    for i in prange(m):
        f = field_of[i]
        values = fields[f].copy()
        nav = navs[f]
        sat = np.zeros((hh + 1, ww + 1))
        nsat = np.zeros((hh + 1, ww + 1), dtype=np.int64)
        peak = 0.0
        for r in range(hh):
            rs = 0.0
            ns = 0
            for c in range(ww):
                if not nav[r, c]:
                    values[r, c] = 0.0
                v = values[r, c]
                if v > peak:
                    peak = v
                rs += v
                ns += 1 if nav[r, c] else 0
                sat[r + 1, c + 1] = sat[r, c + 1] + rs
                nsat[r + 1, c + 1] = nsat[r, c + 1] + ns
        scale = 1.0 / peak if peak > 0.0 else 1.0
        fen = np.zeros((hh + 1, ww + 1))
        r = starts[i, 0]
        c = starts[i, 1]
        h = headings[i]
        v = values[r, c]
        rewards[i, 0] = disc[0] * v
        if v > 0.0:
            values[r, c] = 0.0
            fen_add(fen, r, c, v)
        stuck = False
        for t in range(horizon):
            heads[i, t] = h
            if stuck:
                actions[i, t] = -1
                rewards[i, t + 1] = 0.0
                for b in range(probs.shape[2]):
                    probs[i, t, b] = 0.0
                for q in range(k):
                    feats[i, t, q] = 0.0
                continue
            ft = feats[i, t]
            pt = probs[i, t]
            ring_features(sat, nsat, fen, values, nav, r, c, levels, groups, scale, ft)
            policy_probs(ft, nav, r, c, h, action_set, shared, theta, perm, pt)
            a = choose(pt, uniforms[i, t], greedy)
            actions[i, t] = a
            if a < 0:
                stuck = True
                rewards[i, t + 1] = 0.0
                continue
            d, _, _ = action_geometry(action_set, shared, h, a)
            r += HEADING_DR[d]
            c += HEADING_DC[d]
            h = d
            v = values[r, c]
            rewards[i, t + 1] = disc[t + 1] * v
            if v > 0.0:
                values[r, c] = 0.0
                fen_add(fen, r, c, v)


@njit(cache=True, parallel=True)
def gpomdp_gradient(
    feats: np.ndarray,
    probs: np.ndarray,
    actions: np.ndarray,
    heads: np.ndarray,
    rewards: np.ndarray,
    group: np.ndarray,
    n_groups: int,
    action_set: int,
    shared: bool,
    perm: np.ndarray,
    n_rows: int,
) -> np.ndarray:
    """Eq. 5 with the per-start average return-to-go as baseline; returns the (n_rows, k) gradient."""
    m, horizon, k = feats.shape
    na = probs.shape[2]
    togo = np.zeros((m, horizon))
    for i in range(m):
        acc = 0.0
        for t in range(horizon - 1, -1, -1):
            acc += rewards[i, t + 1]
            togo[i, t] = acc
    base = np.zeros((n_groups, horizon))
    cnt = np.zeros(n_groups)
    for i in range(m):
        cnt[group[i]] += 1.0
        for t in range(horizon):
            base[group[i], t] += togo[i, t]
    for g in range(n_groups):
        if cnt[g] > 0:
            for t in range(horizon):
                base[g, t] /= cnt[g]
    part = np.zeros((m, n_rows, k))
    for i in prange(m):
        g = group[i]
        for t in range(horizon):
            a = actions[i, t]
            if a < 0:
                continue
            adv = togo[i, t] - base[g, t]
            if adv == 0.0:
                continue
            h = heads[i, t]
            for b in range(na):
                pb = probs[i, t, b]
                coef = (1.0 if b == a else 0.0) - pb
                if coef == 0.0:
                    continue
                coef *= adv
                _, rot, row = action_geometry(action_set, shared, h, b)
                for q in range(k):
                    part[i, row, q] += coef * feats[i, t, perm[rot, q]]
    grad = np.zeros((n_rows, k))
    for i in range(m):
        for row in range(n_rows):
            for q in range(k):
                grad[row, q] += part[i, row, q]
    for row in range(n_rows):
        for q in range(k):
            grad[row, q] /= m
    return grad


# --------------------------------------------------------------------------------------- field sampling
def random_training_fields(
    cfg: TrainConfig, rng: np.random.Generator, n: int, shape: tuple[int, int] | None = None,
    island_prob: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` fields of one random shape (or ``shape``) and their navigable masks (islands optional)."""
    if shape is None:
        shape = (int(rng.integers(cfg.min_size, cfg.max_size + 1)), int(rng.integers(cfg.min_size, cfg.max_size + 1)))
    p_island = cfg.island_prob if island_prob is None else island_prob
    fields = np.empty((n, *shape))
    navs = np.ones((n, *shape), dtype=np.bool_)
    for f in range(n):
        k = int(rng.integers(cfg.min_components, cfg.max_components + 1))
        fields[f] = mixture_of_gaussians(shape, rng, n_components=k, width_range=tuple(cfg.width_range),
                                        log_widths=cfg.width_dist == "log")
        if p_island > 0 and rng.random() < p_island:
            land = mixture_of_gaussians(shape, rng, n_components=int(rng.integers(1, 4)),
                                        width_range=(0.03, 0.08)) > 0.5
            if land.mean() < 0.4:
                navs[f] = ~land
                fields[f][land] = 0.0
    return fields, navs


def random_starts(navs: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A uniform random navigable start cell and a random heading per field."""
    starts = np.empty((navs.shape[0], 2), dtype=np.int64)
    for f in range(navs.shape[0]):
        cells = np.flatnonzero(navs[f])
        idx = int(cells[rng.integers(cells.size)])
        starts[f] = divmod(idx, navs.shape[2])
    return starts, rng.integers(0, 8, navs.shape[0]).astype(np.int64)


@dataclass
class Batch:
    """Recorded rollouts of one batch (numpy arrays from :func:`run_batch`)."""

    feats: np.ndarray
    probs: np.ndarray
    actions: np.ndarray
    heads: np.ndarray
    rewards: np.ndarray
    group: np.ndarray

    @property
    def returns(self) -> np.ndarray:
        return self.rewards.sum(axis=1)


def run_batch(
    policy: Policy, fields: np.ndarray, navs: np.ndarray, starts: np.ndarray, headings: np.ndarray,
    per_field: int, uniforms: np.ndarray, disc: np.ndarray, greedy: bool = False,
) -> Batch:
    """``per_field`` rollouts from each field's start; rollout i uses field ``i // per_field``."""
    n_fields = fields.shape[0]
    m = n_fields * per_field
    horizon = uniforms.shape[1]
    group = np.repeat(np.arange(n_fields, dtype=np.int64), per_field)
    k = policy.layout.n_features()
    b = Batch(
        feats=np.empty((m, horizon, k)),
        probs=np.empty((m, horizon, policy.n_actions)),
        actions=np.empty((m, horizon), dtype=np.int64),
        heads=np.empty((m, horizon), dtype=np.int64),
        rewards=np.empty((m, horizon + 1)),
        group=group,
    )
    rollout_batch(
        np.ascontiguousarray(fields, dtype=np.float64), np.ascontiguousarray(navs, dtype=np.bool_), group,
        np.ascontiguousarray(starts[group]), np.ascontiguousarray(headings[group]), policy._theta2d,
        policy.perm, policy.action_set_code, policy.shared, policy.layout.levels, policy.layout.groups,
        uniforms, disc, greedy, b.feats, b.probs, b.actions, b.heads, b.rewards,
    )
    return b


def batch_gradient(policy: Policy, batch: Batch) -> np.ndarray:
    """Flat G(PO)MDP gradient (same layout as ``policy.theta``)."""
    n_rows = 1 if policy.shared else policy.n_actions
    g = gpomdp_gradient(
        batch.feats, batch.probs, batch.actions, batch.heads, batch.rewards, batch.group,
        int(batch.group.max()) + 1, policy.action_set_code, policy.shared, policy.perm, n_rows,
    )
    return g.reshape(-1)


# ----------------------------------------------------------------------------------------- validation
@dataclass
class ValidationSet:
    fields: np.ndarray
    navs: np.ndarray
    starts: np.ndarray
    headings: np.ndarray
    uniforms: np.ndarray
    disc: np.ndarray
    per_field: int

    @staticmethod
    def make(cfg: TrainConfig) -> ValidationSet:
        rng = np.random.default_rng(VALIDATION_SEED)
        fields, navs = random_training_fields(cfg, rng, cfg.val_fields, (cfg.val_size, cfg.val_size), 0.0)
        starts, heads = random_starts(navs, rng)
        uniforms = rng.random((cfg.val_fields * cfg.val_rollouts, cfg.horizon))
        return ValidationSet(fields, navs, starts, heads, uniforms,
                             discount_weights("exponential", cfg.horizon, 0.99), cfg.val_rollouts)

    def evaluate(self, policy: Policy, greedy: bool = False) -> float:
        """Mean γ=0.99 discounted return over the validation rollouts."""
        b = run_batch(policy, self.fields, self.navs, self.starts, self.headings, self.per_field,
                      self.uniforms, self.disc, greedy)
        return float(b.returns.mean())


# ------------------------------------------------------------------------------------------- optimiser
@dataclass
class OptimizerState:
    kind: str
    lr: float
    m: np.ndarray
    v: np.ndarray
    t: int = 0

    def step(self, theta: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """Gradient *ascent* step."""
        self.t += 1
        if self.kind == "sgd":
            return theta + self.lr * grad
        b1, b2, eps = 0.9, 0.999, 1e-8
        self.m = b1 * self.m + (1 - b1) * grad
        self.v = b2 * self.v + (1 - b2) * grad * grad
        mhat = self.m / (1 - b1**self.t)
        vhat = self.v / (1 - b2**self.t)
        return theta + self.lr * mhat / (np.sqrt(vhat) + eps)


def greedy_init(policy: Policy, scale: float) -> np.ndarray:
    """θ that prefers the move towards the best neighbour (one-step greedy in softmax form): a warm start.

    Weight ``scale`` on the ring-0 contrast (or, without contrast, the ring-0 mean) of the block each action
    moves into, expressed in that action's feature frame; everything else zero.
    """
    layout = policy.layout
    col = 16 if layout.contrast else 0  # ring 0: means at 0..7, validity 8..15, contrast 16..23
    k = layout.n_features()
    theta = np.zeros(policy.n_parameters)
    for b in range(policy.n_actions):
        if policy.shared:
            theta[col] = scale  # frame of the action: entry 0 is where it goes
        elif policy.action_set == "four":
            d = int(FOUR_DIRECTIONS[b])
            theta[b * k + col + d] = scale
        else:  # heading frame: action b goes to frame direction (1 - b) mod 8
            theta[b * k + col + (1 - b) % 8] = scale
    return theta


# ------------------------------------------------------------------------------------------ train loop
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


def _save_checkpoint(path: Path, cfg: TrainConfig, it: int, policy: Policy, opt: OptimizerState,
                     rng: np.random.Generator, curve: list[dict], env_steps: int) -> None:
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(
        tmp,
        version=CHECKPOINT_VERSION,
        config=json.dumps(asdict(cfg)),
        iteration=it,
        theta=policy.theta,
        opt_m=opt.m,
        opt_v=opt.v,
        opt_t=opt.t,
        rng_state=json.dumps(rng.bit_generator.state),
        curve=json.dumps(curve),
        env_steps=env_steps,
    )
    tmp.replace(path)


_RESUME_KEYS = ("init", "init_scale", "seed", "layout_kind", "levels", "contrast", "action_set", "parametrization", "horizon", "fields_per_batch",
                "rollouts_per_field", "discount", "kappa", "gamma", "optimizer", "lr", "lr_final", "min_size", "max_size",
                "min_components", "max_components", "island_prob", "width_range", "width_dist")


def _load_checkpoint(path: Path, cfg: TrainConfig):
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise TrainingError(f"{path}: cannot read checkpoint: {exc}") from None
    for key in ("version", "config", "iteration", "theta", "opt_m", "opt_v", "opt_t", "rng_state", "curve"):
        if key not in data:
            raise TrainingError(f"{path}: checkpoint is missing field '{key}'")
    if int(data["version"]) != CHECKPOINT_VERSION:
        raise TrainingError(f"{path}: checkpoint field 'version' = {int(data['version'])}, expected {CHECKPOINT_VERSION}")
    saved = json.loads(str(data["config"]))
    for key in _RESUME_KEYS:
        mine = asdict(cfg)[key]
        mine = list(mine) if isinstance(mine, tuple) else mine
        if key not in saved and key in ("width_range", "width_dist"):  # checkpoints older than these options
            saved[key] = list(TrainConfig.width_range) if key == "width_range" else TrainConfig.width_dist
        if saved.get(key) != mine:
            raise TrainingError(
                f"{path}: checkpoint was made with {key} = {saved.get(key)!r}, this run has {key} = {mine!r}"
            )
    return data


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
        data = _load_checkpoint(ckpt, cfg)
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
                _save_checkpoint(ckpt, cfg, done, policy, opt, rng, result.curve, result.env_steps)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return result


def write_curve_csv(curve: list[dict], path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=CURVE_FIELDS)
        w.writeheader()
        for row in curve:
            w.writerow({k: row.get(k) for k in CURVE_FIELDS})


def plot_curve(curve: list[dict], path: str | Path, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    it = [r["iteration"] for r in curve]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(it, [r["val_return"] for r in curve], label="validation, stochastic (γ=0.99)")
    ax.plot(it, [r["val_return_greedy"] for r in curve], label="validation, greedy (γ=0.99)")
    ax2 = ax.twinx()
    ax2.plot(it, [r["train_return"] for r in curve], color="grey", alpha=0.6, label="training objective")
    ax.set_xlabel("iteration")
    ax.set_ylabel("discounted return (validation)")
    ax2.set_ylabel("training objective (training discount)")
    ax.legend(loc="lower right")
    ax.set_title(title)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ---------------------------------------------------------------------- evaluation through the public API
def episode_return(policy, belief_factory, start, heading: int, horizon: int, gamma: float,
                   rng: np.random.Generator, greedy: bool = False) -> float:
    """Discounted return of one boat through ``act``/``step``/``zero`` (the deployed code path)."""
    belief = belief_factory()
    cell = (int(start[0]), int(start[1]))
    total = belief.zero(cell)
    w = 1.0
    for _ in range(horizon):
        w *= gamma
        a = policy.act(belief, cell, heading, rng, greedy)
        if a is None:
            continue
        cell, heading = policy.step(cell, heading, a)
        total += w * belief.zero(cell)
    return float(total)


__all__ = [
    "TrainConfig", "TrainResult", "TrainingError", "train", "discount_weights", "run_batch", "batch_gradient",
    "ValidationSet", "random_training_fields", "random_starts", "episode_return", "write_curve_csv",
    "plot_curve", "n_actions", "ACTION_SET_CODES",
]
