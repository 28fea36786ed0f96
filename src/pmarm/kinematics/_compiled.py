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

__all__ = ["forward_batch", "tip_jacobian"]


@njit(cache=True, inline="always")
def _to_top(R, p, Rl, pl, Rn):
    """Along one section: ``p += R pl`` and ``R <- R Rl`` (``Rn`` scratch), the base frame
    ``(R, p)`` becoming the section's top from its local transform ``(Rl, pl)``."""
    for r in range(3):
        p[r] += R[r, 0] * pl[0] + R[r, 1] * pl[1] + R[r, 2] * pl[2]
    for r in range(3):
        for c in range(3):
            Rn[r, c] = R[r, 0] * Rl[0, c] + R[r, 1] * Rl[1, c] + R[r, 2] * Rl[2, c]
    R[:] = Rn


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
            _to_top(R, p, Rl, pl, Rn)
            if i < N - 1:
                for r in range(3):
                    p[r] += conn[i] * R[r, 2]
        out[b, :3, :3] = R
        out[b, :3, 3] = p
        out[b, 3, 3] = 1.0
    return out


@njit(cache=True)
def tip_jacobian(q, conn, T, J):
    """Tip pose and Jacobian of one configuration: ``q (3N,)`` arc coordinates, ``conn (N,)``
    (the last one unused) -> ``T (4, 4)`` and ``J (6, 3N)`` (rows ``v, omega``, world frame),
    written in place: :meth:`pmarm.Arm.jacobian_arc` and the tip of :meth:`pmarm.Arm.forward`
    (the same chain: section ``i``'s top ``base_i @ local_i``, the next base ``conn[i]`` along
    its normal), which ``tests/kinematics`` check it against."""
    N = q.shape[0] // 3
    R = np.eye(3)
    p = np.zeros(3)
    Rl = np.empty((3, 3))
    pl = np.empty(3)
    Jl = np.empty((6, 3))
    Rn = np.empty((3, 3))
    tops = np.empty((N, 3))
    lin = np.empty((N, 3, 3))
    ang = np.empty((N, 3, 3))
    for i in range(N):
        _section(q[3 * i], q[3 * i + 1], q[3 * i + 2], Rl, pl, Jl)
        for r in range(3):  # the section's columns in the world frame, at its base's rotation
            for k in range(3):
                lin[i, r, k] = R[r, 0] * Jl[0, k] + R[r, 1] * Jl[1, k] + R[r, 2] * Jl[2, k]
                ang[i, r, k] = R[r, 0] * Jl[3, k] + R[r, 1] * Jl[4, k] + R[r, 2] * Jl[5, k]
        _to_top(R, p, Rl, pl, Rn)
        tops[i] = p
        if i < N - 1:
            for r in range(3):
                p[r] += conn[i] * R[r, 2]
    T[:] = 0.0
    T[:3, :3] = R
    T[:3, 3] = tops[N - 1]
    T[3, 3] = 1.0
    for i in range(N):
        a0, a1, a2 = tops[N - 1, 0] - tops[i, 0], tops[N - 1, 1] - tops[i, 1], tops[N - 1, 2] - tops[i, 2]
        for k in range(3):
            w0, w1, w2 = ang[i, 0, k], ang[i, 1, k], ang[i, 2, k]
            J[0, 3 * i + k] = lin[i, 0, k] + w1 * a2 - w2 * a1
            J[1, 3 * i + k] = lin[i, 1, k] + w2 * a0 - w0 * a2
            J[2, 3 * i + k] = lin[i, 2, k] + w0 * a1 - w1 * a0
            J[3, 3 * i + k] = w0
            J[4, 3 * i + k] = w1
            J[5, 3 * i + k] = w2


def forward_batch(arm, lengths) -> np.ndarray:
    """Tip poses of ``arm`` for PMA lengths ``(..., 4N) -> (..., 4, 4)``, compiled and parallel;
    equal to ``arm.forward(lengths)`` to round-off (lengths are not checked against limits)."""
    lengths = arm.check_lengths(lengths, name="lengths")
    arc = arm.arc(lengths)  # (..., N, 3)
    shape = arc.shape[:-2]
    flat = np.ascontiguousarray(arc.reshape((-1,) + arc.shape[-2:]), dtype=float)
    conn = np.asarray(list(arm.connectors) + [0.0], float)
    return _forward(flat, conn).reshape(shape + (4, 4))
