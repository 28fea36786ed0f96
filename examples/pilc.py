"""A controller of your own: a P-type iterative learning controller with PD feedback.

The classic form (Arimoto et al. 1984, with the current-trial feedback and the zero-phase
Q-filter of Bristow, Tharayil & Alleyne, IEEE Control Syst. Mag. 26 (2006) 96-114):

    u_k(t)       = u_ff,k(t) + Kp e_k(t) + Kd e_k'(t),        e = x_g - x1
    u_ff,k+1(t)  = Q[ u_ff,k(t) + gain (Kp e_k + Kd e_k')(t + dt) ]

with ``Q`` a zero-phase Butterworth low-pass at ``cutoff`` Hz. Settings come from the
scenario's ``[controllers."pilc:PTypeILC"]`` table (examples/pilc.toml). Run it beside the
package's controllers:

    PYTHONPATH=examples pmarm run --scenario examples/pilc.toml \\
        --controllers pilc:PTypeILC ilbc_practical
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, filtfilt

from pmarm.control.base import Memory


class PTypeILC:
    name = "pilc:PTypeILC"
    uses_barrier = False  # a law defined everywhere: the trial loop does not stop it at psi

    def __init__(self, scenario, *, kp_pma=300.0, kd_pma=5.0, kp_base=200.0, kd_base=20.0,
                 gain=0.2, cutoff=2.0):
        nb = scenario.n_base
        self.kp = np.r_[np.full(nb, kp_base), np.full(scenario.n - nb, kp_pma)]
        self.kd = np.r_[np.full(nb, kd_base), np.full(scenario.n - nb, kd_pma)]
        self.gain = float(gain)
        self.cutoff = float(cutoff)
        if not 0 < self.cutoff < 0.5 / scenario.dt:
            raise ValueError(f"cutoff must be in (0, {0.5 / scenario.dt:g}) Hz, got {cutoff!r}")

    def start(self, memory: Memory, n_samples: int, dt: float):
        u_ff = memory.arrays.get("u_ff")
        if u_ff is None or u_ff.shape != (n_samples, self.kp.size):
            u_ff = np.zeros((n_samples, self.kp.size))
        return {"u_ff": u_ff, "fb": np.zeros_like(u_ff), "dt": dt, "steps": 0}

    def step(self, k, t, x1, x2, ref, st):
        fb = self.kp * (ref.xg - x1) + self.kd * (ref.xgd - x2)
        st["fb"][k] = fb
        st["steps"] = k + 1
        return st["u_ff"][k] + fb, st

    def finish(self, memory: Memory, st) -> Memory:
        fb = st["fb"]
        lead = np.zeros_like(fb)
        m = st["steps"]
        lead[: m - 1] = fb[1:m]  # the error one step later: the hold's relative degree
        b, a = butter(2, self.cutoff * 2 * st["dt"])
        u_ff = filtfilt(b, a, st["u_ff"] + self.gain * lead, axis=0)
        return Memory({"u_ff": u_ff}, memory.trials + 1)
