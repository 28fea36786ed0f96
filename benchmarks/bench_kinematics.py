"""Kinematics speed: batched FK throughput and single-call latency of FK and each IK.

Run: ``python benchmarks/bench_kinematics.py`` (prints a table; nothing is asserted).
"""

from __future__ import annotations

import time

import numpy as np

from pmarm import Arm


def _latency(fn, repeat: int) -> tuple[float, float]:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), float(np.max(times))


def main() -> None:
    arm = Arm.paper()
    rng = np.random.default_rng(0)
    n = 1_000_000
    q = np.stack([rng.uniform(-0.4, 0.4, (n, 2)), rng.uniform(-0.4, 0.4, (n, 2)),
                  rng.uniform(0.19, 0.24, (n, 2))], -1)[:, :, [0, 1, 2]]
    lengths = arm.lengths_from_arc(q)
    arm.forward(lengths[:1000])
    t0 = time.perf_counter()
    arm.forward(lengths)
    dt = time.perf_counter() - t0
    print(f"batched FK, {n:,} 2-section configurations: {dt:.3f} s = {n / dt:,.0f} configurations/s")
    t0 = time.perf_counter()
    arm.jacobian(lengths[:100_000])
    dt = time.perf_counter() - t0
    print(f"batched Jacobian, 100,000 configurations: {dt:.3f} s = {1e5 / dt:,.0f} /s")

    one = lengths[0]
    arm.inverse(arm.forward(one)[:3, 3])  # warm-up: imports the optimiser once
    med, worst = _latency(lambda: arm.forward(one), 2000)
    print(f"single FK call: median {med * 1e6:.1f} us, max {worst * 1e6:.1f} us")
    p = arm.forward(lengths[:200])
    sec = Arm(sections=arm.sections[:1])
    p1 = sec.forward(lengths[:1, :4])[0, :3, 3]
    med, worst = _latency(lambda: sec.inverse(p1), 2000)
    print(f"closed-form single-section IK: median {med * 1e6:.1f} us, max {worst * 1e6:.1f} us")
    med, worst = _latency(lambda: arm.inverse_from_frames(arm.frames(one)), 2000)
    print(f"closed-form chain IK from plate frames: median {med * 1e6:.1f} us, max {worst * 1e6:.1f} us")
    times = []
    for k in range(200):
        t0 = time.perf_counter()
        arm.inverse(p[k, :3, 3])
        times.append(time.perf_counter() - t0)
    print(f"numerical full-arm position IK (200 targets): median {np.median(times) * 1e3:.2f} ms, "
          f"max {np.max(times) * 1e3:.2f} ms")
    times = []
    for k in range(50):
        t0 = time.perf_counter()
        arm.inverse(p[k])
        times.append(time.perf_counter() - t0)
    print(f"numerical full-arm pose IK (50 targets): median {np.median(times) * 1e3:.2f} ms, "
          f"max {np.max(times) * 1e3:.2f} ms")
    t0 = time.perf_counter()
    arm.inverse(p[:, :3, 3])
    dt = time.perf_counter() - t0
    print(f"numerical position IK, one batched call of 200 targets: {dt * 1e3 / 200:.2f} ms per target")


if __name__ == "__main__":
    main()
