"""Anti-windup of a learned feedforward: keep it inside what the actuators make.

A learner that grows its feedforward past what the actuators can deliver winds up: the error
the limit leaves is learned again and again, the memory grows, and the input stays saturated.
``ilbc_practical`` and the ILC family keep their memory inside an envelope ``[lo, hi]`` per
sample and channel:

* extensor PMAs (``[actuator] kind = "pma"``): ``[F(0 Pa, l), F(p_max, l)]`` at the reference
  length ``l = x_g`` of each PMA (within the model's length range, as the driver takes it),
  nothing on the base joints. ``x_g`` repeats from trial to trial, so the bounds are kept in
  the memory (``u_lo``, ``u_hi``) from every sample a trial's controller ran at (and the one
  after it, which the update's one-sample lead reaches);
* an ideal actuator with ``force_limit``: ``[-limit, limit]``;
* an ideal actuator without a limit: no envelope.

The envelope is the actuators' as the controller is told them (the scenario's PMA model and
force limit), no plant parameter.
"""

from __future__ import annotations

import numpy as np

__all__ = ["pma_range", "learn_bounds", "clip"]


def pma_range(model, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(F at 0 Pa, F at p_max)`` of the PMA ``model`` at ``lengths``, taken within the model's
    length range as the driver takes them: the least and most force each PMA makes there."""
    return model.force_range(np.clip(lengths, *model.length_range))


def learn_bounds(A: dict, xg: np.ndarray, m: int, model, n_base: int) -> None:
    """Add a trial's envelope to the memory ``A`` (its ``u_lo``, ``u_hi``, ``(samples, n)``):
    the PMAs' force range at the reference lengths ``xg (samples, n)`` on the first ``m``
    samples (the controller ran there), and on sample ``m`` that of sample ``m - 1``. Nothing
    without a PMA ``model``."""
    if model is None:
        return
    shape = xg.shape
    lo, hi = A.get("u_lo"), A.get("u_hi")
    if lo is None or hi is None or lo.shape != shape or hi.shape != shape:
        lo, hi = np.full(shape, -np.inf), np.full(shape, np.inf)
    lo, hi = lo.copy(), hi.copy()
    m = min(int(m), shape[0])
    if m > 0:
        lo[:m, n_base:], hi[:m, n_base:] = pma_range(model, xg[:m, n_base:])
        if m < shape[0]:
            lo[m, n_base:], hi[m, n_base:] = lo[m - 1, n_base:], hi[m - 1, n_base:]
    A["u_lo"], A["u_hi"] = lo, hi


def clip(u_ff: np.ndarray, A: dict | None, limit: np.ndarray | None) -> np.ndarray:
    """``u_ff (samples, n)`` inside the ideal actuators' ``limit (n,)`` (``None``: none) and the
    PMAs' envelope the memory ``A`` holds (where it holds one of ``u_ff``'s shape)."""
    out = u_ff if limit is None else np.clip(u_ff, -limit, limit)
    if A is not None:
        lo, hi = A.get("u_lo"), A.get("u_hi")
        if lo is not None and hi is not None and lo.shape == out.shape == hi.shape:
            out = np.clip(out, lo, hi)
    return out
