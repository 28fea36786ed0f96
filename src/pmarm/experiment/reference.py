"""Desired trajectories of a scenario on its sample grid (outer loop, Sec. 3.1 and Sec. 5).

The impedance outer loop (Eqs. (47)-(49)) runs on the prescribed interaction force
``F_int(t)`` and gives the Cartesian desired trajectory ``x_r = x_d - x_e``. In ``"joint"`` mode
(the paper's simulation, Eqs. (95)-(96)) the joint-space references are given directly and the
outer loop is only recorded; in ``"cartesian"`` mode inverse kinematics of the tip path
``p_0 + x_r(t) axis`` gives the PMA references.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from ..control.impedance import ImpedanceFilter
from .scenario import Scenario

__all__ = ["Reference", "build_reference"]


@dataclass(frozen=True)
class Reference:
    """Arrays over the sample grid ``t (T,)``: ``xc, xcd, xcdd (T, n)`` desired joint-space
    trajectory and derivatives; Cartesian ``x_d, x_e, x_r, F_int (T,)``; ``x_d_derivs (2, T)``
    the first two derivatives of ``x_d`` (for the online outer loop of contact scenarios);
    ``psi, psid (T,)`` the barrier's time-varying bound and its derivative, from the scenario's
    ``Bound`` (built once here and handed to the trial loop, its guards and its figures), and
    ``barrier`` the scenario's barrier settings it was built from."""

    t: np.ndarray
    xc: np.ndarray
    xcd: np.ndarray
    xcdd: np.ndarray
    x_d: np.ndarray
    x_e: np.ndarray
    x_r: np.ndarray
    F_int: np.ndarray
    x_d_derivs: np.ndarray
    psi: np.ndarray
    psid: np.ndarray
    barrier: object = None


def _command(sc: Scenario, t: np.ndarray) -> np.ndarray:
    """``x_d(t)`` of Eq. (92) and its first two derivatives: (3, T)."""
    r = sc.reference
    w = r.xd_w
    c, s = np.cos(w * t), np.sin(w * t)
    return np.stack([
        r.xd_a0 + r.xd_a1 * c + r.xd_b1 * s,
        w * (-r.xd_a1 * s + r.xd_b1 * c),
        -w * w * (r.xd_a1 * c + r.xd_b1 * s),
    ])


def build_reference(sc: Scenario) -> Reference:
    """Evaluate the scenario's references on ``t_k = k dt, k = 0..n_steps``."""
    t = np.arange(sc.n_steps + 1) * sc.dt
    r = sc.reference
    F = sc.force(t)
    imp = ImpedanceFilter(r.H, r.B, r.K, sc.dt).run(r.F_id - F)  # Eq. (48)
    xd = _command(sc, t)
    x_r = xd - imp.T  # Eq. (49), with derivatives
    off, amp, om = (np.asarray(v, float) for v in (r.offset, r.amplitude, r.omega))
    wt = t[:, None] * om
    xc = off + amp * np.sin(wt)  # Eqs. (95)-(96)
    xcd = amp * om * np.cos(wt)
    xcdd = -amp * om * om * np.sin(wt)
    if r.mode == "cartesian":
        arm = sc.arm_model()
        nb = sc.n_base
        axis = np.asarray(r.axis, float) / np.linalg.norm(r.axis)
        p0 = arm.forward(xc[0, nb:])[:3, 3]
        n_ik = max(int(round(sc.T * r.ik_rate)), 3) + 1
        t_ik = np.linspace(0.0, sc.T, n_ik)
        xr_ik = np.interp(t_ik, t, x_r[0])
        lengths = np.empty((n_ik, arm.n_pma))
        guess = xc[0, nb:]
        for i, x in enumerate(xr_ik):  # continuation: each solve changes the last one least
            guess = arm.inverse(p0 + (x - x_r[0, 0]) * axis, initial=guess)
            lengths[i] = guess
        spline = CubicSpline(t_ik, lengths, axis=0)
        xc[:, nb:], xcd[:, nb:], xcdd[:, nb:] = spline(t), spline(t, 1), spline(t, 2)
    bound = sc.barrier.build()
    return Reference(t, xc, xcd, xcdd, xd[0], imp[:, 0], x_r[0], F, xd[1:], bound(t),
                     bound.derivative(t), sc.barrier)
