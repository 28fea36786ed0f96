"""Shared machinery of the iterative-learning controllers (Eqs. (64)-(66) and (98)).

Both laws have the form ``u = zeta_k(t)^T Phi(t) + d_hat(t) + u_fb(t)`` with the learning law
``zeta_k(t) = zeta_{k-1}(t) + varsigma Phi(t) s(t)^T`` (Eq. (65)) and the adaptive law
``d_hat' = gamma s`` (Eq. (66)), sampled at the control step ``dt``:

* without ``lead`` (as printed) the update uses the current sample, so ``u`` contains the
  in-trial term ``varsigma ||Phi||^2 s`` (ERRATA C6);
* with ``lead`` the stored parameter at ``t_{n-1}`` is updated with ``s(t_n)`` and ``u`` uses
  the previous trial's ``zeta_{k-1}(t_n)``;
* ``d_hat`` integrates by forward Euler; at the start of a trial it is 0 (``"reset"``) or the
  previous trial's final value (``"carry"``) (ERRATA C7).

One sample of each law is one compiled function (:func:`._kernels.ilbc_step`,
:func:`._kernels.iilsmc_step`, with the learning and adaptive laws in ``_kernels._learn``),
which the Python ``step()`` and the compiled trial loop both call.

Memory arrays: ``zeta`` (samples, 2n+1, n) and ``dhat`` (n,).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._records import Forward
from . import _kernels
from .base import Memory

__all__ = ["LearningState", "LearningController"]


@dataclass
class LearningState:
    """A trial's state: ``law`` the kernel's :class:`._kernels.LearnState` (its arrays are
    updated in place), ``dt`` the control step."""

    law: _kernels.LearnState
    dt: float

    zeta_prev = Forward("law")
    zeta = Forward("law")
    dhat = Forward("law")
    phi_last = Forward("law")


class LearningController:
    """Base class of ``ilbc`` and ``iilsmc``: the memory and the trial's state; subclasses set
    ``gains`` (their kernel's record) and implement ``step()`` and ``kernel()``."""

    name = "learning"
    uses_barrier = False

    def __init__(self, n: int, *, dhat: str):
        self.n = int(n)
        self.dhat_mode = dhat

    def start(self, memory: Memory, n_samples: int, dt: float) -> LearningState:
        m = 2 * self.n + 1
        zeta_prev = memory.arrays.get("zeta")
        if zeta_prev is None:
            zeta_prev = np.zeros((n_samples, m, self.n))  # ERRATA C7: zero initial parameters
        elif zeta_prev.shape != (n_samples, m, self.n):
            raise ValueError(
                f"memory zeta has shape {zeta_prev.shape}, this trial needs {(n_samples, m, self.n)}"
                " (same T, dt and channels as the trials that made it)"
            )
        dhat = memory.arrays.get("dhat")
        if dhat is None or self.dhat_mode == "reset":
            dhat = np.zeros(self.n)
        return LearningState(_kernels.learn_state(zeta_prev, dhat), float(dt))

    def finish(self, memory: Memory, st: LearningState) -> Memory:
        return Memory({"zeta": st.zeta, "dhat": st.dhat}, memory.trials + 1)


def contiguous(x) -> np.ndarray:
    """``x`` as the C-contiguous float vector the kernels take."""
    return np.ascontiguousarray(x, float)
