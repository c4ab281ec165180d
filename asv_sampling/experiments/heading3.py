"""A θ for the heading-constrained action set: given, shipped, or trained here with core.training's API.

The 4-connected θ cannot drive the three forward actions (different action count and frame), so
``constrained`` needs its own θ. Order of preference: ``--theta-heading3 FILE``, the shipped
``config/theta_heading3.yaml``, else a small training run (seeded; its metadata records how it was made),
written to ``OUT/theta_heading3.yaml`` and reused by later runs into the same folder.
"""

from __future__ import annotations

import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from ..core.policy import default_theta_path, load_theta, save_theta
from ..core.training import TrainConfig, train
from ..paths import share_path
from .runner import ExperimentError, derive_seed
from .suites import Options

TRAIN_ITERATIONS = 200
QUICK_TRAIN_ITERATIONS = 8


def heading3_theta(explicit: str | None, outdir: Path, opts: Options) -> str:
    """Path of a heading3 θ file (see the module docstring)."""
    if explicit is not None:
        if not Path(explicit).is_file():
            raise ExperimentError(f"--theta-heading3: {explicit}: no such file")
        return str(explicit)
    shipped = share_path("config", "theta_heading3.yaml")
    if shipped.is_file():
        return str(shipped)
    target = Path(outdir) / "theta_heading3.yaml"
    if target.is_file():
        return str(target)
    return str(train_heading3(target, opts))


def train_heading3(target: Path, opts: Options) -> Path:
    """Train a heading3 θ with the shipped θ's feature layout and parametrisation; save it to ``target``."""
    copied: dict[str, Any] = {}
    try:
        base = load_theta(opts.theta if opts.theta else default_theta_path())
        copied = {"layout_kind": base.layout.kind, "levels": base.layout.levels,
                  "contrast": base.layout.contrast, "parametrization": base.parametrization}
    except (OSError, ValueError):
        pass  # no 4-connected θ to copy from: the training defaults
    iters = QUICK_TRAIN_ITERATIONS if opts.quick else TRAIN_ITERATIONS
    cfg = TrainConfig(
        iterations=iters, seed=derive_seed(opts.seed, "train-heading3"), action_set="heading3",
        horizon=min(400, max(opts.n_horizon, 20)), eval_every=max(1, iters // 4),
        val_fields=4 if opts.quick else 16, val_size=32 if opts.quick else 64,
        **copied,
    )
    res = train(cfg, progress=opts.progress)
    target.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "command": " ".join(["run_experiments", *map(str, opts.argv.get("argv", []))]) or "run_experiments",
        "trained_by": "asv_sampling.experiments.heading3.train_heading3 (core.training.train)",
        "config": asdict(cfg),
        "curve": res.curve,
        "python": sys.version.split()[0],
    }
    save_theta(res.policy, target, meta)
    return target
