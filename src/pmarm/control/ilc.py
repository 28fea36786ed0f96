"""The ILC laws the field compares against, MIMO over every channel, beside one feedback
(docs/ilc.md).

Every law of this module runs the same stabilising feedback, fixed and model-free, with the
learned feedforward ``u_ff,k`` added to it (:func:`._kernels.ilc_step`, one source for the
Python ``step()`` and the compiled loop):

    e = x_g - x1,   u_k(t_n) = u_ff,k(t_n) + kp o e + kd o e' + c o P v_f          (held for dt)

``kp, kd`` per channel (one value for the base joints, one for the PMAs), ``c o P v_f`` the
low-frequency damping of each section's bending directions that ``ilbc_practical`` uses
(:func:`._kernels.bending_damping`; ``c`` follows the arm's geometry by the lever rule, never a
plant parameter). They differ only in the update between trials:

* ``"ilc_pd"`` (:class:`ILCPD`): the model-free PD-type law of MATLAB's Iterative Learning
  Control block (Simulink Control Design), per channel,
  ``u_ff,k+1(t) = Q[u_ff,k(t) + g_p e_k(t+1) + g_d (e_k(t+1) - e_k(t))]``;
* ``"ilc_norm_optimal"`` (:class:`NormOptimalILC`): norm-optimal ILC (Amann, Owens & Rogers
  1996) on a lifted model identified from the run's own trials;
* ``"ilc_gradient"`` (:class:`GradientILC`): model-free gradient ILC (Huo et al.), three
  rollouts per iteration.

``Q`` is a zero-phase (forward-backward) Butterworth low-pass along time, per channel
(:func:`.identify.lowpass`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels
from .base import Memory, RefSample
from .identify import lowpass

__all__ = ["ILCPD", "feedback_gains"]

#: rows of the per-sample record ``_State.rec``
E, ED, U_FB, U, X1 = range(5)


def feedback_gains(scenario, fb) -> np.ndarray:
    """``(3, n)``: ``kp``, ``kd`` and the bending damping ``c`` per channel of the family's
    feedback ``fb`` (a :class:`~pmarm.experiment.scenario.ILCFeedbackConfig`) on the
    scenario's arm (``c = damping_per_lever (R_i / d_i)^1.5`` on the PMAs of section ``i``,
    :func:`pmarm.experiment.scenario.levers`; the arm's geometry, no plant parameter)."""
    from ..experiment.scenario import levers

    nb, n = scenario.n_base, scenario.n
    kp = np.r_[np.full(nb, fb.kp_base), np.full(n - nb, fb.kp_pma)]
    kd = np.r_[np.full(nb, fb.kd_base), np.full(n - nb, fb.kd_pma)]
    c = np.zeros(n)
    for i, lever in enumerate(levers(scenario.arm)):
        c[nb + 4 * i: nb + 4 * i + 4] = fb.damping_per_lever * lever
    return np.vstack([kp, kd, c])


@dataclass
class _State:
    u_ff: np.ndarray
    rec: np.ndarray  # (5, samples, n): e, e', u_fb, u and x1 at every sample
    vf: np.ndarray  # the damping filter
    p: np.ndarray
    dt: float
    steps: int = 0
    ok: bool = True


class _Family:
    """What the laws share: the feedback, the per-step law, the records, the lead."""

    name = "ilc"
    uses_barrier = False
    needs_scenario = True

    def __init__(self, scenario, cfg):
        self.n = scenario.n
        self.n_base = scenario.n_base
        self.cfg = cfg
        self.fb = scenario.ilc_feedback
        self.gains = feedback_gains(scenario, self.fb)

    def start(self, memory: Memory, n_samples: int, dt: float) -> _State:
        u_ff = memory.arrays.get("u_ff")
        if u_ff is None:
            u_ff = np.zeros((n_samples, self.n))
        elif u_ff.shape != (n_samples, self.n):
            raise ValueError(f"memory u_ff has shape {u_ff.shape}, this trial needs "
                             f"{(n_samples, self.n)} (same T, dt and channels)")
        u_ff = self.trial_input(memory, u_ff)
        a = float(1.0 - np.exp(-2.0 * np.pi * self.fb.f_damping * dt))
        p = np.array([float(self.n_base), a])
        return _State(np.ascontiguousarray(u_ff, float), np.zeros((5, n_samples, self.n)),
                      np.zeros(self.n), p, float(dt))

    def trial_input(self, memory: Memory, u_ff: np.ndarray) -> np.ndarray:
        """The feedforward this trial applies (a law with rollouts of other roles changes it)."""
        return u_ff

    def step(self, k, t, x1, x2, ref: RefSample, st: _State):
        u = np.empty(self.n)
        _kernels.ilc_step(k, np.ascontiguousarray(x1, float), np.ascontiguousarray(x2, float),
                          np.ascontiguousarray(ref.xg, float),
                          np.ascontiguousarray(ref.xgd, float), st.p, self.gains, st.vf,
                          st.rec, st.u_ff, u)
        st.steps = k + 1
        return u, st

    def kernel(self, st: _State):
        """Arguments of :func:`._kernels.control_step` bound to this trial's state."""
        ph3 = _kernels.placeholder3()
        return (_kernels.ILC, st.p, self.gains, ph3, ph3, np.zeros(self.n), st.vf, st.rec,
                st.u_ff)

    def kernel_done(self, st: _State, steps: int) -> None:
        st.steps = int(steps)

    def ended(self, st: _State, status: str) -> None:
        st.ok = status == "ok"

    def errors(self, st: _State) -> tuple[np.ndarray, np.ndarray]:
        """``e_k(t_n)`` and ``e_k(t_{n+1})`` at every sample ``n`` (the one-sample lead: the
        loop has relative degree one under the hold). The controller ran at samples
        ``0..steps-1``; beyond the last sample it measured the error holds its last value."""
        m = min(st.steps + 1, st.rec.shape[1])
        e = st.rec[E].copy()
        if m < e.shape[0]:
            e[m:] = e[m - 1]
        lead = np.empty_like(e)
        lead[:-1] = e[1:]
        lead[-1] = e[-1]
        return e, lead

    def gain_vector(self, base: float, pma: float) -> np.ndarray:
        return np.r_[np.full(self.n_base, base), np.full(self.n - self.n_base, pma)]


class ILCPD(_Family):
    """``"ilc_pd"``: the PD-type ILC of MATLAB's Iterative Learning Control block, per channel::

        u_ff,k+1(t_n) = Q[ u_ff,k(t_n) + g_p o e_k(t_{n+1}) + g_d o (e_k(t_{n+1}) - e_k(t_n)) ]

    ``g_p = gain_p kp`` and ``g_d = gain_d kp`` (the learning gains as shares of the feedback's
    stiffness), ``Q`` the zero-phase low-pass at ``cutoff`` Hz."""

    name = "ilc_pd"

    def finish(self, memory: Memory, st: _State) -> Memory:
        c = self.cfg
        e, lead = self.errors(st)
        kp = self.gains[0]
        upd = st.u_ff + c.gain_p * kp * lead + c.gain_d * kp * (lead - e)
        u_ff = lowpass(upd, c.cutoff, st.dt)
        return Memory({"u_ff": u_ff}, memory.trials + 1,
                      {"learning": "learned" if st.ok else "learned (trial ended early)"})
