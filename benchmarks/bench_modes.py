"""Why learning stalled on long arms: the closed loop's bending modes, linearised.

Run: ``python benchmarks/bench_modes.py`` (prints a markdown table; asserts nothing).

For arms of 1-4 paper sections on either base, the analytic plant is linearised (central
differences of its public ``acceleration``) about the mid-range straight arm under the peak tip
force of ``Scenario.paper_1khz()`` (9 N, no disturbance), and closed with the linear part of
``ilbc_practical``'s feedback once ``psi`` has shrunk to ``psi_inf`` (stiffness
``1/psi_inf^2 + k2 (k1 psi_inf^2 + Q1)``, velocity gain ``k2``), sampled with a zero-order hold
at the 1 kHz control step, with and without the low-frequency damping
(``practical.damping`` through the first-order low-pass at ``practical.f_damping``). Columns:
the smallest eigenvalue of the open loop's stiffness (N/m; negative: the tip force buckles
the arm), the largest closed-loop pole magnitude (< 1: stable) and the smallest damping ratio of
the modes below 8 Hz with its frequency. Model terms are read here for analysis only;
controllers never see them.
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


def closed_loop(sc: Scenario, A, B, damping: bool):
    """Poles (z-plane) of the sampled loop at ``psi = psi_inf``."""
    n, dt, c = sc.n, sc.dt, sc.practical
    psi = sc.barrier.psi_inf
    Z = sl.expm(np.block([[A, B], [np.zeros((n, 3 * n))]]) * dt)
    Ad, Bd = Z[:2 * n, :2 * n], Z[:2 * n, 2 * n:]
    kp = 1 / psi**2 + c.k2 * (c.k1 * psi**2 + c.Q1)
    K = np.hstack([kp * np.eye(n), c.k2 * np.eye(n)])
    G = np.diag(c.damping) if damping else np.zeros((n, n))
    a = 1.0 - np.exp(-2 * np.pi * c.f_damping * dt)
    # state [x; v; w] with w the low-passed velocity (w = -vf: the reference is still):
    # u_k = -K [x; v]_k - G w_k,  w_k = (1 - a) w_{k-1} + a v_k
    Acl = np.zeros((3 * n, 3 * n))
    Acl[:2 * n, :2 * n] = Ad - Bd @ K
    Acl[:2 * n, 2 * n:] = -(1 - a) * (Bd @ G)
    Acl[:2 * n, n:2 * n] -= a * (Bd @ G)
    Acl[2 * n:, n:2 * n] = a * np.eye(n)
    Acl[2 * n:, 2 * n:] = (1 - a) * np.eye(n)
    return np.linalg.eigvals(Acl)


def main() -> None:
    print("| sections | base | open-loop stiffness min (N/m) | damping | max pole |z| | "
          "least damping ratio (< 8 Hz) | at (Hz) |")
    print("|---|---|---|---|---|---|---|")
    base = Scenario.paper_1khz()
    for N in (1, 2, 3, 4):
        for kind in ("scara", "fixed"):
            sc = base.with_sections(N)
            sc = sc.replace(base=sc.base.replace(kind=kind),
                            disturbance=sc.disturbance.replace(offset=0.0, slope=0.0,
                                                               amplitude=0.0),
                            force=sc.force.replace(mean=sc.force.mean + sc.force.amplitude,
                                                   amplitude=0.0))
            A, B, M = linearise(sc)
            Kol = -M @ A[sc.n:, :sc.n]
            kmin = np.linalg.eigvalsh(0.5 * (Kol + Kol.T)).min()
            for damping in (False, True):
                z = closed_loop(sc, A, B, damping)
                s = np.log(z.astype(complex)) / sc.dt
                f = np.abs(s.imag) / (2 * np.pi)
                zeta = -s.real / np.maximum(np.abs(s), 1e-12)
                low = (f < 8.0) & (f > 1e-3)  # oscillatory modes below 8 Hz
                worst = "none | -"
                if low.any():
                    j = np.flatnonzero(low)[np.argmin(zeta[low])]
                    worst = f"{zeta[j]:.3f} | {f[j]:.2f}"
                print(f"| {N} | {kind} | {kmin:.0f} | {'on' if damping else 'off'} | "
                      f"{np.abs(z).max():.5f} | {worst} |", flush=True)


if __name__ == "__main__":
    main()
