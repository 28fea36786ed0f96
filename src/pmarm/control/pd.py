"""Baseline: impedance PD (Eq. (97)), ``u = P (x_g - x1) + D (x_g' - x2)`` per channel.

One sample of the law is :func:`._kernels.pd_step`, which :meth:`PD.step` and the compiled trial
loop both call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._config import Config, param
from .._records import Forward
from . import _kernels
from .base import Memory, RefSample
from .learning import contiguous as _c

__all__ = ["PDConfig", "PD"]


class PD:
    P = Forward("gains", doc="``(n,)``: the proportional gains of Eq. (97).")
    D = Forward("gains", doc="``(n,)``: the derivative gains of Eq. (97).")
    name = "pd"
    uses_barrier = False

    def __init__(self, n: int, cfg):
        self.n = int(n)
        self.gains = _kernels.pd_gains(cfg, self.n)

    def start(self, memory: Memory, n_samples: int, dt: float):
        return None

    def step(self, k, t, x1, x2, ref: RefSample, state):
        u = np.empty(self.n)
        _kernels.pd_step(self.gains, _c(x1), _c(x2), _c(ref.xg), _c(ref.xgd), u)
        return u, state

    def kernel(self, state):
        """``(kind, laws, states)`` of :func:`._kernels.control_step` (PD has no state)."""
        return _kernels.PD, _kernels.laws(pd=self.gains), _kernels.states()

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
