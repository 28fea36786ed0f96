"""Trajectory reconstruction (Sec. 3.2.1, Eqs. (50)-(53), ERRATA C3).

    x_g(t) = x_c(t) - Gamma_1(t) (x_c(0) - x_1(0)) - Gamma_2(t) (x_c'(0) - x_2(0))      (50)

with ``Gamma_1(0) = 1``, ``Gamma_1'(0) = 0``, ``Gamma_2(0) = 0``, ``Gamma_2'(0) = 1`` so that
``x_g(0) = x_1(0)`` and ``x_g'(0) = x_2(0)`` (then ``s_1(0) = s_2(0) = 0``, Eqs. (75), (78)), and
both vanishing with their first two derivatives at ``t = rho`` (Eq. (51)). With ``tau = t/rho``:

* ``"minimal"`` (default, ERRATA C3): ``Gamma_1 = (1-tau)^3 (1+3 tau)``, ``Gamma_2 = t (1-tau)^3``;
* ``"gentle"``: ``Gamma_1 = 1 - 10 tau^3 + 15 tau^4 - 6 tau^5``, ``Gamma_2 = t (1-tau)^3 (1+3 tau)``
  (half the peak second derivative);
* ``"as_printed"``: Eq. (52) as printed, ``Gamma_1 = (1-tau)^3``, whose ``Gamma_1'(0) = -3/rho``
  breaks ``x_g'(0) = x_2(0)``.
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as P

__all__ = ["VARIANTS", "gammas", "reconstruct"]

VARIANTS = ("minimal", "gentle", "as_printed")

_ONE_MINUS_TAU_CUBED = P.polypow([1.0, -1.0], 3)
_G1 = {
    "minimal": P.polymul(_ONE_MINUS_TAU_CUBED, [1.0, 3.0]),
    "gentle": np.array([1.0, 0.0, 0.0, -10.0, 15.0, -6.0]),
    "as_printed": _ONE_MINUS_TAU_CUBED,
}
# Gamma_2 = t * g(tau) = rho * tau * g(tau)
_G2 = {
    "minimal": P.polymul([0.0, 1.0], _ONE_MINUS_TAU_CUBED),
    "gentle": P.polymul([0.0, 1.0], P.polymul(_ONE_MINUS_TAU_CUBED, [1.0, 3.0])),
    "as_printed": P.polymul([0.0, 1.0], _ONE_MINUS_TAU_CUBED),
}


def gammas(t: np.ndarray, rho: float, variant: str = "minimal") -> np.ndarray:
    """``Gamma_1, Gamma_2`` and their first two time derivatives.

    ``t (T,) -> (2, 3, T)``: ``[i, m]`` is the m-th derivative of ``Gamma_{i+1}``; zero for
    ``t >= rho``.
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    if not rho > 0:
        raise ValueError(f"rho must be > 0, got {rho!r}")
    t = np.asarray(t, float)
    tau = t / rho
    inside = (t >= 0) & (t < rho)
    out = np.zeros((2, 3) + t.shape)
    for i, (coef, scale) in enumerate(((_G1[variant], 1.0), (_G2[variant], rho))):
        c = np.asarray(coef, float)
        for m in range(3):
            out[i, m] = np.where(inside, scale * P.polyval(tau, c) / rho**m, 0.0)
            c = P.polyder(c)
    return out


def reconstruct(t: np.ndarray, xc: np.ndarray, xcd: np.ndarray, xcdd: np.ndarray,
                x1_0: np.ndarray, x2_0: np.ndarray, rho: float, variant: str = "minimal"):
    """Eq. (50) on a time grid.

    ``t (T,), xc, xcd, xcdd (T, n), x1_0, x2_0 (n,) -> (xg, xgd, xgdd)`` each ``(T, n)``, where
    ``xc*`` is the desired trajectory and its derivatives and ``(x1_0, x2_0)`` the measured
    initial state of the trial. ``t[0]`` must be 0.
    """
    t = np.asarray(t, float)
    if t.ndim != 1 or t[0] != 0:
        raise ValueError("t must be a 1-D time grid starting at 0")
    G = gammas(t, rho, variant)
    e0 = xc[0] - np.asarray(x1_0, float)
    e0d = xcd[0] - np.asarray(x2_0, float)
    outs = []
    for m, base in enumerate((xc, xcd, xcdd)):
        outs.append(base - G[0, m][:, None] * e0 - G[1, m][:, None] * e0d)
    return tuple(outs)
