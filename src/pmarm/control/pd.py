"""Baseline: impedance PD (Eq. (97)), ``u = P (x_g - x1) + D (x_g' - x2)`` per channel."""

from __future__ import annotations

import numpy as np

from .base import Memory, RefSample

__all__ = ["PD"]


class PD:
    name = "pd"
    uses_barrier = False

    def __init__(self, n: int, cfg):
        self.P = np.asarray(cfg.P, float)
        self.D = np.asarray(cfg.D, float)

    def start(self, memory: Memory, n_samples: int, dt: float):
        return None

    def step(self, k, t, x1, x2, ref: RefSample, state):
        return self.P * (ref.xg - x1) + self.D * (ref.xgd - x2), state

    def finish(self, memory: Memory, state) -> Memory:
        return Memory({}, memory.trials + 1)
