"""The paper's adaptive iterative-learning backstepping controller (Sec. 3.2.2).

Notation as in the paper; errors on the reconstructed reference ``x_g`` (Eq. (56), ERRATA C4):

    s1 = x_g - x1,  D = psi^2 - s1^T s1
    z1 = x_g' + k1 D s1 + Q1 s1            (58), with +Q1 (ERRATA C1; "as_printed": -Q1)
    s2 = z1 - x2                           (56)
    Phi = [z1'; z1; 1]                     (63), z1' from measured x2 (no acceleration needed)
    u = zeta^T Phi + d_hat + s1 / D + k2 s2 + k3 sw(s2)      (64)
    zeta_k = zeta_{k-1} + varsigma Phi s2^T                  (65)
    d_hat' = gamma s2                                        (66)

One sample of the law is :func:`._kernels.ilbc_step`, which :meth:`ILBC.step` and the compiled
trial loop both call. The law is defined only while ``||s1|| < psi``; the trial runner stops a
trial that reaches the bound (``uses_barrier``).
"""

from __future__ import annotations

import numpy as np

from . import _kernels
from .base import RefSample
from .learning import LearningController, LearningState
from .learning import contiguous as _c

__all__ = ["ILBC"]


class ILBC(LearningController):
    name = "ilbc"
    uses_barrier = True

    def __init__(self, n: int, cfg):
        super().__init__(n, dhat=cfg.dhat)
        self.cfg = cfg
        self.gains = _kernels.ilbc_gains(cfg, self.n)

    def step(self, k, t, x1, x2, ref: RefSample, st: LearningState):
        u = np.empty(self.n)
        _kernels.ilbc_step(k, self.gains, st.law, _c(x1), _c(x2), _c(ref.xg), _c(ref.xgd),
                           _c(ref.xgdd), float(ref.psi), float(ref.psid), st.dt, u)
        return u, st

    def kernel(self, st: LearningState):
        """``(kind, laws, states)`` of :func:`._kernels.control_step`, bound to this trial's
        state (the kernel updates ``st`` in place, as :meth:`step` does)."""
        return _kernels.ILBC, _kernels.laws(ilbc=self.gains), _kernels.states(learn=st.law)
