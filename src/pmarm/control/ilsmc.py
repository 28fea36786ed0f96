"""Baseline: impedance iterative-learning sliding-mode control, IILSMC (Eq. (98)).

    e1 = x_g - x1,  e2 = x_g' - x2,  s = c1 e1 + e2
    x_a = c1 e1 + x_g',  I = [x_a'; x_a; 1]  with x_a' = c1 e2 + x_g''
    u = xi^T I + d_hat + k1 s + k2 sw(s)
    xi_k = xi_{k-1} + q I s^T,   d_hat' = gamma s      (ERRATA C8: the printed law omits gamma)
"""

from __future__ import annotations

import numpy as np

from . import _kernels
from .base import RefSample, switch
from .learning import LearningController

__all__ = ["IILSMC"]


class IILSMC(LearningController):
    name = "iilsmc"
    uses_barrier = False

    def __init__(self, n: int, cfg):
        super().__init__(n, rate=cfg.q, gamma=cfg.gamma, lead=cfg.lead, dhat=cfg.dhat)
        self.cfg = cfg
        self.c1 = np.asarray(cfg.c1, float)
        self.k1 = np.asarray(cfg.k1, float)

    def regressor(self, t, x1, x2, ref: RefSample):
        c = self.cfg
        e1 = ref.xg - x1
        e2 = ref.xgd - x2
        s = self.c1 * e1 + e2
        phi = np.concatenate([self.c1 * e2 + ref.xgdd, self.c1 * e1 + ref.xgd, (1.0,)])
        u_fb = self.k1 * s + c.k2 * switch(s, c.switching, c.eps)
        return phi, s, u_fb

    def kernel_params(self):
        c = self.cfg
        p = np.array([c.k2, c.eps, c.switching == "sign", self.rate, self.lead], float)
        v = np.stack([np.broadcast_to(self.c1, (self.n,)), np.broadcast_to(self.k1, (self.n,)),
                      self.gamma])
        return _kernels.IILSMC, p, v
