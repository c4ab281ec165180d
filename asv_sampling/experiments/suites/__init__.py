"""The paper's experiments (Figs. 7-10) as functions writing CSV, summary.json and PNG figures to a folder.

One module per suite (``comm_sweep``, ``team_size``, ``compare``, ``failure``, ``constrained``, ``coordination``,
``adaptive``, ``fleet_size``), each a function
``suite(opts) -> summary``; ``options`` holds :class:`Options`, ``common`` what they share, ``starts`` the start
specifications. Design choices (docs/EXPERIMENTS.md explains them):

- One field per distribution (seeded from ``--seed`` and the distribution name), as in the paper's Fig. 5;
  trials vary the start cells (random starts) and the boats' decisions.
- Common random numbers: the start cells and the method seed of trial i depend on the run seed and the
  *scenario* (distribution, start configuration, team size, trial index), not on the method or the range,
  so methods and ranges are compared on the same starts and the differences are less noisy. Everything is a
  deterministic function of ``--seed`` and the configuration, never of the worker count or order.
"""

from __future__ import annotations

from .adaptive import adaptive
from .comm_sweep import comm_sweep
from .compare import compare
from .constrained import constrained
from .coordination import coordination
from .failure import failure
from .fleet_size import fleet_size, fleet_size_on
from .options import Options, with_out
from .starts import check_start, parse_cells
from .team_size import team_size

__all__ = ["Options", "adaptive", "check_start", "comm_sweep", "compare", "constrained", "coordination", "failure", "fleet_size",
           "fleet_size_on", "parse_cells",
           "team_size", "with_out"]
