"""Synchronous team simulator: K boats, each deciding from its own belief, talking over a range-limited channel.

One run (``simulate_team``)::

    t = 0      every boat samples its start cell (zeroes it in its own belief; the cell enters its outbox)
    t = 1..H   every live boat, in index order, decides from its own belief and moves (samples the new cell);
               boats whose failure step is t fail now, *before* broadcasting: their unsent visits are lost;
               if t % comm_period == 0 every live boat broadcasts; the channel (comms.Channel) gates each
               message by range and loss; receivers zero the cells before anybody's next decision.

Each boat is a ``mission.BoatMission`` around an ``online`` brain: the very object the ROS planner drives, so
sampling, hearing and the broadcast schedule have one implementation.

Boats never see each other's decisions within a step (synchronous). Randomness: boat i's decisions use only
``np.random.default_rng([seed, i])`` (the ROS planner reproduces this); message loss uses
``default_rng([seed, COMM_STREAM, 0])`` and random start cells ``default_rng([seed, STARTS_STREAM, 0])`` —
separate streams, so switching loss on does not change any boat's decisions. Rewards come from
``metrics.evaluate_paths`` on the grid (the prior score), exactly like the offline planners' paths, and with a
``truth`` field also on it (``truth_metrics``: what the boats really found).

Measurements: with a ``truth`` (or for methods that learn from measurements, ``brains.MEASURING``, on the prior
itself) every sample reads ``core.truth.TruthSensor`` (noise ``noise_std``, keyed on (seed, boat, cell)) and the
value goes to the boat's mission (``BoatMission.sample``); adaptive boats learn from it and broadcast it.
``TeamResult.observations`` keeps every (row, col, value) and ``final_map`` the map the team ends with (the
posterior of all of them for adaptive methods, the GP of gp_ucb, the prior for the others).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .adaptive import AdaptiveSettings, fleet_map, split_method
from .brains import MEASURING, METHODS, NEEDS_THETA, REFERENCES, MethodError, MethodOptions, make_team_brains
from .comms import Channel, CommsError, comm_range_cells
from .coordination import CoordinationError, CoordinationSettings, Roster
from .gp_ucb import GPUCBSettings
from .grid import Cell, Grid
from .lookahead import LookaheadConfig
from .metrics import evaluate_paths
from .mission import BoatMission
from .policy import Policy, load_theta
from .posterior import Posterior
from .truth import TruthSensor

COMM_STREAM = 0xC0C0
STARTS_STREAM = 0x5A5A
START_KINDS = ("same", "random", "corners")


class TeamError(ValueError):
    """Invalid team-simulation input; the message names the field and value."""


@dataclass
class TeamResult:
    """Everything one team run produced; ``metrics`` is ``evaluate_paths`` of ``paths`` on the true field."""

    method: str
    paths: list[np.ndarray]  # per boat, (H+1, 2) int64 cells at t = 0..H
    starts: list[Cell]
    messages: np.ndarray  # messages sent per boat
    bytes: np.ndarray  # bytes sent per boat (len of each encoded message)
    messages_received: np.ndarray
    messages_lost: np.ndarray
    metrics: dict
    range_cells: float
    failures: dict[int, int] = field(default_factory=dict)
    lost_cells: dict[int, int] = field(default_factory=dict)  # per failed boat: distinct cells never sent
    brains: list | None = None  # the boats' final state (beliefs, claims), only with keep_brains=True
    truth_metrics: dict | None = None  # evaluate_paths on the truth field (with a truth)
    observations: list[tuple[int, int, float]] = field(default_factory=list)  # every measurement, boat order
    final_map: np.ndarray | None = None  # the team's map at the end (with a truth; module docstring)

    @property
    def total_messages(self) -> int:
        return int(self.messages.sum())

    @property
    def total_bytes(self) -> int:
        return int(self.bytes.sum())


# --- start configurations -----------------------------------------------------------------------------------


def nearest_navigable(grid: Grid, point: tuple[float, float]) -> Cell:
    """Navigable cell whose centre is closest to ``point`` (row, col in cell units); ties: lowest row-major."""
    nav = grid.navigable_cells()
    d = (nav[:, 0] - point[0]) ** 2 + (nav[:, 1] - point[1]) ** 2
    r, c = nav[int(np.argmin(d))]
    return (int(r), int(c))


def parse_cells(spec: str) -> list[Cell]:
    """Explicit start cells from ``"R,C;R,C..."`` (empty parts skipped); TeamError naming the bad part."""
    cells = []
    for part in spec.split(";"):
        part = part.strip()
        if not part:
            continue
        bits = part.split(",")
        if len(bits) != 2:
            raise TeamError(f"starts: {part!r} in {spec!r} is not 'ROW,COL'")
        try:
            cells.append((int(bits[0]), int(bits[1])))
        except ValueError:
            raise TeamError(f"starts: {part!r} in {spec!r} is not 'ROW,COL' with integers") from None
    if not cells:
        raise TeamError(f"starts: {spec!r} holds no cell")
    return cells


def resolve_starts(
    grid: Grid,
    spec: str | Sequence[Cell] | np.ndarray,
    n_boats: int,
    rng: np.random.Generator | None = None,
) -> list[Cell]:
    """Start cells for ``n_boats`` from ``"same" | "random" | "corners" | "R,C;R,C..."`` or a list of cells.

    - ``same``: every boat on the navigable cell nearest the map centre (deterministic).
    - ``random``: distinct navigable cells drawn uniformly with ``rng`` (repeats only if there are fewer cells
      than boats).
    - ``corners``: boats go round the corners SW (0,0), NE, SE, NW (opposite corners first), each snapped to
      the nearest navigable cell; boat 4 is back at SW, and so on.
    - explicit cells: one per boat, or a single cell shared by all. Each must be navigable.
    """
    n = int(n_boats)
    if n < 1:
        raise TeamError(f"n_boats must be >= 1, got {n_boats!r}")
    h, w = grid.shape
    if isinstance(spec, str):
        key = spec.strip().lower()
        if key == "same":
            return [nearest_navigable(grid, ((h - 1) / 2, (w - 1) / 2))] * n
        if key == "random":
            if rng is None:
                raise TeamError("starts: 'random' needs a seeded rng")
            nav = grid.navigable_cells()
            pick = rng.choice(len(nav), size=n, replace=n > len(nav))
            return [(int(nav[i, 0]), int(nav[i, 1])) for i in pick]
        if key == "corners":
            corners = [(0, 0), (h - 1, w - 1), (0, w - 1), (h - 1, 0)]
            return [nearest_navigable(grid, corners[i % 4]) for i in range(n)]
        if "," not in key and ";" not in key:
            raise TeamError(f"starts: {spec!r} is not one of {START_KINDS} or 'ROW,COL[;ROW,COL...]'")
        cells = parse_cells(spec)
    else:
        arr = np.asarray(spec)
        if arr.ndim == 1 and arr.size == 2:
            arr = arr.reshape(1, 2)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise TeamError(f"starts: expected (row, col) cells, got {spec!r}")
        if not np.issubdtype(arr.dtype, np.integer):
            raise TeamError(f"starts: cells must be integers, got {spec!r}")
        cells = [(int(r), int(c)) for r, c in arr]
    if len(cells) == 1:
        cells = cells * n
    if len(cells) != n:
        raise TeamError(f"starts: {len(cells)} cells given for {n} boats ({spec!r})")
    for i, cell in enumerate(cells):
        if not grid.in_bounds(cell):
            raise TeamError(f"starts: boat {i} start {cell} is outside the {h}x{w} grid")
        if not grid.is_navigable(cell):
            raise TeamError(f"starts: boat {i} start {cell} is not navigable")
    return cells


def _failures(failures: Mapping[int, int] | Sequence[tuple[int, int]] | None, n: int) -> dict[int, int]:
    if failures is None:
        return {}
    items = failures.items() if isinstance(failures, Mapping) else failures
    out: dict[int, int] = {}
    for item in items:
        try:
            b, t = item
            bi, ti = int(b), int(t)
        except (TypeError, ValueError):
            raise TeamError(f"failures: expected (boat, step) pairs, got {item!r}") from None
        if not 0 <= bi < n:
            raise TeamError(f"failures: boat {b!r} is not in 0..{n - 1}")
        if ti < 0:
            raise TeamError(f"failures: step {t!r} of boat {bi} must be >= 0")
        out[bi] = ti
    return out


def _policies(policy: Policy | Sequence[Policy] | None, n: int) -> list[Policy]:
    if policy is None:
        p = load_theta(None)
        return [p] * n
    if isinstance(policy, Sequence) and not isinstance(policy, str):
        if len(policy) != n:
            raise TeamError(f"policy: {len(policy)} policies given for {n} boats")
        return list(policy)
    return [policy] * n  # type: ignore[list-item]


# --- the simulator ------------------------------------------------------------------------------------------


def simulate_team(
    grid: Grid,
    method: str,
    n_boats: int,
    horizon: int,
    starts: str | Sequence[Cell] | np.ndarray = "same",
    *,
    seed: int,
    comm_range: float | None = None,
    comm_range_m: float | None = None,
    comm_period: int = 10,
    loss: float = 0.0,
    gossip: bool = False,
    failures: Mapping[int, int] | Sequence[tuple[int, int]] | None = None,
    policy: Policy | Sequence[Policy] | None = None,
    greedy: bool = False,
    headings: int | Sequence[int] = 0,
    gamma: float = 0.99,
    shaping_refresh: int = 10,
    keep_brains: bool = False,
    lookahead: LookaheadConfig | None = None,
    coordination: CoordinationSettings | None = None,
    truth: Grid | None = None,
    noise_std: float = 0.0,
    adaptive: AdaptiveSettings | None = None,
    gp_ucb: GPUCBSettings | None = None,
    cumulative: bool = False,
) -> TeamResult:
    """Run K online boats for ``horizon`` steps (module docstring); returns paths, traffic and metrics.

    ``comm_range`` is a fraction of D_max, ``comm_range_m`` metres; neither means unlimited range, 0 means
    none. ``failures`` maps boat -> step t_f: the boat samples its cell at t_f, then stops (stays, samples and
    sends nothing). ``policy`` (one for all or one per boat; default: the shipped θ) is used by ``policy`` and
    ``shaping``. ``headings``: initial heading(s) for heading-constrained policies. ``shaping_refresh``: weight
    map period of ``shaping`` boats when there is no communication. ``keep_brains`` returns the boats'
    final state (their beliefs) for inspection. ``lookahead``: rollout settings of ``lookahead`` boats;
    ``coordination``: failure and trust rules of model-based boats (``coordinated``, ``lookahead``,
    ``maxima``; their range and period are the channel's). Methods: ``core.brains``; the full-information
    references (``sequential``, ``greedy``, ...) share one model and send nothing. ``truth``: the field the
    boats measure (same geometry as ``grid``; module docstring), ``noise_std`` its sensor noise; ``adaptive`` /
    ``gp_ucb``: settings of ``adaptive:METHOD`` and ``gp_ucb`` boats. ``cumulative``: every broadcast carries
    the boat's whole visited set (``BoatMission``; what a fleet on a real radio sends, so a lost message is
    repaired by the next one); without loss the paths are the same as with increments.
    """
    if method not in METHODS:
        raise TeamError(f"method {method!r} is not one of {METHODS}")
    try:
        seed_i = int(seed)
    except (TypeError, ValueError):
        raise TeamError(f"seed must be a non-negative integer, got {seed!r}") from None
    if seed_i != seed or seed_i < 0:
        raise TeamError(f"seed must be a non-negative integer, got {seed!r}")
    n = int(n_boats)
    if n < 1:
        raise TeamError(f"n_boats must be >= 1, got {n_boats!r}")
    h_steps = int(horizon)
    if h_steps < 0:
        raise TeamError(f"horizon must be >= 0, got {horizon!r}")
    if truth is not None and (truth.shape != grid.shape or not np.array_equal(truth.navigable, grid.navigable)):
        raise TeamError(f"truth: shape {truth.shape} or navigability differs from the grid's {grid.shape}")
    start_cells = resolve_starts(grid, starts, n, np.random.default_rng([seed_i, STARTS_STREAM, 0]))
    fail = _failures(failures, n)
    try:
        rng_cells = comm_range_cells(grid, comm_range, comm_range_m)
        channel = Channel(n, rng_cells, comm_period, loss=loss, rng=np.random.default_rng([seed_i, COMM_STREAM, 0]))
    except CommsError as exc:
        raise TeamError(str(exc)) from None
    heads = [int(headings)] * n if np.isscalar(headings) else [int(x) for x in headings]  # type: ignore[union-attr]
    if len(heads) != n:
        raise TeamError(f"headings: {len(heads)} given for {n} boats")
    base = coordination if coordination is not None else CoordinationSettings()
    try:
        settings = dataclasses.replace(
            base, comm_range_cells=rng_cells if channel.enabled else 0.0, comm_period=int(comm_period))
        opts = MethodOptions(
            greedy=greedy, shaping_refresh=0 if channel.enabled else int(shaping_refresh), horizon=h_steps,
            lookahead=lookahead if lookahead is not None else LookaheadConfig(), coordination=settings,
            adaptive=adaptive if adaptive is not None else AdaptiveSettings(),
            gp_ucb=gp_ucb if gp_ucb is not None else GPUCBSettings(),
        )
        roster = Roster(tuple(start_cells), seed_i, tuple(heads))
        pols = _policies(policy, n) if method in NEEDS_THETA or policy is not None else None
        brains = make_team_brains(method, grid, roster, pols, opts)
    except (MethodError, CoordinationError, ValueError) as exc:
        raise TeamError(str(exc)) from None
    talk = channel.enabled and method not in REFERENCES
    missions = [
        BoatMission(grid, b, comm_period=comm_period, gossip=gossip, keep_heard=False, cumulative=cumulative)
        for b in brains
    ]

    sensors = None
    if truth is not None or method in MEASURING:
        try:
            sensors = [TruthSensor(truth if truth is not None else grid, noise_std=noise_std, seed=seed_i,
                                   boat_index=i) for i in range(n)]
        except ValueError as exc:
            raise TeamError(str(exc)) from None
    observations: list[tuple[int, int, float]] = []

    def reading(i: int, cell: Cell) -> float | None:
        if sensors is None:
            return None
        v = sensors[i].at(cell)
        if v is not None:
            observations.append((int(cell[0]), int(cell[1]), v))
        return v

    paths = np.empty((n, h_steps + 1, 2), dtype=np.int64)
    alive = np.ones(n, dtype=bool)
    lost: dict[int, int] = {}
    for i, m in enumerate(missions):
        m.start(start_cells[i], 0, reading(i, start_cells[i]))
        paths[i, 0] = m.cell
    for i, tf in fail.items():
        if tf == 0:
            alive[i] = False
            lost[i] = missions[i].drop_outbox()
    for t in range(1, h_steps + 1):
        for i, m in enumerate(missions):
            if alive[i] and m.decide() is not None:
                m.sample(None, t, value=reading(i, m.target))  # type: ignore[arg-type]
            paths[i, t] = m.cell
        for i, tf in fail.items():
            if tf == t:
                alive[i] = False
                lost[i] = missions[i].drop_outbox()
        if talk and channel.due(t):
            sent = [m.broadcast(t) if alive[i] else None for i, m in enumerate(missions)]
            inbox = channel.deliver(sent, paths[:, t], alive)
            for j, msgs in enumerate(inbox):
                if msgs:
                    missions[j].hear_all(msgs)
            for j, m in enumerate(missions):
                if alive[j]:
                    m.at_broadcast_instant()
    path_list = [paths[i].copy() for i in range(n)]
    st = channel.stats
    final_map = None
    if truth is not None:
        final_map = team_map(grid, method, observations, opts.adaptive)
    return TeamResult(
        method=method,
        paths=path_list,
        starts=start_cells,
        messages=st.messages_sent.copy(),
        bytes=st.bytes_sent.copy(),
        messages_received=st.messages_received.copy(),
        messages_lost=st.messages_lost.copy(),
        metrics=evaluate_paths(grid, path_list, gamma),
        range_cells=rng_cells,
        failures=fail,
        lost_cells=lost,
        brains=brains if keep_brains else None,
        truth_metrics=evaluate_paths(truth, path_list, gamma) if truth is not None else None,
        observations=observations,
        final_map=final_map,
    )


def team_map(grid: Grid, method: str, observations: list[tuple[int, int, float]],
             settings: AdaptiveSettings | None = None) -> np.ndarray:
    """The map a team ends with: the posterior mean of all its measurements for ``adaptive:*``, their GP
    (constant mean, no prior) for ``gp_ucb``, the prior itself for methods that never learn."""
    if split_method(method)[0] or method == "gp_ucb":
        return measured_posterior(grid, method, observations, settings).mean()
    return np.where(grid.navigable, grid.scores, 0.0)


def measured_posterior(grid: Grid, method: str, observations: Sequence[tuple[int, int, float]],
                       settings: AdaptiveSettings | None = None) -> Posterior:
    """One posterior of all a team's measurements (``fleet_map``): on the prior, or for ``gp_ucb`` on no prior
    with gp_ucb's own GP settings (``settings`` then ignored). Also what a fleet mission maps for a method that
    never learns (``fleet/posterior_outputs.py``): the prior corrected by what the boats measured."""
    if method == "gp_ucb":
        return fleet_map(grid, observations, AdaptiveSettings(posterior=GPUCBSettings().posterior), zero_prior=True)
    return fleet_map(grid, observations, settings)
