"""ILBC with learning between trials: converges at a 1 kHz control rate (docs/learning.md).

The paper's structure -- backstepping on the corrected barrier (ERRATA C1-C3), an adaptive
disturbance estimate (Eq. (66)) and iterative learning of the unknown dynamics -- with the
learning moved *between* trials. Per trial ``k`` at samples ``t_n = n dt``:

    s1 = x_g - x1,  D = psi^2 - s1^T s1,  z1 = x_g' + k1 D s1 + Q1 s1,  s2 = z1 - x2
    u_fb = s1 / D + k2 s2 + k3 tanh(s2 / eps)
    u_k(t_n) = u_ff,k(t_n) + d_hat_k(t_n) + u_fb(t_n)                        (held for dt)
    d_hat_k(t_{n+1}) = d_hat_k(t_n) + dt gamma s2(t_n),   d_hat_k(0) = 0       (Eq. (66))

and after the trial, with a one-sample lead (the loop has relative degree one under the hold):

    u_ff,k+1(t_n) = Q_fL[ u_ff,k(t_n) + L o s2_k(t_{n+1}) ]
                    + Q_fB[ beta u_fb,k(t_{n+1}) + k_axial E s1_k(t_{n+1}) ]

``Q_f`` is a zero-phase (forward-backward) Butterworth low-pass of order 2 at ``f`` Hz along
time, per channel; ``u_ff,0 = 0``. ``E`` maps the PMA errors of each section to their mean (the
section's elongation) on each of its four PMAs and the SCARA errors to 0: in PMA-length
coordinates the elongation mode's static stiffness is the PMAs' own axial stiffness ``k``,
whatever the load, so ``k_axial ~ k`` learns it in about one trial (docs/learning.md). In the
paper's notation this is ``zeta_{k+1} = zeta_k + Phi_d e_k^T / ||Phi_d||^2`` with
``Phi_d = [x_g''; x_g'; 1]`` and ``e_k`` the bracketed update, so ``zeta^T Phi_d = u_ff``
exactly.

Convergence needs every ``L_j < 2 k2``: the backstepping Lyapunov function makes the map from
feedforward error to ``s2`` output-passive with gain ``k2``; and ``k_axial < 2 k``. A trial that
ends early (a guard fired) teaches nothing: the memory is kept as it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels
from .base import Memory, RefSample
from .ilbc import backstep, barrier_feedback

__all__ = ["PracticalILBC", "elongation"]


def elongation(s1: np.ndarray) -> np.ndarray:
    """``E s1``: each section's mean PMA error on its four PMAs, 0 on the SCARA joints.

    ``s1 (..., 2 + 4N) -> (..., 2 + 4N)``.
    """
    s1 = np.asarray(s1, float)
    out = np.zeros_like(s1)
    pma = s1[..., 2:]
    mean = pma.reshape(pma.shape[:-1] + (-1, 4)).mean(axis=-1)
    out[..., 2:] = np.repeat(mean, 4, axis=-1)
    return out


@dataclass
class _State:
    u_ff: np.ndarray
    rec: np.ndarray  # (3, samples, n): s1, s2, u_fb at every sample
    dhat: np.ndarray
    dt: float
    steps: int = 0

    @property
    def s1(self) -> np.ndarray:
        return self.rec[0]

    @property
    def s2(self) -> np.ndarray:
        return self.rec[1]

    @property
    def u_fb(self) -> np.ndarray:
        return self.rec[2]


class PracticalILBC:
    name = "ilbc_practical"
    uses_barrier = True

    def __init__(self, n: int, cfg):
        self.n = int(n)
        if self.n < 6 or (self.n - 2) % 4:
            raise ValueError(f"n must be 2 SCARA joints + 4 PMAs per section (6, 10, 14, ...), "
                             f"got {n!r}")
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
        return _State(u_ff, np.zeros((3, n_samples, self.n)), np.zeros(self.n), float(dt))

    def step(self, k, t, x1, x2, ref: RefSample, st: _State):
        c = self.cfg
        s1, D, _, s2 = backstep(ref, x1, x2, c.k1, c.Q1)
        u_fb = barrier_feedback(s1, D, s2, c.k2, c.k3, "tanh", c.eps)
        u = st.u_ff[k] + st.dhat + u_fb
        st.s1[k] = s1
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
                st.rec, st.u_ff)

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
        s1, s2, u_fb = (self._lead(r) for r in st.rec)
        c = self.cfg
        u_ff = (self._lowpass(st.u_ff + self.L * s2, c.f_learn, st.dt)
                + self._lowpass(c.beta * u_fb + c.k_axial * elongation(s1), c.f_feedback, st.dt))
        return Memory({"u_ff": u_ff}, memory.trials + 1)
