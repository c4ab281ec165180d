"""Trial: the spec of one simulated survey, what the suites build, the runner runs and the methods read.

Why its own module: the runner (which runs trials) and the methods (which read one) both need it; here, neither
imports the other for it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Trial:
    """One simulated survey. ``group`` labels the aggregate it belongs to (method, range, distribution...)."""

    group: tuple[tuple[str, Any], ...]
    grid_key: str
    method: str
    n_boats: int
    horizon: int
    start: str
    trial: int
    seed: int  # method randomness (per-boat RNGs are derived from it by the simulator)
    start_seed: int  # random start cells; shared by all methods/ranges of one scenario trial
    comm_range: float = 1.0
    comm_period: int = 10
    gamma: float = 0.99
    theta: str | None = None
    fail_boat: int | None = None
    fail_step: int | None = None
    inject_failure: bool = True  # False: measure a no-failure control run with the same survivor metrics
    keep_paths: bool = False
    keep_curve: bool = False
    with_bound: bool = True
    options: tuple[tuple[str, Any], ...] = field(default=())

    def group_dict(self) -> dict[str, Any]:
        return dict(self.group)
