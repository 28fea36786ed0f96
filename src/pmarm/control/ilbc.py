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

from dataclasses import dataclass

import numpy as np

from .._config import Config, param
from .._records import Forward
from . import _kernels
from .base import RefSample
from .learning import LearningController, LearningState
from .learning import contiguous as _c

__all__ = ["ILBC"]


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
    sQ = Forward("gains", doc="+Q1 (ERRATA C1) or the printed -Q1 in Eq. (58).")
    gamma = Forward("gains", doc="``(n,)``: the adaptive step of Eq. (66).")
    rate = Forward("gains", "varsigma", "the learning step varsigma of Eq. (65).")
    lead = Forward("gains")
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
