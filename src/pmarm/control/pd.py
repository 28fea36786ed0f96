"""Baseline: impedance PD (Eq. (97)), ``u = P (x_g - x1) + D (x_g' - x2)`` per channel."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._config import Config, param
from . import _kernels
from .base import Memory, RefSample

__all__ = ["PDConfig", "PD"]


class PD:
    name = "pd"
    uses_barrier = False

    def __init__(self, n: int, cfg):
        self.n = int(n)
        self.P = np.asarray(cfg.P, float)
        self.D = np.asarray(cfg.D, float)

    def start(self, memory: Memory, n_samples: int, dt: float):
        return None

    def step(self, k, t, x1, x2, ref: RefSample, state):
        return self.P * (ref.xg - x1) + self.D * (ref.xgd - x2), state

    def kernel(self, state):
        """Arguments of :func:`._kernels.control_step` (PD has no state)."""
        ph3, ph2 = _kernels.placeholder3(), _kernels.placeholder2()
        v = np.stack([np.broadcast_to(self.P, (self.n,)), np.broadcast_to(self.D, (self.n,))])
        return (_kernels.PD, np.zeros(1), v, ph3, ph3, np.zeros(self.n), np.zeros(1), ph3, ph2)

    def finish(self, memory: Memory, state) -> Memory:
        return Memory({}, memory.trials + 1)


# ------------------------------------------------------------------ settings record

@dataclass(frozen=True)
class PDConfig(Config):
    """Baseline impedance PD (Eq. (97)): ``u = P e + D e'``."""

    P: tuple = param((), check="nonneg", auto=True, unit="N/m | N m/rad",
                     doc="stiffness per channel, Eq. (97); empty = 1e-4 per SCARA joint, 1e-3 per "
                         "PMA")
    D: tuple = param((), check="nonneg", auto=True, unit="N s/m | N m s/rad",
                     doc="damping per channel, Eq. (97); empty = 1e-2 per SCARA joint, 1e-1 per "
                         "PMA")

    #: Table 2's gains: per SCARA joint, per PMA
    per_channel = (("P", (1e-4, 1e-4), (1e-3,) * 4), ("D", (1e-2, 1e-2), (1e-1,) * 4))
