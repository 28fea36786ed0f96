"""Why learning stalled on long arms: the closed loop's bending modes, linearised.

Run: ``python benchmarks/bench_modes.py`` (prints a markdown table; asserts nothing).

For arms of 1-4 paper sections on either base, the analytic plant is linearised (central
differences of its public ``acceleration``) about the mid-range straight arm under the peak tip
force of ``Scenario.paper_1khz()`` (9 N, no disturbance), and closed with the linear part of
``ilbc_practical``'s feedback once ``psi`` has shrunk to ``psi_inf`` (``linear_loop.py``),
sampled with a zero-order hold at the 1 kHz control step, with and without the low-frequency
damping (``practical.damping`` through the first-order low-pass at ``practical.f_damping``,
on each section's bending directions). Columns:
the smallest eigenvalue of the open loop's stiffness (N/m; negative: the tip force buckles
the arm), the largest closed-loop pole magnitude (< 1: stable) and the smallest damping ratio of
the modes below 8 Hz with its frequency. Model terms are read here for analysis only;
controllers never see them.
"""

from __future__ import annotations

import numpy as np

from linear_loop import linearise, radius, transition
from pmarm import Scenario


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
                T = transition(sc, A, B, psi=sc.barrier.psi_inf, damping=damping)
                z = np.linalg.eigvals(T)
                z = z[np.abs(z - 1.0) > 1e-9]  # not the integrator states no channel drives
                s = np.log(z.astype(complex)) / sc.dt
                f = np.abs(s.imag) / (2 * np.pi)
                zeta = -s.real / np.maximum(np.abs(s), 1e-12)
                low = (f < 8.0) & (f > 1e-3)  # oscillatory modes below 8 Hz
                worst = "none | -"
                if low.any():
                    j = np.flatnonzero(low)[np.argmin(zeta[low])]
                    worst = f"{zeta[j]:.3f} | {f[j]:.2f}"
                print(f"| {N} | {kind} | {kmin:.0f} | {'on' if damping else 'off'} | "
                      f"{radius(T):.6f} | {worst} |", flush=True)


if __name__ == "__main__":
    main()
