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

from dataclasses import dataclass

import numpy as np

from .._config import Config, param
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


# ------------------------------------------------------------------ settings record

@dataclass(frozen=True)
class ILBCConfig(Config):
    """The paper's controller (Eqs. (54)-(66), Table 2) and its unstated options (ERRATA C6-C7).

    ``variant = "corrected"`` uses ``+Q1`` in Eq. (58) (ERRATA C1); ``"as_printed"`` the
    printed ``-Q1``. ``lead``: update the stored parameter at ``t_{n-1}`` with ``s2(t_n)``
    (C6). ``dhat``: the adaptive estimate at the start of a trial, ``"carry"`` (the previous
    trial's final value) or ``"reset"`` (0). ``switching``: ``sgn(s2)`` or ``tanh(s2/eps)``.
    """

    k1: float = param(10.0, check="positive", unit="1/(m^2 s)",
                      doc="gain of the barrier term k1 D s1 in z1, Eq. (58), D = psi^2 - ||s1||^2 "
                          "(Table 2: 10)")
    k2: float = param(20.0, check="positive", unit="N s/m | N m s/rad",
                      doc="gain on s2 in u, Eq. (64) (Table 2: 20)")
    k3: float = param(0.5, check="nonneg", unit="N | N m",
                      doc="gain of the switching term k3 sw(s2) in u, Eq. (64) (Table 2: 0.5)")
    Q1: float = param(2.0, check="nonneg", unit="1/s",
                      doc="auxiliary gain Q1 s1 in z1, Eq. (58) (Table 2: 2; ERRATA C1-C2)")
    gamma: float = param(0.2, check="nonneg", unit="N/m | N m/rad",
                         doc="adaptive step, d_hat' = gamma s2, Eq. (66) (Table 2: 0.2)")
    varsigma: float = param(0.5, check="nonneg", unit="N s/m per |Phi|^2",
                            doc="learning step, zeta_k = zeta_{k-1} + varsigma Phi s2^T, Eq. (65) "
                                "(Table 2: 0.5); Phi mixes units: varsigma ||Phi||^2 is a "
                                "velocity gain (ERRATA C6)")
    variant: str = param("corrected", check=None, choices=("corrected", "as_printed"), unit="-",
                         doc="corrected: +Q1 in Eq. (58) (ERRATA C1); as_printed: -Q1")
    lead: bool = param(False, check=None, unit="-",
                       doc="update the stored parameter at t_{n-1} with s2(t_n) (ERRATA C6)")
    dhat: str = param("carry", check=None, choices=("carry", "reset"), unit="-",
                      doc="d_hat at the start of a trial: the previous trial's final value, or 0 "
                          "(ERRATA C7)")
    switching: str = param("tanh", check=None, choices=("tanh", "sign"), unit="-",
                           doc="sw(s2) in Eq. (64): tanh(s2 / eps) or sgn(s2) (ERRATA C7)")
    eps: float = param(1e-3, check="positive", unit="m/s | rad/s",
                       doc="boundary layer of tanh(s2 / eps)")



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
