"""What a suite is asked to do: :class:`Options`, filled from the run_experiments command line (or by tests).

The full-run defaults are the paper's (64x64 fields, horizon 400, 20 trials); ``--quick`` shrinks them for smoke
runs and tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ...core.fields import PAPER_DISTRIBUTIONS

DEFAULT_SIZE = (64, 64)
DEFAULT_HORIZON = 400
DEFAULT_TRIALS = 20
QUICK_SIZE = (24, 24)
QUICK_HORIZON = 60
QUICK_TRIALS = 3


@dataclass
class Options:
    """Everything a suite needs; filled from the CLI (or directly by tests)."""

    out: Path
    seed: int = 0
    workers: int | None = None
    quick: bool = False
    trials: int | None = None
    horizon: int | None = None
    robots: int = 2
    comm_range: float = 1.0
    comm_period: int = 10
    gamma: float = 0.99
    size: tuple[int, int] | None = None
    theta: str | None = None
    distributions: Sequence[str] | None = None
    starts: Sequence[str] | None = None
    methods: Sequence[str] | None = None
    scoremap: str | None = None
    fail_step: int | None = None
    fail_at: int | None = None  # compare, coordination: boat 0 fails after this many steps
    loss: float = 0.0  # compare, coordination: probability that a delivery is lost
    truth: str | None = None  # compare: the truth field the boats measure (core.truth spec or file)
    noise_std: float = 0.0  # compare: the sensor's noise standard deviation
    scenarios: Sequence[str] | None = None  # adaptive: which wrong priors
    noise_levels: Sequence[str] | None = None  # adaptive: sensor noise std values
    ranges: Sequence[float] | None = None
    periods: Sequence[int] | None = None
    team_sizes: Sequence[int] | None = None
    progress: bool = True
    bound: str = "relaxation"  # compare: "relaxation" (the assignment bound) or "lagrangian" (the tighter LP bound)
    optimum: bool = False  # compare: also the exact optimum (HiGHS MILP) where the instance is small enough
    optimum_time_limit: float = 60.0  # s per instance; HiGHS stops there with its gap
    optimum_max_variables: int = 200_000  # larger instances are skipped (reported as such)
    argv: dict[str, Any] = field(default_factory=dict)

    # resolved defaults
    @property
    def n_trials(self) -> int:
        return int(self.trials) if self.trials is not None else (QUICK_TRIALS if self.quick else DEFAULT_TRIALS)

    @property
    def n_horizon(self) -> int:
        return int(self.horizon) if self.horizon is not None else (QUICK_HORIZON if self.quick else DEFAULT_HORIZON)

    @property
    def shape(self) -> tuple[int, int]:
        if self.size is not None:
            return (int(self.size[0]), int(self.size[1]))
        return QUICK_SIZE if self.quick else DEFAULT_SIZE

    @property
    def dists(self) -> tuple[str, ...]:
        return tuple(self.distributions) if self.distributions else PAPER_DISTRIBUTIONS



def with_out(opts: Options, sub: str) -> Options:
    """The same options writing into ``opts.out / sub`` (one folder per part of ``run_experiments all``)."""
    return replace(opts, out=Path(opts.out) / sub)
