"""The sampled closed loop of ``ilbc_practical``'s feedback, linearised (analysis only).

Shared by ``bench_modes.py`` and ``bench_delay.py``. The analytic plant is linearised
(central differences of its public ``acceleration``) about the mid-range straight arm at rest,
and closed with the linear part of the feedback of :mod:`pmarm.control.practical` at a frozen
bound ``psi`` and ``s1`` near 0 (the reference still):

    u = -(g/psi^2 + (k2 + k3/eps)(k1 psi^2 + Q1)) q_m - P g_b q_m / psi^2 - (k2 + k3/eps) v_m
        + C P v_f + d_hat + w

with ``g = min(1, K_b psi^2)``, ``g_b = max(min(1, K_B psi^2) - g, 0)`` per channel, ``v_f``
the damping filter, ``d_hat`` (Eq. (66)) and ``w`` the arc integral, ``q_m, v_m`` the
measurement ``delay`` samples late, the velocity exact or differentiated
(:mod:`pmarm.sensors`), a zero-order hold at ``dt``. Model terms are read here for analysis
only; controllers never see them.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sl

from pmarm import Scenario
from pmarm.experiment.trials import make_plant


def linearise(sc: Scenario):
    """``(A, B, M)`` of the plant about the mid-range arm at rest (continuous time)."""
    plant = make_plant(sc)
    n = plant.n
    q0, v0 = np.asarray(sc.reference.offset, float), np.zeros(n)
    M = plant.mass_matrix(q0)
    u0 = -M @ plant.acceleration(0.0, q0, v0, np.zeros(n))  # holds the arm still
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    h = 1e-6
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        A[n:, k] = (plant.acceleration(0, q0 + e, v0, u0)
                    - plant.acceleration(0, q0 - e, v0, u0)) / (2 * h)
        A[n:, n + k] = (plant.acceleration(0, q0, v0 + e, u0)
                        - plant.acceleration(0, q0, v0 - e, u0)) / (2 * h)
    B = np.vstack([np.zeros((n, n)), np.linalg.inv(M)])
    return A, B, M


def projections(n: int, n_base: int) -> tuple[np.ndarray, np.ndarray]:
    """``E`` (each section's mean on its PMAs) and ``P`` (its two bending directions)."""
    E = np.zeros((n, n))
    P = np.zeros((n, n))
    for b in range(n_base, n, 4):
        E[b:b + 4, b:b + 4] = 0.25
        for i, j in ((0, 2), (1, 3)):
            u = np.zeros(n)
            u[b + i], u[b + j] = 1.0, -1.0
            P += np.outer(u, u) / 2
    return E, P


def transition(sc: Scenario, A, B, *, psi: float, delay: int = 0, damping: bool = True,
               differentiated: bool = False, cutoff: float = 100.0) -> np.ndarray:
    """The transition matrix of the sampled loop (see the module docstring)."""
    n, dt, c = sc.n, sc.dt, sc.practical
    E, P = projections(n, sc.n_base)
    C = np.diag(np.asarray(c.damping, float)) @ (P + np.diag([1.0] * sc.n_base + [0.0] * (n - sc.n_base)))
    if not damping:
        C = np.zeros((n, n))
    Z = sl.expm(np.block([[A, B], [np.zeros((n, 3 * n))]]) * dt)
    Ad, Bd = Z[:2 * n, :2 * n], Z[:2 * n, 2 * n:]
    d = int(delay)
    o = 2 * n * (1 + d)
    N = o + 5 * n
    eye = np.eye(n)
    ivf, idh, iw, ivm, iqp = (slice(o + i * n, o + (i + 1) * n) for i in range(5))
    meas = 2 * n * d  # the oldest slot of the delay line (the plant itself when d = 0)
    Qm = np.zeros((n, N))
    Qm[:, meas:meas + n] = eye
    Vm = np.zeros((n, N))
    if differentiated:
        a = 1.0 - np.exp(-2 * np.pi * cutoff * dt)
        Vm[:, ivm] = (1 - a) * eye
        Vm += (a / dt) * Qm
        Vm[:, iqp] -= (a / dt) * eye
    else:
        Vm[:, meas + n:meas + 2 * n] = eye
    kv = c.k2 + c.k3 / c.eps
    g = min(1.0, c.barrier_stiffness * psi**2)
    kp = g / psi**2 + kv * (c.k1 * psi**2 + c.Q1)
    a1 = 1.0 - np.exp(-2 * np.pi * c.f_damping * dt)
    Vf = np.zeros((n, N))
    Vf[:, ivf] = (1 - a1) * eye
    Vf -= a1 * Vm
    gb = np.maximum(np.minimum(1.0, np.asarray(c.bending_stiffness, float) * psi**2) - g, 0.0)
    U = -kp * Qm - (P @ np.diag(gb) / psi**2) @ Qm - kv * Vm + C @ Vf
    U[:, idh] += eye
    U[:, iw] += eye
    T = np.zeros((N, N))
    T[:2 * n] = Ad @ np.eye(2 * n, N) + Bd @ U
    for i in range(d):
        T[2 * n * (1 + i):2 * n * (2 + i), 2 * n * i:2 * n * (i + 1)] = np.eye(2 * n)
    T[ivf] = Vf
    S2 = -(c.k1 * psi**2 + c.Q1) * Qm - Vm
    T[idh] = np.eye(n, N, idh.start) + dt * c.gamma * S2
    T[iw] = np.eye(n, N, iw.start) - dt * (c.ki_elongation * E + c.ki_bending * P) @ Qm
    T[ivm] = Vm
    T[iqp] = Qm
    return T


def radius(T: np.ndarray) -> float:
    """The largest pole magnitude (< 1: stable), leaving out the poles at exactly 1 of the
    integrator states no channel drives (the arc integral on base joints)."""
    lam = np.linalg.eigvals(T)
    lam = lam[np.abs(lam - 1.0) > 1e-9]
    return float(np.abs(lam).max())


def largest_delay(sc: Scenario, A, B, psis, *, limit: int = 15, **kw) -> int:
    """The largest measurement delay (control steps, up to ``limit``) at which the loop is
    stable at every ``psi`` of ``psis``; -1 when it is not even without delay."""
    best = -1
    for d in range(limit + 1):
        if max(radius(transition(sc, A, B, psi=p, delay=d, **kw)) for p in psis) >= 1.0:
            break
        best = d
    return best
