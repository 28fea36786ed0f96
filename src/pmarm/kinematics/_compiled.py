"""Compiled batched forward kinematics (numba, parallel over configurations).

The same PCC formulas as :mod:`.pcc` (scalar form in :mod:`pmarm.plants._kernel`); the numpy
path of :meth:`pmarm.Arm.forward` is the reference and ``tests/kinematics`` checks the two agree.
"""

from __future__ import annotations  # noqa: I001 (the cache's import comes first)

# first: numba's cache keyed on all of pmarm's compiled code, before numba or any of it
from .. import _numba_cache  # noqa: F401

import numpy as np
from numba import njit, prange

from ._scalar import _section

__all__ = ["forward_batch"]


@njit(cache=True, parallel=True)
def _forward(arc, conn):
    """``arc (B, N, 3)`` exponential arc coordinates, ``conn (N,)`` -> tip poses ``(B, 4, 4)``."""
    B, N = arc.shape[0], arc.shape[1]
    out = np.zeros((B, 4, 4))
    for b in prange(B):
        R = np.eye(3)
        p = np.zeros(3)
        Rl = np.empty((3, 3))
        pl = np.empty(3)
        J = np.empty((6, 3))
        Rn = np.empty((3, 3))
        for i in range(N):
            _section(arc[b, i, 0], arc[b, i, 1], arc[b, i, 2], Rl, pl, J)
            for r in range(3):
                p[r] += R[r, 0] * pl[0] + R[r, 1] * pl[1] + R[r, 2] * pl[2]
            for r in range(3):
                for c in range(3):
                    Rn[r, c] = R[r, 0] * Rl[0, c] + R[r, 1] * Rl[1, c] + R[r, 2] * Rl[2, c]
            R[:] = Rn
            if i < N - 1:
                for r in range(3):
                    p[r] += conn[i] * R[r, 2]
        out[b, :3, :3] = R
        out[b, :3, 3] = p
        out[b, 3, 3] = 1.0
    return out


def forward_batch(arm, lengths) -> np.ndarray:
    """Tip poses of ``arm`` for PMA lengths ``(..., 4N) -> (..., 4, 4)``, compiled and parallel;
    equal to ``arm.forward(lengths)`` to round-off (lengths are not checked against limits)."""
    lengths = arm.check_lengths(lengths, name="lengths")
    arc = arm.arc(lengths)  # (..., N, 3)
    shape = arc.shape[:-2]
    flat = np.ascontiguousarray(arc.reshape((-1,) + arc.shape[-2:]), dtype=float)
    conn = np.asarray(list(arm.connectors) + [0.0], float)
    return _forward(flat, conn).reshape(shape + (4, 4))
