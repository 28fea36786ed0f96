"""MuJoCo plant: cost and accuracy against sections and disks per section.

Run: ``python benchmarks/bench_mujoco.py [--quick]`` (needs ``pip install 'pmarm[mujoco]'``;
prints markdown tables, asserts nothing; ``--quick`` measures fewer cases).

* **Disks**: for arms of 1, 2 and 4 paper sections, microseconds per physics step (0.5 ms) of
  ``plant.step()``, the real-time factor, and the *arc error*: with gravity off and constant PMA
  forces that bend and stretch every section, the arm is left to settle (8 s); the error is the
  largest distance between a top plate of the MuJoCo chain and the PCC forward kinematics of
  the tendon lengths MuJoCo measures (``Arm.frames`` of their projection on the PCC manifold).
* **Sections** at the default disk count: microseconds per physics step, ``plant.step()``
  and the bare ``mujoco.mj_step``, for 1, 2, 4 and 8 sections; and one 5 s paper-scenario trial
  of ``ilbc_practical`` at 1 kHz (the Python ``step()``; the compiled loop is for the analytic
  plant).
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from pmarm import Scenario, run_trials
from pmarm.plants import AnalyticParams
from pmarm.plants.mujoco import DEFAULT_DISKS, MujocoPlant


def step_cost(plant: MujocoPlant, n: int, steps: int = 1000) -> float:
    """Microseconds per physics step of ``plant.step()`` at rest inputs."""
    t0 = time.perf_counter()
    for _ in range(steps // 10):
        plant.step(np.zeros(n), 10 * plant.physics_dt)
    return (time.perf_counter() - t0) / steps * 1e6


def arc_error(n_sections: int, n_disks: int, settle: float = 8.0) -> float:
    """Largest top-plate distance (m) from the PCC kinematics of the measured tendon lengths,
    settled under constant forces with gravity off."""
    sc = Scenario.paper().with_sections(n_sections)
    plant = MujocoPlant(sc.arm_model(), AnalyticParams(gravity=0.0), n_disks=n_disks,
                        physics_dt=5e-4)
    arm = plant.arm
    plant.reset(np.asarray(sc.q0), np.zeros(sc.n))
    u = np.zeros(sc.n)
    u[2:] = np.tile([4.0, -2.0, -3.0, 1.5], n_sections)  # bend both ways, stretch
    for _ in range(int(settle / 0.25)):
        plant.step(u, 0.25)
    q, _ = plant.state()
    predicted = plant.arm_base_frame() @ arm.frames(arm.project(q[2:])[0])
    return float(np.linalg.norm(predicted[:, :3, 3] - plant.plate_frames()[:, :3, 3],
                                axis=1).max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    disks = (3, 4, 6, 10) if args.quick else (3, 4, 5, 6, 8, 10, 20)
    print("## Disks per section: cost and arc error\n")
    print("| sections | disks | us / physics step | real-time factor | arc error (mm) |")
    print("|---|---|---|---|---|")
    for n in (1, 2, 4):
        sc = Scenario.paper().with_sections(n)
        for k in disks:
            plant = MujocoPlant(sc.arm_model(), sc.analytic, n_disks=k, physics_dt=5e-4)
            plant.reset(np.asarray(sc.q0), np.asarray(sc.qd0))
            us = step_cost(plant, sc.n)
            err = arc_error(n, k)
            mark = " (default)" if k == DEFAULT_DISKS else ""
            print(f"| {n} | {k}{mark} | {us:.1f} | {500 / us:.2f} | {1e3 * err:.3f} |",
                  flush=True)
    print(f"\n## Sections at the default {DEFAULT_DISKS} disks\n")
    print("| sections | plant.step() us | bare mj_step us | real-time factor | "
          "ilbc_practical 5 s trial at 1 kHz (s) |")
    print("|---|---|---|---|---|")
    for n in (1, 2, 4, 8):
        s = Scenario.paper_1khz().with_sections(n).replace(plant="mujoco")
        plant = MujocoPlant(s.arm_model(), s.analytic, n_disks=s.mujoco_disks, physics_dt=5e-4)
        plant.reset(np.asarray(s.q0), np.asarray(s.qd0))
        wrapped = step_cost(plant, s.n, 2000)
        t0 = time.perf_counter()
        for _ in range(2000):
            mujoco.mj_step(plant.model, plant.data)
        raw = (time.perf_counter() - t0) / 2000 * 1e6
        trial = "-"
        if n <= 4 and not args.quick:
            t0 = time.perf_counter()
            run_trials(s, "ilbc_practical", trials=1)
            trial = f"{time.perf_counter() - t0:.2f}"
        print(f"| {n} | {wrapped:.1f} | {raw:.1f} | {500 / wrapped:.2f} | {trial} |", flush=True)


if __name__ == "__main__":
    main()
