"""The update rule (Adam or SGD gradient ascent) and the greedy warm start of θ."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..actions import FOUR_DIRECTIONS
from ..policy import Policy


@dataclass
class OptimizerState:
    kind: str
    lr: float
    m: np.ndarray
    v: np.ndarray
    t: int = 0

    def step(self, theta: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """Gradient *ascent* step."""
        self.t += 1
        if self.kind == "sgd":
            return theta + self.lr * grad
        b1, b2, eps = 0.9, 0.999, 1e-8
        self.m = b1 * self.m + (1 - b1) * grad
        self.v = b2 * self.v + (1 - b2) * grad * grad
        mhat = self.m / (1 - b1**self.t)
        vhat = self.v / (1 - b2**self.t)
        return theta + self.lr * mhat / (np.sqrt(vhat) + eps)


def greedy_init(policy: Policy, scale: float) -> np.ndarray:
    """θ that prefers the move towards the best neighbour (one-step greedy in softmax form): a warm start.

    Weight ``scale`` on the ring-0 contrast (or, without contrast, the ring-0 mean) of the block each action
    moves into, expressed in that action's feature frame; everything else zero.
    """
    layout = policy.layout
    col = 16 if layout.contrast else 0  # ring 0: means at 0..7, validity 8..15, contrast 16..23
    k = layout.n_features()
    theta = np.zeros(policy.n_parameters)
    for b in range(policy.n_actions):
        if policy.shared:
            theta[col] = scale  # frame of the action: entry 0 is where it goes
        elif policy.action_set == "four":
            d = int(FOUR_DIRECTIONS[b])
            theta[b * k + col + d] = scale
        else:  # heading frame: action b goes to frame direction (1 - b) mod 8
            theta[b * k + col + (1 - b) % 8] = scale
    return theta

