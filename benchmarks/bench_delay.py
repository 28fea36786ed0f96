"""Why a delay breaks the barrier: the loop's stiffness against psi, and the delay it stands.

Run: ``python benchmarks/bench_delay.py [--arms]`` (prints markdown tables; asserts nothing;
``--arms``: the arms of ``examples/arms/`` with today's bending damping and the earlier one).

The paper's barrier term ``s1 / D`` has the stiffness ``1/psi^2`` at ``s1 = 0``: 1 N/m at
``psi = 1``, 10^4 N/m at ``psi_inf = 0.01``. For each ``psi`` the sampled loop of
``ilbc_practical`` on the nominal analytic plant is linearised (``linear_loop.py``) and the
largest measurement delay (ms, at the 1 kHz control rate) at which all its poles stay inside
the unit circle is found, with the barrier as printed (``barrier_stiffness = inf``, no bending
cap) and capped (the defaults), with the exact and with the differentiated velocity
(100 Hz). Then the same for the robustness family's plants at ``psi_inf``. Model terms are read
here for analysis only.
"""

from __future__ import annotations

import numpy as np

from linear_loop import largest_delay, linearise
from pmarm import Scenario
from pmarm.experiment import robustness_family

PSIS = (0.3, 0.1, 0.03, 0.01)


def uncapped(sc: Scenario) -> Scenario:
    """The barrier as printed (``g = 1``; the bending cap then adds nothing)."""
    return sc.replace(practical=sc.practical.replace(barrier_stiffness=np.inf))


def ms(sc: Scenario, A, B, psis, differentiated: bool) -> str:
    d = largest_delay(sc, A, B, psis, differentiated=differentiated)
    return f"{d} ms" if d >= 0 else "unstable at 0"


def main() -> None:
    sc = Scenario.paper_1khz()
    A, B, _ = linearise(sc)
    c = sc.practical
    print("| psi (m) | 1/psi^2 (N/m) | capped stiffness (N/m) | largest delay, barrier as "
          "printed: exact / differentiated | capped: exact / differentiated |")
    print("|---|---|---|---|---|")
    for psi in PSIS:
        row = []
        for s in (uncapped(sc), sc):
            row.append(" / ".join(ms(s, A, B, (psi,), dv) for dv in (False, True)))
        capped = min(1.0 / psi**2, c.barrier_stiffness)
        print(f"| {psi:g} | {1 / psi**2:.0f} | {capped:.0f} | {row[0]} | {row[1]} |", flush=True)
    print("\nRobustness family (analytic plants), at psi_inf, defaults:\n")
    print("| case | largest delay: exact / differentiated | barrier as printed: exact / "
          "differentiated |")
    print("|---|---|---|")
    for name, s in robustness_family(mujoco=False).items():
        A, B, _ = linearise(s)
        psi = (s.barrier.psi_inf,)
        cells = [" / ".join(ms(x, A, B, psi, dv) for dv in (False, True))
                 for x in (s, uncapped(s))]
        print(f"| {name} | {cells[0]} | {cells[1]} |", flush=True)


def arms() -> None:
    """The delay each arm of ``examples/arms/`` stands at ``psi_inf`` (ideal actuator, nominal
    plant), with the bending damping of today's default (19.7 per unit of lever on the first
    section, 13.8 on the outer ones) and with 19.7 on every section (the earlier default). The
    pneumatic stage's chambers are not in the linear model."""
    from pathlib import Path

    from pmarm.control.levers import DAMPING_PER_LEVER, per_lever

    print("\nThe arms of examples/arms/, at psi_inf (ideal actuator):\n")
    print("| arm | largest delay: exact / differentiated | with 19.7 on every section |")
    print("|---|---|---|")
    for f in sorted((Path(__file__).resolve().parents[1] / "examples" / "arms").glob("*.toml")):
        s = Scenario.from_toml(f)
        A, B, _ = linearise(s)
        psi = (s.barrier.psi_inf,)
        old = (0.0,) * s.n_base + tuple(c for c in per_lever(s.arm, DAMPING_PER_LEVER)
                                         for _ in range(4))
        earlier = s.replace(practical=s.practical.replace(damping=old))
        cells = [" / ".join(ms(x, A, B, psi, dv) for dv in (False, True)) for x in (s, earlier)]
        print(f"| {f.stem} | {cells[0]} | {cells[1]} |", flush=True)


if __name__ == "__main__":
    import sys

    if "--arms" in sys.argv:
        arms()
    else:
        main()
