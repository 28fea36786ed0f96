"""Arms of 1-8 sections on both bases: the controller step and the trial, compiled.

Run: ``python benchmarks/bench_arms.py`` (prints figures; asserts nothing; the MuJoCo plant's
cost against sections and disks is ``bench_mujoco.py``). For ``Scenario.paper_1khz()`` on
``N`` copies of the paper's section, SCARA and fixed base: the ``ilbc_practical`` step inside
the compiled loop and in Python (``bench_speed.controller_latency``, along a recorded trial),
and the wall time of one 5 s trial at 1 kHz on the analytic plant (compiled loop, cache warm).
"""

from __future__ import annotations

import time

from bench_speed import controller_latency
from pmarm import Scenario, run_trials


def main() -> None:
    print("## ilbc_practical step (1 s trials, dt = 1 ms)")
    for kind in ("scara", "fixed"):
        for n in (1, 2, 4, 8):
            sc = Scenario.paper_1khz().with_sections(n).replace(T=1.0)
            sc = sc.replace(base=sc.base.replace(kind=kind))
            print(f"{kind}:", end="")
            controller_latency(sc, ("ilbc_practical",), title="")
    print("\n## One 5 s trial of ilbc_practical at 1 kHz, analytic plant, compiled loop")
    print("| sections | base | channels | wall (s) | real-time factor |")
    print("|---|---|---|---|---|")
    for n in (1, 2, 4, 8):
        for kind in ("scara", "fixed"):
            sc = Scenario.paper_1khz().with_sections(n)
            sc = sc.replace(base=sc.base.replace(kind=kind))
            run_trials(sc.replace(T=1.0), "ilbc_practical", trials=1)  # compile / warm
            t0 = time.perf_counter()
            run_trials(sc, "ilbc_practical", trials=1)
            wall = time.perf_counter() - t0
            print(f"| {n} | {kind} | {sc.n} | {wall:.3f} | {sc.T / wall:.1f} |", flush=True)


if __name__ == "__main__":
    main()
