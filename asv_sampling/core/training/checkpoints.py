"""Training checkpoints: θ, optimiser moments, RNG state and curve in one ``.npz``, so a resumed run
reproduces the uninterrupted one exactly; a checkpoint of a different configuration is refused."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..policy import Policy
from .config import TrainConfig, TrainingError
from .optimizer import OptimizerState

CHECKPOINT_VERSION = 1


def save_checkpoint(path: Path, cfg: TrainConfig, it: int, policy: Policy, opt: OptimizerState,
                    rng: np.random.Generator, curve: list[dict], env_steps: int) -> None:
    """Write atomically (temporary file, then rename): a crash never leaves half a checkpoint."""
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


def load_checkpoint(path: Path, cfg: TrainConfig) -> dict[str, np.ndarray]:
    """The checkpoint's arrays, after checking that it was made by a run of this configuration."""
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

