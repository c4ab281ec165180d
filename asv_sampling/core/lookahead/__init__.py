"""Lookahead planning: a boat that spends its decision time on θ rollouts of its team from each valid move.

- ``config``: :class:`LookaheadConfig` (depth, rollouts, branches, targets, terminal value, budget), validated;
- ``kernels``: the numba rollout kernel (``evaluate_candidates``: the team rolled forward on the belief's own
  arrays, every change undone bit for bit) and its move rules;
- ``candidates``: what is rolled out in one decision (:class:`CandidateTable`: the incumbent plan, θ per move,
  branches, shortest paths to the best places in reach by :func:`target_paths`, sampled rollouts);
- ``brain``: :class:`LookaheadBrain`, the boat that draws a decision's uniforms, scores the table within its
  wall-clock budget and keeps the winner as its incumbent plan.
"""

from __future__ import annotations

from .brain import LookaheadBrain, TeamView
from .candidates import CandidateTable, target_paths
from .config import LookaheadConfig, LookaheadError
from .kernels import evaluate_candidates

__all__ = ["CandidateTable", "LookaheadBrain", "LookaheadConfig", "LookaheadError", "TeamView", "evaluate_candidates",
           "target_paths"]
