"""Numerical inverse kinematics of a whole arm (ERRATA K10).

A tip position (3 equations) or pose (6 equations, of which the PCC chain satisfies at most 5
independently: the pose Jacobian has rank 5) leaves a family of exact solutions. The extra
criterion, stated once here and in :meth:`pmarm.Arm.inverse`:

    minimise  || l(q) - l_ref ||^2   subject to   tip(q) = target,   l_min <= l(q) <= l_max

with ``l_ref`` the ``initial`` lengths (default: the straight mid-range arm) -- the solution that
changes the PMAs least. ``l(q) = E q`` is linear in the arc coordinates ``q``.

Two phases:

1. *Reach* (vectorised over the batch): Gauss-Newton steps of least length change,
   ``dq = S (K S)^+ r`` with ``S = chol(E^T E)^-T``, ``K`` the task Jacobian stacked with the
   rows of the active length limits (weighted to take priority) and ``r`` their residuals; steps
   capped at 0.3 rad / 0.03 m. It converges to the target, or to the closest reachable tip, which
   is what :class:`UnreachableError` reports. Targets that fail from ``initial`` are retried
   from a few deterministic bent starts.
2. *Least change* (per target): scipy's SLSQP on the criterion above from the phase-1 solution
   (the task and its Jacobian on the compiled chain, :func:`._compiled.tip_jacobian`),
   then phase-1 steps again to restore the task to round-off. For a pose the equality rows are
   the 5 independent combinations at the phase-1 solution.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from .._validate import as_float_array, check_finite
from .checks import UnreachableError, check_poses

if TYPE_CHECKING:  # annotations only: Arm calls solve()
    from .arm import Arm

__all__ = ["solve"]

_ROT_SCALE = 0.1  # m per rad: weight of orientation error against position error
_CAP_ANGLE = 0.3  # rad, largest arc-angle change per iteration
_CAP_LENGTH = 0.03  # m, largest arc-length change per iteration


def _residual(arm: Arm, q: np.ndarray, target: np.ndarray, pose: bool):
    """Task residual ``target - tip`` (orientation scaled) and its Jacobian w.r.t. ``q``."""
    n = arm.n_sections
    qs = q.reshape(q.shape[:-1] + (n, 3))
    _, frames = arm._chain(qs)
    return _task(target, frames[..., -1, :, :], arm.jacobian_arc(qs), pose)


def _residual_one(arm: Arm, q: np.ndarray, target: np.ndarray, pose: bool, conn, T, J):
    """:func:`_residual` of one configuration ``q (3N,)`` on the compiled chain
    (:func:`._compiled.tip_jacobian`; ``conn``, ``T (4, 4)``, ``J (6, 3N)`` its arrays): the
    least-change phase evaluates it some 40 times per target."""
    from ._compiled import tip_jacobian

    tip_jacobian(np.ascontiguousarray(q, dtype=float), conn, T, J)
    return _task(target, T, J, pose)


def _task(target, tip, J, pose: bool):
    """The residual and its Jacobian from the tip frame ``tip (..., 4, 4)`` and the tip
    Jacobian ``J (..., 6, 3N)`` (left as it is): the position's, or for a pose the position's
    and the orientation's (a rotation vector, scaled by :data:`_ROT_SCALE`, rows and all)."""
    if not pose:
        return target - tip[..., :3, 3], J[..., :3, :].copy()
    e_pos = target[..., :3, 3] - tip[..., :3, 3]
    rel = target[..., :3, :3] @ np.swapaxes(tip[..., :3, :3], -1, -2)
    e_rot = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec().reshape(e_pos.shape)
    J = J.copy()
    J[..., 3:, :] *= _ROT_SCALE
    return np.concatenate([e_pos, _ROT_SCALE * e_rot], -1), J


def _reach(arm: Arm, target, q0, pose, tol, max_iter):
    """Phase 1 on a flat batch: returns (q, task error norm)."""
    E = arm.lengths_matrix()
    S = np.linalg.inv(np.linalg.cholesky(E.T @ E).T)
    lo, hi = arm.l_min, arm.l_max
    angle = np.ones(3 * arm.n_sections, bool)
    angle[2::3] = False
    q = q0.copy()
    done = np.zeros(q.shape[0], bool)
    for _ in range(max_iter):
        idx = np.flatnonzero(~done)
        if idx.size == 0:
            break
        qa = q[idx]
        e, J = _residual(arm, qa, target[idx], pose)
        err = np.linalg.norm(e, axis=-1)
        lengths = qa @ E.T
        m_lo = np.zeros_like(lengths, bool)
        m_hi = np.zeros_like(lengths, bool)
        for _inner in range(lengths.shape[-1] + 1):
            weight = np.where(m_lo | m_hi, 1e6, 0.0)
            K = np.concatenate([J, E[None] * weight[..., None]], -2)
            r = np.concatenate([e, weight * (np.where(m_lo, lo, hi) - lengths)], -1)
            dq = (S @ np.linalg.pinv(K @ S, rcond=1e-14) @ r[..., None])[..., 0]
            l_new = (qa + dq) @ E.T
            viol = np.where(m_lo | m_hi, 0.0, np.maximum(lo - l_new, l_new - hi))
            worst = np.argmax(viol, axis=-1)
            rows = np.flatnonzero(viol[np.arange(len(idx)), worst] > 1e-14)
            if rows.size == 0:
                break
            w = worst[rows]
            below = l_new[rows, w] < lo[w]
            m_lo[rows[below], w[below]] = True
            m_hi[rows[~below], w[~below]] = True
        size = np.maximum(
            np.abs(dq[:, angle]).max(-1) / _CAP_ANGLE, np.abs(dq[:, ~angle]).max(-1) / _CAP_LENGTH
        )
        step = dq / np.maximum(size, 1.0)[:, None]
        q[idx] = qa + step
        done[idx[(err < tol) | (np.abs(step).max(-1) < 1e-15)]] = True
    e, _ = _residual(arm, q, target, pose)
    return q, np.linalg.norm(e, axis=-1)


def _least_change(arm: Arm, target, q1, q_ref, pose) -> np.ndarray:
    """Phase 2 for one target: SLSQP on the least-change criterion from a feasible ``q1``."""
    E = arm.lengths_matrix()
    W = E.T @ E
    lo, hi = arm.l_min, arm.l_max
    if pose:
        # keep the 5 independent task rows at q1 (ERRATA K10: the pose Jacobian has rank 5)
        _, J1 = _residual(arm, q1, target, True)
        U, _, _ = np.linalg.svd(J1)
        P = U[:, :5]
    else:
        P = np.eye(3)

    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
    conn = np.asarray(list(arm.connectors) + [0.0], float)
    T, Jw = np.empty((4, 4)), np.empty((6, 3 * arm.n_sections))

    def task(x):  # SLSQP asks for the value and the Jacobian at the same point: compute once
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            e, J = _residual_one(arm, x, target, pose, conn, T, Jw)
            cache[key] = (P.T @ e, -(P.T @ J))
        return cache[key]

    res = minimize(
        lambda x: (0.5 * (x - q_ref) @ W @ (x - q_ref), W @ (x - q_ref)),
        q1,
        jac=True,
        method="SLSQP",
        constraints=[
            {"type": "eq", "fun": lambda x: task(x)[0], "jac": lambda x: task(x)[1]},
            {"type": "ineq", "fun": lambda x: E @ x - lo, "jac": lambda x: E},
            {"type": "ineq", "fun": lambda x: hi - E @ x, "jac": lambda x: -E},
        ],
        options={"ftol": 1e-15, "maxiter": 200},
    )
    return res.x


def _starts(arm: Arm, target: np.ndarray, pose: bool) -> list[np.ndarray]:
    """Deterministic bent starting configurations (arc coordinates, flat) for retries."""
    p = target[..., :3, 3] if pose else target
    phi = np.arctan2(p[..., 1], p[..., 0])
    n = arm.n_sections
    starts = []
    for theta, sign in [(0.4, 1.0), (0.8, 1.0), (0.4, -1.0), (1.2, 1.0), (0.8, -1.0)]:
        q = np.zeros(p.shape[:-1] + (n, 3))
        for i, s in enumerate(arm.sections):
            t = theta * (sign if i % 2 else 1.0)
            q[..., i, 0] = t * np.cos(phi)
            q[..., i, 1] = t * np.sin(phi)
            q[..., i, 2] = s.nominal
        starts.append(q.reshape(p.shape[:-1] + (3 * n,)))
    return starts


def solve(arm: Arm, target: object, *, initial: object = None, tol: float = 1e-12,
          max_iter: int = 200) -> np.ndarray:
    """See :meth:`pmarm.Arm.inverse`."""
    tgt = check_finite("target", as_float_array("target", target))
    if tgt.ndim >= 2 and tgt.shape[-2:] == (4, 4):
        pose = True
        tgt = check_poses("target", tgt)
        batch = tgt.shape[:-2]
    elif tgt.ndim >= 1 and tgt.shape[-1] == 3:
        pose = False
        batch = tgt.shape[:-1]
    else:
        raise ValueError(
            f"target must be a tip position of shape (..., 3) or a pose of shape (..., 4, 4) in "
            f"metres, got shape {tgt.shape}"
        )
    if isinstance(tol, bool) or not isinstance(tol, float | int) or not tol > 0:
        raise ValueError(f"tol must be a positive number, got {tol!r}")
    if initial is None:
        l_ref = np.broadcast_to(arm.neutral(), batch + (arm.n_pma,))
    else:
        l_ref = arm.check_lengths(initial, check_limits=True, name="initial")
        try:
            l_ref = np.broadcast_to(l_ref, batch + (arm.n_pma,))
        except ValueError:
            raise ValueError(
                f"initial must broadcast to shape {batch + (arm.n_pma,)}, got {l_ref.shape}"
            ) from None

    if arm.n_sections == 1 and not pose:
        lengths = arm.inverse_section(tgt)
        if np.all((lengths >= arm.l_min) & (lengths <= arm.l_max)):
            return lengths

    n = arm.n_sections
    flat_t = tgt.reshape((-1, 4, 4) if pose else (-1, 3))
    flat_ref = np.ascontiguousarray(l_ref.reshape(-1, arm.n_pma))
    q_ref = arm.arc(flat_ref).reshape(-1, 3 * n)
    thresh = max(tol, 1e-11)

    q, err = _reach(arm, flat_t, q_ref.copy(), pose, tol, max_iter)
    for start in _starts(arm, flat_t, pose):
        bad = np.flatnonzero(err > thresh)
        if bad.size == 0:
            break
        q_b, err_b = _reach(arm, flat_t[bad], start[bad], pose, tol, max_iter)
        better = err_b < err[bad]
        q[bad[better]] = q_b[better]
        err[bad[better]] = err_b[better]
    bad = np.flatnonzero(err > thresh)
    if bad.size:
        k = int(bad[0])
        where = f" (entry {tuple(int(i) for i in np.unravel_index(k, batch))})" if batch else ""
        what = "pose" if pose else "position"
        dist = float(err[k])
        unit = "(m, orientation weighted 0.1 m per rad)" if pose else "m"
        raise UnreachableError(
            f"target {what}{where} is unreachable within the PMA limits: the closest tip found is "
            f"{dist:.4g} {unit} away ({bad.size} of {err.size} targets unreachable)",
            dist,
        )

    E = arm.lengths_matrix()
    W = E.T @ E
    q2 = np.stack([_least_change(arm, flat_t[k], q[k], q_ref[k], pose) for k in range(len(q))])
    q2, err2 = _reach(arm, flat_t, q2, pose, tol, 20)
    l2 = q2 @ E.T
    cost1 = np.einsum("bi,ij,bj->b", q - q_ref, W, q - q_ref)
    cost2 = np.einsum("bi,ij,bj->b", q2 - q_ref, W, q2 - q_ref)
    inside = np.all((l2 >= arm.l_min - 1e-12) & (l2 <= arm.l_max + 1e-12), axis=-1)
    use = (err2 <= thresh) & inside & (cost2 <= cost1 + 1e-15)
    q[use] = q2[use]
    lengths = arm.lengths_from_arc(q.reshape(-1, n, 3))
    # The limits hold to ~1e-14 m; remove that round-off so the bounds hold exactly.
    lengths = np.clip(lengths, arm.l_min, arm.l_max)
    return lengths.reshape(batch + (arm.n_pma,))
