"""Baseline: impedance iterative-learning sliding-mode control, IILSMC (Eq. (98)).

    e1 = x_g - x1,  e2 = x_g' - x2,  s = c1 e1 + e2
    x_a = c1 e1 + x_g',  I = [x_a'; x_a; 1]  with x_a' = c1 e2 + x_g''
    u = xi^T I + d_hat + k1 s + k2 sw(s)
    xi_k = xi_{k-1} + q I s^T,   d_hat' = gamma s      (ERRATA C8: the printed law omits gamma)

One sample of the law is :func:`._kernels.iilsmc_step`, which :meth:`IILSMC.step` and the
compiled trial loop both call.
"""

from __future__ import annotations

import numpy as np

from . import _kernels
from .base import RefSample
from .learning import LearningController, LearningState
from .learning import contiguous as _c

__all__ = ["IILSMC"]


class IILSMC(LearningController):
    name = "iilsmc"
    uses_barrier = False

    def __init__(self, n: int, cfg):
        super().__init__(n, dhat=cfg.dhat)
        self.cfg = cfg
        self.gains = _kernels.iilsmc_gains(cfg, self.n)

    def step(self, k, t, x1, x2, ref: RefSample, st: LearningState):
        u = np.empty(self.n)
        _kernels.iilsmc_step(k, self.gains, st.law, _c(x1), _c(x2), _c(ref.xg), _c(ref.xgd),
                             _c(ref.xgdd), st.dt, u)
        return u, st

    def kernel(self, st: LearningState):
        """``(kind, laws, states)`` of :func:`._kernels.control_step`, bound to this trial's
        state (the kernel updates ``st`` in place, as :meth:`step` does)."""
        return _kernels.IILSMC, _kernels.laws(iilsmc=self.gains), _kernels.states(learn=st.law)
