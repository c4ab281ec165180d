"""The one factory of boat brains: ``simulate_team`` and the ROS planner build every method's boats here.

Methods (``METHODS``):

- ``policy`` — the paper's boat: θ on its own belief, teammates' visits zeroed when heard (unchanged);
- ``coordinated`` — the paper's θ inside a model of the whole team (``core.coordination``): the sequential
  full-information team, predicted from the fleet roster, corrected from broadcasts;
- ``lookahead`` — the same model with boats that choose their moves by θ rollouts (``core.lookahead``);
- ``maxima`` — multi-robot maxima search with the same roster and model (claims predicted, not only heard);
- ``maxima_paper`` — the paper's maxima baseline: claims travel only in broadcasts (boats from one start chase
  the same maximum until they hear each other);
- ``random`` — uniform random walk; ``shaping`` — the paper's Eq. 6 reward shaping;
- ``adaptive:METHOD`` (METHOD in ``core.adaptive.ADAPTIVE_BASES``) — METHOD's brain on the posterior belief
  (the prior corrected by the measurements, ``core.adaptive``);
- ``gp_ucb`` — no prior: GP-UCB targets of the measurements alone (``core.gp_ucb``), the adaptive IPP baseline.

Full-information references, simulator only (``REFERENCES``; one team model shared by all boats, so they need
no messages and a single boat cannot run them): ``sequential`` (θ), ``greedy`` (one-step greedy),
``sequential_maxima``, ``sequential_lookahead``. Boats decide in index order, each after seeing the
lower-index boats' move of that step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .adaptive import ADAPTIVE_BASES, PREFIX, AdaptiveBrain, AdaptiveSettings
from .coordination import CoordinatedBrain, CoordinationSettings, SharedBrain
from .features import Belief
from .gp_ucb import GPUCBBrain, GPUCBSettings
from .grid import Grid
from .lookahead import LookaheadConfig
from .online import PaperMaximaBrain, PolicyBrain, ShapingBrain, components
from .policy import Policy, RandomWalkPolicy
from .team_model import Roster, TeamModel

MODELLED = {"coordinated": "policy", "lookahead": "lookahead", "maxima": "maxima"}
REFERENCE_KINDS = {"sequential": "policy", "greedy": "greedy", "sequential_maxima": "maxima",
                   "sequential_lookahead": "lookahead"}
REFERENCES = tuple(REFERENCE_KINDS)
ONLINE = ("policy", "coordinated", "lookahead", "maxima", "maxima_paper", "random", "shaping")
ADAPTIVE = tuple(PREFIX + m for m in ADAPTIVE_BASES)
METHODS = ONLINE + REFERENCES + ADAPTIVE + ("gp_ucb",)
MEASURING = ADAPTIVE + ("gp_ucb",)  # methods that plan on measured values (their boats need a sensor)
NEEDS_THETA = ("policy", "coordinated", "lookahead", "shaping", "sequential", "sequential_lookahead")
NEEDS_THETA += tuple(PREFIX + m for m in ADAPTIVE_BASES if m in NEEDS_THETA)


class MethodError(ValueError):
    """A method that does not exist, or cannot run as asked (a reference on one boat); names the method."""


@dataclass(frozen=True)
class MethodOptions:
    """Settings of the methods beyond θ and the roster.

    ``greedy``: θ's argmax instead of sampling (policy, coordinated, shaping). ``shaping_refresh``: weight map
    period of shaping boats when nobody talks. ``horizon``: the mission length (lookahead rollouts stop there).
    ``coordination``: what coordinated boats expect of the radio (its range and period, failure and trust rules).
    """

    greedy: bool = False
    shaping_refresh: int = 0
    horizon: int | None = None
    lookahead: LookaheadConfig = field(default_factory=LookaheadConfig)
    coordination: CoordinationSettings = field(default_factory=CoordinationSettings)
    adaptive: AdaptiveSettings = field(default_factory=AdaptiveSettings)
    gp_ucb: GPUCBSettings = field(default_factory=GPUCBSettings)


def check_method(method: str) -> str:
    if method not in METHODS:
        raise MethodError(f"method {method!r} is not one of {', '.join(METHODS)}")
    return method


def _policies(policy: Policy | Sequence[Policy] | None, n: int, method: str) -> list[Policy] | None:
    if policy is None:
        if method in NEEDS_THETA:
            raise MethodError(f"method {method!r} needs a policy (θ)")
        return None
    if isinstance(policy, Sequence):
        if len(policy) != n:
            raise MethodError(f"policy: {len(policy)} policies given for {n} boats")
        return list(policy)
    return [policy] * n


def _model(
    kind: str, grid: Grid, roster: Roster, pols: list[Policy] | None, opts: MethodOptions, own: int | None = None,
    memo: dict | None = None,
) -> TeamModel:
    return TeamModel(grid, roster, kind, pols, greedy=opts.greedy, lookahead=opts.lookahead, horizon=opts.horizon,
                     own=own, memo=memo)


def make_brain(
    method: str,
    grid: Grid,
    index: int,
    roster: Roster,
    policy: Policy | Sequence[Policy] | None,
    options: MethodOptions | None = None,
    *,
    belief: Belief | None = None,
    memo: dict | None = None,
):
    """Boat ``index``'s brain for ``method`` (any method but the references): what the ROS planner runs.

    ``roster``: the fleet's start cells, headings and seed (every boat's random stream is
    ``default_rng([seed, j])``). ``belief``: a pre-built belief to copy for θ methods (saves the tables per
    boat in big simulated teams). ``memo``: a dict shared by the boats of one simulated team, where lookahead
    models keep the decisions they computed so that the others replay them (exact, only faster).
    """
    opts = options if options is not None else MethodOptions()
    check_method(method)
    if method in REFERENCES:
        raise MethodError(f"method {method!r} is a full-information reference of the simulator: it needs the "
                          "whole team in one process (core.team.simulate_team)")
    n = roster.n
    if not 0 <= int(index) < n:
        raise MethodError(f"boat index {index} is not in the roster of {n} boats")
    i = int(index)
    if method.startswith(PREFIX):
        base = method[len(PREFIX):]
        inner = make_brain(base, grid, i, roster, policy, opts, belief=belief, memo=memo)
        sync = opts.adaptive.sync
        # with the radios off a team model has no instants, so its synced boats keep the prior: deliberate (a boat
        # learning alone predicts its teammates on a posterior they do not hold: -5 to -7 % truth reward, 3 boats,
        # 40², H 80, gauss_a and reef x 4 seeds, shifted and correct priors; docs/ARCHITECTURE.md, posterior)
        synced = sync == "instant" or (sync == "auto" and base in MODELLED and n > 1)
        post_memo = memo.setdefault("posterior", {}) if memo is not None else None
        return AdaptiveBrain(inner, grid, opts.adaptive, synced=synced, memo=post_memo)
    if method == "gp_ucb":
        return GPUCBBrain(grid, i, roster.starts, opts.gp_ucb, adaptive=opts.adaptive)
    start, heading = roster.starts[i], roster.headings[i]
    if method == "maxima_paper":
        labels = components(grid)
        return PaperMaximaBrain(grid, i, start, labels == labels[start])
    if method == "random":
        return PolicyBrain(grid, i, start, np.random.default_rng([roster.seed, i]), RandomWalkPolicy("four"),
                           belief.copy() if belief is not None else Belief(grid))
    pols = _policies(policy, n, method)
    if method in MODELLED:
        model = _model(MODELLED[method], grid, roster, pols, opts, own=i, memo=memo)
        return CoordinatedBrain(model, i, opts.coordination)
    assert pols is not None
    pol = pols[i]
    own = belief.copy() if belief is not None else Belief(grid, pol.layout)
    rng = np.random.default_rng([roster.seed, i])
    if method == "policy":
        return PolicyBrain(grid, i, start, rng, pol, own, heading, opts.greedy)
    others = {j: roster.starts[j] for j in range(n) if j != i}
    return ShapingBrain(grid, i, start, rng, pol, own, others, heading, opts.greedy, opts.shaping_refresh)


def make_team_brains(
    method: str,
    grid: Grid,
    roster: Roster,
    policy: Policy | Sequence[Policy] | None,
    options: MethodOptions | None = None,
    *,
    share_decisions: bool = True,
) -> list:
    """Every boat's brain for ``method`` (the simulator): references share one model, the rest are built
    boat by boat with :func:`make_brain` (with one decision memo unless ``share_decisions`` is False)."""
    opts = options if options is not None else MethodOptions()
    check_method(method)
    pols = _policies(policy, roster.n, method)
    if method in REFERENCES:
        model = _model(REFERENCE_KINDS[method], grid, roster, pols, opts)
        return [SharedBrain(model, j) for j in range(roster.n)]
    bases: dict[object, Belief] = {}  # one set of static tables per layout; boats get cheap copies
    memo: dict | None = {} if share_decisions else None
    out = []
    for j in range(roster.n):
        layout = pols[j].layout if pols is not None and method not in ("random", "maxima_paper") else None
        if layout not in bases:
            bases[layout] = Belief(grid, layout)
        out.append(make_brain(method, grid, j, roster, pols, opts, belief=bases[layout], memo=memo))
    return out
