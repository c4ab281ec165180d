"""The candidates of a lookahead decision: where a boat's own continuations start.

Why more than θ's own rollouts: θ (trained on hotspots) follows gradients of belief mass, so a rollout of it
from each move misses a rich place just out of its sight, and one sampled rollout per move is noisy. The
table of one decision therefore also holds the boat's incumbent plan (a rollout it committed to), variations
of it (branches), and shortest water paths to the best places within reach (:func:`target_paths`), each
followed by θ's argmax; the kernel (``kernels.evaluate_candidates``) scores them all the same way.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..actions import HEADING_DC, HEADING_DR
from ..features import Belief, fen_prefix
from .config import LookaheadConfig
from .kernels import ROW_THETA, ROW_VALUE


@njit(cache=True)
def target_paths(
    prior_sat: np.ndarray,
    fen: np.ndarray,
    nav: np.ndarray,
    r0: int,
    c0: int,
    eight: bool,
    radius: int,
    stride: int,
    reach: int,
    gamma: float,
    dist: np.ndarray,
    queue: np.ndarray,
    paths: np.ndarray,
    lens: np.ndarray,
) -> int:
    """Shortest water paths to the ``len(lens)`` best *targets* within ``reach`` moves; returns how many.

    A target is a lattice cell (every ``stride``-th row and column) scored by the current belief mass in the
    (2 radius + 1)^2 window around it, discounted by ``gamma**distance``; targets closer than 2 radius + 1
    (Chebyshev) to a better one are skipped, so they lie in different places. Paths (own cells after the
    start, the target last) come from a breadth-first search over navigable cells (8-connected with
    ``eight``), written into ``paths[q, :lens[q]]``.
    """
    hh = nav.shape[0]
    ww = nav.shape[1]
    dist[:, :] = -1
    dist[r0, c0] = 0
    head = 0
    tail = 0
    queue[tail, 0] = r0
    queue[tail, 1] = c0
    tail += 1
    nd = 8 if eight else 4
    while head < tail:
        r = queue[head, 0]
        c = queue[head, 1]
        head += 1
        d = dist[r, c]
        if d >= reach:
            continue
        for q in range(nd):
            h = q if eight else 2 * q
            rr = r + HEADING_DR[h]
            cc = c + HEADING_DC[h]
            if 0 <= rr < hh and 0 <= cc < ww and nav[rr, cc] and dist[rr, cc] < 0:
                dist[rr, cc] = d + 1
                queue[tail, 0] = rr
                queue[tail, 1] = cc
                tail += 1
    n_lat_r = (hh + stride - 1) // stride
    n_lat_c = (ww + stride - 1) // stride
    score = np.full(n_lat_r * n_lat_c, -1.0)
    for i in range(n_lat_r):
        r = i * stride + stride // 2
        if r >= hh:
            r = hh - 1
        r_lo = max(r - radius, 0)
        r_hi = min(r + radius + 1, hh)
        for j in range(n_lat_c):
            c = j * stride + stride // 2
            if c >= ww:
                c = ww - 1
            d = dist[r, c]
            if d < 1:
                continue
            c_lo = max(c - radius, 0)
            c_hi = min(c + radius + 1, ww)
            mass = (prior_sat[r_hi, c_hi] - prior_sat[r_lo, c_hi] - prior_sat[r_hi, c_lo] + prior_sat[r_lo, c_lo])
            mass -= (fen_prefix(fen, r_hi, c_hi) - fen_prefix(fen, r_lo, c_hi) - fen_prefix(fen, r_hi, c_lo)
                     + fen_prefix(fen, r_lo, c_lo))
            if mass > 1e-12:
                score[i * n_lat_c + j] = mass * gamma ** d
    n = 0
    width = paths.shape[1]
    for _q in range(lens.shape[0]):
        best = int(np.argmax(score))
        if score[best] <= 0.0:
            break
        bi = best // n_lat_c
        bj = best % n_lat_c
        tr = min(bi * stride + stride // 2, hh - 1)
        tc = min(bj * stride + stride // 2, ww - 1)
        sup = (2 * radius + 1 + stride - 1) // stride
        for i in range(max(bi - sup, 0), min(bi + sup + 1, n_lat_r)):
            for j in range(max(bj - sup, 0), min(bj + sup + 1, n_lat_c)):
                score[i * n_lat_c + j] = -1.0
        d = dist[tr, tc]
        length = min(d, width)
        r = tr
        c = tc
        k = d
        while k > 0:  # walk back down the distance field; keep the first ``width`` cells of the path
            if k <= width:
                paths[n, k - 1, 0] = r
                paths[n, k - 1, 1] = c
            for h8 in range(nd):
                h = h8 if eight else 2 * h8
                rr = r - HEADING_DR[h]
                cc = c - HEADING_DC[h]
                if 0 <= rr < hh and 0 <= cc < ww and dist[rr, cc] == k - 1:
                    r = rr
                    c = cc
                    break
            k -= 1
        lens[n] = length
        n += 1
    return n


class CandidateTable:
    """The candidates of one decision as the arrays ``evaluate_candidates`` reads (one row per candidate).

    Rows: the incumbent | θ's argmax after each move | the best neighbour by belief after each move (with
    ``value_rollouts``) | ``branches`` (the incumbent to a random step, a random move there, then θ's argmax) |
    ``targets`` (paths to the best places in reach: half hotspots in small windows, half rich regions in
    large ones) | ``rollouts`` sampled θ rollouts per move. The moves, continuations and sampled rows are
    fixed; :meth:`fill` writes the incumbent, branches and targets of each decision. ``traj`` and ``scores``
    receive the kernel's output.
    """

    def __init__(self, config: LookaheadConfig, n_actions: int, shape: tuple[int, int]) -> None:
        cfg, na = config, int(n_actions)
        self.n_actions = na
        nv = na if cfg.value_rollouts else 0
        self.o_branch = 1 + na + nv
        self.o_target = self.o_branch + cfg.branches
        self.o_sample = self.o_target + cfg.targets
        self.n = self.o_sample + na * cfg.rollouts
        self.branches, self.targets = int(cfg.branches), int(cfg.targets)
        self.traj = np.empty((self.n, cfg.depth + 1, 2), dtype=np.int64)
        self.scores = np.empty(self.n)
        self.plans = np.zeros((self.n, cfg.depth + 1, 2), dtype=np.int64)  # own plan per candidate
        self.plan_len = np.zeros(self.n, dtype=np.int64)
        self._dist = np.empty(shape, dtype=np.int64)  # target search scratch
        self._queue = np.empty((shape[0] * shape[1], 2), dtype=np.int64)
        side = max(shape)
        self.stride = max(1, round(side / 64))
        self.radius = max(3, self.stride)
        self.window = max(4, side // 8)  # a rich region (and the terminal value window): 1/8 of the side each way
        # the fixed part of the table (branches and targets are filled per decision)
        self.prefix = np.zeros(self.n, dtype=np.int64)
        self.action = np.full(self.n, -1, dtype=np.int64)
        self.row = np.full(self.n, ROW_THETA, dtype=np.int64)
        self.action[1:1 + na] = np.arange(na)
        self.action[1 + na: 1 + na + nv] = np.arange(nv)
        self.row[1 + na: 1 + na + nv] = ROW_VALUE
        base = self.o_sample
        for r in range(cfg.rollouts):
            for a in range(na):
                self.action[base + r * na + a] = a
                self.row[base + r * na + a] = r * na + a

    def fill(
        self, own: np.ndarray, pick: np.ndarray, belief: Belief, cell: tuple[int, int], eight: bool, depth: int,
        gamma: float,
    ) -> None:
        """This decision's incumbent (``own``: its next cells), branches (``pick``: two uniforms per branch) and
        targets (searched from ``cell`` on ``belief``, ``depth`` moves at most)."""
        na, no = self.n_actions, len(own)
        ob, nb = self.o_branch, self.o_target
        self.plan_len[:] = 0
        self.plans[0, :no] = own
        self.plans[ob: nb, :no] = own
        self.plan_len[0] = self.prefix[0] = no
        self.plan_len[ob: nb] = no
        for q in range(self.branches):  # a branch needs an incumbent of 2+ cells; otherwise it repeats a move
            self.prefix[ob + q] = 1 + int(pick[q, 0] * (no - 1)) if no > 1 else 0
            self.action[ob + q] = int(pick[q, 1] * na)
        half = (self.targets + 1) // 2
        for lo, hi, radius in ((nb, nb + half, self.radius), (nb + half, nb + self.targets, self.window)):
            if hi > lo:  # hotspots (small windows) and rich regions (large ones)
                found = target_paths(
                    belief._prior_sat, belief._fen, belief._nav, cell[0], cell[1], eight, radius,
                    self.stride, max(depth, 1), gamma, self._dist, self._queue,
                    self.plans[lo:hi, : depth + 1], self.plan_len[lo:hi],
                )
                self.plan_len[lo + found: hi] = 0
        self.prefix[nb: nb + self.targets] = self.plan_len[nb: nb + self.targets]
