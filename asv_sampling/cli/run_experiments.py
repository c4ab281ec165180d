"""run_experiments: the paper's multi-robot experiments as one seeded, parallel command.

Only argparse is imported at module level so that ``--help`` answers instantly (no numpy, matplotlib, numba
or ROS); the experiment code is imported after the arguments are parsed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, NoReturn

if TYPE_CHECKING:
    from ..experiments.suites import Options

SUBCOMMANDS = ("comm-sweep", "team-size", "compare", "failure", "constrained", "coordination", "adaptive", "all")


class _Parser(argparse.ArgumentParser):
    """Bad arguments: one line on stderr and exit 2 (no usage dump)."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _fail(message: str) -> NoReturn:
    sys.stderr.write(f"run_experiments: error: {message}\n")
    raise SystemExit(2)


def _int_at_least(low: int, name: str = "") -> Callable[[str], int]:
    """argparse type: an integer >= ``low``; the message starts with ``name`` when given."""
    who = f"{name} " if name else ""

    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{who}must be an integer, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{who}must be >= {low}, got {v}")
        return v

    return conv


def _positive_int(name: str) -> Callable[[str], int]:
    return _int_at_least(1, name)


_nonneg_int = _int_at_least(0)


def _nonneg_float(name: str) -> Callable[[str], float]:
    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number >= 0, got {text!r}") from None
        if not (v >= 0 and v != float("inf")):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number >= 0, got {text}")
        return v

    return conv


def _fraction(name: str) -> Callable[[str], float]:
    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number in [0, 1], got {text!r}") from None
        if not 0.0 <= v <= 1.0:
            raise argparse.ArgumentTypeError(f"{name} must be a fraction of D_max in [0, 1], got {text}")
        return v

    return conv


def _size(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    try:
        vals = [int(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size must be N or ROWSxCOLS, got {text!r}") from None
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2 or min(vals) < 3:
        raise argparse.ArgumentTypeError(f"--size must be N or ROWSxCOLS with sides >= 3, got {text!r}")
    return (vals[0], vals[1])


def _methods(text: str) -> list[str]:
    from ..experiments.methods import ALL_METHODS

    names = [m.strip() for m in text.split(",") if m.strip()]
    if not names:
        raise argparse.ArgumentTypeError("--methods is empty")
    for m in names:
        if m not in ALL_METHODS:
            raise argparse.ArgumentTypeError(f"unknown method {m!r} in --methods; choose from {','.join(ALL_METHODS)}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"--methods lists a method twice: {text!r}")
    return names


def _start(text: str) -> str:
    from ..experiments.runner import ExperimentError
    from ..experiments.suites import parse_cells

    key = text.strip()
    try:
        parse_cells(key)
    except ExperimentError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--start: ")) from None
    return key


def _start_names(text: str) -> list[str]:
    from ..core.team import START_KINDS

    names = [x.strip() for x in text.split(",") if x.strip()]
    for n in names:
        if n not in START_KINDS:
            raise argparse.ArgumentTypeError(
                f"--starts: unknown start configuration {n!r}; choose from {','.join(START_KINDS)}")
    if not names:
        raise argparse.ArgumentTypeError("--starts is empty")
    return names


def _floats(text: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--ranges must be comma-separated fractions, got {text!r}") from None
    if not vals or any(not 0.0 <= v <= 1.0 for v in vals):
        raise argparse.ArgumentTypeError(f"--ranges must be fractions of D_max in [0, 1], got {text!r}")
    return sorted(set(vals))


def _ints_named(name: str) -> Callable[[str], list[int]]:
    def conv(text: str) -> list[int]:
        try:
            vals = [int(x) for x in text.split(",") if x.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be comma-separated integers, got {text!r}") from None
        if not vals or min(vals) < 1:
            raise argparse.ArgumentTypeError(f"{name} must be integers >= 1, got {text!r}")
        return sorted(set(vals))

    return conv


_ints = _ints_named("--team-sizes")


def _names(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def _loss_and_failure(s: argparse.ArgumentParser) -> None:
    s.add_argument("--loss", type=_fraction("--loss"), default=0.0, metavar="P",
                   help="probability that a message delivery is lost (0)")
    s.add_argument("--fail-at", type=_nonneg_int, default=None, metavar="T", help="boat 0 fails after T steps")


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("common options")
    g.add_argument("--out", required=True, metavar="DIR", help="output folder (CSV, summary.json, PNG figures)")
    g.add_argument("--seed", type=_nonneg_int, default=0, help="run seed; every trial's seed derives from it (default 0)")
    g.add_argument("--workers", type=_positive_int("--workers"), default=None,
                   help="worker processes (spawn); default os.cpu_count()")
    g.add_argument("--quick", action="store_true", help="small maps, short horizon, few trials (smoke runs, tests)")
    g.add_argument("--trials", type=_positive_int("--trials"), default=None, help="trials per configuration (20)")
    g.add_argument("--horizon", type=_positive_int("--horizon"), default=None, help="steps per survey (400)")
    g.add_argument("--robots", type=_positive_int("--robots"), default=2, help="boats in the team (2)")
    g.add_argument("--comm-range", type=_fraction("--comm-range"), default=1.0, metavar="R",
                   help="communication range as a fraction of D_max (1.0); comm-sweep sweeps it instead")
    g.add_argument("--comm-period", type=_positive_int("--comm-period"), default=10, metavar="P",
                   help="broadcast every P samples (10)")
    g.add_argument("--gamma", type=_fraction("--gamma"), default=0.99, help="discount factor for evaluation (0.99)")
    g.add_argument("--size", type=_size, default=None, help="map size N or ROWSxCOLS of the paper's fields (64)")
    g.add_argument("--distributions", type=_names, default=None,
                   help="comma list from gauss_a,gauss_b,reef,diffusion,diffusion_trimmed (all five)")
    g.add_argument("--theta", default=None, metavar="FILE", help="θ YAML for the policy (config/theta_default.yaml)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = _Parser(prog="run_experiments", description=__doc__.splitlines()[0] + (
        " Each subcommand writes CSV, summary.json and PNG figures (mean with standard-error bands) to --out."))
    sub = p.add_subparsers(dest="command", required=True, metavar="{" + ",".join(SUBCOMMANDS) + "}",
                           parser_class=_Parser)
    s = sub.add_parser("comm-sweep", parents=[common], help="reward and overlap vs communication range (Figs. 7, 8a)")
    s.add_argument("--ranges", type=_floats, default=None, help="fractions of D_max (10 ranges from 0 to 1)")
    s.add_argument("--starts", type=_start_names, default=None, help="start configurations (same,random,corners)")
    s = sub.add_parser("team-size", parents=[common], help="total reward vs team size, path pictures (Figs. 8b, 8c)")
    s.add_argument("--team-sizes", type=_ints, default=None, help="team sizes (2,4,5,10,15,20)")
    s.add_argument("--start", type=_start, default="random", help="start configuration (random)")
    s = sub.add_parser("compare", parents=[common], help="policy vs baselines: reward curves, paths (Fig. 9)")
    s.add_argument("--scoremap", default=None, metavar="FILE",
                   help="evaluate on this field (any format core.scoremaps reads; scores used as loaded)")
    s.add_argument("--start", type=_start, default="random", help="same|random|corners|R,C[;R,C...] (random)")
    s.add_argument("--methods", type=_methods, default=None, help="comma list (policy,darp,maxima,lawnmower,"
                   "random,shaping); also coordinated, lookahead, maxima_paper, greedy, sequential, "
                   "sequential_maxima, sequential_lookahead, adaptive:METHOD, gp_ucb, oracle:METHOD (with --truth)")
    s.add_argument("--bound", choices=("relaxation", "lagrangian"), default="relaxation",
                   help="upper bound the fractions are of: the assignment relaxation (fast) or the Lagrangian "
                        "LP bound (tighter, seconds to minutes per start set)")
    s.add_argument("--optimum", action="store_true",
                   help="also the exact optimum (HiGHS MILP) of each start set, for small instances")
    s.add_argument("--optimum-time-limit", type=float, default=60.0, metavar="S",
                   help="seconds per instance; HiGHS stops there and the MIP gap is reported (60)")
    s.add_argument("--optimum-max-variables", type=_positive_int("--optimum-max-variables"), default=200_000,
                   metavar="N", help="skip instances whose MILP would be larger (200000)")
    _loss_and_failure(s)
    s.add_argument("--truth", default=None, metavar="FILE|SPEC",
                   help="the field the boats measure (a scoremap file, prior, shifted:DX,DY, perturbed:S, "
                        "missing:A,W, phantom:W, affine:G,B, contrast:C or a distribution): scores every method on "
                        "it too (truth_discounted_reward) and gives the final map's RMSE")
    s.add_argument("--noise-std", type=_nonneg_float("--noise-std"), default=0.0, metavar="S",
                   help="standard deviation of the sensor noise, in the field's units (0)")
    s = sub.add_parser("failure", parents=[common], help="one boat fails after 75 steps (Fig. 10b)")
    s.add_argument("--fail-step", type=_nonneg_int, default=None, help="failure step (75; 20 with --quick)")
    s.add_argument("--start", type=_start, default="same", help="start configuration (same)")
    s = sub.add_parser("constrained", parents=[common], help="heading-constrained action set (Fig. 10c)")
    s.add_argument("--theta-heading3", default=None, metavar="FILE",
                   help="θ trained for the heading3 action set (default: config/theta_heading3.yaml, else one is "
                        "trained into DIR)")
    s.add_argument("--start", type=_start, default="random", help="start configuration (random)")
    s = sub.add_parser("coordination", parents=[common],
                       help="shared start vs corners over team size, range and period (issue 8)")
    s.add_argument("--methods", type=_methods, default=None,
                   help="comma list (policy,coordinated,lookahead,greedy,maxima)")
    s.add_argument("--team-sizes", type=_ints, default=None, help="team sizes (2,3,5)")
    s.add_argument("--ranges", type=_floats, default=None, help="fractions of D_max (0,0.1,0.2,1)")
    s.add_argument("--periods", type=_ints_named("--periods"), default=None, help="broadcast periods (1,10)")
    s.add_argument("--starts", type=_start_names, default=None, help="start configurations (same,corners)")
    _loss_and_failure(s)
    s = sub.add_parser("adaptive", parents=[common],
                       help="adaptive boats on wrong priors: METHOD, adaptive:METHOD, oracle:METHOD, gp_ucb (issue 19)")
    s.add_argument("--methods", type=_methods, default=None,
                   help="comma list (coordinated,adaptive:coordinated,oracle:coordinated,lookahead,"
                        "adaptive:lookahead,oracle:lookahead,gp_ucb)")
    s.add_argument("--scenarios", type=_names, default=None,
                   help="comma list from correct,shifted15,shifted30,missing,phantom,gain (all)")
    s.add_argument("--noise", type=_names, default=None, help="sensor noise std values (0.02,0.1)")
    s.add_argument("--team-sizes", type=_ints, default=None, help="team sizes, one dock (1,2,3)")
    s = sub.add_parser("all", parents=[common], help="the full reproduction: every subcommand into DIR/<name>")
    s.add_argument("--theta-heading3", default=None, metavar="FILE", help="as for constrained")
    return p


def _options(args: argparse.Namespace, argv: list[str]) -> Options:
    from ..experiments.suites import Options

    start = getattr(args, "start", None)
    starts = getattr(args, "starts", None)
    return Options(
        out=args.out, seed=args.seed, workers=args.workers or os.cpu_count(), quick=args.quick, trials=args.trials,
        horizon=args.horizon, robots=args.robots, comm_range=args.comm_range, comm_period=args.comm_period,
        gamma=args.gamma, size=args.size, theta=args.theta, distributions=args.distributions,
        starts=starts if starts is not None else ([start] if start is not None else None),
        methods=getattr(args, "methods", None), scoremap=getattr(args, "scoremap", None),
        fail_step=getattr(args, "fail_step", None), ranges=getattr(args, "ranges", None),
        team_sizes=getattr(args, "team_sizes", None), progress=not args.no_progress,
        loss=getattr(args, "loss", 0.0), fail_at=getattr(args, "fail_at", None), periods=getattr(args, "periods", None),
        truth=getattr(args, "truth", None), noise_std=getattr(args, "noise_std", 0.0),
        scenarios=getattr(args, "scenarios", None), noise_levels=getattr(args, "noise", None),
        bound=getattr(args, "bound", "relaxation"), optimum=getattr(args, "optimum", False),
        optimum_time_limit=getattr(args, "optimum_time_limit", 60.0),
        optimum_max_variables=getattr(args, "optimum_max_variables", 200_000),
        argv={k: v for k, v in vars(args).items()} | {"argv": argv},
    )


def _run(args: argparse.Namespace, argv: list[str]) -> dict:
    from pathlib import Path

    from ..experiments import suites

    opts = _options(args, argv)
    if args.command == "comm-sweep":
        return suites.comm_sweep(opts)
    if args.command == "team-size":
        return suites.team_size(opts)
    if args.command == "compare":
        return suites.compare(opts)
    if args.command == "failure":
        return suites.failure(opts)
    if args.command == "coordination":
        return suites.coordination(opts)
    if args.command == "adaptive":
        return suites.adaptive(opts)
    if args.command == "constrained":
        from ..experiments.heading3 import heading3_theta

        return suites.constrained(opts, heading3_theta(args.theta_heading3, Path(opts.out), opts))
    # all: the full reproduction, each part in its own folder, with wall times
    from ..experiments.heading3 import heading3_theta
    from ..experiments.runner import write_json

    timings: dict[str, float] = {}
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    for name, fn in (("comm-sweep", suites.comm_sweep), ("team-size", suites.team_size),
                     ("compare", suites.compare), ("failure", suites.failure)):
        t0 = time.perf_counter()
        sub_opts = suites.with_out(opts, name)
        sub_opts.starts = {"comm-sweep": None, "failure": ["same"]}.get(name, ["random"])
        fn(sub_opts)
        timings[name] = round(time.perf_counter() - t0, 2)
        write_json(out / "timings.json", {"wall_time_s": timings, "workers": opts.workers})
    t0 = time.perf_counter()
    sub_opts = suites.with_out(opts, "constrained")
    sub_opts.starts = ["random"]
    suites.constrained(sub_opts, heading3_theta(args.theta_heading3, sub_opts.out, sub_opts))
    timings["constrained"] = round(time.perf_counter() - t0, 2)
    timings["total"] = round(time.perf_counter() - t_all, 2)
    write_json(out / "timings.json", {"wall_time_s": timings, "workers": opts.workers})
    return {"wall_time_s": timings}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.theta is not None and not os.path.isfile(args.theta):
        _fail(f"--theta: {args.theta}: no such file")
    if getattr(args, "scoremap", None) is not None and not os.path.exists(args.scoremap):
        _fail(f"--scoremap: {args.scoremap}: no such file")
    from ..experiments.runner import ExperimentError

    try:
        summary = _run(args, argv)
    except ExperimentError as exc:
        _fail(str(exc))
    except ValueError as exc:  # a core domain error (GridError, ThetaError, TeamError, BaselineError, ...)
        _fail(f"{type(exc).__name__}: {exc}")
    except KeyboardInterrupt:
        sys.stderr.write("run_experiments: interrupted\n")
        return 130
    wall = summary.get("wall_time_s")
    sys.stdout.write(f"run_experiments {args.command}: results in {args.out} (wall time {wall} s)\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
