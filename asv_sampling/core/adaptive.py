"""Adaptive boats: any online method planning on the posterior belief instead of the fixed prior.

``adaptive:METHOD`` (METHOD one of ``ADAPTIVE_BASES``) wraps METHOD's brain in an :class:`AdaptiveBrain`: the
brain decides exactly as before, on a belief whose unvisited cells hold the posterior mean of the truth given
every measurement the boat knows (its own and those its teammates broadcast: wire version 3 carries quantised
values beside the cells, ``core.comms``), ``core.posterior``; visited (and, in a team model, claimed) cells stay
0. ``beta`` adds β·σ (optimism in unexplored water).

When the posterior changes (a *sync*):

- boats of a team model (``coordinated``, ``lookahead``, ``maxima`` with two or more boats) sync only at
  broadcast instants (``at_broadcast_instant``, after the instant's messages are delivered), absorbing their own
  measurements since the last instant and the ones heard, as one batch sorted by (row, col, value). Why: every
  boat of the model predicts its teammates on its *own* belief; boats in contact then hold bit-identical
  posteriors (the same batches in the same order), so the predictions stay exact and the model deterministic
  given the same messages. A boat out of contact learns less, its teammates' predictions drift, and the
  model's correction rules (``core.coordination``) take over as for any other surprise;
- other boats (``policy``, or a single boat) sync their own measurement right after each sample (every
  ``every`` samples) and heard ones at broadcast instants.

A refresh writes the new field into the belief: nothing when no cell moved by more than ``tol`` × the prior's
peak, the moved cells through the Fenwick tree when they are few (< 1/64 of the map), else a rebuild of the
summed-area table (``Belief.refill``, O(H W)). A team model's ``prior`` (what a claim given back restores) becomes
the field too, and the posterior's digest enters the model's memo key (``TeamModel.zkey``), so simulated boats
replaying each other's lookahead decisions only do so between identical posteriors.

Values are quantised to the fleet's common step (``value_step``: a power of two, 1/1024 of the prior's peak by
default) before they enter any posterior, own ones included, so a boat's own value and the copy its teammates
decode are the same number.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .comms import VisitMessage
from .grid import Cell, Grid
from .posterior import Posterior, PosteriorSettings

ADAPTIVE_BASES = ("policy", "coordinated", "lookahead", "maxima")
PREFIX = "adaptive:"
SYNCS = ("auto", "instant", "sample")

Observation = tuple[int, int, float]


class AdaptiveError(ValueError):
    """An invalid adaptive setting; the message names the field and value."""


@dataclass(frozen=True)
class AdaptiveSettings:
    """Settings of adaptive boats (module docstring). ``beta``: weight of σ in the belief (0: the mean).

    ``tol``: refresh tolerance relative to the prior's peak. ``every``: own samples between syncs of a boat that
    syncs per sample. ``sync``: ``auto`` (instants for team models of 2+ boats, else per sample), ``instant``,
    ``sample``. ``value_exponent``: the value quantum is 2**value_exponent (None: 1/1024 of the prior's peak,
    rounded to a power of two).
    """

    beta: float = 0.0
    tol: float = 1e-3
    every: int = 1
    sync: str = "auto"
    value_exponent: int | None = None
    posterior: PosteriorSettings = field(default_factory=PosteriorSettings)

    def __post_init__(self) -> None:
        if not (math.isfinite(float(self.beta)) and float(self.beta) >= 0):
            raise AdaptiveError(f"adaptive beta must be >= 0, got {self.beta!r}")
        if not float(self.tol) >= 0:
            raise AdaptiveError(f"adaptive tol must be >= 0, got {self.tol!r}")
        if int(self.every) != self.every or self.every < 1:
            raise AdaptiveError(f"adaptive every must be an integer >= 1, got {self.every!r}")
        if self.sync not in SYNCS:
            raise AdaptiveError(f"adaptive sync must be one of {SYNCS}, got {self.sync!r}")
        if self.value_exponent is not None and (int(self.value_exponent) != self.value_exponent
                                                or not -60 <= self.value_exponent <= 60):
            raise AdaptiveError(f"adaptive value_exponent must be an integer in [-60, 60], got {self.value_exponent!r}")


def split_method(method: str) -> tuple[bool, str]:
    """``adaptive:coordinated`` -> (True, 'coordinated'); any other name -> (False, name)."""
    if method.startswith(PREFIX):
        return True, method[len(PREFIX):]
    return False, method


def value_exponent(grid: Grid, settings: AdaptiveSettings | None = None) -> int:
    """The fleet's value quantum 2**q: the setting, else 1/1024 of the prior's peak as a power of two."""
    if settings is not None and settings.value_exponent is not None:
        return int(settings.value_exponent)
    peak = float(np.asarray(grid.scores).max())
    return int(round(math.log2(peak))) - 10 if peak > 0 else -10


def quantise(value: float, exponent: int) -> float:
    """``value`` on the lattice 2**exponent (what the wire carries; exact in binary floating point)."""
    return math.ldexp(round(math.ldexp(float(value), -int(exponent))), int(exponent))


def message_observations(msg: VisitMessage) -> list[Observation]:
    """The (row, col, value) pairs a message carries (cells without a value are skipped)."""
    return [(int(c[0]), int(c[1]), float(v)) for c, v in zip(msg.cells, msg.values, strict=False) if v is not None]


class AdaptiveBrain:
    """A brain (``core.online`` / ``core.coordination``) deciding on the posterior belief (module docstring)."""

    def __init__(
        self, inner: Any, grid: Grid, settings: AdaptiveSettings | None = None, *, synced: bool = False,
        memo: dict | None = None,
    ) -> None:
        self.inner = inner
        self.grid = grid
        self.settings = settings if settings is not None else AdaptiveSettings()
        self.synced = bool(synced)
        self.index = int(inner.index)
        self.exponent = value_exponent(grid, self.settings)
        self.memo = memo
        self.posterior = Posterior(grid, self.settings.posterior, memo=memo)
        self.cleared = np.zeros(grid.shape, dtype=bool)
        self._own: list[Observation] = []
        self._heard: list[Observation] = []
        self._seen: set[Observation] = set()
        self._own_count = 0
        self._zmark = 0
        self.refreshes = 0  # belief refreshes that changed something (for analysis and benchmarks)

    # --- the inner brain's interface --------------------------------------------------------------------
    @property
    def cell(self) -> Cell:
        return self.inner.cell

    @property
    def heading(self) -> int:
        return self.inner.heading

    @property
    def rng(self) -> np.random.Generator | None:
        return getattr(self.inner, "rng", None)

    @property
    def decisions(self) -> int:
        return self.inner.decisions

    @decisions.setter
    def decisions(self, value: int) -> None:
        self.inner.decisions = value

    @property
    def decisions_cut(self) -> int:
        return int(getattr(self.inner, "decisions_cut", 0))

    def __getattr__(self, name: str) -> Any:  # model, plan, corrections, ...: the inner brain's
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def propose(self) -> tuple[Cell, int] | None:
        return self.inner.propose()

    def sample(self, cell: Cell, heading: int) -> float:
        gained = self.inner.sample(cell, heading)
        self.cleared[cell] = True
        return gained

    def extras(self) -> dict:
        return self.inner.extras()

    def hear_all(self, cells: np.ndarray, msgs: list[VisitMessage]) -> None:
        self.inner.hear_all(cells, msgs)
        arr = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        if len(arr):
            self.cleared[arr[:, 0], arr[:, 1]] = True
        for msg in msgs:
            if msg.sender != self.index:
                self._heard.extend(o for o in message_observations(msg) if self._valid(o))

    def at_broadcast_instant(self) -> None:
        self.inner.at_broadcast_instant()
        self.sync()

    def rebase(self, grid: Grid, cleared: np.ndarray) -> None:
        """A new prior: the same observations, in the same order, on a fresh posterior of it."""
        self.inner.rebase(grid, cleared)
        old = list(zip(self.posterior.rows.tolist(), self.posterior.cols.tolist(), self.posterior.values.tolist(),
                       strict=True))
        self.grid = grid
        self.posterior = Posterior(grid, self.settings.posterior, memo=self.memo)
        if len(cleared):
            self.cleared[cleared[:, 0], cleared[:, 1]] = True
        self.posterior.add(old)
        self._zmark_reset()
        self.refresh(force=True)

    # --- measurements -------------------------------------------------------------------------------------
    def _valid(self, obs: Observation) -> bool:
        r, c, v = obs
        return self.grid.in_bounds((r, c)) and bool(self.grid.navigable[r, c]) and math.isfinite(v)

    def measure(self, cell: Cell, value: float | None) -> None:
        """The boat's own measurement at ``cell`` (quantised like the wire's); syncs now unless synced."""
        if value is None or not math.isfinite(float(value)):
            return
        obs = (int(cell[0]), int(cell[1]), quantise(value, self.exponent))
        if not self._valid(obs):
            return
        self._own.append(obs)
        self._own_count += 1
        if not self.synced and self._own_count % int(self.settings.every) == 0:
            self._absorb(self._own)
            self._own = []
            self.refresh()

    def sync(self) -> None:
        """Absorb the pending own and heard measurements as one canonical batch, then refresh the belief."""
        batch = self._own + self._heard
        self._own, self._heard = [], []
        if self._absorb(sorted(batch)) or not self.refreshes:
            self.refresh()

    def _absorb(self, batch: Iterable[Observation]) -> bool:
        fresh = []
        for obs in batch:
            if obs not in self._seen:
                self._seen.add(obs)
                fresh.append(obs)
        if fresh:
            self.posterior.add(fresh)
        return bool(fresh)

    def replay(self, events: Sequence[tuple]) -> None:
        """Rebuild the posterior from a journal's events, in order (a resumed mission):
        ``("step", cell, heading)`` an own sample (taken again: a team model predicts its teammates on the belief
        of that moment), ``("own", (r, c, v))`` a measurement of own sample, ``("message", msg, cells)`` a
        teammate's message heard again (``("heard", [(r, c, v), ...])``: only its values, older journals),
        ``("instant",)`` a broadcast instant (the sync, as it happened)."""
        self.posterior = Posterior(self.grid, self.settings.posterior, memo=self.memo)
        self._own, self._heard, self._seen, self._own_count = [], [], set(), 0
        for ev in events:
            if ev[0] == "step":
                self.sample((int(ev[1][0]), int(ev[1][1])), int(ev[2]))
            elif ev[0] == "message":  # a teammate's message heard again, its values with it ("heard": without)
                self.hear_all(ev[2], [ev[1]])
            elif ev[0] == "own":
                cell = (int(ev[1][0]), int(ev[1][1]))
                self.measure(cell, ev[1][2])
            elif ev[0] == "heard":
                self._heard.extend(o for o in ((int(r), int(c), float(v)) for r, c, v in ev[1]) if self._valid(o))
            elif ev[0] == "instant":
                self.at_broadcast_instant()
        # no final refresh: the belief was refreshed at the moments it was live, so it is the live one, stale cells
        # included (a teammate's visit heard ahead of the model is zeroed only at the next sync); a fresh brain
        # (the resume's) that never synced still plans on the prior, as it did

    # --- the belief -----------------------------------------------------------------------------------------
    def field(self) -> np.ndarray:
        """The belief field before zeroing: max(mean + β σ, 0) on water, 0 on land."""
        f = self.posterior.mean()
        if self.settings.beta > 0:
            f = f + self.settings.beta * self.posterior.std()
        out = np.maximum(f, 0.0)
        out[~self.posterior.nav] = 0.0
        return out

    def _zmark_reset(self) -> None:
        model = getattr(self.inner, "model", None)
        if model is not None:
            model.zkey ^= self._zmark
            self._zmark = 0

    def refresh(self, force: bool = False) -> None:
        """Write the posterior field into the brain's belief (module docstring)."""
        fld = self.field()
        model = getattr(self.inner, "model", None)
        if model is not None:
            belief = model.belief
            mask = self.cleared | model.cleared | (model.claims > 0)
            model.prior = fld.copy()
            mark = self.posterior.digest
            model.zkey ^= self._zmark ^ mark
            self._zmark = mark
        else:
            belief = getattr(self.inner, "belief", None)
            mask = self.cleared
        new = np.where(mask, 0.0, fld)
        if belief is None:  # a brain on a bare value array (maxima_paper)
            self.inner.values[...] = new
            self.refreshes += 1
            return
        diff = np.abs(new - belief.values)
        changed = diff > float(self.settings.tol) * self.posterior.peak
        count = int(changed.sum())
        if count == 0 and not force:
            return
        self.refreshes += 1
        if force or count * 64 > new.size:
            belief.refill(new)
        else:
            cells = np.argwhere(changed)
            belief.set_many(cells, new[changed])


def fleet_map(grid: Grid, observations: Iterable[Observation], settings: AdaptiveSettings | None = None,
              *, zero_prior: bool = False) -> Posterior:
    """The map a fleet ends with: one posterior of every measurement (sorted, quantised, duplicates once)."""
    s = settings if settings is not None else AdaptiveSettings()
    q = value_exponent(grid, s)
    obs = sorted({(int(r), int(c), quantise(v, q)) for r, c, v in observations
                  if v is not None and grid.in_bounds((int(r), int(c))) and grid.navigable[int(r), int(c)]})
    # one fit on all of them (the refit schedule of a live posterior only matters for reproducing a boat)
    post = Posterior(grid, dataclasses.replace(s.posterior, first_fit=max(3, len(obs))), zero_prior=zero_prior)
    post.add(obs)
    return post


def map_rmse(estimate: np.ndarray, truth: Grid) -> float:
    """RMSE of a map against the truth over the navigable cells."""
    nav = np.asarray(truth.navigable, dtype=bool)
    d = np.asarray(estimate, dtype=np.float64)[nav] - np.asarray(truth.scores)[nav]
    return float(np.sqrt(np.mean(d * d))) if d.size else 0.0
