"""Linear Gibbs softmax policy over a boat's action set, and the θ file format.

π(a|s) ∝ exp(θᵀφ_sa) over the *valid* actions only (invalid moves are removed from the softmax).

Parametrisations (θ is a flat vector, as in the paper):

- ``"per_action"`` (the paper's ``n_actions × k``): φ_sa = φ'_s ⊗ e_a, so θ holds one weight row per action.
  For ``"four"`` φ'_s is in the world frame; for ``"heading3"`` it is in the boat's heading frame (rings turned
  so that entry 0 is the heading), because the actions themselves are relative to the heading.
- ``"rotation_shared"``: φ_sa = φ'_s expressed in the frame of action a's move direction (rings turned so
  entry 0 points where a goes), and a single weight vector of length k shared by all actions. "Is the mass
  ahead of me?" is learnt once instead of four times. It trains better: validation return (γ=0.99, 16 fields,
  one validation every 100 iterations, same seed and settings) after 100 / 800 iterations:
  rotation_shared 53.9 / 55.1 vs per_action 47.4 / 53.9 (multires+contrast, "four"); 50.1 / 54.1 vs
  30.4 / 51.7 (multires without contrast); 53.9 / 54.9 vs 48.9 / 52.9 (heading3). One-step greedy scores 55.0
  on that set. It is exactly equivariant under quarter turns of the map for "four".

``act`` draws exactly one ``rng.random()`` per call (also in greedy mode and when no move is valid), so a seeded
run is reproducible and the ROS planner replays the core simulation step for step. Greedy mode takes the
argmax; exact ties are broken by that same draw.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numba import njit

from ..paths import share_path
from .actions import ACTION_SET_CODES, ACTION_SETS, FOUR_DIRECTIONS, HEADING_DC, HEADING_DR, n_actions
from .actions import step as action_step
from .features import Belief, FeatureLayout, ring_features, rotation_table
from .grid import Cell
from .yamldoc import YamlError, parse_yaml

PARAMETRIZATIONS = ("per_action", "rotation_shared")
THETA_FORMAT_VERSION = 1
THETA_FILE_KIND = "asv_sampling/theta"


class ThetaError(ValueError):
    """A θ file (or θ vector) is invalid; the message names the file, the field and the value."""


# ----------------------------------------------------------------------------------------- numba kernels
@njit(cache=True)
def action_geometry(action_set: int, shared: bool, heading: int, b: int) -> tuple[int, int, int]:
    """(move direction, feature-frame rotation, θ row) of action ``b``."""
    if action_set == 0:
        d = FOUR_DIRECTIONS[b]
        rot = d if shared else 0
    else:
        d = (heading + 1 - b) % 8
        rot = d if shared else heading
    row = 0 if shared else b
    return d, rot, row


@njit(cache=True)
def policy_probs(
    feats: np.ndarray,
    nav: np.ndarray,
    r: int,
    c: int,
    heading: int,
    action_set: int,
    shared: bool,
    theta: np.ndarray,
    perm: np.ndarray,
    probs: np.ndarray,
) -> int:
    """Softmax over valid actions into ``probs``; returns the number of valid actions."""
    hh = nav.shape[0]
    ww = nav.shape[1]
    na = probs.shape[0]
    k = feats.shape[0]
    best = -np.inf
    nvalid = 0
    for b in range(na):
        d, rot, row = action_geometry(action_set, shared, heading, b)
        rr = r + HEADING_DR[d]
        cc = c + HEADING_DC[d]
        if rr < 0 or rr >= hh or cc < 0 or cc >= ww or not nav[rr, cc]:
            probs[b] = -np.inf
            continue
        z = 0.0
        for i in range(k):
            z += theta[row, i] * feats[perm[rot, i]]
        probs[b] = z
        nvalid += 1
        if z > best:
            best = z
    if nvalid == 0:
        for b in range(na):
            probs[b] = 0.0
        return 0
    tot = 0.0
    for b in range(na):
        if probs[b] == -np.inf:
            probs[b] = 0.0
        else:
            e = math.exp(probs[b] - best)
            probs[b] = e
            tot += e
    for b in range(na):
        probs[b] /= tot
    return nvalid


@njit(cache=True)
def choose(probs: np.ndarray, u: float, greedy: bool) -> int:
    """Sample an action from ``probs`` with uniform ``u`` (or argmax, ties broken by ``u``); -1 if none."""
    na = probs.shape[0]
    if greedy:
        best = -1.0
        for b in range(na):
            if probs[b] > best:
                best = probs[b]
        if best <= 0.0:
            return -1
        nt = 0
        for b in range(na):
            if probs[b] >= best * (1.0 - 1e-12):
                nt += 1
        pick = min(int(u * nt), nt - 1)
        for b in range(na):
            if probs[b] >= best * (1.0 - 1e-12):
                if pick == 0:
                    return b
                pick -= 1
        return -1
    acc = 0.0
    last = -1
    for b in range(na):
        if probs[b] > 0.0:
            acc += probs[b]
            last = b
            if u < acc:
                return b
    return last


@njit(cache=True)
def decide(
    prior_sat: np.ndarray,
    nav_sat: np.ndarray,
    fen: np.ndarray,
    values: np.ndarray,
    nav: np.ndarray,
    r: int,
    c: int,
    heading: int,
    action_set: int,
    shared: bool,
    levels: int,
    groups: int,
    scale: float,
    theta: np.ndarray,
    perm: np.ndarray,
    u: float,
    greedy: bool,
    feats: np.ndarray,
    probs: np.ndarray,
) -> int:
    """Features + softmax + choice in one call: the whole per-step decision of a boat."""
    ring_features(prior_sat, nav_sat, fen, values, nav, r, c, levels, groups, scale, feats)
    policy_probs(feats, nav, r, c, heading, action_set, shared, theta, perm, probs)
    return choose(probs, u, greedy)


# ----------------------------------------------------------------------------------------------- Policy
def n_parameters(layout: FeatureLayout, action_set: str, parametrization: str) -> int:
    k = layout.n_features()
    return k if parametrization == "rotation_shared" else k * n_actions(action_set)


class Policy:
    """Linear Gibbs softmax policy; see the module docstring for the parametrisations."""

    def __init__(
        self,
        layout: FeatureLayout | None = None,
        action_set: str = "four",
        parametrization: str = "per_action",
        theta: np.ndarray | None = None,
    ):
        self.layout = layout if layout is not None else FeatureLayout()
        if action_set not in ACTION_SETS:
            raise ValueError(f"unknown action_set {action_set!r}; expected one of {ACTION_SETS}")
        if parametrization not in PARAMETRIZATIONS:
            raise ValueError(f"unknown parametrization {parametrization!r}; expected one of {PARAMETRIZATIONS}")
        self.action_set = action_set
        self.parametrization = parametrization
        self.n_actions = n_actions(action_set)
        n = n_parameters(self.layout, action_set, parametrization)
        if theta is None:
            theta = np.zeros(n)
        theta = np.array(theta, dtype=np.float64).reshape(-1)
        if theta.size != n:
            raise ThetaError(
                f"theta has {theta.size} values; layout {self.layout.to_dict()} with action_set {action_set!r} "
                f"and parametrization {parametrization!r} needs {n}"
            )
        if not np.isfinite(theta).all():
            raise ThetaError(f"theta contains non-finite values at index {int(np.argmax(~np.isfinite(theta)))}")
        self._perm = rotation_table(self.layout)
        self._code = ACTION_SET_CODES[action_set]
        self._shared = parametrization == "rotation_shared"
        self._feats = np.empty(self.layout.n_features())
        self._probs = np.empty(self.n_actions)
        self.theta = theta

    # theta is stored flat; the kernels use a (rows, k) view of the same memory.
    @property
    def theta(self) -> np.ndarray:
        return self._theta

    @theta.setter
    def theta(self, value: np.ndarray) -> None:
        v = np.ascontiguousarray(np.asarray(value, dtype=np.float64).reshape(-1))
        if v.size != n_parameters(self.layout, self.action_set, self.parametrization):
            raise ThetaError(f"theta has {v.size} values, expected {self.n_parameters}")
        self._theta = v
        self._theta2d = v.reshape(-1, self.layout.n_features())

    @property
    def n_parameters(self) -> int:
        return n_parameters(self.layout, self.action_set, self.parametrization)

    @property
    def shared(self) -> bool:
        return self._shared

    @property
    def perm(self) -> np.ndarray:
        return self._perm

    @property
    def action_set_code(self) -> int:
        return self._code

    def _heading(self, heading: int) -> int:
        if self._code == 0:
            return 0
        h = int(heading)
        if not 0 <= h < 8:
            raise ValueError(f"heading {heading} out of range (0..7)")
        return h

    def probabilities(self, belief: Belief, cell: Cell, heading: int = 0) -> np.ndarray:
        """π(·|s): one entry per action, 0 for invalid moves (all 0 if none is valid)."""
        r, c = belief._check(cell)
        feats = np.empty(self.layout.n_features())
        probs = np.empty(self.n_actions)
        ring_features(
            belief._prior_sat, belief._nav_sat, belief._fen, belief._values, belief._nav, r, c, self.layout.levels, self.layout.groups,
            belief.scale, feats,
        )
        policy_probs(feats, belief._nav, r, c, self._heading(heading), self._code, self._shared,
                     self._theta2d, self._perm, probs)
        return probs

    def act(
        self, belief: Belief, cell: Cell, heading: int, rng: np.random.Generator, greedy: bool = False
    ) -> int | None:
        """One decision: an action index, or None when no move is valid. Exactly one ``rng.random()``."""
        u = rng.random()
        r, c = belief._check(cell)
        a = decide(
            belief._prior_sat, belief._nav_sat, belief._fen, belief._values, belief._nav, r, c,
            self._heading(heading),
            self._code, self._shared, self.layout.levels, self.layout.groups, belief.scale,
            self._theta2d, self._perm, u, greedy, self._feats, self._probs,
        )
        return None if a < 0 else int(a)

    def step(self, cell: Cell, heading: int, action: int) -> tuple[Cell, int]:
        """Next cell and heading (the direction moved)."""
        return action_step(self.action_set, cell, self._heading(heading), action)

    # --- for tests and analysis ----------------------------------------------------------------------
    def action_features(self, belief: Belief, cell: Cell, heading: int = 0) -> np.ndarray:
        """φ_sa for every action as rows of a (n_actions, n_parameters) matrix."""
        phi = belief.features(cell)
        k = phi.size
        out = np.zeros((self.n_actions, self.n_parameters))
        h = self._heading(heading)
        for b in range(self.n_actions):
            _, rot, row = action_geometry(self._code, self._shared, h, b)
            out[b, row * k:(row + 1) * k] = phi[self._perm[rot]]
        return out

    def grad_log_prob(self, belief: Belief, cell: Cell, heading: int, action: int) -> np.ndarray:
        """∇_θ log π(a|s) = φ_sa − Σ_b π(b|s) φ_sb."""
        probs = self.probabilities(belief, cell, heading)
        if probs[action] <= 0:
            raise ValueError(f"action {action} is not valid at {tuple(cell)}")
        phi = self.action_features(belief, cell, heading)
        return phi[action] - probs @ phi

    def copy(self) -> Policy:
        return Policy(self.layout, self.action_set, self.parametrization, self._theta.copy())


class RandomWalkPolicy:
    """Uniform choice among the valid moves: the reference any informed policy must beat."""

    def __init__(self, action_set: str = "four"):
        self.action_set = action_set
        self.n_actions = n_actions(action_set)
        self._code = ACTION_SET_CODES[action_set]

    def probabilities(self, belief: Belief, cell: Cell, heading: int = 0) -> np.ndarray:
        from .actions import valid_mask

        m = valid_mask(belief._nav, self.action_set, cell, 0 if self._code == 0 else heading).astype(float)
        return m / m.sum() if m.sum() > 0 else m

    def act(self, belief: Belief, cell: Cell, heading: int, rng: np.random.Generator, greedy: bool = False):
        u = rng.random()
        p = self.probabilities(belief, cell, heading)
        a = choose(p, u, False)
        return None if a < 0 else int(a)

    def step(self, cell: Cell, heading: int, action: int) -> tuple[Cell, int]:
        return action_step(self.action_set, cell, 0 if self._code == 0 else heading, action)


class GreedyPolicy(RandomWalkPolicy):
    """One-step greedy: the valid neighbour with the highest current belief; ties (e.g. all zero) at random."""

    def probabilities(self, belief: Belief, cell: Cell, heading: int = 0) -> np.ndarray:
        valid = super().probabilities(belief, cell, heading) > 0
        vals = np.full(self.n_actions, -1.0)
        for a in np.flatnonzero(valid):
            (r, c), _ = self.step(cell, heading, int(a))
            vals[a] = belief._values[r, c]
        out = np.zeros(self.n_actions)
        if valid.any():
            top = vals == vals.max()
            out[top] = 1.0 / top.sum()
        return out


# --------------------------------------------------------------------------------------------- θ files
def default_theta_path() -> Path:
    """The shipped θ (config/theta_default.yaml) in the source tree or the ament share dir."""
    return share_path("config", "theta_default.yaml")


def save_theta(policy: Policy, path: str | Path, metadata: dict | None = None) -> None:
    """Write θ as YAML (floats in repr form, so loading gives back the exact same vector)."""
    doc: dict[str, Any] = {
        "format_version": THETA_FORMAT_VERSION,
        "kind": THETA_FILE_KIND,
        "layout": policy.layout.to_dict(),
        "action_set": policy.action_set,
        "parametrization": policy.parametrization,
        "n_features": policy.layout.n_features(),
        "n_parameters": policy.n_parameters,
        "theta": [float(x) for x in policy.theta],
        "training": dict(metadata or {}),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write("# Linear Gibbs softmax policy parameters for asv_sampling (see asv_sampling/core/policy.py).\n")
        yaml.safe_dump(doc, fh, sort_keys=False, default_flow_style=None, width=120)
    tmp.replace(path)


_FLOAT_MAX = float(np.finfo(np.float64).max)
_REQUIRED = ("format_version", "layout", "action_set", "parametrization", "theta")


def load_theta(path: str | Path | None = None) -> Policy:
    """Load and validate a θ file (the shipped default when ``path`` is None)."""
    path = Path(path) if path is not None else default_theta_path()
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ThetaError(f"{src}: cannot read theta file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ThetaError(f"{src}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        doc = parse_yaml(text)
    except YamlError as exc:
        raise ThetaError(f"{src}: {'not valid' if exc.syntax else 'not usable'} YAML{exc.where()}: {exc.problem}") from None
    if not isinstance(doc, dict):
        raise ThetaError(f"{src}: expected a YAML mapping at top level, got {type(doc).__name__}")
    for name in _REQUIRED:
        if name not in doc:
            raise ThetaError(f"{src}: missing field '{name}'")
    version = doc["format_version"]
    if version != THETA_FORMAT_VERSION:
        raise ThetaError(
            f"{src}: field 'format_version' = {version!r} is not supported (this version reads "
            f"{THETA_FORMAT_VERSION})"
        )
    if "kind" in doc and doc["kind"] != THETA_FILE_KIND:
        raise ThetaError(f"{src}: field 'kind' = {doc['kind']!r}, expected {THETA_FILE_KIND!r}")
    try:
        layout = FeatureLayout.from_dict(doc["layout"])
    except ValueError as exc:
        raise ThetaError(f"{src}: field 'layout' = {doc['layout']!r}: {exc}") from None
    action_set = doc["action_set"]
    if action_set not in ACTION_SETS:
        raise ThetaError(f"{src}: field 'action_set' = {action_set!r}; expected one of {ACTION_SETS}")
    param = doc["parametrization"]
    if param not in PARAMETRIZATIONS:
        raise ThetaError(f"{src}: field 'parametrization' = {param!r}; expected one of {PARAMETRIZATIONS}")
    raw = doc["theta"]
    if not isinstance(raw, list) or not all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in raw
    ):
        raise ThetaError(f"{src}: field 'theta' must be a list of numbers, got {str(raw)[:60]!r}")
    huge = next((i for i, x in enumerate(raw) if isinstance(x, int) and abs(x) > _FLOAT_MAX), None)
    if huge is not None:
        raise ThetaError(f"{src}: field 'theta' has a value at index {huge} beyond float64: {str(raw[huge])[:40]}...")
    theta = np.array(raw, dtype=np.float64)
    need = n_parameters(layout, action_set, param)
    if theta.size != need:
        raise ThetaError(
            f"{src}: field 'theta' has {theta.size} values; layout {layout.to_dict()} with action_set "
            f"{action_set!r} and parametrization {param!r} needs {need}"
        )
    bad = ~np.isfinite(theta)
    if bad.any():
        i = int(np.argmax(bad))
        raise ThetaError(f"{src}: field 'theta' has a non-finite value at index {i}: {theta[i]}")
    for name, expect in (("n_features", layout.n_features()), ("n_parameters", need)):
        if name in doc and doc[name] != expect:
            raise ThetaError(f"{src}: field '{name}' = {doc[name]!r} disagrees with the layout ({expect})")
    if "training" in doc and not isinstance(doc["training"], dict):
        raise ThetaError(f"{src}: field 'training' must be a mapping, got {type(doc['training']).__name__}")
    policy = Policy(layout, action_set, param, theta)
    policy.metadata = dict(doc.get("training") or {})  # type: ignore[attr-defined]
    policy.source = src  # type: ignore[attr-defined]
    return policy
