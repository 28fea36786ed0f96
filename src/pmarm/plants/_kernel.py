"""Compiled rigid-body terms of the analytic plant (numba, scalar loops).

The generalised coordinates of the kernel are ``x = [theta_1, theta_2, q_1, ..., q_N]``: the two
SCARA joint angles and the exponential arc coordinates ``q_i = (theta_x, theta_y, L)`` of every
section (see :mod:`pmarm.kinematics.pcc`). The plant maps them to PMA lengths with the constant
matrix ``dq/dl``. The section formulas repeat those of :mod:`pmarm.kinematics.pcc` in scalar
form; ``tests/plants`` checks the two agree.

World frame: ``Y`` up, gravity along ``-Y`` (Sec. 5). The SCARA joints turn about ``Y``; its links
lie in the horizontal ``XZ`` plane; the arm hangs from the flange with its base ``z`` along
``-Y``.

Bodies (index order): SCARA link 1, SCARA link 2, then per section ``i`` a point mass at the
mid-slice ``kappa = 1/2`` (the PMAs and fittings) and a rigid body fixed to its top plate (plate
plus connector, COM offset along the plate normal).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SERIES_BELOW = 0.1


@njit(cache=True, inline="always")
def _even(t2):
    t = math.sqrt(t2)
    if t < _SERIES_BELOW:
        f1 = 1.0 + t2 * (-1 / 6 + t2 * (1 / 120 + t2 * (-1 / 5040 + t2 * (1 / 362880))))
        f2 = 0.5 + t2 * (-1 / 24 + t2 * (1 / 720 + t2 * (-1 / 40320 + t2 * (1 / 3628800))))
        f3 = 1 / 6 + t2 * (-1 / 120 + t2 * (1 / 5040 + t2 * (-1 / 362880 + t2 / 39916800)))
        g1 = -1 / 3 + t2 * (1 / 30 + t2 * (-1 / 840 + t2 * (1 / 45360 - t2 / 3991680)))
        g2 = -1 / 12 + t2 * (1 / 180 + t2 * (-1 / 6720 + t2 * (1 / 453600 - t2 / 47900160)))
    else:
        s, c = math.sin(t), math.cos(t)
        f1 = s / t
        f2 = (1.0 - c) / t2
        f3 = (1.0 - f1) / t2
        g1 = (c - f1) / t2
        g2 = (f1 - 2.0 * f2) / t2
    return f1, f2, f3, g1, g2


@njit(cache=True)
def _section(tx, ty, L, R, p, J):
    """Local transform (R 3x3, p 3) and Jacobian J (6x3) of one section, written in place."""
    t2 = tx * tx + ty * ty
    f1, f2, f3, g1, g2 = _even(t2)
    R[0, 0] = 1.0 - f2 * tx * tx
    R[0, 1] = -f2 * tx * ty
    R[0, 2] = f1 * tx
    R[1, 0] = -f2 * tx * ty
    R[1, 1] = 1.0 - f2 * ty * ty
    R[1, 2] = f1 * ty
    R[2, 0] = -f1 * tx
    R[2, 1] = -f1 * ty
    R[2, 2] = 1.0 - f2 * t2
    p[0] = L * f2 * tx
    p[1] = L * f2 * ty
    p[2] = L * f1
    J[0, 0] = L * (f2 + g2 * tx * tx)
    J[1, 0] = L * g2 * tx * ty
    J[2, 0] = L * g1 * tx
    J[0, 1] = L * g2 * tx * ty
    J[1, 1] = L * (f2 + g2 * ty * ty)
    J[2, 1] = L * g1 * ty
    J[0, 2] = f2 * tx
    J[1, 2] = f2 * ty
    J[2, 2] = f1
    # omega = J_l(w) dw/dq, w = (-ty, tx, 0); W = [w]x, J_l = I + f2 W + f3 W^2
    # columns of J_l: dw/dtx = e_y -> J_l[:, 1]; dw/dty = -e_x -> -J_l[:, 0]
    # W = [[0, 0, tx], [0, 0, ty], [-tx, -ty, 0]]; W^2 = [[-tx^2, -tx ty, 0], [-tx ty, -ty^2, 0],
    # [0, 0, -t2]]
    J[3, 0] = -f3 * tx * ty
    J[4, 0] = 1.0 - f3 * ty * ty
    J[5, 0] = -f2 * ty
    J[3, 1] = -(1.0 - f3 * tx * tx)
    J[4, 1] = f3 * tx * ty
    J[5, 1] = f2 * tx


@njit(cache=True, inline="always")
def _mat3(A, B, out):
    """``out = A @ B`` for 3x3 arrays (explicit loops: no BLAS call for tiny matrices)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True, inline="always")
def _affine3(p0, A, v, out):
    """``out = p0 + A @ v`` for a 3x3 ``A``."""
    for i in range(3):
        out[i] = p0[i] + A[i, 0] * v[0] + A[i, 1] * v[1] + A[i, 2] * v[2]


@njit(cache=True, inline="always")
def _rotate_rows(R, J, r0, scale, out):
    """``out[i, k] = scale * sum_j R[i, j] J[r0 + j, k]`` for a 3x3 ``R`` (no slicing copies)."""
    for i in range(3):
        for k in range(J.shape[1]):
            acc = 0.0
            for j in range(3):
                acc += R[i, j] * J[r0 + j, k]
            out[i, k] = scale * acc


@njit(cache=True)
def bodies(x, d, conn, com, a1, a2):
    """Kinematics of every body.

    ``x (2 + 3N,)`` -> ``pos (nb, 3)`` COM positions, ``rot (nb, 3, 3)`` orientations,
    ``Jv (nb, 3, nx)`` and ``Jw (nb, 3, nx)`` world-frame Jacobians w.r.t. ``x``, and
    ``tip (3,)``, ``Jtip (3, nx)``: the top-plate origin of the last section and its Jacobian.
    ``nb = 2 + 2N``. ``conn[i]`` joins section i and i+1; ``com[i]`` is the top body's COM
    offset along the plate normal.
    """
    n = d.shape[0]
    nx = 2 + 3 * n
    nb = 2 + 2 * n
    pos = np.zeros((nb, 3))
    rot = np.zeros((nb, 3, 3))
    Jv = np.zeros((nb, 3, nx))
    Jw = np.zeros((nb, 3, nx))
    c1, s1 = math.cos(x[0]), math.sin(x[0])
    c12, s12 = math.cos(x[0] + x[1]), math.sin(x[0] + x[1])
    # R_y(a) = [[c, 0, s], [0, 1, 0], [-s, 0, c]]; link directions R_y(a) e_x = (c, 0, -s)
    o2 = np.array([a1 * c1, 0.0, -a1 * s1])
    fl = o2 + a2 * np.array([c12, 0.0, -s12])
    for b, (cc, ss) in enumerate(((c1, s1), (c12, s12))):
        rot[b, 0, 0] = cc
        rot[b, 0, 2] = ss
        rot[b, 1, 1] = 1.0
        rot[b, 2, 0] = -ss
        rot[b, 2, 2] = cc
    pos[0] = 0.5 * a1 * np.array([c1, 0.0, -s1])
    pos[1] = o2 + 0.5 * a2 * np.array([c12, 0.0, -s12])
    # flange orientation: R_y(theta12) R_x(+90 deg): arm z -> world -Y
    Rb = np.zeros((3, 3))
    Rb[0, 0] = c12
    Rb[0, 1] = s12
    Rb[1, 2] = -1.0
    Rb[2, 0] = -s12
    Rb[2, 1] = c12
    pb = fl.copy()
    # per-section world quantities
    Rl = np.zeros((3, 3))
    pl = np.zeros(3)
    Jl = np.zeros((6, 3))
    Jm = np.zeros((6, 3))
    Rm = np.zeros((3, 3))
    pm = np.zeros(3)
    tops = np.zeros((n, 3))
    vcol = np.zeros((n, 3, 3))  # world velocity of top origin per unit q_i (columns)
    wcol = np.zeros((n, 3, 3))  # world angular velocity per unit q_i
    for i in range(n):
        tx, ty, L = x[2 + 3 * i], x[3 + 3 * i], x[4 + 3 * i]
        _section(tx, ty, L, Rl, pl, Jl)
        _section(0.5 * tx, 0.5 * ty, 0.5 * L, Rm, pm, Jm)
        Rt = np.empty((3, 3))
        _mat3(Rb, Rl, Rt)
        pt = np.empty(3)
        _affine3(pb, Rb, pl, pt)
        tops[i] = pt
        _rotate_rows(Rb, Jl, 0, 1.0, vcol[i])
        _rotate_rows(Rb, Jl, 3, 1.0, wcol[i])
        # mid-slice point mass: d(p_mid)/dq_i = 0.5 * Jm[:3] (chain rule through kappa q)
        bm = 2 + 2 * i
        _affine3(pb, Rb, pm, pos[bm])
        _mat3(Rb, Rm, rot[bm])
        tmp = np.empty((3, 3))
        _rotate_rows(Rb, Jm, 0, 0.5, tmp)
        Jv[bm, :, 2 + 3 * i: 5 + 3 * i] = tmp
        _rotate_rows(Rb, Jm, 3, 0.5, tmp)
        Jw[bm, :, 2 + 3 * i: 5 + 3 * i] = tmp
        # top body
        bt = 3 + 2 * i
        rot[bt] = Rt
        pos[bt] = pt + com[i] * Rt[:, 2]
        # next base
        Rb = Rt
        pb = pt + conn[i] * Rt[:, 2]
    tip = tops[n - 1].copy()
    Jtip = np.zeros((3, nx))
    # fill Jacobian columns of the sections preceding / owning each body
    for b in range(2, nb):
        sec = (b - 2) // 2
        is_top = (b - 2) % 2 == 1
        last = sec if is_top else sec - 1
        for i in range(last + 1):
            r = pos[b] - tops[i]
            for k in range(3):
                w = wcol[i, :, k]
                v = vcol[i, :, k]
                col = 2 + 3 * i + k
                Jv[b, 0, col] = v[0] + w[1] * r[2] - w[2] * r[1]
                Jv[b, 1, col] = v[1] + w[2] * r[0] - w[0] * r[2]
                Jv[b, 2, col] = v[2] + w[0] * r[1] - w[1] * r[0]
                Jw[b, :, col] = w
    for i in range(n):
        r = tip - tops[i]
        for k in range(3):
            w = wcol[i, :, k]
            v = vcol[i, :, k]
            col = 2 + 3 * i + k
            Jtip[0, col] = v[0] + w[1] * r[2] - w[2] * r[1]
            Jtip[1, col] = v[1] + w[2] * r[0] - w[0] * r[2]
            Jtip[2, col] = v[2] + w[0] * r[1] - w[1] * r[0]
    # SCARA joints: axis Y through the origin (joint 1) and through o2 (joint 2)
    for b in range(nb):
        Jv[b, 0, 0] = pos[b, 2]
        Jv[b, 2, 0] = -pos[b, 0]
        Jw[b, 1, 0] = 1.0
        if b >= 1:
            r2 = pos[b] - o2
            Jv[b, 0, 1] = r2[2]
            Jv[b, 2, 1] = -r2[0]
            Jw[b, 1, 1] = 1.0
    Jtip[0, 0] = tip[2]
    Jtip[2, 0] = -tip[0]
    Jtip[0, 1] = tip[2] - o2[2]
    Jtip[2, 1] = -(tip[0] - o2[0])
    return pos, rot, Jv, Jw, tip, Jtip


@njit(cache=True)
def mass_matrix_x(x, d, conn, com, a1, a2, mass, inertia):
    """``M_x (nx, nx)`` in kernel coordinates: sum of m Jv^T Jv + Jw^T (R I R^T) Jw."""
    pos, rot, Jv, Jw, tip, Jtip = bodies(x, d, conn, com, a1, a2)
    nx = x.shape[0]
    M = np.zeros((nx, nx))
    for b in range(pos.shape[0]):
        Iw = rot[b] @ np.diag(inertia[b]) @ rot[b].T
        M += mass[b] * (Jv[b].T @ Jv[b]) + Jw[b].T @ Iw @ Jw[b]
    return M


@njit(cache=True)
def terms_x(x, xd, d, conn, com, a1, a2, mass, inertia, g):
    """Mass matrix, bias ``h = C(x, xd) xd``, gravity gradient, tip point and its Jacobian.

    ``h`` follows from the Newton-Euler form ``sum_b Jv^T m (dJv xd) + Jw^T (I_w dJw xd +
    w x I_w w)``; ``dJ xd`` is the directional derivative of the Jacobians along ``xd`` by a
    central difference (step 1e-6 / |xd|, error ~1e-12 relative).
    """
    pos, rot, Jv, Jw, tip, Jtip = bodies(x, d, conn, com, a1, a2)
    nx = x.shape[0]
    nb = pos.shape[0]
    M = np.zeros((nx, nx))
    h = np.zeros(nx)
    G = np.zeros(nx)
    speed = 0.0
    for k in range(nx):
        speed = max(speed, abs(xd[k]))
    if speed > 0.0:
        eps = 1e-6 / speed
        _, _, Jvp, Jwp, _, _ = bodies(x + eps * xd, d, conn, com, a1, a2)
        _, _, Jvm, Jwm, _, _ = bodies(x - eps * xd, d, conn, com, a1, a2)
    Iw = np.empty((3, 3))
    av = np.empty(3)
    aw = np.empty(3)
    w = np.empty(3)
    Iww = np.empty(3)
    torque = np.empty(3)
    for b in range(nb):
        m = mass[b]
        R = rot[b]
        In = inertia[b]
        spins = In[0] != 0.0 or In[1] != 0.0 or In[2] != 0.0
        if spins:
            for i in range(3):
                for j in range(3):
                    Iw[i, j] = (R[i, 0] * In[0] * R[j, 0] + R[i, 1] * In[1] * R[j, 1]
                                + R[i, 2] * In[2] * R[j, 2])
        # M += m Jv^T Jv + Jw^T Iw Jw  (symmetric: upper triangle, mirrored)
        for i in range(nx):
            for j in range(i, nx):
                acc = m * (Jv[b, 0, i] * Jv[b, 0, j] + Jv[b, 1, i] * Jv[b, 1, j]
                           + Jv[b, 2, i] * Jv[b, 2, j])
                if spins:
                    for k in range(3):
                        if Jw[b, k, i] != 0.0:
                            acc += Jw[b, k, i] * (Iw[k, 0] * Jw[b, 0, j] + Iw[k, 1] * Jw[b, 1, j]
                                                  + Iw[k, 2] * Jw[b, 2, j])
                M[i, j] += acc
                if i != j:
                    M[j, i] += acc
            G[i] += m * g * Jv[b, 1, i]
        if speed > 0.0:
            for k in range(3):
                a_v = 0.0
                a_w = 0.0
                w_k = 0.0
                for c in range(nx):
                    a_v += (Jvp[b, k, c] - Jvm[b, k, c]) * xd[c]
                    a_w += (Jwp[b, k, c] - Jwm[b, k, c]) * xd[c]
                    w_k += Jw[b, k, c] * xd[c]
                av[k] = a_v / (2.0 * eps)
                aw[k] = a_w / (2.0 * eps)
                w[k] = w_k
            if spins:
                for k in range(3):
                    Iww[k] = Iw[k, 0] * w[0] + Iw[k, 1] * w[1] + Iw[k, 2] * w[2]
                torque[0] = w[1] * Iww[2] - w[2] * Iww[1]
                torque[1] = w[2] * Iww[0] - w[0] * Iww[2]
                torque[2] = w[0] * Iww[1] - w[1] * Iww[0]
                for k in range(3):
                    torque[k] += Iw[k, 0] * aw[0] + Iw[k, 1] * aw[1] + Iw[k, 2] * aw[2]
            for c in range(nx):
                hc = m * (Jv[b, 0, c] * av[0] + Jv[b, 1, c] * av[1] + Jv[b, 2, c] * av[2])
                if spins:
                    hc += Jw[b, 0, c] * torque[0] + Jw[b, 1, c] * torque[1] + Jw[b, 2, c] * torque[2]
                h[c] += hc
    return M, h, G, tip, Jtip


@njit(cache=True)
def potential_x(x, d, conn, com, a1, a2, mass, g):
    """Gravitational potential ``sum_b m_b g y_b`` (J)."""
    pos, _, _, _, _, _ = bodies(x, d, conn, com, a1, a2)
    V = 0.0
    for b in range(pos.shape[0]):
        V += mass[b] * g * pos[b, 1]
    return V


@njit(cache=True)
def accel(t, q, qd, u, P, Tm, d, conn, com, a1, a2, mass, inertia, g, dist, force):
    """Generalised acceleration of the plant in PMA-length coordinates.

    ``q = [theta_1, theta_2, l_1..l_4N]``; ``Tm`` maps them to kernel coordinates (``x = Tm q``).
    ``P = [m_axial, k_pma, l_rest, c_pma, b_scara, J_rotor]``.
    ``dist (5, n)`` rows: offset, slope, amplitude, angular frequency and phase of the lumped
    disturbance ``d(t) = c0 + c1 t + a sin(w t + phi)`` per channel.
    ``force (7,)``: mean, amplitude, angular frequency of ``F_int(t)``, the unit direction ``e``
    along which the tip pushes on the environment (which pushes back with ``-F_int e``), and a
    flag (1 = on). Equation: ``M qdd = u - C qd - G - D qd - d(t) + J_tip^T (-F_int e)``
    (Eqs. (32)-(33)).
    """
    x = Tm @ q
    xd = Tm @ qd
    M, h, G, tip, Jtip = terms_x(x, xd, d, conn, com, a1, a2, mass, inertia, g)
    n = q.shape[0]
    Mq = Tm.T @ M @ Tm
    rhs = u - Tm.T @ (h + G)
    for j in range(2, n):
        Mq[j, j] += P[0]
        rhs[j] -= P[1] * (q[j] - P[2]) + P[3] * qd[j]
    Mq[0, 0] += P[5]
    Mq[1, 1] += P[5]
    rhs[0] -= P[4] * qd[0]
    rhs[1] -= P[4] * qd[1]
    for j in range(n):
        rhs[j] -= dist[0, j] + dist[1, j] * t + dist[2, j] * math.sin(dist[3, j] * t + dist[4, j])
    if force[6] != 0.0:
        f = force[0] + force[1] * math.sin(force[2] * t)
        fe = -f * force[3:6]
        rhs += Tm.T @ (Jtip.T @ fe)
    return np.linalg.solve(Mq, rhs)


@njit(cache=True)
def rk4(t, q, qd, u, dt, n_sub, P, Tm, d, conn, com, a1, a2, mass, inertia, g, dist, force):
    """``n_sub`` classical Runge-Kutta steps of ``dt / n_sub`` with ``u`` held (zero-order hold)."""
    h = dt / n_sub
    q = q.copy()
    qd = qd.copy()
    for _ in range(n_sub):
        k1v = accel(t, q, qd, u, P, Tm, d, conn, com, a1, a2, mass, inertia, g, dist, force)
        q2 = q + 0.5 * h * qd
        v2 = qd + 0.5 * h * k1v
        k2v = accel(t + 0.5 * h, q2, v2, u, P, Tm, d, conn, com, a1, a2, mass, inertia, g,
                    dist, force)
        q3 = q + 0.5 * h * v2
        v3 = qd + 0.5 * h * k2v
        k3v = accel(t + 0.5 * h, q3, v3, u, P, Tm, d, conn, com, a1, a2, mass, inertia, g,
                    dist, force)
        q4 = q + h * v3
        v4 = qd + h * k3v
        k4v = accel(t + h, q4, v4, u, P, Tm, d, conn, com, a1, a2, mass, inertia, g,
                    dist, force)
        q = q + (h / 6.0) * (qd + 2.0 * v2 + 2.0 * v3 + v4)
        qd = qd + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        t += h
    return q, qd
