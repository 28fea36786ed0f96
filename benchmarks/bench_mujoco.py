"""MuJoCo plant speed: microseconds per physics step and real-time factor for 5, 10, 20 disks.

Run: ``python benchmarks/bench_mujoco.py`` (needs ``pip install 'pmarm[mujoco]'``; prints
figures, asserts nothing). Beside pmarm's ``plant.step()`` it prints the bare ``mj_step`` of the
same model (the engine's own cost). "with controller" runs one paper-scenario trial of the
proposed controller (Python ``step()`` at 0.5 ms; the compiled loop is for the analytic plant).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from pmarm import Scenario, run_trials
from pmarm.plants.mujoco import MujocoPlant


def main() -> None:
    sc = Scenario.paper()
    for n_disks in (5, 10, 20):
        plant = MujocoPlant(sc.arm_model(), sc.analytic, n_disks=n_disks, physics_dt=5e-4)
        plant.reset(np.asarray(sc.q0), np.asarray(sc.qd0))
        steps = 4000
        t0 = time.perf_counter()
        for _ in range(steps // 10):
            plant.step(np.zeros(sc.n), 5e-3)  # 10 physics steps a call
        wall = time.perf_counter() - t0
        us = wall / steps * 1e6
        print(f"{n_disks:>3} disks/section: {us:6.1f} us per physics step, real-time factor "
              f"{5e-4 * steps / wall:5.1f} (plant alone)")
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(plant.model, plant.data)  # the engine alone, no pmarm wrapper
        raw = (time.perf_counter() - t0) / steps * 1e6
        print(f"{'':>3}                  bare mujoco.mj_step: {raw:6.1f} us per physics step")
        t0 = time.perf_counter()
        run_trials(sc.replace(plant="mujoco", mujoco_disks=n_disks), "ilbc", trials=1)
        wall = time.perf_counter() - t0
        print(f"{'':>3}                  with the proposed controller: {sc.T} s trial in "
              f"{wall:.2f} s, real-time factor {sc.T / wall:.2f}")
    print("sections (10 disks each): us per physics step, plant.step() | bare mj_step")
    for n in (1, 2, 4, 8):
        s = Scenario.paper().with_sections(n)
        plant = MujocoPlant(s.arm_model(), s.analytic, n_disks=10, physics_dt=5e-4)
        plant.reset(np.asarray(s.q0), np.asarray(s.qd0))
        t0 = time.perf_counter()
        for _ in range(200):
            plant.step(np.zeros(s.n), 5e-3)
        wrapped = (time.perf_counter() - t0) / 2000 * 1e6
        t0 = time.perf_counter()
        for _ in range(2000):
            mujoco.mj_step(plant.model, plant.data)
        raw = (time.perf_counter() - t0) / 2000 * 1e6
        print(f"{n:>8}: {wrapped:7.1f} us | {raw:7.1f} us (real-time factor {500 / wrapped:.1f})")


if __name__ == "__main__":
    main()
