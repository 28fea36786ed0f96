"""ILBC with learning between trials: converges at a 1 kHz control rate (docs/learning.md).

The paper's structure -- backstepping on the corrected barrier (ERRATA C1-C3), an adaptive
disturbance estimate (Eq. (66)) and iterative learning of the unknown dynamics -- with the
learning moved *between* trials. Per trial ``k`` at samples ``t_n = n dt``:

    s1 = x_g - x1,  D = psi^2 - s1^T s1,  z1 = x_g' + k1 D s1 + Q1 s1,  s2 = z1 - x2
    u_fb = s1 / D + k2 s2 + k3 tanh(s2 / eps)
    u_k(t_n) = u_ff,k(t_n) + d_hat_k(t_n) + u_fb(t_n)                        (held for dt)
    d_hat_k(t_{n+1}) = d_hat_k(t_n) + dt gamma s2(t_n),   d_hat_k(0) = 0       (Eq. (66))

and after the trial, with a one-sample lead (the loop has relative degree one under the hold):

    u_ff,k+1(t_n) = Q_fL[ u_ff,k(t_n) + L o s2_k(t_{n+1}) ] + Q_fB[ beta u_fb,k(t_{n+1}) ]

``Q_f`` is a zero-phase (forward-backward) Butterworth low-pass of order 2 at ``f`` Hz along
time, per channel; ``u_ff,0 = 0``. In the paper's notation this is
``zeta_{k+1} = zeta_k + Phi_d e_k^T / ||Phi_d||^2`` with ``Phi_d = [x_g''; x_g'; 1]`` and
``e_k`` the bracketed update, so ``zeta^T Phi_d = u_ff`` exactly.

Convergence needs every ``L_j < 2 k2``: the backstepping Lyapunov function makes the map from
feedforward error to ``s2`` output-passive with gain ``k2``. A trial that ends early (a guard
fired) teaches nothing: the memory is kept as it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels
from .base import Memory, RefSample
from .ilbc import backstep, barrier_feedback

__all__ = ["PracticalILBC"]


@dataclass
class _State:
    u_ff: np.ndarray
    s2: np.ndarray
    u_fb: np.ndarray
    dhat: np.ndarray
    dt: float
    steps: int = 0


class PracticalILBC:
    name = "ilbc_practical"
    uses_barrier = True

    def __init__(self, n: int, cfg):
        self.n = int(n)
        self.cfg = cfg
        self.L = np.asarray(cfg.L, float)
        self.gamma = float(cfg.gamma)

    def start(self, memory: Memory, n_samples: int, dt: float) -> _State:
        u_ff = memory.arrays.get("u_ff")
        if u_ff is None:
            u_ff = np.zeros((n_samples, self.n))
        elif u_ff.shape != (n_samples, self.n):
            raise ValueError(f"memory u_ff has shape {u_ff.shape}, this trial needs "
                             f"{(n_samples, self.n)} (same T, dt and channels)")
        return _State(u_ff, np.zeros((n_samples, self.n)), np.zeros((n_samples, self.n)),
                      np.zeros(self.n), float(dt))

    def step(self, k, t, x1, x2, ref: RefSample, st: _State):
        c = self.cfg
        s1, D, _, s2 = backstep(ref, x1, x2, c.k1, c.Q1)
        u_fb = barrier_feedback(s1, D, s2, c.k2, c.k3, "tanh", c.eps)
        u = st.u_ff[k] + st.dhat + u_fb
        st.s2[k] = s2
        st.u_fb[k] = u_fb
        st.dhat = st.dhat + st.dt * self.gamma * s2
        st.steps = k + 1
        return u, st

    def kernel(self, st: _State):
        """Arguments of :func:`._kernels.control_step` bound to this trial's state."""
        c = self.cfg
        p = np.array([c.k1, c.Q1, c.k2, c.k3, c.eps, self.gamma], float)
        ph3 = _kernels.placeholder3()
        return (_kernels.PRACTICAL, p, _kernels.placeholder2(), ph3, ph3, st.dhat, np.zeros(1),
                st.s2, st.u_fb, st.u_ff)

    def kernel_done(self, st: _State, steps: int) -> None:
        st.steps = int(steps)

    @staticmethod
    def _lead(x: np.ndarray) -> np.ndarray:
        """``x(t_{n+1})`` at every sample ``n``; the controller ran at samples ``0..N-1`` of
        ``N + 1``, so the last two samples hold ``x(t_{N-1})``."""
        out = np.empty_like(x)
        out[:-2] = x[1:-1]
        out[-2:] = x[-2]
        return out

    def _lowpass(self, x: np.ndarray, f: float, dt: float) -> np.ndarray:
        from scipy.signal import butter, filtfilt  # imported on first use (0.5 s)

        b, a = butter(2, f, fs=1.0 / dt)
        return filtfilt(b, a, x, axis=0)

    def finish(self, memory: Memory, st: _State) -> Memory:
        n_samples = st.u_ff.shape[0]
        if st.steps < n_samples - 1:  # the trial ended early: learn nothing from it
            return Memory({"u_ff": st.u_ff}, memory.trials + 1)
        lead_s2, lead_fb = self._lead(st.s2), self._lead(st.u_fb)
        c = self.cfg
        u_ff = (self._lowpass(st.u_ff + self.L * lead_s2, c.f_learn, st.dt)
                + self._lowpass(c.beta * lead_fb, c.f_feedback, st.dt))
        return Memory({"u_ff": u_ff}, memory.trials + 1)
