"""Baseline: impedance iterative-learning sliding-mode control, IILSMC (Eq. (98)).

    e1 = x_g - x1,  e2 = x_g' - x2,  s = c1 e1 + e2
    x_a = c1 e1 + x_g',  I = [x_a'; x_a; 1]  with x_a' = c1 e2 + x_g''
    u = xi^T I + d_hat + k1 s + k2 sw(s)
    xi_k = xi_{k-1} + q I s^T,   d_hat' = gamma s      (ERRATA C8: the printed law omits gamma)

One sample of the law is :func:`._kernels.iilsmc_step`, which :meth:`IILSMC.step` and the
compiled trial loop both call.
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

__all__ = ["IILSMC"]


# ------------------------------------------------------------------ settings record

@dataclass(frozen=True)
class IILSMCConfig(Config):
    """Baseline IILSMC (Eq. (98)). The printed gain vectors have 9 or 8 entries for 10 channels
    (ERRATA C8): padded by repeating the PMA value; the adaptive law uses the printed gamma."""

    c1: tuple = param((), check="nonneg", auto=True, unit="1/s",
                      doc="slope of the sliding surface s = c1 e1 + e2 per channel, Eq. (98); "
                          "empty = 2 per SCARA joint, 3 per PMA")
    q: float = param(1.0, check="nonneg", unit="N s/m per |I|^2",
                     doc="learning step, xi_k = xi_{k-1} + q I s^T, Eq. (98) (printed: 1)")
    gamma: tuple = param((), check="nonneg", auto=True, unit="N/m | N m/rad",
                         doc="adaptive step per channel, d_hat' = gamma s (the printed law omits "
                             "it, ERRATA C8); empty = 1000 and 200 on SCARA joints 1 and 2, 100 "
                             "per PMA")
    k1: tuple = param((), check="nonneg", auto=True, unit="N s/m | N m s/rad",
                      doc="gain on s in u per channel, Eq. (98); empty = 10 per SCARA joint, 8 "
                          "per PMA")
    k2: float = param(2.0, check="nonneg", unit="N | N m",
                      doc="gain of the switching term k2 sw(s) in u, Eq. (98) (printed: 2)")
    lead: bool = param(False, check=None, unit="-",
                       doc="update the stored parameter at t_{n-1} with s(t_n) (as ilbc.lead)")
    dhat: str = param("carry", check=None, choices=("carry", "reset"), unit="-",
                      doc="d_hat at the start of a trial: the previous trial's final value, or 0")
    switching: str = param("tanh", check=None, choices=("tanh", "sign"), unit="-",
                           doc="sw(s) in Eq. (98): tanh(s / eps) or sgn(s) (printed: sgn)")
    eps: float = param(1e-3, check="positive", unit="m/s | rad/s",
                       doc="boundary layer of tanh(s / eps)")

    #: Eq. (98)'s printed gains, padded (ERRATA C8): per SCARA joint, per PMA
    per_channel = (("c1", (2.0, 2.0), (3.0,) * 4), ("gamma", (1000.0, 200.0), (100.0,) * 4),
                   ("k1", (10.0, 10.0), (8.0,) * 4))



class IILSMC(LearningController):
    c1 = Forward("gains", doc="``(n,)``: the sliding surface's c1 of Eq. (98).")
    k1 = Forward("gains", doc="``(n,)``: the gain on s of Eq. (98).")
    gamma = Forward("gains", doc="``(n,)``: the adaptive step (ERRATA C8).")
    rate = Forward("gains", "q", "the learning step q of Eq. (98).")
    lead = Forward("gains")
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
