"""The paper's adaptive iterative-learning backstepping controller (Sec. 3.2.2).

Notation as in the paper; errors on the reconstructed reference ``x_g`` (Eq. (56), ERRATA C4):

    s1 = x_g - x1,  D = psi^2 - s1^T s1
    z1 = x_g' + k1 D s1 + Q1 s1            (58), with +Q1 (ERRATA C1; "as_printed": -Q1)
    s2 = z1 - x2                           (56)
    Phi = [z1'; z1; 1]                     (63), z1' from measured x2 (no acceleration needed)
    u = zeta^T Phi + d_hat + s1 / D + k2 s2 + k3 sw(s2)      (64)
    zeta_k = zeta_{k-1} + varsigma Phi s2^T                  (65)
    d_hat' = gamma s2                                        (66)

The law is defined only while ``||s1|| < psi``; the trial runner stops a trial that reaches the
bound (``uses_barrier``).
"""

from __future__ import annotations

import numpy as np

from . import _kernels
from .base import RefSample, dot, switch
from .learning import LearningController

__all__ = ["ILBC", "backstep", "barrier_feedback"]


def backstep(ref: RefSample, x1, x2, k1: float, sQ: float):
    """``s1, D, z1, s2`` of Eqs. (56)-(58); ``sQ = +Q1`` is ERRATA C1, ``-Q1`` as printed."""
    s1 = ref.xg - x1
    D = ref.psi * ref.psi - dot(s1, s1)
    z1 = ref.xgd + (k1 * D + sQ) * s1
    return s1, D, z1, z1 - x2


def barrier_feedback(s1, D, s2, k2: float, k3: float, switching: str, eps: float):
    """The feedback part of Eq. (64): ``s1 / D + k2 s2 + k3 sw(s2)``."""
    return s1 / D + k2 * s2 + k3 * switch(s2, switching, eps)


class ILBC(LearningController):
    name = "ilbc"
    uses_barrier = True

    def __init__(self, n: int, cfg):
        super().__init__(n, rate=cfg.varsigma, gamma=cfg.gamma, lead=cfg.lead, dhat=cfg.dhat)
        self.cfg = cfg
        self.sQ = cfg.Q1 if cfg.variant == "corrected" else -cfg.Q1

    def regressor(self, t, x1, x2, ref: RefSample):
        c = self.cfg
        s1, D, z1, s2 = backstep(ref, x1, x2, c.k1, self.sQ)
        s1d = ref.xgd - x2
        Dd = 2.0 * ref.psi * ref.psid - 2.0 * dot(s1, s1d)
        z1d = ref.xgdd + c.k1 * (Dd * s1 + D * s1d) + self.sQ * s1d
        phi = np.concatenate([z1d, z1, (1.0,)])
        return phi, s2, barrier_feedback(s1, D, s2, c.k2, c.k3, c.switching, c.eps)

    def kernel_params(self):
        c = self.cfg
        p = np.array([c.k1, self.sQ, c.k2, c.k3, c.eps, c.switching == "sign", self.rate, self.lead],
                     float)
        return _kernels.ILBC, p, self.gamma[None, :]
