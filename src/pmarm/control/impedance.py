"""Position-based impedance outer loop (Sec. 3.1, Eqs. (47)-(49)).

    H (x_d'' - x_r'') + B (x_d' - x_r') + K (x_d - x_r) = F_id - F_int(t)          (47)
    x_e = (F_id - F_int) / (H s^2 + B s + K),     x_r = x_d - x_e                   (48)-(49)

Discretisation (stated): the filter is the state-space system ``z = (x_e, x_e')``,
``z' = A z + b (F_id - F_int)``, discretised *exactly* under a zero-order hold of its input at
the control step (matrix exponential), so it can run online on a measured force as well as
offline on a prescribed one. Initial state ``x_e(0) = x_e'(0) = 0``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

__all__ = ["ImpedanceFilter"]


class ImpedanceFilter:
    """Discrete impedance filter; ``H, B, K > 0`` (inertia, damping, stiffness)."""

    def __init__(self, H: float, B: float, K: float, dt: float):
        for name, v in (("H", H), ("B", B), ("K", K), ("dt", dt)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"impedance {name} must be a finite number > 0, got {v!r}")
        A = np.array([[0.0, 1.0], [-K / H, -B / H]])
        b = np.array([0.0, 1.0 / H])
        aug = np.zeros((3, 3))
        aug[:2, :2] = A
        aug[:2, 2] = b
        E = expm(aug * dt)
        self.Ad, self.bd = E[:2, :2], E[:2, 2]
        self.A, self.b = A, b
        self.state = np.zeros(2)

    def reset(self) -> None:
        self.state = np.zeros(2)

    def step(self, force_error: float) -> np.ndarray:
        """Advance one control step with input ``F_id - F_int`` held; returns ``(x_e, x_e')``
        at the *start* of the step (the value to use now)."""
        out = self.state.copy()
        self.state = self.Ad @ self.state + self.bd * force_error
        return out

    def acceleration(self, state: np.ndarray, force_error: float) -> float:
        """``x_e''`` from the filter equation at ``state = (x_e, x_e')``."""
        return float(self.A[1] @ state + self.b[1] * force_error)

    def run(self, force_error: np.ndarray) -> np.ndarray:
        """Offline: ``force_error (T,) -> (T, 3)`` columns ``x_e, x_e', x_e''``."""
        self.reset()
        out = np.zeros((len(force_error), 3))
        for k, f in enumerate(np.asarray(force_error, float)):
            z = self.step(f)
            out[k, :2] = z
            out[k, 2] = self.acceleration(z, f)
        return out
