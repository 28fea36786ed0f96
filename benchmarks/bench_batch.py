"""Simulated seconds per wall second of the Gymnasium vector environment, by batch size and arm.

Run: ``python benchmarks/bench_batch.py [--batches 1 8 64 256] [--sections 1 2 4]
[--seconds S]`` (prints a table; nothing is asserted).

Protocol: ``pmarm/Track-v0``'s vector entry point (:class:`pmarm.envs.TrackVectorEnv`) with
``num_envs`` = the batch, on the paper's scenario with 1, 2 or 4 sections on the SCARA base
(``Scenario.paper().with_sections(N)``: the ideal actuator, the exact sensor, the paper's
physics, classical RK4 at 0.5 ms with the control step of 0.5 ms) and 1 s trials (episodes),
so the memory of a batch of 1024 stays small; the environments are reset with ``seed=0`` (arm
``i`` seeded ``i``) before the clock starts, then stepped with uniform random actions in
``[-0.1, 0.1]`` (one ``step()`` of the vector env per control step; next-step autoresets
inside the clock, as in training). Simulated seconds = batch x steps x dt. Each case runs for
about ``--seconds`` of wall (at least 20 steps). The batch-1 column is the same vector env
with one arm.

For comparison (their protocol, not rerun here): SoRoMoX, a 2-segment piecewise-constant-
strain arm, reports 0.099 simulated s per wall s at batch 1 and 53.6 at batch 1024 (GPU, FP64,
Tsit5 at 0.1 ms), and 3 s of a planar PCS in 4.18 s on a laptop CPU. The differences: their
model is a PCS rod, ours a PCC arm in PMA-length coordinates with a SCARA base; their step is
adaptive-order Tsit5 at 0.1 ms, ours fixed RK4 at 0.5 ms; their batch runs on a GPU, ours on
this machine's cores; our figure includes the environment's API (observation, reward, checks).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def rate(n_sections: int, batch: int, seconds: float) -> tuple[float, int]:
    """(simulated s per wall s, steps timed) of ``batch`` arms of ``n_sections`` sections."""
    from pmarm import Scenario
    from pmarm.envs import TrackVectorEnv

    sc = Scenario.paper().with_sections(n_sections).replace(T=1.0, rho=0.3)
    env = TrackVectorEnv(batch, sc)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.1, 0.1, (64,) + env.action_space.shape)
    env.step(actions[0])  # warm: the compiled kernels loaded
    steps, t0 = 0, time.perf_counter()
    while steps < 20 or time.perf_counter() - t0 < seconds:
        env.step(actions[steps % 64])
        steps += 1
    wall = time.perf_counter() - t0
    return batch * steps * env.dt / wall, steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 8, 64, 256])
    ap.add_argument("--sections", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    print(f"pmarm/Track-v0 vector env, {os.cpu_count()} cores, RK4 at 0.5 ms, control 0.5 ms, "
          f"1 s episodes; simulated s per wall s (x batch 1)")
    print(f"{'sections':>8s}" + "".join(f"{'batch ' + str(b):>18s}" for b in args.batches))
    for n in args.sections:
        cells, base = [], None
        for b in args.batches:
            r, _ = rate(n, b, args.seconds)
            base = r if base is None else base
            cells.append(f"{r:9.2f} (x{r / base:4.1f})")
        print(f"{n:8d}" + "".join(f"{c:>18s}" for c in cells))


if __name__ == "__main__":
    main()
