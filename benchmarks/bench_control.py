"""Controller step latency and reproduction wall time.

Run: ``python benchmarks/bench_control.py`` (prints figures; nothing is asserted).
Measures, on the paper scenario, the Python-callable ``step()`` of each controller (median and
p99 over every sample of one trial, reference path in numpy), the analytic plant's ``step()``
at the scenario's control step, the wall time of one full trial per controller (the compiled
loop, as ``run_trials`` picks it), and the wall time per trial of ``ilbc_practical`` on
``Scenario.paper_1khz()``. ``bench_speed.py`` sets each figure beside its reference.
"""

from __future__ import annotations

import time

import numpy as np

from pmarm import Scenario, run_trials
from pmarm.control import Memory, RefSample, make_controller
from pmarm.control.reconstruction import reconstruct
from pmarm.experiment import make_plant
from pmarm.experiment.reference import build_reference


def step_latency(name: str, sc: Scenario) -> np.ndarray:
    ref = build_reference(sc)
    plant = make_plant(sc)
    plant.reset(np.asarray(sc.q0), np.asarray(sc.qd0))
    x1, x2 = plant.state()
    xg, xgd, xgdd = reconstruct(ref.t, ref.xc, ref.xcd, ref.xcdd, x1, x2, sc.rho, sc.reconstruction)
    bound = sc.barrier.build()
    psi, psid = bound(ref.t), bound.derivative(ref.t)
    ctrl = make_controller(name, sc)
    state = ctrl.start(Memory(), len(ref.t), sc.dt)
    times = np.empty(len(ref.t) - 1)
    for k in range(len(ref.t) - 1):
        q, qd = plant.state()
        r = RefSample(xg[k], xgd[k], xgdd[k], psi[k], psid[k])
        t0 = time.perf_counter()
        u, state = ctrl.step(k, ref.t[k], q, qd, r, state)
        times[k] = time.perf_counter() - t0
        plant.step(u, sc.dt)
    return times


def main() -> None:
    sc = Scenario.paper()
    print(f"paper scenario: dt = {sc.dt} s, physics_dt = {sc.physics_dt} s, T = {sc.T} s")
    for name in ("ilbc", "iilsmc", "pd", "ilbc_practical"):
        t = step_latency(name, sc.replace(T=2.0) if name == "pd" else sc) * 1e6
        print(f"{name:>7} step(): median {np.median(t):6.1f} us, p99 {np.percentile(t, 99):6.1f} us"
              f" ({t.size} samples)")
    plant = make_plant(sc)
    plant.step(np.zeros(sc.n), sc.dt)
    t0 = time.perf_counter()
    for _ in range(2000):
        plant.step(np.zeros(sc.n), sc.dt)
    print(f"analytic plant step({sc.dt} s): {(time.perf_counter() - t0) / 2000 * 1e6:.1f} us")
    for name in ("ilbc", "iilsmc", "pd", "ilbc_practical"):
        t0 = time.perf_counter()
        run_trials(sc, name, trials=1)
        print(f"one {sc.T} s trial, {name}: {time.perf_counter() - t0:.2f} s wall")
    fast = Scenario.paper_1khz()
    t0 = time.perf_counter()
    run_trials(fast, "ilbc_practical", trials=3)
    print(f"paper_1khz (dt = {fast.dt} s, physics {fast.physics_dt} s), ilbc_practical: "
          f"{(time.perf_counter() - t0) / 3:.2f} s wall per {fast.T} s trial")
    t = step_latency("ilbc_practical", fast) * 1e6
    print(f"ilbc_practical step() at 1 kHz: median {np.median(t):.1f} us, "
          f"p99 {np.percentile(t, 99):.1f} us")


if __name__ == "__main__":
    main()
