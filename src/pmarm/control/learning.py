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

Memory arrays: ``zeta`` (samples, 2n+1, n) and ``dhat`` (n,).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels
from .base import Memory, RefSample

__all__ = ["LearningState", "LearningController"]


@dataclass
class LearningState:
    zeta_prev: np.ndarray
    zeta: np.ndarray
    dhat: np.ndarray
    phi_last: np.ndarray
    dt: float


class LearningController:
    """Base class; subclasses implement :meth:`regressor` returning ``(Phi, s, u_fb)``."""

    name = "learning"
    uses_barrier = False

    def __init__(self, n: int, *, rate: float, gamma, lead: bool, dhat: str):
        self.n = int(n)
        self.rate = float(rate)
        self.gamma = np.broadcast_to(np.asarray(gamma, float), (self.n,)).copy()
        self.lead = bool(lead)
        self.dhat_mode = dhat

    def regressor(self, t: float, x1, x2, ref: RefSample):  # pragma: no cover - abstract
        raise NotImplementedError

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
        return LearningState(zeta_prev, zeta_prev.copy(), dhat.copy(), np.zeros(m), float(dt))

    def step(self, k, t, x1, x2, ref: RefSample, st: LearningState):
        phi, s, u_fb = self.regressor(t, x1, x2, ref)
        if self.lead:
            if k > 0:
                st.zeta[k - 1] = st.zeta_prev[k - 1] + self.rate * np.outer(st.phi_last, s)
            zeta = st.zeta_prev[k]
            st.phi_last = phi
        else:
            st.zeta[k] = st.zeta_prev[k] + self.rate * np.outer(phi, s)
            zeta = st.zeta[k]
        # zeta^T Phi, each channel summed pairwise over Phi (the kernels' order, bit for bit)
        u = np.multiply(zeta.T, phi, order="C").sum(axis=1) + st.dhat + u_fb
        st.dhat = st.dhat + st.dt * self.gamma * s
        return u, st

    def kernel_params(self):  # pragma: no cover - abstract
        """``(kind, p, v)`` of :mod:`._kernels` for this law."""
        raise NotImplementedError

    def kernel(self, st: LearningState):
        """Arguments of :func:`._kernels.control_step` bound to this trial's state (the kernel
        updates ``st`` in place, as :meth:`step` would)."""
        kind, p, v = self.kernel_params()
        return (kind, p, v, st.zeta_prev, st.zeta, st.dhat, st.phi_last,
                _kernels.placeholder3(), _kernels.placeholder2())

    def finish(self, memory: Memory, st: LearningState) -> Memory:
        return Memory({"zeta": st.zeta, "dhat": st.dhat}, memory.trials + 1)
