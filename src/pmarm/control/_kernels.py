"""Compiled control laws (numba): the same equations as the Python controllers, one sample each.

The Python classes (:mod:`.ilbc`, :mod:`.ilsmc`, :mod:`.pd`, :mod:`.practical`) are the readable
reference; these kernels run inside the compiled trial loop (:mod:`pmarm.experiment._compiled`).
``tests/experiment/test_compiled.py`` checks the two paths agree to round-off.

One entry point, :func:`control_step`, takes the controller ``kind`` and its data as a fixed set of
arrays (unused ones are 1-element placeholders), so one compiled loop serves every controller:

* ``p`` scalar gains, ``v (rows, n)`` per-channel gains (layouts in :data:`LAYOUT`);
* ``Zp, Z (samples, 2n + 1, n)``: learned parameters of the previous / current trial
  (``ilbc_practical``: ``Z (1, 1, n)`` holds its arc integral);
* ``dhat (n,)`` adaptive estimate, ``phi_last (2n + 1,)`` the regressor at the previous sample;
* ``R (5, samples, n)`` per-sample records of ``ilbc_practical`` (``s1``, ``s2``, ``u_fb``, the
  command ``u`` and the measured ``x1``) and ``UFF (samples, n)`` its learned feedforward.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..actuators import _force_nb

PD, ILBC, IILSMC, PRACTICAL, ILC = 0, 1, 2, 3, 4

#: What ``p`` and ``v`` hold for each kind.
LAYOUT = {
    PD: ("", "P D"),
    ILBC: ("k1 sQ k2 k3 eps sign varsigma lead", "gamma"),
    IILSMC: ("k2 eps sign q lead", "c1 k1 gamma"),
    PRACTICAL: ("k1 Q1 k2 k3 eps gamma a_damping barrier_stiffness n_base ki_elongation "
                "ki_bending act c b2 end kr lr p_max l_lo l_hi", "damping bending_cap"),
    ILC: ("n_base a_damping", "kp kd damping"),
}


#: where the actuator's parameters start in ``ilbc_practical``'s ``p`` (``act c b2 ...``)
_ACT = LAYOUT[PRACTICAL][0].split().index("act")


@njit(cache=True)
def bending_damping(ed, vf, a, c, nb, out):
    """Low-frequency damping of ``ilbc_practical`` (docs/learning.md, "Long arms"): the velocity
    error ``ed = x_g' - x2`` through a first-order low-pass, ``vf <- vf + a (ed - vf)`` (in
    place), then ``out = c o P vf``. ``P`` is the identity on the ``nb`` base joints and, on each
    section's PMAs ``(1, 2, 3, 4)`` at 90 deg, the orthogonal projection onto its two bending
    directions ``l1 - l3`` and ``l2 - l4``: the heavy modes it is there for are bending modes,
    and the light modes (elongation, the PMAs' own axial mode) keep it out of their loop
    (docs/sensors.md)."""
    n = ed.shape[0]
    for j in range(n):
        vf[j] += a * (ed[j] - vf[j])
    project_bending(vf, nb, out)
    for j in range(nb):
        out[j] = vf[j]
    for j in range(n):
        out[j] *= c[j]


@njit(cache=True)
def project_bending(x, nb, out):
    """``out = P x``: 0 on the ``nb`` base joints; on each section's PMAs ``(1, 2, 3, 4)`` at
    90 deg, the orthogonal projection onto its bending directions ``l1 - l3`` and ``l2 - l4``."""
    n = x.shape[0]
    for j in range(nb):
        out[j] = 0.0
    for b in range(nb, n - 3, 4):
        bx = 0.5 * (x[b] - x[b + 2])
        by = 0.5 * (x[b + 1] - x[b + 3])
        out[b] = bx
        out[b + 2] = -bx
        out[b + 1] = by
        out[b + 3] = -by


@njit(cache=True)
def arc_integral(s1, ki_e, ki_b, nb, dt, w, sat):
    """``w <- w + dt (ki_e E s1 + ki_b P s1)`` (in place): the integral of each section's
    elongation error (the mean of its four PMA errors, ``E``) and of its two bending errors
    (``P``, :func:`project_bending`); 0 on the ``nb`` base joints. These are the coordinates of
    the constant-curvature arc: the heavy and the stiff directions, which take an integral
    without losing the loop's delay margin (docs/sensors.md). A channel whose command is past
    its actuator's upper (``sat = 1``) or lower (``-1``) force does not integrate further that
    way (anti-windup, :func:`saturation`)."""
    n = s1.shape[0]
    bend = np.empty(n)
    project_bending(s1, nb, bend)
    for b in range(nb, n - 3, 4):
        m = 0.25 * (s1[b] + s1[b + 1] + s1[b + 2] + s1[b + 3])
        for j in range(b, b + 4):
            inc = dt * (ki_e * m + ki_b * bend[j])
            if sat[j] * inc <= 0.0:
                w[j] += inc


@njit(cache=True)
def saturation(u, x1, p, at, sat):
    """``sat[j]``: 1 where the command ``u[j]`` is above the force the PMA can make at the
    measured length ``x1[j]`` (at ``p_max``), -1 where it is below its force at 0 Pa, else 0;
    0 on the base joints and with the ideal actuator (``p[at] = 0``). ``p[at:at + 9]``: ``act c
    b2 end kr lr p_max l_lo l_hi`` (:meth:`pmarm.actuators.ExtensorMcKibben.kernel_params`); a
    length outside ``[l_lo, l_hi]`` counts at the nearest end, as the driver takes it."""
    n = u.shape[0]
    nb = int(p[8])
    for j in range(n):
        sat[j] = 0.0
    if p[at] == 0.0:
        return
    c, b2, end, kr, lr, p_max = p[at + 1], p[at + 2], p[at + 3], p[at + 4], p[at + 5], p[at + 6]
    for j in range(nb, n):
        lj = min(max(x1[j], p[at + 7]), p[at + 8])
        if u[j] > _force_nb(p_max, lj, c, b2, end, kr, lr):
            sat[j] = 1.0
        elif u[j] < _force_nb(0.0, lj, c, b2, end, kr, lr):
            sat[j] = -1.0


@njit(cache=True)
def practical_step(k, x1, x2, xg, xgd, psi, dt, p, c, kb_bend, vf, dhat, w, R, UFF, u):
    """One sample of ``ilbc_practical`` (:mod:`.practical`), shared by its Python ``step()`` and
    :func:`control_step`: writes the command into ``u`` and the records into ``R[:, k]``, and
    advances the damping filter ``vf``, ``dhat`` (Eq. (66)) and the arc integral ``w``.
    ``p`` as :data:`LAYOUT`."""
    n = x1.shape[0]
    k1, Q1, k2, k3, eps, gam, a_damp, kb = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]
    nb = int(p[8])
    s1 = np.empty(n)
    prod = np.empty(n)
    for j in range(n):
        s1[j] = xg[j] - x1[j]
        prod[j] = s1[j] * s1[j]
    # floored: a late or noisy measurement may put s1 past psi while the true error is inside,
    # and the law must stay defined (and push inwards) there (docs/sensors.md)
    D = max(psi * psi - psum(prod, 0, n), 1e-3 * psi * psi)
    gain = k1 * D + Q1
    # the barrier's stiffness at s1 = 0 is 1/psi^2, capped at kb, and on each section's bending
    # directions at the larger kb_bend (docs/sensors.md): g s1 / D + P ((g_b - g) s1) / D
    g = min(1.0, kb * psi * psi)
    gb = np.empty(n)
    for j in range(n):
        gb[j] = max(min(1.0, kb_bend[j] * psi * psi) - g, 0.0) * s1[j]
    bend = np.empty(n)
    project_bending(gb, nb, bend)
    ed = prod  # scratch from here on: the velocity error
    for j in range(n):
        ed[j] = xgd[j] - x2[j]
    fd = np.empty(n)
    bending_damping(ed, vf, a_damp, c, nb, fd)
    for j in range(n):
        s2 = xgd[j] + gain * s1[j] - x2[j]
        u_fb = ((g * s1[j] + bend[j]) / D + k2 * s2 + k3 * math.tanh(s2 / eps) + fd[j]
                + w[j])
        u[j] = UFF[k, j] + dhat[j] + u_fb
        R[0, k, j] = s1[j]
        R[1, k, j] = s2
        R[2, k, j] = u_fb + dhat[j]  # everything but the memory: folded into the next trial
        R[3, k, j] = u[j]
        R[4, k, j] = x1[j]
    # the integrators stop winding a command past what the PMA can make (pneumatic actuators)
    sat = fd  # scratch from here on
    saturation(u, x1, p, _ACT, sat)
    for j in range(n):
        inc = dt * gam * R[1, k, j]
        if sat[j] * inc <= 0.0:
            dhat[j] = dhat[j] + inc
    arc_integral(s1, p[9], p[10], nb, dt, w, sat)


@njit(cache=True)
def ilc_step(k, x1, x2, xg, xgd, p, v, vf, R, UFF, u):
    """One sample of the ILC family (:mod:`.ilc`: ``ilc_pd``, ``ilc_norm_optimal``,
    ``ilc_gradient``), shared by their Python ``step()`` and :func:`control_step`: the learned
    feedforward plus the one stabilising feedback of the family,

        e = x_g - x1,  u_fb = kp o e + kd o e' + c o P v_f,  u = u_ff,k + u_fb,

    ``v_f`` the low-passed velocity error of :func:`bending_damping` (in place). Writes ``u``
    and the records ``R[:, k]`` (``e``, ``e'``, ``u_fb``, ``u``, ``x1``). ``p``, ``v`` as
    :data:`LAYOUT`."""
    n = x1.shape[0]
    nb = int(p[0])
    ed = np.empty(n)
    for j in range(n):
        ed[j] = xgd[j] - x2[j]
    fd = np.empty(n)
    bending_damping(ed, vf, p[1], v[2], nb, fd)
    for j in range(n):
        e = xg[j] - x1[j]
        u_fb = v[0, j] * e + v[1, j] * ed[j] + fd[j]
        u[j] = UFF[k, j] + u_fb
        R[0, k, j] = e
        R[1, k, j] = ed[j]
        R[2, k, j] = u_fb
        R[3, k, j] = u[j]
        R[4, k, j] = x1[j]


@njit(cache=True, inline="always")
def _sw(s, sign, eps):
    """``sgn(s)`` or ``tanh(s / eps)`` (ERRATA C7)."""
    if sign:
        return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    return math.tanh(s / eps)


@njit(cache=True)
def _block(a, lo, n):
    """numpy's pairwise-sum leaf (``n <= 128``): 8 running sums, then the rest in order."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True, inline="always")
def _split(n):
    n2 = n // 2
    return n2 - n2 % 8


# numpy's recursion, one function per level (numba's cache cannot hold recursive functions)
@njit(cache=True)
def _pw1(a, lo, n):
    if n <= 128:
        return _block(a, lo, n)
    n2 = _split(n)
    return _block(a, lo, n2) + _block(a, lo + n2, n - n2)


@njit(cache=True)
def _pw2(a, lo, n):
    if n <= 128:
        return _block(a, lo, n)
    n2 = _split(n)
    return _pw1(a, lo, n2) + _pw1(a, lo + n2, n - n2)


@njit(cache=True)
def _pw3(a, lo, n):
    if n <= 128:
        return _block(a, lo, n)
    n2 = _split(n)
    return _pw2(a, lo, n2) + _pw2(a, lo + n2, n - n2)


@njit(cache=True)
def _pw4(a, lo, n):
    if n <= 128:
        return _block(a, lo, n)
    n2 = _split(n)
    return _pw3(a, lo, n2) + _pw3(a, lo + n2, n - n2)


@njit(cache=True)
def _pw5(a, lo, n):
    if n <= 128:
        return _block(a, lo, n)
    n2 = _split(n)
    return _pw4(a, lo, n2) + _pw4(a, lo + n2, n - n2)


@njit(cache=True)
def psum(a, lo, n):
    """``sum(a[lo:lo + n])`` in numpy's pairwise order (``np.sum`` of a contiguous float64
    vector) for ``n <= 1024``, so a kernel reproduces the Python controllers bit for bit."""
    if n > 1024:
        raise ValueError("psum supports at most 1024 terms")
    return _pw5(a, lo, n)


@njit(cache=True)
def _learn(k, phi, s, u_fb, rate, lead, gamma, dt, Zp, Z, dhat, phi_last, u):
    """Eqs. (65)-(66) and ``u = zeta^T Phi + d_hat + u_fb`` (see :mod:`.learning`)."""
    n = s.shape[0]
    m = phi.shape[0]
    if lead:
        if k > 0:
            for a in range(m):
                for j in range(n):
                    Z[k - 1, a, j] = Zp[k - 1, a, j] + rate * (phi_last[a] * s[j])
        zeta = Zp[k]
        for a in range(m):
            phi_last[a] = phi[a]
    else:
        for a in range(m):
            for j in range(n):
                Z[k, a, j] = Zp[k, a, j] + rate * (phi[a] * s[j])
        zeta = Z[k]
    prod = np.empty(m)
    for j in range(n):
        for a in range(m):
            prod[a] = zeta[a, j] * phi[a]
        u[j] = psum(prod, 0, m) + dhat[j] + u_fb[j]
        dhat[j] = dhat[j] + dt * gamma[j] * s[j]


@njit(cache=True)
def control_step(kind, k, x1, x2, xg, xgd, xgdd, psi, psid, dt, p, v, Zp, Z, dhat, phi_last,
                 R, UFF, u):
    """The command ``u (n,)`` of controller ``kind`` at sample ``k`` (written in place); the
    controller's state arrays are updated as its Python ``step()`` would."""
    n = x1.shape[0]
    if kind == ILC:  # the ILC family (docs/ilc.md); phi_last: the damping filter
        ilc_step(k, x1, x2, xg, xgd, p, v, phi_last, R, UFF, u)
        return
    if kind == PRACTICAL:  # docs/learning.md; phi_last: the damping filter, Z[0, 0]: the integral
        practical_step(k, x1, x2, xg, xgd, psi, dt, p, v[0], v[1], phi_last, dhat, Z[0, 0], R,
                       UFF, u)
        return
    if kind == PD:  # Eq. (97)
        for j in range(n):
            u[j] = v[0, j] * (xg[j] - x1[j]) + v[1, j] * (xgd[j] - x2[j])
        return
    if kind == IILSMC:  # Eq. (98), ERRATA C8
        k2, eps, sign, rate, lead = p[0], p[1], p[2] != 0.0, p[3], p[4] != 0.0
        phi = np.empty(2 * n + 1)
        s = np.empty(n)
        u_fb = np.empty(n)
        for j in range(n):
            e1 = xg[j] - x1[j]
            e2 = xgd[j] - x2[j]
            c1 = v[0, j]
            s[j] = c1 * e1 + e2
            phi[j] = c1 * e2 + xgdd[j]
            phi[n + j] = c1 * e1 + xgd[j]
            u_fb[j] = v[1, j] * s[j] + k2 * _sw(s[j], sign, eps)
        phi[2 * n] = 1.0
        _learn(k, phi, s, u_fb, rate, lead, v[2], dt, Zp, Z, dhat, phi_last, u)
        return
    # barrier backstepping, Eqs. (56)-(58) with ERRATA C1 (sQ = +Q1)
    k1, sQ, k2, k3, eps = p[0], p[1], p[2], p[3], p[4]
    s1 = np.empty(n)
    prod = np.empty(n)
    for j in range(n):
        s1[j] = xg[j] - x1[j]
        prod[j] = s1[j] * s1[j]
    D = psi * psi - psum(prod, 0, n)
    gain = k1 * D + sQ
    s2 = np.empty(n)
    u_fb = np.empty(n)
    z1 = np.empty(n)
    sign = kind == ILBC and p[5] != 0.0
    for j in range(n):
        z1[j] = xgd[j] + gain * s1[j]
        s2[j] = z1[j] - x2[j]
        u_fb[j] = s1[j] / D + k2 * s2[j] + k3 * _sw(s2[j], sign, eps)  # feedback of Eq. (64)
    # ILBC: Phi = [z1'; z1; 1] (Eq. (63)), z1' from measured x2
    rate, lead = p[6], p[7] != 0.0
    for j in range(n):
        prod[j] = s1[j] * (xgd[j] - x2[j])
    Dd = 2.0 * psi * psid - 2.0 * psum(prod, 0, n)
    phi = np.empty(2 * n + 1)
    for j in range(n):
        s1d = xgd[j] - x2[j]
        phi[j] = xgdd[j] + k1 * (Dd * s1[j] + D * s1d) + sQ * s1d
        phi[n + j] = z1[j]
    phi[2 * n] = 1.0
    _learn(k, phi, s2, u_fb, rate, lead, v[0], dt, Zp, Z, dhat, phi_last, u)


def placeholder3() -> np.ndarray:
    """A stand-in for an unused ``Zp``, ``Z`` or ``R`` argument of :func:`control_step`."""
    return np.zeros((1, 1, 1))


def placeholder2() -> np.ndarray:
    """A stand-in for an unused ``v`` or ``UFF`` argument."""
    return np.zeros((1, 1))
