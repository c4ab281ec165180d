"""What every suite shares: the paper's fields, seeded trials, the θ check, the summary header, figure data."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ...core.fields import PAPER_DISTRIBUTIONS, make_field
from ...core.grid import Grid
from ...core.policy import default_theta_path
from .. import methods as M
from .. import plots
from ..runner import ExperimentError, Trial, derive_seed, run_trials
from .options import Options


def make_grids(opts: Options, names: Sequence[str]) -> dict[str, Grid]:
    """The paper's fields at ``opts.shape``, one per distribution, seeded from the run seed and the name."""
    grids = {}
    for name in names:
        if name not in PAPER_DISTRIBUTIONS:
            raise ExperimentError(f"unknown distribution {name!r}; expected one of {', '.join(PAPER_DISTRIBUTIONS)}")
        grids[name] = make_field(name, opts.shape, derive_seed(opts.seed, "field", name))
    return grids


def check_methods(methods: Sequence[str]) -> None:
    """Refuse an unknown method name before any trial runs."""
    for m in methods:
        if m not in M.ALL_METHODS:
            raise ExperimentError(f"unknown method {m!r}; expected one of {', '.join(M.ALL_METHODS)}")


def check_policy(theta: str | None) -> None:
    """Load the θ file once up front, so a bad file is one clear error instead of one per worker."""
    try:
        M.load_policy(theta)
    except (OSError, ValueError) as exc:  # ThetaError is a ValueError
        what = "--theta" if theta is not None else "the default θ (pass --theta FILE)"
        raise ExperimentError(f"{what}: {exc}") from None


def scenario_trial(opts: Options, group: dict[str, Any], scenario: Sequence[Any], t: int, **kw: Any) -> Trial:
    """A Trial with seeds derived from (run seed, scenario, trial index): common random numbers."""
    seed = derive_seed(opts.seed, "method", *scenario, t)
    start_seed = derive_seed(opts.seed, "start", *scenario, t)
    base = dict(
        horizon=opts.n_horizon,
        comm_range=opts.comm_range,
        comm_period=opts.comm_period,
        gamma=opts.gamma,
        theta=opts.theta,
    )
    base.update(kw)
    return Trial(group=tuple(group.items()), trial=t, seed=seed, start_seed=start_seed, **base)


def fail_spec(opts: Options) -> dict[str, Any]:
    """Trial fields for ``--fail-at T`` (boat 0 stops after T steps; nothing without it)."""
    if opts.fail_at is None:
        return {}
    if not 0 <= int(opts.fail_at) < opts.n_horizon:
        raise ExperimentError(f"--fail-at {opts.fail_at} must be in [0, horizon={opts.n_horizon})")
    return {"fail_boat": 0, "fail_step": int(opts.fail_at)}


def loss_options(opts: Options, method: str) -> tuple[tuple[str, Any], ...]:
    """simulate_team options for ``--loss`` (message loss only concerns online methods)."""
    return (("loss", float(opts.loss)),) if opts.loss > 0 and method in M.ONLINE_METHODS else ()


def make_out(opts: Options) -> Path:
    """The output folder, created."""
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    return out



def start_policy_suite(opts: Options) -> tuple[float, Path]:
    """Start clock, output folder and the θ check shared by the policy-only suites."""
    t0 = time.perf_counter()
    out = make_out(opts)
    check_policy(opts.theta)
    return t0, out


def run(opts: Options, trials: list[Trial], grids: dict[str, Grid], desc: str) -> list[dict[str, Any]]:
    """Run the trials on ``opts.workers`` processes, or on the Ray cluster ``opts.ray`` (rows in trial order)."""
    return run_trials(trials, grids, workers=opts.workers, progress=opts.progress, desc=desc, ray_address=opts.ray)


def common_summary(opts: Options, name: str, wall: float, n_trials_run: int) -> dict[str, Any]:
    """The header every summary.json starts with: the options of the run, trial count and wall time."""
    return {
        "experiment": name,
        "seed": opts.seed,
        "trials": opts.n_trials,
        "horizon": opts.n_horizon,
        "robots": opts.robots,
        "comm_range": opts.comm_range,
        "comm_period": opts.comm_period,
        "gamma": opts.gamma,
        "map_size": list(opts.shape),
        "theta": opts.theta or str(default_theta_path()),
        "quick": opts.quick,
        "workers": opts.workers,
        "ray": opts.ray,
        "trials_run": n_trials_run,
        "wall_time_s": round(wall, 3),
        "args": opts.argv,
    }


def band_series(aggs: list[dict], xkey: str, metric: str, label: str, scale: float = 1.0) -> dict[str, Any]:
    """One mean ± SEM line of a band plot from aggregate rows, sorted by ``xkey``."""
    aggs = sorted(aggs, key=lambda a: a[xkey])
    return {
        "label": label,
        "x": [a[xkey] * scale for a in aggs],
        "mean": [a[f"{metric}_mean"] for a in aggs],
        "sem": [a[f"{metric}_sem"] for a in aggs],
    }


def path_panel(grid: Grid, paths: Sequence[Any], title: str, fail: tuple[int, int] | None = None) -> dict[str, Any]:
    """One path picture: the field, the paths, a title and the failure mark (boat, step) if any."""
    return {"scores": grid.scores, "navigable": grid.navigable, "paths": paths, "title": title, "fail": fail}


def first_row(rows: Sequence[dict], **match: Any) -> dict | None:
    """The first row whose fields equal ``match``."""
    for r in rows:
        if all(r.get(k) == v for k, v in match.items()):
            return r
    return None



def paths_and_curves(out: Path, name: str, panels: list[dict], curve_panels: list[dict]) -> dict[str, str]:
    """The two figures of the failure and constrained suites: path pictures, and reward curves per distribution."""
    return {
        "paths": str(plots.path_pictures(out / f"{name}_paths.png", panels, ncols=4)),
        "curves": str(plots.grid_of_band_plots(out / f"{name}_curves.png", curve_panels, "time step",
                                               "cumulative discounted reward")),
    }
