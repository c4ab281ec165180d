"""The settings of a lookahead boat (validated; a bad value names the field)."""

from __future__ import annotations

from dataclasses import dataclass, replace

SMALL_FLEET = 3  # fleets of up to this many boats score the full table every step (for_fleet)
FLEET_MATES = 4  # teammates rolled out per table in larger fleets (for_fleet)


class LookaheadError(ValueError):
    """An invalid lookahead setting; the message names the field and value."""


@dataclass(frozen=True)
class LookaheadConfig:
    """Rollout settings of a lookahead boat.

    ``depth``: team steps rolled out after the move. Candidates of one decision: the boat's incumbent plan, one
    greedy θ rollout per move, ``branches`` variations of the incumbent (follow it to a random step, take a
    random action there, then θ's argmax), shortest paths to the ``targets`` best places within reach (belief
    mass around a cell, discounted by its distance; :func:`target_paths`) followed by θ's argmax, and
    ``rollouts`` sampled θ rollouts per move; with ``value_rollouts`` also one rollout per move that steps to
    the best neighbour by belief (θ where no neighbour holds anything): a second base heuristic, which wins
    on smooth fields where θ (trained on hotspots) is too cautious. ``terminal`` values what a rollout leaves around its end: the
    mean belief in a window round the boat's last cell, times ``terminal`` times the discounted number of steps
    left after the rollout (0 turns it off). Why: without it a rollout shorter than the mission prefers a
    small prize that leaves the boat far from everything else. ``gamma`` discounts the rollout reward per step
    (the metric's discount). ``budget_ms`` caps the wall-clock time of one decision (None: always the full
    count, as simulations and tests need).

    Fleets (:meth:`for_fleet`): a boat that models its teammates scores every teammate's table too, so a fleet of
    K costs each boat K tables per step. ``replan`` P > 1 makes every boat (own and modelled alike) follow its
    incumbent plan and score a full table only at path indices t with (t + index) % P == 0, when the plan runs
    out or when somebody took a cell of its next P planned cells: K / P tables per step. ``mates`` M > 0 rolls
    out θ only for the M teammates nearest the boat (ties: lower index) once their plans end; the others follow
    their plans, then hold. Both are deterministic in the team model's state, so a modelled teammate
    still reproduces every decision. None: sized by :meth:`for_fleet` (1 and all for fleets of up to
    ``SMALL_FLEET`` boats: their decisions are those of the full table every step).
    """

    depth: int = 60
    rollouts: int = 2
    branches: int = 8
    targets: int = 8
    value_rollouts: bool = True
    terminal: float = 0.1
    gamma: float = 0.99
    budget_ms: float | None = None
    replan: int | None = None
    mates: int | None = None

    def __post_init__(self) -> None:
        if int(self.depth) != self.depth or self.depth < 0:
            raise LookaheadError(f"lookahead depth must be an integer >= 0, got {self.depth!r}")
        if int(self.rollouts) != self.rollouts or self.rollouts < 0:
            raise LookaheadError(f"lookahead rollouts must be an integer >= 0, got {self.rollouts!r}")
        if int(self.branches) != self.branches or self.branches < 0:
            raise LookaheadError(f"lookahead branches must be an integer >= 0, got {self.branches!r}")
        if not 0.0 <= float(self.terminal) <= 10.0:
            raise LookaheadError(f"lookahead terminal must be in [0, 10], got {self.terminal!r}")
        if int(self.targets) != self.targets or self.targets < 0:
            raise LookaheadError(f"lookahead targets must be an integer >= 0, got {self.targets!r}")
        if not 0.0 < float(self.gamma) <= 1.0:
            raise LookaheadError(f"lookahead gamma must be in (0, 1], got {self.gamma!r}")
        if self.budget_ms is not None and not float(self.budget_ms) > 0:
            raise LookaheadError(f"lookahead budget_ms must be > 0 (or None), got {self.budget_ms!r}")

        if self.replan is not None and (int(self.replan) != self.replan or self.replan < 1):
            raise LookaheadError(f"lookahead replan must be an integer >= 1 (or None), got {self.replan!r}")
        if self.mates is not None and (int(self.mates) != self.mates or self.mates < 0):
            raise LookaheadError(f"lookahead mates must be an integer >= 0 (or None), got {self.mates!r}")

    def for_fleet(self, n_boats: int) -> LookaheadConfig:
        """This config with ``replan`` and ``mates`` sized for a fleet of ``n_boats`` where they are None.

        Why these sizes: a modelled fleet scores about K / P tables per boat and step, each rolling out 1 + M
        boats; P = ceil(K / 2) keeps that at two tables whatever K, and M = 4 bounds each table's cost (the
        nearest four are the teammates whose next cells a move can contest). Fleets of up to ``SMALL_FLEET``
        boats keep the full table every step (P = 1, every teammate rolled out).
        """
        k = int(n_boats)
        replan = self.replan if self.replan is not None else (1 if k <= SMALL_FLEET else -(-k // 2))
        mates = self.mates if self.mates is not None else (0 if k <= SMALL_FLEET else FLEET_MATES)
        return replace(self, replan=int(replan), mates=int(mates))

    def draws(self, n_actions: int) -> int:
        """Uniforms drawn per decision: a fixed block, whatever the budget cuts."""
        return n_actions * self.rollouts * (self.depth + 1) + 2 * self.branches
