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

Signals are section means, low-passed (zero phase) before the fit. A section's first-trial
slope is used only when its low-passed mean length varied by at least ``excitation`` (standard
deviation, m) in that trial; its pair estimate only when the RMS of the mean-length changes
over all pairs so far is at least ``excitation``. Estimates are clipped to ``bounds``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["section_mean", "lowpass", "trial_slope", "pair_sums", "StiffnessFit", "FIT_KEYS"]


def section_mean(x: np.ndarray, n_base: int = 2) -> np.ndarray:
    """Mean of each section's four PMA channels: ``(..., n_base + 4N) -> (..., N)``."""
    x = np.asarray(x, float)
    pma = x[..., n_base:]
    return pma.reshape(pma.shape[:-1] + (-1, 4)).mean(axis=-1)


def lowpass(x: np.ndarray, f: float, dt: float) -> np.ndarray:
    """Zero-phase (forward-backward) 2nd-order Butterworth low-pass at ``f`` Hz along axis 0.

    The ends are padded by even (mirror) reflection over one period of the cut-off,
    ``1 / (f dt)`` samples (at most the record's length less one). scipy's default, an odd
    reflection of 9 samples, is too short for a 1 Hz filter at 1 kHz: the transient it left at
    the end of the trial halved the rate at which the learned feedforward converged there
    (paper scenario, 20 trials: 30x against 61x); an odd reflection anchors the edge on the
    last sample, which carries its measurement noise into the memory (with 0.1 mm of noise:
    8.6x against 25x).
    """
    from scipy.signal import butter, filtfilt  # imported on first use (0.5 s)

    b, a = butter(2, f, fs=1.0 / dt)
    n = x.shape[0]
    return filtfilt(b, a, x, axis=0, padtype="even",
                    padlen=int(min(n - 1, max(round(1.0 / (f * dt)), 9))))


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


#: the names of the fit's state in a controller's memory
FIT_KEYS = ("k_num", "k_den", "k_count", "k_prev_u", "k_prev_x")


class StiffnessFit:
    """The running fit of each section's elongation stiffness (see the module docstring).

    Its state is a dict of named arrays (kept in a controller's memory under
    :data:`FIT_KEYS`): ``k_num, k_den (N,)``, ``k_count ()`` and the previous complete trial's
    low-passed section means ``k_prev_u, k_prev_x (samples, N)``.
    """

    def __init__(self, bounds: tuple[float, float], excitation: float):
        self.lo, self.hi = float(bounds[0]), float(bounds[1])
        self.excitation = float(excitation)

    def _bounded(self, raw: np.ndarray, ok: np.ndarray, k_now: np.ndarray, source: str
                 ) -> tuple[np.ndarray, str]:
        k = np.clip(raw, self.lo, self.hi)
        if np.any(ok & (k != raw)):
            source += " (clipped to k_bounds)"
        return np.where(ok, k, k_now), source

    def update(self, state: dict, k_now: np.ndarray, u_e: np.ndarray, x_e: np.ndarray, *,
               seeded: bool) -> tuple[np.ndarray, str, dict]:
        """Fold one complete trial's low-passed section means ``u_e, x_e (samples, N)`` into
        the fit ``state``. Returns the estimate to use now -- ``k_now (N,)`` for a section whose
        data do not yet say more --, where it came from (``"pairs"``, ``"trial"`` (the first
        trial's own slope), ``"given"`` (the first trial of a fit ``seeded`` with a given
        value) or ``"kept"`` (too little excitation), marked where ``bounds`` clipped it) and
        the new state."""
        new = {"k_prev_u": u_e, "k_prev_x": x_e}
        prev_u, prev_x = state.get("k_prev_u"), state.get("k_prev_x")
        if prev_u is None or prev_u.shape != u_e.shape:
            if seeded:
                return k_now, "given", new
            slope, ok = trial_slope(u_e, x_e, self.excitation)
            if not ok.any():
                return k_now, "kept", new
            return (*self._bounded(slope, ok, k_now, "trial"), new)
        num, den, count = pair_sums(u_e - prev_u, x_e - prev_x)
        new["k_num"] = state.get("k_num", 0.0) + num
        new["k_den"] = state.get("k_den", 0.0) + den
        new["k_count"] = np.array(int(state.get("k_count", 0)) + count)
        ok = new["k_den"] >= int(new["k_count"]) * self.excitation**2
        if not ok.any():
            return k_now, "kept", new
        raw = new["k_num"] / np.where(ok, new["k_den"], 1.0)
        return (*self._bounded(raw, ok, k_now, "pairs"), new)
