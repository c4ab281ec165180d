"""train_policy: learn θ offline with G(PO)MDP on random mixture-of-Gaussian fields and write a θ YAML file.

    train_policy --out THETA.yaml [--iterations N] [--seed S] [options]

Besides THETA.yaml it writes, next to it unless told otherwise, the training curve (CSV and PNG) and a
checkpoint (``--resume`` continues from it, reproducing the uninterrupted run exactly).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from dataclasses import asdict
from pathlib import Path

from ..core.policy import save_theta
from ..core.training import DISCOUNTS, OPTIMIZERS, TrainConfig, TrainingError, train
from ..experiments.plots import training_curve


def build_parser() -> argparse.ArgumentParser:
    d = TrainConfig()
    p = argparse.ArgumentParser(
        prog="train_policy",
        description="Train the boat's linear Gibbs policy θ with G(PO)MDP on random mixture-of-Gaussian fields.",
    )
    p.add_argument("--out", required=True, help="θ YAML file to write")
    p.add_argument("--iterations", type=int, default=d.iterations, help="policy-gradient updates (%(default)s)")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the whole run (%(default)s)")
    g = p.add_argument_group("policy")
    g.add_argument("--layout", choices=("multires", "legacy24"), default=d.layout_kind)
    g.add_argument("--levels", type=int, default=d.levels, help="multires rings (%(default)s); legacy24 uses 3")
    g.add_argument("--contrast", action=argparse.BooleanOptionalAction, default=d.contrast,
                   help="add per-ring contrast features (multires only)")
    g.add_argument("--action-set", choices=("four", "heading3"), default=d.action_set)
    g.add_argument("--parametrization", choices=("per_action", "rotation_shared"), default=d.parametrization)
    g = p.add_argument_group("optimisation")
    g.add_argument("--horizon", type=int, default=d.horizon, help="steps per rollout (%(default)s)")
    g.add_argument("--fields-per-batch", type=int, default=d.fields_per_batch)
    g.add_argument("--rollouts-per-field", type=int, default=d.rollouts_per_field,
                   help="rollouts per field and start; m = fields x rollouts (%(default)s)")
    g.add_argument("--discount", choices=DISCOUNTS, default=d.discount)
    g.add_argument("--kappa", type=float, default=d.kappa, help="hyperbolic 1/(1+kappa t) (%(default)s)")
    g.add_argument("--gamma", type=float, default=d.gamma, help="exponential gamma^t (%(default)s)")
    g.add_argument("--optimizer", choices=OPTIMIZERS, default=d.optimizer)
    g.add_argument("--lr", type=float, default=d.lr, help="learning rate (%(default)s)")
    g.add_argument("--init", choices=("zero", "greedy"), default=d.init,
                   help="initial θ: zeros, or a softmax form of one-step greedy as a warm start (%(default)s)")
    g.add_argument("--init-scale", type=float, default=d.init_scale, help="weight of the greedy warm start")
    g.add_argument("--lr-final", type=float, default=d.lr_final,
                   help="learning rate at the last iteration as a fraction of --lr, linear decay (%(default)s)")
    g = p.add_argument_group("training fields")
    g.add_argument("--min-size", type=int, default=d.min_size)
    g.add_argument("--max-size", type=int, default=d.max_size)
    g.add_argument("--min-components", type=int, default=d.min_components)
    g.add_argument("--max-components", type=int, default=d.max_components)
    g.add_argument("--width-range", type=float, nargs=2, metavar=("LO", "HI"), default=list(d.width_range),
                   help="hotspot widths as fractions of the map side (%(default)s)")
    g.add_argument("--width-dist", choices=("uniform", "log"), default=d.width_dist,
                   help="uniform or log-uniform hotspot widths within --width-range (%(default)s)")
    g.add_argument("--island-prob", type=float, default=d.island_prob,
                   help="probability that a training field has islands (land) (%(default)s)")
    g = p.add_argument_group("bookkeeping")
    g.add_argument("--eval-every", type=int, default=d.eval_every, help="validate every N iterations")
    g.add_argument("--val-fields", type=int, default=d.val_fields)
    g.add_argument("--artifacts", default=None,
                   help="folder for the curve CSV/PNG and the checkpoint (default: next to --out)")
    g.add_argument("--checkpoint-every", type=int, default=50)
    g.add_argument("--resume", action="store_true", help="continue from the checkpoint of the same --out")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.add_argument("--no-plot", action="store_true", help="skip the PNG")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    raw_argv = sys.argv[1:] if argv is None else list(argv)
    out = Path(args.out)
    art = Path(args.artifacts) if args.artifacts else out.parent
    stem = out.name[:-5] if out.name.endswith(".yaml") else out.name
    cfg = TrainConfig(
        iterations=args.iterations, seed=args.seed, layout_kind=args.layout,
        levels=3 if args.layout == "legacy24" else args.levels,
        contrast=bool(args.contrast) and args.layout == "multires", action_set=args.action_set,
        parametrization=args.parametrization, horizon=args.horizon, fields_per_batch=args.fields_per_batch,
        rollouts_per_field=args.rollouts_per_field, discount=args.discount, kappa=args.kappa, gamma=args.gamma,
        init=args.init, init_scale=args.init_scale, optimizer=args.optimizer, lr=args.lr, lr_final=args.lr_final, min_size=args.min_size, max_size=args.max_size,
        min_components=args.min_components, max_components=args.max_components,
        width_range=(float(args.width_range[0]), float(args.width_range[1])), width_dist=args.width_dist,
        island_prob=args.island_prob, eval_every=args.eval_every, val_fields=args.val_fields,
    )
    try:
        if args.checkpoint_every < 1:
            raise TrainingError(f"option --checkpoint-every = {args.checkpoint_every}: must be >= 1")
        art.mkdir(parents=True, exist_ok=True)
        t0 = time.time()
        res = train(
            cfg, checkpoint=art / f"{stem}.ckpt.npz", checkpoint_every=args.checkpoint_every,
            resume=args.resume, progress=not args.no_progress, curve_csv=art / f"{stem}.curve.csv",
        )
        if not args.no_plot and res.curve:
            training_curve(art / f"{stem}.curve.png", res.curve, title=f"train_policy {out.name}")
        last = res.curve[-1] if res.curve else {}
        meta = {
            "command": "train_policy " + shlex.join(raw_argv),
            "seed": cfg.seed,
            "iterations": cfg.iterations,
            "rollouts_per_update": cfg.fields_per_batch * cfg.rollouts_per_field,
            "fields": cfg.field_distribution(),
            "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
            "validation": {
                "fields": cfg.val_fields, "size": cfg.val_size, "gamma": 0.99, "horizon": cfg.horizon,
                "val_return": last.get("val_return"), "val_return_greedy": last.get("val_return_greedy"),
            },
            "env_steps": res.env_steps,
            "wall_seconds": round(time.time() - t0, 1),
        }
        save_theta(res.policy, out, meta)
    except (TrainingError, OSError, ValueError) as exc:
        print(f"train_policy: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out} (val return {last.get('val_return', float('nan')):.3f} stochastic, "
          f"{last.get('val_return_greedy', float('nan')):.3f} greedy; {res.steps_per_second:,.0f} env steps/s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
