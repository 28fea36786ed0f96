"""Time-varying bound and log-type barrier Lyapunov function (Sec. 3.2.2, Eqs. (54)-(55)).

    psi(t) = (psi_0 - psi_inf) exp(-r t) + psi_inf            (Table 2: exp(-2 t) + 0.01)
    V_1 = 1/2 log(psi^2 / (psi^2 - s_1^T s_1))                 (54), defined for ||s_1|| < psi

ERRATA C2: ``Q_1`` must satisfy ``Q_1 >= sup_t |psi'(t) / psi(t)|``, which for this family is
``r (psi_0 - psi_inf) / psi_0`` (at ``t = 0``; 1.980 for Table 2, whose Q_1 = 2 meets it).
"""

from __future__ import annotations

import numpy as np

__all__ = ["Bound", "blf"]


class Bound:
    """``psi(t) = (psi0 - psi_inf) exp(-rate t) + psi_inf`` and its derivative."""

    def __init__(self, psi0: float, rate: float, psi_inf: float):
        if not (psi0 > 0 and psi_inf > 0 and rate >= 0 and psi0 >= psi_inf):
            raise ValueError(
                f"psi needs psi0 >= psi_inf > 0 and rate >= 0, got psi0={psi0!r}, "
                f"psi_inf={psi_inf!r}, rate={rate!r}"
            )
        self.psi0, self.rate, self.psi_inf = float(psi0), float(rate), float(psi_inf)

    def __call__(self, t):
        return (self.psi0 - self.psi_inf) * np.exp(-self.rate * np.asarray(t, float)) + self.psi_inf

    def derivative(self, t):
        return -self.rate * (self.psi0 - self.psi_inf) * np.exp(-self.rate * np.asarray(t, float))

    def sup_log_rate(self) -> float:
        """``sup_t |psi'/psi|`` (ERRATA C2), attained at t = 0."""
        return self.rate * (self.psi0 - self.psi_inf) / self.psi0


def blf(s1: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """``V_1`` of Eq. (54): ``s1 (..., n), psi (...) -> (...)``; ``inf`` outside the domain.

    Never evaluates the logarithm outside ``||s_1|| < psi``.
    """
    s1 = np.asarray(s1, float)
    psi2 = np.asarray(psi, float) ** 2
    D = psi2 - np.sum(s1 * s1, axis=-1)
    inside = D > 0
    safe = np.where(inside, D, 1.0)
    return np.where(inside, 0.5 * np.log(psi2 / safe), np.inf)
