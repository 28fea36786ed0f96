"""Identification from a run's own data: each section's static elongation stiffness.

``ilbc_practical`` needs one number per section that no controller can read off a real arm:
the static stiffness ``k`` of the section's *elongation* (its four PMAs lengthening together) in
PMA-length coordinates, ``E u = k E x + f(t)`` at low frequency, where ``E`` takes each
section's mean and ``f`` collects gravity, the tip force and the disturbance. Gravity and a tip
force of fixed direction do work linear in the elongation, so ``k`` is the PMAs' own axial
stiffness whatever the load (docs/learning.md). It is found from what the controller measured
and commanded, never from the plant's parameters:

* **Between two complete trials** ``a, b`` on the same reference the exogenous ``f(t)`` repeats
  and cancels: ``E(u_b - u_a) = k E(x_b - x_a)`` along the whole trial. The estimate is the
  least-squares slope over every pair so far (sums of ``du dx`` and ``dx^2`` accumulate), so the
  large first changes of the feedforward dominate and a noisy late pair hardly moves it.
* **Before any pair** (after the first trial) a slope of ``E u`` on ``E x`` with an intercept
  over that trial alone: biased by whatever part of ``f(t)`` correlates with the motion (42-140%
  of the true value on the plants of docs/learning.md), it only seeds the first update and is
  replaced by the pair estimate one trial later.

Signals are section means, low-passed (zero phase) before the fit. An estimate is used only
when the section's low-passed mean length moved by at least ``excitation`` (RMS, m); it is
clipped to ``bounds``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["section_mean", "lowpass", "trial_slope", "pair_sums", "StiffnessFit"]


def section_mean(x: np.ndarray, n_base: int = 2) -> np.ndarray:
    """Mean of each section's four PMA channels: ``(..., n_base + 4N) -> (..., N)``."""
    x = np.asarray(x, float)
    pma = x[..., n_base:]
    return pma.reshape(pma.shape[:-1] + (-1, 4)).mean(axis=-1)


def lowpass(x: np.ndarray, f: float, dt: float) -> np.ndarray:
    """Zero-phase (forward-backward) 2nd-order Butterworth low-pass at ``f`` Hz along axis 0."""
    from scipy.signal import butter, filtfilt  # imported on first use (0.5 s)

    b, a = butter(2, f, fs=1.0 / dt)
    return filtfilt(b, a, x, axis=0)


def trial_slope(u_e: np.ndarray, x_e: np.ndarray, excitation: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Per column, the least-squares slope of ``u_e`` on ``x_e`` with an intercept.

    ``u_e, x_e (samples, N) -> slope (N,), ok (N,)``; ``ok`` is False where ``x_e`` varies by
    less than ``excitation`` (standard deviation), and the slope there is 0.
    """
    xc = x_e - x_e.mean(axis=0)
    uc = u_e - u_e.mean(axis=0)
    var = (xc * xc).mean(axis=0)
    ok = var >= excitation**2
    slope = np.where(ok, (uc * xc).mean(axis=0) / np.where(ok, var, 1.0), 0.0)
    return slope, ok


def pair_sums(du: np.ndarray, dx: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """``sum du dx``, ``sum dx^2`` per column and the number of samples, for one trial pair."""
    return (du * dx).sum(axis=0), (dx * dx).sum(axis=0), du.shape[0]


class StiffnessFit:
    """The running fit of each section's elongation stiffness (see the module docstring).

    State lives in named arrays (a controller's memory): ``k_num, k_den (N,)``, ``k_count ()``
    and the previous complete trial's low-passed section means ``k_prev_u, k_prev_x``.
    """

    def __init__(self, bounds: tuple[float, float], excitation: float):
        self.lo, self.hi = float(bounds[0]), float(bounds[1])
        self.excitation = float(excitation)

    def clip(self, k: np.ndarray) -> np.ndarray:
        return np.clip(k, self.lo, self.hi)

    def update(self, arrays: dict, k_now: np.ndarray, u_e: np.ndarray, x_e: np.ndarray, *,
               seeded: bool) -> tuple[np.ndarray, str]:
        """Fold one complete trial's low-passed section means ``u_e, x_e (samples, N)`` into
        the fit held in ``arrays`` (updated in place). Returns the estimate to use now --
        ``k_now (N,)`` for a section whose data do not yet say more -- and where it came from:
        ``"pairs"``, ``"trial"`` (the first trial's own slope), ``"given"`` (the first trial of a
        fit ``seeded`` with a given initial value) or ``"kept"`` (too little excitation)."""
        prev_u, prev_x = arrays.get("k_prev_u"), arrays.get("k_prev_x")
        arrays["k_prev_u"], arrays["k_prev_x"] = u_e, x_e
        if prev_u is None or prev_u.shape != u_e.shape:
            if seeded:
                return k_now, "given"
            slope, ok = trial_slope(u_e, x_e, self.excitation)
            return np.where(ok, self.clip(slope), k_now), "trial" if ok.any() else "kept"
        num, den, count = pair_sums(u_e - prev_u, x_e - prev_x)
        num = arrays.get("k_num", 0.0) + num
        den = arrays.get("k_den", 0.0) + den
        count = int(arrays.get("k_count", 0)) + count
        arrays["k_num"], arrays["k_den"], arrays["k_count"] = num, den, np.array(count)
        ok = den >= count * self.excitation**2
        if not ok.any():
            return k_now, "kept"
        return np.where(ok, self.clip(num / np.where(ok, den, 1.0)), k_now), "pairs"
