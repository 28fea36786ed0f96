"""Compiled rigid-body terms of the analytic plant (numba, scalar loops).

The generalised coordinates of the kernel are ``x = [theta_1, theta_2, q_1, ..., q_N]``: the two
SCARA joint angles and the exponential arc coordinates ``q_i = (theta_x, theta_y, L)`` of every
section (see :mod:`pmarm.kinematics.pcc`). The plant maps them to PMA lengths with the constant
matrix ``dq/dl``. The section formulas are those of :mod:`pmarm.kinematics._scalar` (the
scalar form of :mod:`pmarm.kinematics.pcc`); ``tests/plants`` checks the plant against the
kinematics and its own energy and Christoffel identities.

Evaluation uses preallocated :data:`Work` arrays (no allocation per step) and the velocity
products of the Newton-Euler bias are propagated along the chain (:func:`chain_into`) with the
closed-form section term of :func:`pmarm.kinematics._scalar._section_bias`.

World frame: ``Y`` up, gravity along ``-Y`` (Sec. 5). The SCARA joints turn about ``Y``; its links
lie in the horizontal ``XZ`` plane; the arm hangs from the flange with its base ``z`` along
``-Y``.

Bodies (index order): SCARA link 1, SCARA link 2, then per section ``i`` a point mass at the
mid-slice ``kappa = 1/2`` (the PMAs and fittings) and a rigid body fixed to its top plate (plate
plus connector, COM offset along the plate normal).
"""

from __future__ import annotations  # noqa: I001 (the cache's import comes first)

# first: numba's cache keyed on all of pmarm's compiled code, before numba or any of it
from .. import _numba_cache  # noqa: F401

import math
from collections import namedtuple

import numpy as np
from numba import njit

from ..kinematics._scalar import _section, _section_bias


@njit(cache=True, inline="always")
def _mat3(A, B, out):
    """``out = A @ B`` for 3x3 arrays (explicit loops: no BLAS call for tiny matrices)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True, inline="always")
def _rotate_rows(R, J, r0, scale, out):
    """``out[i, k] = scale * sum_j R[i, j] J[r0 + j, k]`` for a 3x3 ``R`` (no slicing copies)."""
    for i in range(3):
        for k in range(J.shape[1]):
            acc = 0.0
            for j in range(3):
                acc += R[i, j] * J[r0 + j, k]
            out[i, k] = scale * acc


# ---------------------------------------------------------------- small vector algebra (tuples)
@njit(cache=True, inline="always")
def _cr(a, b):
    """``a x b`` for 3-vectors (tuples or arrays) -> tuple."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def _mv(R, v):
    """``R @ v`` for a 3x3 array and a 3-vector -> tuple."""
    return (R[0, 0] * v[0] + R[0, 1] * v[1] + R[0, 2] * v[2],
            R[1, 0] * v[0] + R[1, 1] * v[1] + R[1, 2] * v[2],
            R[2, 0] * v[0] + R[2, 1] * v[1] + R[2, 2] * v[2])


@njit(cache=True, inline="always")
def _jv(J, r0, v):
    """``J[r0:r0 + 3] @ v`` for a (6, 3) section Jacobian -> tuple."""
    return (J[r0, 0] * v[0] + J[r0, 1] * v[1] + J[r0, 2] * v[2],
            J[r0 + 1, 0] * v[0] + J[r0 + 1, 1] * v[1] + J[r0 + 1, 2] * v[2],
            J[r0 + 2, 0] * v[0] + J[r0 + 2, 1] * v[1] + J[r0 + 2, 2] * v[2])


@njit(cache=True, inline="always")
def _add(a, b, s=1.0):
    """``a + s b`` -> tuple."""
    return (a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2])


@njit(cache=True, inline="always")
def _carry(a, al, w, r):
    """Velocity-product acceleration of a point ``r`` away on a frame with origin acceleration
    ``a``, angular acceleration ``al`` and angular velocity ``w``: ``a + al x r + w x (w x r)``."""
    return _add(_add(a, _cr(al, r)), _cr(w, _cr(w, r)))


@njit(cache=True, inline="always")
def _put(out, v):
    out[0] = v[0]
    out[1] = v[1]
    out[2] = v[2]


#: Preallocated arrays of one plant evaluation (:func:`make_work`); no allocation per step.
#: ``z (4N,)`` is the one field that carries over from a step to the next: the dry-friction state
#: of every PMA (:func:`friction_update`), zero at the start of a trial; ``qn (4N,)`` holds the
#: PMA lengths at the start of the current RK4 step, from which each stage's friction moves.
Work = namedtuple("Work", "pos rot Jv Jw av aw w tops vcol wcol tip Jtip Jl Jm Rl Rm Rf pl pm beta "
                          "x xd M h G fx MT Mq rhs z qn")


@njit(cache=True)
def make_work(n_sec, n_q):
    """Work arrays for an arm of ``n_sec`` sections and ``n_q`` plant coordinates."""
    nx = 2 + 3 * n_sec
    nb = 2 + 2 * n_sec
    return Work(np.zeros((nb, 3)), np.zeros((nb, 3, 3)), np.zeros((nb, 3, nx)),
                np.zeros((nb, 3, nx)), np.zeros((nb, 3)), np.zeros((nb, 3)), np.zeros((nb, 3)),
                np.zeros((n_sec, 3)), np.zeros((n_sec, 3, 3)), np.zeros((n_sec, 3, 3)),
                np.zeros(3), np.zeros((3, nx)), np.zeros((6, 3)), np.zeros((6, 3)),
                np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3), np.zeros(3),
                np.zeros(6), np.zeros(nx), np.zeros(nx), np.zeros((nx, nx)), np.zeros(nx),
                np.zeros(nx), np.zeros(nx), np.zeros((nx, n_q)), np.zeros((n_q, n_q)),
                np.zeros(n_q), np.zeros(4 * n_sec), np.zeros(4 * n_sec))


@njit(cache=True)
def chain_into(x, xd, n, conn, com, a1, a2, work):
    """Kinematics and velocity-product accelerations of every body, written into ``work``.

    ``x, xd (2 + 3N,)`` -> ``pos (nb, 3)`` COM positions, ``rot (nb, 3, 3)`` orientations,
    ``Jv, Jw (nb, 3, nx)`` world-frame Jacobians w.r.t. ``x``, ``av, aw (nb, 3)`` the linear and
    angular accelerations at ``x'' = 0`` (``Jv' xd``, ``Jw' xd``), ``w (nb, 3)`` angular
    velocities, and ``tip (3,)``, ``Jtip (3, nx)``: the top-plate origin of the last section.
    ``nb = 2 + 2N``; ``conn[i]`` joins section i and i+1; ``com[i]`` is the top body's COM
    offset along the plate normal.

    The accelerations follow the chain outwards: a frame with angular velocity ``w``, angular
    acceleration ``al`` and origin acceleration ``a`` carries a section whose top sits at
    ``r = R p_l(q)``; with ``v_rel = R J_v q'`` and ``w_rel = R J_w q'``,
    ``a_top = a + al x r + w x (w x r) + 2 w x v_rel + R J_v' q'`` and
    ``al_top = al + w x w_rel + R J_w' q'``.
    """
    nb = 2 + 2 * n
    pos, rot, Jv, Jw, av, aw, w = work.pos, work.rot, work.Jv, work.Jw, work.av, work.aw, work.w
    tops, vcol, wcol, Jtip = work.tops, work.vcol, work.wcol, work.Jtip
    Jl, Jm, Rl, Rm, pl, pm = work.Jl, work.Jm, work.Rl, work.Rm, work.pl, work.pm
    beta = work.beta
    Jv[:] = 0.0
    Jw[:] = 0.0
    aw[0] = 0.0
    aw[1] = 0.0
    rot[0] = 0.0
    rot[1] = 0.0
    w[0] = 0.0
    w[1] = 0.0
    Jtip[:] = 0.0
    c1, s1 = math.cos(x[0]), math.sin(x[0])
    c12, s12 = math.cos(x[0] + x[1]), math.sin(x[0] + x[1])
    w1, w12 = xd[0], xd[0] + xd[1]
    # R_y(a) = [[c, 0, s], [0, 1, 0], [-s, 0, c]]; link directions R_y(a) e_x = (c, 0, -s)
    o2 = (a1 * c1, 0.0, -a1 * s1)
    e2 = (c12, 0.0, -s12)
    fl = _add(o2, e2, a2)
    for b in range(2):
        cc, ss = (c1, s1) if b == 0 else (c12, s12)
        rot[b, 0, 0] = cc
        rot[b, 0, 2] = ss
        rot[b, 1, 1] = 1.0
        rot[b, 2, 0] = -ss
        rot[b, 2, 2] = cc
    _put(pos[0], (0.5 * o2[0], 0.0, 0.5 * o2[2]))
    _put(pos[1], _add(o2, e2, 0.5 * a2))
    # about the vertical axes: w x (w x r) = -w^2 r_horizontal (r_y = 0 here)
    _put(av[0], (-w1 * w1 * pos[0, 0], 0.0, -w1 * w1 * pos[0, 2]))
    _put(av[1], _add((-w1 * w1 * o2[0], 0.0, -w1 * w1 * o2[2]), e2, -w12 * w12 * 0.5 * a2))
    w[0, 1] = w1
    w[1, 1] = w12
    # flange frame: R_y(theta12) R_x(+90 deg): arm z -> world -Y
    Rb = work.Rf
    Rb[:] = 0.0
    Rb[0, 0] = c12
    Rb[0, 1] = s12
    Rb[1, 2] = -1.0
    Rb[2, 0] = -s12
    Rb[2, 1] = c12
    pb = fl
    ab = _add((-w1 * w1 * o2[0], 0.0, -w1 * w1 * o2[2]), e2, -w12 * w12 * a2)
    wb = (0.0, w12, 0.0)
    alb = (0.0, 0.0, 0.0)
    for i in range(n):
        tx, ty, L = x[2 + 3 * i], x[3 + 3 * i], x[4 + 3 * i]
        vs = (xd[2 + 3 * i], xd[3 + 3 * i], xd[4 + 3 * i])
        vh = (0.5 * vs[0], 0.5 * vs[1], 0.5 * vs[2])
        _section(tx, ty, L, Rl, pl, Jl)
        _section(0.5 * tx, 0.5 * ty, 0.5 * L, Rm, pm, Jm)
        bm = 2 + 2 * i
        bt = 3 + 2 * i
        Rt = rot[bt]
        _mat3(Rb, Rl, Rt)
        _mat3(Rb, Rm, rot[bm])
        pt = _add(pb, _mv(Rb, pl))
        _put(tops[i], pt)
        _rotate_rows(Rb, Jl, 0, 1.0, vcol[i])
        _rotate_rows(Rb, Jl, 3, 1.0, wcol[i])
        # mid-slice point mass: p_mid(q) = p(q / 2), so d(p_mid)/dq_i = 0.5 Jm[:3] and its
        # velocity-product term is d/dt(0.5 J(q/2) q') = (dJ(q/2)[q'/2]) q'/2
        rm = _mv(Rb, pm)
        _put(pos[bm], _add(pb, rm))
        for r in range(3):
            for k in range(3):
                Jv[bm, r, 2 + 3 * i + k] = 0.5 * (Rb[r, 0] * Jm[0, k] + Rb[r, 1] * Jm[1, k]
                                                  + Rb[r, 2] * Jm[2, k])
                Jw[bm, r, 2 + 3 * i + k] = 0.5 * (Rb[r, 0] * Jm[3, k] + Rb[r, 1] * Jm[4, k]
                                                  + Rb[r, 2] * Jm[5, k])
        vrel = _mv(Rb, _jv(Jm, 0, vh))
        wrel = _mv(Rb, _jv(Jm, 3, vh))
        _section_bias(0.5 * tx, 0.5 * ty, 0.5 * L, vh, beta)
        _put(av[bm], _add(_add(_carry(ab, alb, wb, rm), _cr(wb, vrel), 2.0),
                          _mv(Rb, (beta[0], beta[1], beta[2]))))
        _put(aw[bm], _add(_add(alb, _cr(wb, wrel)), _mv(Rb, (beta[3], beta[4], beta[5]))))
        _put(w[bm], _add(wb, wrel))
        # top plate frame
        _section_bias(tx, ty, L, vs, beta)
        r = _mv(Rb, pl)
        vrel = _mv(Rb, _jv(Jl, 0, vs))
        wrel = _mv(Rb, _jv(Jl, 3, vs))
        at = _add(_add(_carry(ab, alb, wb, r), _cr(wb, vrel), 2.0),
                  _mv(Rb, (beta[0], beta[1], beta[2])))
        alt = _add(_add(alb, _cr(wb, wrel)), _mv(Rb, (beta[3], beta[4], beta[5])))
        wt = _add(wb, wrel)
        # top body (plate + connector): COM com[i] along the plate normal
        zt = (Rt[0, 2], Rt[1, 2], Rt[2, 2])
        rc = (com[i] * zt[0], com[i] * zt[1], com[i] * zt[2])
        _put(pos[bt], _add(pt, rc))
        _put(av[bt], _carry(at, alt, wt, rc))
        _put(aw[bt], alt)
        _put(w[bt], wt)
        # next base: the connector's far end
        rn = (conn[i] * zt[0], conn[i] * zt[1], conn[i] * zt[2])
        ab = _carry(at, alt, wt, rn)
        alb = alt
        wb = wt
        Rb = Rt
        pb = _add(pt, rn)
    _put(work.tip, tops[n - 1])
    tip = work.tip
    # fill Jacobian columns of the sections preceding / owning each body
    for b in range(2, nb):
        sec = (b - 2) // 2
        is_top = (b - 2) % 2 == 1
        last = sec if is_top else sec - 1
        for i in range(last + 1):
            r = _add(pos[b], tops[i], -1.0)
            for k in range(3):
                col = 2 + 3 * i + k
                wx, wy, wz = wcol[i, 0, k], wcol[i, 1, k], wcol[i, 2, k]
                Jv[b, 0, col] = vcol[i, 0, k] + wy * r[2] - wz * r[1]
                Jv[b, 1, col] = vcol[i, 1, k] + wz * r[0] - wx * r[2]
                Jv[b, 2, col] = vcol[i, 2, k] + wx * r[1] - wy * r[0]
                Jw[b, 0, col] = wx
                Jw[b, 1, col] = wy
                Jw[b, 2, col] = wz
    for i in range(n):
        r = _add(tip, tops[i], -1.0)
        for k in range(3):
            col = 2 + 3 * i + k
            wx, wy, wz = wcol[i, 0, k], wcol[i, 1, k], wcol[i, 2, k]
            Jtip[0, col] = vcol[i, 0, k] + wy * r[2] - wz * r[1]
            Jtip[1, col] = vcol[i, 1, k] + wz * r[0] - wx * r[2]
            Jtip[2, col] = vcol[i, 2, k] + wx * r[1] - wy * r[0]
    # SCARA joints: axis Y through the origin (joint 1) and through o2 (joint 2)
    for b in range(nb):
        Jv[b, 0, 0] = pos[b, 2]
        Jv[b, 2, 0] = -pos[b, 0]
        Jw[b, 1, 0] = 1.0
        if b >= 1:
            Jv[b, 0, 1] = pos[b, 2] - o2[2]
            Jv[b, 2, 1] = -(pos[b, 0] - o2[0])
            Jw[b, 1, 1] = 1.0
    Jtip[0, 0] = tip[2]
    Jtip[2, 0] = -tip[0]
    Jtip[0, 1] = tip[2] - o2[2]
    Jtip[2, 1] = -(tip[0] - o2[0])


@njit(cache=True)
def chain(x, xd, n, conn, com, a1, a2):
    """:func:`chain_into` with fresh arrays: ``pos, rot, Jv, Jw, av, aw, w, tip, Jtip``."""
    work = make_work(n, 2 + 4 * n)
    chain_into(x, xd, n, conn, com, a1, a2, work)
    return (work.pos, work.rot, work.Jv, work.Jw, work.av, work.aw, work.w, work.tip, work.Jtip)


@njit(cache=True)
def terms_into(x, xd, n, conn, com, a1, a2, mass, inertia, g, work):
    """Mass matrix ``work.M``, bias ``work.h = C(x, xd) xd`` and gravity gradient ``work.G``.

    ``M = sum_b m Jv^T Jv + Jw^T I_w Jw`` and the Newton-Euler bias
    ``h = sum_b Jv^T m (Jv' xd) + Jw^T (I_w Jw' xd + w x I_w w)`` with the velocity-product
    accelerations of :func:`chain_into` (whose outputs, tip included, stay in ``work``).
    """
    chain_into(x, xd, n, conn, com, a1, a2, work)
    Jv, Jw, av, aw, w, rot = work.Jv, work.Jw, work.av, work.aw, work.w, work.rot
    nx = x.shape[0]
    M, h, G = work.M, work.h, work.G
    M[:] = 0.0
    h[:] = 0.0
    G[:] = 0.0
    Iw = work.Rm  # scratch 3x3
    for b in range(2 + 2 * n):
        m = mass[b]
        R = rot[b]
        In = inertia[b]
        spins = In[0] != 0.0 or In[1] != 0.0 or In[2] != 0.0
        torque = (0.0, 0.0, 0.0)
        if spins:
            for i in range(3):
                for j in range(3):
                    Iw[i, j] = (R[i, 0] * In[0] * R[j, 0] + R[i, 1] * In[1] * R[j, 1]
                                + R[i, 2] * In[2] * R[j, 2])
            torque = _add(_cr(w[b], _mv(Iw, w[b])), _mv(Iw, aw[b]))
        # M += m Jv^T Jv + Jw^T Iw Jw  (symmetric: upper triangle, mirrored)
        for i in range(nx):
            vi0, vi1, vi2 = Jv[b, 0, i], Jv[b, 1, i], Jv[b, 2, i]
            if (vi0 == 0.0 and vi1 == 0.0 and vi2 == 0.0 and Jw[b, 0, i] == 0.0
                    and Jw[b, 1, i] == 0.0 and Jw[b, 2, i] == 0.0):
                continue  # a coordinate outboard of this body does not move it
            for j in range(i, nx):
                acc = m * (vi0 * Jv[b, 0, j] + vi1 * Jv[b, 1, j] + vi2 * Jv[b, 2, j])
                if spins:
                    for k in range(3):
                        if Jw[b, k, i] != 0.0:
                            acc += Jw[b, k, i] * (Iw[k, 0] * Jw[b, 0, j] + Iw[k, 1] * Jw[b, 1, j]
                                                  + Iw[k, 2] * Jw[b, 2, j])
                M[i, j] += acc
                if i != j:
                    M[j, i] += acc
            G[i] += m * g * vi1
            hc = m * (vi0 * av[b, 0] + vi1 * av[b, 1] + vi2 * av[b, 2])
            if spins:
                hc += Jw[b, 0, i] * torque[0] + Jw[b, 1, i] * torque[1] + Jw[b, 2, i] * torque[2]
            h[i] += hc


@njit(cache=True)
def potential_x(x, n, conn, com, a1, a2, mass, g):
    """Gravitational potential ``sum_b m_b g y_b`` (J)."""
    pos = chain(x, np.zeros_like(x), n, conn, com, a1, a2)[0]
    V = 0.0
    for b in range(pos.shape[0]):
        V += mass[b] * g * pos[b, 1]
    return V


@njit(cache=True)
def _cholesky_solve(A, b, y):
    """Solve ``A y = b`` for a symmetric positive definite ``A`` (its lower triangle is
    overwritten by the Cholesky factor). Returns False when a pivot is not positive."""
    n = b.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if not s > 0.0:
            return False
        ljj = math.sqrt(s)
        A[j, j] = ljj
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / ljj
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= A[i, k] * y[k]
        y[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= A[k, i] * y[k]
        y[i] = s / A[i, i]
    return True


#: Constant data of one analytic plant, in the order the kernels take it. ``Tm`` maps plant to
#: kernel coordinates and is block diagonal: ``I_nb`` for the ``nb`` base joints (2 on the SCARA
#: base; 0 on a fixed base, whose kernel angles stay 0), then per section the (3, 4) map from
#: its four PMA lengths to its arc coordinates (:func:`accel_into` relies on it). ``rest (4N,)``:
#: each PMA's unloaded length. ``surface (4,)``: the compliant floor of :func:`surface_force`.
#: ``spring (3, 4N)``: per PMA the stiffness ``k``, the hardening ``h`` and ``1 / (l_max -
#: l_rest)`` of :func:`spring_force`. ``friction (2,)``: the Coulomb level ``F_c`` (N, 0 = no
#: friction) and pre-sliding stiffness ``sigma_0`` (N/m) of every PMA's Dahl friction
#: (:func:`friction_update`). ``tipf (m, 3)``: a tip force (N, world frame) sampled every
#: ``tipf_dt`` seconds from ``t = 0``, linear in between, held after its last sample (``m = 0``:
#: none).
Model = namedtuple("Model", "P Tm n_sec nb rest conn com a1 a2 mass inertia g dist force surface "
                            "spring friction tipf tipf_dt")


@njit(cache=True)
def spring_force(d, k, h, inv_span):
    """Elastic force of a PMA stretched ``d = l - l_rest`` (m) from its rest length: the
    hardening spring ``k(l) d`` with ``k(l) = k (1 + h xi^2)``, ``xi = d / (l_max - l_rest)``
    (``inv_span = 1 / (l_max - l_rest)``); ``h = 0`` is the linear spring ``k d``."""
    f = k * d
    if h != 0.0:
        xi = d * inv_span
        f *= 1.0 + h * xi * xi
    return f


@njit(cache=True)
def friction_update(z, dl, friction):
    """The Dahl friction state ``z`` (m) of a PMA after it moved by ``dl`` (m): the friction
    force is ``sigma_0 z`` against the motion, with
    ``dz = dl - (sigma_0 / F_c) |dl| z`` (Dahl 1968; the LuGre model of Canudas de Wit et al.
    1995 without its Stribeck and micro-damping terms). Over a step it is integrated exactly for
    the step's displacement, ``z -> z_s + (z - z_s) exp(-sigma_0 |dl| / F_c)`` with
    ``z_s = sign(dl) F_c / sigma_0``, so ``|sigma_0 z| <= F_c`` at any step size (an explicit
    step of the same equation is unstable once ``sigma_0 |v| h / F_c > 2.8``). Every RK4 stage
    takes the state its own displacement from the step's start reaches, so the stuck friction's
    spring ``sigma_0`` is inside the integrator (stable while ``h sqrt(sigma_0 / m_axial)`` <
    2.8: 0.32 at the defaults, 2e4 N/m, 0.05 kg and h = 0.5 ms)."""
    if dl == 0.0:
        return z
    a = friction[1] / friction[0]
    zs = friction[0] / friction[1] if dl > 0.0 else -friction[0] / friction[1]
    return zs + (z - zs) * math.exp(-a * abs(dl))


@njit(cache=True)
def tip_force_at(t, tipf, tipf_dt, out):
    """The sampled tip force of :data:`Model` at ``t`` into ``out (3,)`` (linear between samples,
    the last one held)."""
    m = tipf.shape[0]
    s = t / tipf_dt
    i = int(math.floor(s))
    if i >= m - 1:
        for a in range(3):
            out[a] = tipf[m - 1, a]
        return
    if i < 0:
        i = 0
        s = 0.0
    w = s - i
    for a in range(3):
        out[a] = tipf[i, a] + w * (tipf[i + 1, a] - tipf[i, a])


@njit(cache=True)
def surface_force(tip_y, tip_vy, surface):
    """Normal force (N, along ``+Y``) of a horizontal compliant floor on the tip.

    ``surface = [on, y_s, k, c]``: a Kelvin-Voigt floor at height ``y_s`` (m), stiffness ``k``
    (N/m) and damping ``c`` (N s/m). With penetration ``delta = y_s - y_tip > 0`` the floor
    pushes ``F = max(k delta - c y_tip', 0)`` (it never pulls: the tip leaves it freely);
    ``F = 0`` out of contact or with ``on = 0``. ``F`` is the ``F_int`` the impedance loop
    measures (Eqs. (47)-(49)).
    """
    if surface[0] == 0.0:
        return 0.0
    delta = surface[1] - tip_y
    if delta <= 0.0:
        return 0.0
    f = surface[2] * delta - surface[3] * tip_vy
    return f if f > 0.0 else 0.0


@njit(cache=True, inline="always")
def kernel_coordinates(q, qd, Tm, x, xd):
    """``x = Tm q``, ``xd = Tm qd`` into ``x, xd``: the plant's state in the kernel's
    coordinates (the base angles, then each section's arc), summed over the nonzero entries."""
    n = q.shape[0]
    nx = Tm.shape[0]
    for i in range(nx):
        s = 0.0
        sd = 0.0
        for j in range(n):
            if Tm[i, j] != 0.0:
                s += Tm[i, j] * q[j]
                sd += Tm[i, j] * qd[j]
        x[i] = s
        xd[i] = sd


@njit(cache=True, inline="always")
def _surface_on_tip(model, work, xd):
    """The floor's normal force on the tip from the kinematics pass in ``work`` (its ``tip``
    and ``Jtip``) and the kernel velocity ``xd``."""
    vy = 0.0
    for i in range(xd.shape[0]):
        vy += work.Jtip[1, i] * xd[i]
    return surface_force(work.tip[1], vy, model.surface)


@njit(cache=True, inline="always")  # into the trial loop, which has chain_into already
def contact_force_at(q, qd, model, work):
    """The normal force (N) of ``model.surface`` on the tip at the state ``(q, qd)``: the force
    :func:`accel_into` applies there (the same kinematics pass, the same sums); 0 without a
    surface. Uses ``work`` as scratch (its friction state ``z`` untouched)."""
    if model.surface[0] == 0.0:
        return 0.0
    x, xd = work.x, work.xd
    kernel_coordinates(q, qd, model.Tm, x, xd)
    chain_into(x, xd, model.n_sec, model.conn, model.com, model.a1, model.a2, work)
    return _surface_on_tip(model, work, xd)


@njit(cache=True, inline="always")
def _mass_in_lengths(M, Tm, nb, n_sec, n, MT, Mq):
    """``Mq = Tm^T M Tm`` (``MT = M Tm`` on the way) for the block-diagonal ``Tm`` of
    :data:`Model` (``I_nb``, then a (3, 4) block per section), over its nonzero blocks."""
    nx = Tm.shape[0]
    for b in range(nb):
        MT[:, b] = M[:, b]
    for s in range(n_sec):
        r0 = 2 + 3 * s
        c0 = nb + 4 * s
        for j in range(4):
            a0, a1_, a2_ = Tm[r0, c0 + j], Tm[r0 + 1, c0 + j], Tm[r0 + 2, c0 + j]
            for i in range(nx):
                MT[i, c0 + j] = M[i, r0] * a0 + M[i, r0 + 1] * a1_ + M[i, r0 + 2] * a2_
    for b in range(nb):
        for j in range(n):
            Mq[b, j] = MT[b, j]
    for s in range(n_sec):
        r0 = 2 + 3 * s
        c0 = nb + 4 * s
        for i in range(4):
            a0, a1_, a2_ = Tm[r0, c0 + i], Tm[r0 + 1, c0 + i], Tm[r0 + 2, c0 + i]
            for j in range(n):
                Mq[c0 + i, j] = a0 * MT[r0, j] + a1_ * MT[r0 + 1, j] + a2_ * MT[r0 + 2, j]


@njit(cache=True, inline="always")
def _to_lengths(fx, Tm, nb, n_sec, out):
    """``out += Tm^T fx``: a generalised force on the kernel's coordinates onto the plant's
    (the block-diagonal ``Tm`` of :data:`Model`)."""
    for b in range(nb):
        out[b] += fx[b]
    for s in range(n_sec):
        r0 = 2 + 3 * s
        c0 = nb + 4 * s
        for j in range(4):
            a0, a1_, a2_ = Tm[r0, c0 + j], Tm[r0 + 1, c0 + j], Tm[r0 + 2, c0 + j]
            out[c0 + j] += fx[r0] * a0 + fx[r0 + 1] * a1_ + fx[r0 + 2] * a2_


@njit(cache=True)
def dynamics_into(q, qd, model, work, h_out, g_out):
    """The model's ``M(q)`` (into ``work.Mq``), ``C(q, qd) qd`` (``h_out``) and ``G(q)``
    (``g_out``: gravity and the PMA springs) in PMA-length coordinates, the terms of
    :func:`accel_into`'s equation that a controller cancelling the model needs: the same
    kinematics pass, the same mass map (rotor and axial masses on the diagonal), the same
    springs (:func:`spring_force`). Uses ``work`` as scratch (its friction state untouched)."""
    n = q.shape[0]
    Tm, nb, P = model.Tm, model.nb, model.P
    x, xd = work.x, work.xd
    kernel_coordinates(q, qd, Tm, x, xd)
    terms_into(x, xd, model.n_sec, model.conn, model.com, model.a1, model.a2, model.mass,
               model.inertia, model.g, work)
    Mq = work.Mq
    _mass_in_lengths(work.M, Tm, nb, model.n_sec, n, work.MT, Mq)
    for i in range(n):
        h_out[i] = 0.0
        g_out[i] = 0.0
    _to_lengths(work.h, Tm, nb, model.n_sec, h_out)
    _to_lengths(work.G, Tm, nb, model.n_sec, g_out)
    rest, spring = model.rest, model.spring
    for j in range(nb, n):
        Mq[j, j] += P[0]
        p = j - nb
        g_out[j] += spring_force(q[j] - rest[p], spring[0, p], spring[1, p], spring[2, p])
    for b in range(nb):
        Mq[b, b] += P[4]


@njit(cache=True)
def accel_into(t, q, qd, u, model, work, out):
    """Generalised acceleration of the plant in PMA-length coordinates, into ``out``.

    ``q = [theta_1, theta_2, l_1..l_4N]`` (no angles on a fixed base, ``model.nb = 0``: the
    joints are locked, so their rows drop out); ``model.Tm`` maps them to kernel coordinates
    (``x = Tm q``). ``model.P = [m_axial, k_pma, c_pma, b_scara, J_rotor]`` (``k_pma`` the
    nominal stiffness; each PMA's spring is ``model.spring``'s, :func:`spring_force`).
    ``model.dist (5, n)`` rows: offset, slope, amplitude, angular frequency and phase of the
    lumped disturbance ``d(t) = c0 + c1 t + a sin(w t + phi)`` per channel.
    ``model.force (7,)``: mean, amplitude, angular frequency of ``F_int(t)``, the unit direction
    ``e`` along which the tip pushes on the environment (which pushes back with ``-F_int e``),
    and a flag (1 = on). ``model.surface``: a compliant floor (:func:`surface_force`), whose
    normal force ``F_s`` acts on the tip along ``+Y``. Equation:
    ``M qdd = u - C qd - G - D qd - d(t) + J_tip^T (-F_int e + F_s e_y)`` (Eqs. (32)-(33)).
    Returns False when ``M`` is not numerically positive definite.
    """
    P, Tm, dist, force = model.P, model.Tm, model.dist, model.force
    n = q.shape[0]
    nx = Tm.shape[0]
    x, xd = work.x, work.xd
    kernel_coordinates(q, qd, Tm, x, xd)
    terms_into(x, xd, model.n_sec, model.conn, model.com, model.a1, model.a2, model.mass,
               model.inertia, model.g, work)
    M, h, G, Jtip = work.M, work.h, work.G, work.Jtip
    # generalised force on x: -(h + G) + Jtip^T (-F_int e)
    fx = work.fx
    f = 0.0
    if force[6] != 0.0:
        f = force[0] + force[1] * math.sin(force[2] * t)
    fs = 0.0
    if model.surface[0] != 0.0:
        fs = _surface_on_tip(model, work, xd)
    for i in range(nx):
        fx[i] = -(h[i] + G[i]) - f * (Jtip[0, i] * force[3] + Jtip[1, i] * force[4]
                                      + Jtip[2, i] * force[5]) + fs * Jtip[1, i]
    if model.tipf.shape[0] > 0:  # a random tip force (PlantVariations.tip_force_std)
        fr = work.pl  # scratch (3,)
        tip_force_at(t, model.tipf, model.tipf_dt, fr)
        for i in range(nx):
            fx[i] += Jtip[0, i] * fr[0] + Jtip[1, i] * fr[1] + Jtip[2, i] * fr[2]
    nb = model.nb
    Mq, rhs = work.Mq, work.rhs
    for i in range(n):
        rhs[i] = u[i]
    _to_lengths(fx, Tm, nb, model.n_sec, rhs)
    _mass_in_lengths(M, Tm, nb, model.n_sec, n, work.MT, Mq)
    rest, spring = model.rest, model.spring
    rubs = model.friction[0] != 0.0
    for j in range(nb, n):
        Mq[j, j] += P[0]
        p = j - nb
        rhs[j] -= (spring_force(q[j] - rest[p], spring[0, p], spring[1, p], spring[2, p])
                   + P[2] * qd[j])
        if rubs:  # the state this stage reaches from the step's start (:func:`rk4_into`)
            rhs[j] -= model.friction[1] * friction_update(work.z[p], q[j] - work.qn[p],
                                                          model.friction)
    for b in range(nb):
        Mq[b, b] += P[4]
        rhs[b] -= P[3] * qd[b]
    for j in range(n):
        rhs[j] -= dist[0, j] + dist[1, j] * t + dist[2, j] * math.sin(dist[3, j] * t + dist[4, j])
    return _cholesky_solve(Mq, rhs, out)


@njit(cache=True)
def rk4_into(t, q, qd, u, dt, n_sub, model, work, scratch):
    """``n_sub`` classical Runge-Kutta steps of ``dt / n_sub`` with ``u`` held (zero-order
    hold), updating ``q`` and ``qd`` in place; ``scratch (7, n)``. Returns False (``q, qd`` at
    the last good substep) when the mass matrix stopped being positive definite on the way."""
    h = dt / n_sub
    n = q.shape[0]
    k1, k2, k3, k4, qs, v2, v3 = (scratch[0], scratch[1], scratch[2], scratch[3], scratch[4],
                                  scratch[5], scratch[6])
    rubs = model.friction[0] != 0.0
    nb = model.nb
    for _ in range(n_sub):
        if rubs:  # each stage's friction: the state moved by the stage's displacement
            for j in range(nb, n):
                work.qn[j - nb] = q[j]
        ok = accel_into(t, q, qd, u, model, work, k1)
        for j in range(n):
            qs[j] = q[j] + 0.5 * h * qd[j]
            v2[j] = qd[j] + 0.5 * h * k1[j]
        ok &= accel_into(t + 0.5 * h, qs, v2, u, model, work, k2)
        for j in range(n):
            qs[j] = q[j] + 0.5 * h * v2[j]
            v3[j] = qd[j] + 0.5 * h * k2[j]
        ok &= accel_into(t + 0.5 * h, qs, v3, u, model, work, k3)
        for j in range(n):
            qs[j] = q[j] + h * v3[j]
            v2[j] = qd[j] + 2.0 * v2[j] + 2.0 * v3[j]  # qd + 2 v2 + 2 v3
            v3[j] = qd[j] + h * k3[j]  # v4
        ok &= accel_into(t + h, qs, v3, u, model, work, k4)
        if not ok:
            return False
        for j in range(n):
            dq = (h / 6.0) * (v2[j] + v3[j])
            q[j] += dq
            qd[j] += (h / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            if rubs and j >= nb:  # the step's end: the state moved by the step's displacement
                work.z[j - nb] = friction_update(work.z[j - nb], dq, model.friction)
        t += h
    return True
