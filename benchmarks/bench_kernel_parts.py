"""Where a compiled sample's time goes: each piece of the plant kernel called from a compiled loop.

Run: ``python benchmarks/bench_kernel_parts.py [--sections N]`` (prints figures; nothing is
asserted). On the paper arm (or N sections on the SCARA) at its initial state with a small
velocity, 20,000 calls each of the kinematics pass (``chain_into``), the model's terms
(``terms_into``: the pass plus ``M``, ``C q'``, ``G``), one evaluation of the acceleration
(``accel_into``: the terms plus the map to PMA coordinates, springs, disturbance, Cholesky) and
one RK4 step (``rk4_into``: four of them), from loops compiled here; then the compiled trial
loop's time per sample for ``ilbc_practical``, ``ilbc`` and ``iilsmc`` (best of 3 trials).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from pmarm.experiment import Scenario, _compiled, run_trials
from pmarm.experiment.plant import make_plant
from pmarm.plants import _kernel as K


@njit
def _chain(m, q, qd, N):
    work = K.make_work(m.n_sec, q.shape[0])
    x, xd = m.Tm @ q, m.Tm @ qd
    for _ in range(N):
        K.chain_into(x, xd, m.n_sec, m.conn, m.com, m.a1, m.a2, work)


@njit
def _terms(m, q, qd, N):
    work = K.make_work(m.n_sec, q.shape[0])
    x, xd = m.Tm @ q, m.Tm @ qd
    for _ in range(N):
        K.terms_into(x, xd, m.n_sec, m.conn, m.com, m.a1, m.a2, m.mass, m.inertia, m.g, work)


@njit
def _accel(m, q, qd, N):
    n = q.shape[0]
    work, out, u = K.make_work(m.n_sec, n), np.empty(n), np.zeros(n)
    for _ in range(N):
        K.accel_into(0.0, q, qd, u, m, work, out)


@njit
def _rk4(m, q, qd, N):
    n = q.shape[0]
    work, scratch, u = K.make_work(m.n_sec, n), np.empty((7, n)), np.zeros(n)
    qq, qqd = q.copy(), qd.copy()
    for _ in range(N):
        qq[:] = q
        qqd[:] = qd
        K.rk4_into(0.0, qq, qqd, u, 0.0005, 1, m, work, scratch)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sections", type=int, default=2)
    args = ap.parse_args()
    sc = Scenario.paper().with_sections(args.sections)
    plant = make_plant(sc)
    m = plant.kernel_model
    q, qd = plant.state()
    qd = qd + 0.01
    N = 20_000
    for name, fn in (("chain_into", _chain), ("terms_into", _terms), ("accel_into", _accel),
                     ("rk4_into", _rk4)):
        fn(m, q, qd, 10)  # compile
        t0 = time.perf_counter()
        fn(m, q, qd, N)
        print(f"{name:12s} {(time.perf_counter() - t0) / N * 1e6:7.2f} us per call")
    loop = _compiled.trial_loop
    seconds = []

    def timed(*a):
        t0 = time.perf_counter()
        out = loop(*a)
        seconds.append(time.perf_counter() - t0)
        return out

    _compiled.trial_loop = timed
    try:
        for name in ("ilbc_practical", "ilbc", "iilsmc"):
            seconds.clear()
            run_trials(sc.replace(trials=3), name, engine="compiled")
            n = round(sc.T / sc.dt)
            print(f"trial loop, {name:14s} {min(seconds) / n * 1e6:7.2f} us per sample")
    finally:
        _compiled.trial_loop = loop


if __name__ == "__main__":
    main()
