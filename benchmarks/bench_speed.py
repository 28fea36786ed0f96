"""Speed of the compiled paths, each beside its numpy/Python reference measured in the same run.

Run: ``python benchmarks/bench_speed.py [--quick]`` (prints figures; nothing is asserted).

* controller step: the Python ``step()`` (reference, per call) and the same law in the compiled
  loop (``pmarm.control._kernels``; numba has no clock, so blocks of 100 steps are timed and
  divided: median and p99 over blocks);
* analytic plant step: the numba kernel called from the Python ``plant.step()``, the same kernel
  inside a compiled loop, and the kernel's source run by the interpreter
  (``NUMBA_DISABLE_JIT=1``, pure Python + numpy: the reference);
* one trial per controller: the Python reference loop and the compiled loop;
* scaling with the number of sections (1, 2, 4, 8) and with the number of time steps;
* batched FK: numpy ``Arm.forward`` and the compiled ``forward_batch``;
* ``pmarm reproduce``: wall time of the command, compiled and ``--engine reference``, and the
  first-run compilation (empty numba cache);
* sweep: 1,000 short trials, in one process and on an embedded Dask LocalCluster (threads,
  then processes).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from numba import njit

from pmarm import Arm, Scenario, run_trials
from pmarm.control import Memory, RefSample, make_controller
from pmarm.control._kernels import control_step
from pmarm.experiment import Sweep, make_cases, make_plant, run_sweep
from pmarm.kinematics import forward_batch
from pmarm.plants import _kernel

QUICK = "--quick" in sys.argv
NAMES = ("ilbc", "iilsmc", "pd", "ilbc_practical")


@njit(cache=True)
def _control_block(kind, laws, states, q, qd, xg, xgd, xgdd, psi, psid, dt, k0, k1, u):
    for k in range(k0, k1):
        control_step(kind, laws, states, k, q[k], qd[k], xg[k], xgd[k], xgdd[k], psi[k], psid[k],
                     dt, u)


@njit(cache=True)
def _plant_loop(q, qd, u, dt, n_sub, steps, model):
    work = _kernel.make_work(model.n_sec, q.shape[0])
    scratch = np.empty((7, q.shape[0]))
    t = 0.0
    for _ in range(steps):
        _kernel.rk4_into(t, q, qd, u, dt, n_sub, model, work, scratch)
        t += dt
    return q


def _pct(x):
    return f"median {np.median(x):7.2f} us, p99 {np.percentile(x, 99):7.2f} us"


def controller_latency(sc: Scenario, names=NAMES, title: str | None = None) -> None:
    if title is None:
        title = f"\n## Controller step, paper scenario (dt = {sc.dt} s), along a recorded ilbc trial"
    if title:
        print(title)
    ds = run_trials(sc, "ilbc", trials=1)
    q, qd, xg, xgd = (np.ascontiguousarray(ds[v].values[0]) for v in ("q", "qd", "x_ref", "x_ref_d"))
    xgdd = np.ascontiguousarray(np.gradient(xgd, sc.dt, axis=0))
    psi = ds["psi"].values
    psid = np.gradient(psi, sc.dt)
    n = len(psi) - 1
    for name in names:
        ctrl = make_controller(name, sc)
        st = ctrl.start(Memory(), n + 1, sc.dt)
        ref_t = np.empty(n)
        for k in range(n):
            r = RefSample(xg[k], xgd[k], xgdd[k], psi[k], psid[k])
            t0 = time.perf_counter()
            _, st = ctrl.step(k, k * sc.dt, q[k], qd[k], r, st)
            ref_t[k] = time.perf_counter() - t0
        st = ctrl.start(Memory(), n + 1, sc.dt)
        args = ctrl.kernel(st)
        u = np.zeros(sc.n)
        _control_block(*args, q, qd, xg, xgd, xgdd, psi, psid, sc.dt, 0, 1, u)
        st = ctrl.start(Memory(), n + 1, sc.dt)
        args = ctrl.kernel(st)
        blocks = []
        for k0 in range(0, n - 100, 100):
            t0 = time.perf_counter()
            _control_block(*args, q, qd, xg, xgd, xgdd, psi, psid, sc.dt, k0, k0 + 100, u)
            blocks.append((time.perf_counter() - t0) / 100)
        print(f"{name + f' ({sc.arm.n_sections} sec.)':>24}  Python step() {_pct(ref_t * 1e6)}  |  "
              f"compiled loop {_pct(np.array(blocks) * 1e6)}")


def _interpreted_plant_step(sections: int, steps: int) -> float:
    """us per plant step with the kernel's source interpreted (NUMBA_DISABLE_JIT=1)."""
    code = ("import time, numpy as np; from pmarm import Scenario; from pmarm.experiment import "
            f"make_plant; sc = Scenario.paper().with_sections({sections}); p = make_plant(sc); "
            "u = np.zeros(sc.n); p.step(u, sc.dt); t = time.perf_counter()\n"
            f"for _ in range({steps}): p.step(u, sc.dt)\n"
            f"print((time.perf_counter() - t) / {steps} * 1e6)")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def plant_step(sections: int, steps: int = 4000) -> tuple[float, float, float]:
    sc = Scenario.paper().with_sections(sections)
    plant = make_plant(sc)
    plant.reset(np.asarray(sc.q0, float), np.asarray(sc.qd0, float))
    u = np.full(sc.n, 0.5)
    plant.step(u, sc.dt)
    t0 = time.perf_counter()
    for _ in range(steps):
        plant.step(u, sc.dt)
    py = (time.perf_counter() - t0) / steps * 1e6
    q, qd = plant.state()
    _plant_loop(q.copy(), qd.copy(), u, sc.dt, 1, 1, plant.kernel_model)
    t0 = time.perf_counter()
    _plant_loop(q.copy(), qd.copy(), u, sc.dt, 1, steps, plant.kernel_model)
    loop = (time.perf_counter() - t0) / steps * 1e6
    interp = _interpreted_plant_step(sections, 3 if sections > 2 else 10)
    return interp, py, loop


def trial_time(sc: Scenario, name: str, engine: str) -> float:
    run_trials(sc.replace(T=sc.rho + 0.1), name, trials=1, engine=engine)  # warm
    t0 = time.perf_counter()
    run_trials(sc, name, trials=1, engine=engine)
    return time.perf_counter() - t0


def scaling() -> None:
    print("\n## Analytic plant step (RK4, 0.5 ms) and its growth with the number of sections")
    print("sections | interpreted reference | compiled, called from Python | compiled loop")
    for n in (1, 2, 4, 8):
        interp, py, loop = plant_step(n)
        print(f"{n:>8} | {interp:>12.0f} us | {py:>12.1f} us | {loop:>8.1f} us")
    print("\n## Proposed-controller step against the number of sections (1 s trials)")
    for n in (1, 2, 4, 8):
        controller_latency(Scenario.paper().with_sections(n).replace(T=1.0), ("ilbc",), title="")
    print("\n## One trial of the proposed controller (ilbc) against the number of sections and steps")
    print("sections | T (s) | steps | Python reference loop | compiled loop | us per step (compiled)")
    for n in (1, 2, 4, 8):
        for T in ((1.0,) if n != 2 else (1.0, 2.0, 4.0)):
            sc = Scenario.paper().with_sections(n).replace(T=T)
            ref = trial_time(sc, "ilbc", "reference")
            fast = trial_time(sc, "ilbc", "compiled")
            print(f"{n:>8} | {T:>5} | {sc.n_steps:>5} | {ref:>8.2f} s | {fast:>8.3f} s | "
                  f"{fast / sc.n_steps * 1e6:6.1f}")
    print("\n## Batched FK (PMA lengths -> tip pose)")
    print("sections | configurations | numpy Arm.forward | compiled forward_batch")
    rng = np.random.default_rng(0)
    for n in (1, 2, 4, 8):
        arm = Arm(sections=Arm.paper().sections[:1] * n, connectors=(0.05,) * (n - 1))
        m = 200_000 if QUICK else 1_000_000
        lengths = rng.uniform(0.17, 0.26, (m, arm.n_pma))
        forward_batch(arm, lengths[:10])
        t0 = time.perf_counter()
        arm.forward(lengths)
        a = time.perf_counter() - t0
        t0 = time.perf_counter()
        forward_batch(arm, lengths)
        b = time.perf_counter() - t0
        print(f"{n:>8} | {m:>13,} | {m / a:>12,.0f} /s | {m / b:>12,.0f} /s")


def trials_per_controller() -> None:
    sc = Scenario.paper()
    print(f"\n## One {sc.T} s paper trial per controller")
    for name in NAMES:
        ref = trial_time(sc, name, "reference")
        fast = trial_time(sc, name, "compiled")
        print(f"{name:>15}: Python reference loop {ref:6.2f} s | compiled loop {fast:6.3f} s")


def reproduce() -> None:
    print("\n## pmarm reproduce (paper scenario, analytic plant, dt = 0.5 ms, 10 trials)")
    with tempfile.TemporaryDirectory() as tmp:
        for label, extra in (("3 paper controllers", ["--controllers", "ilbc", "iilsmc", "pd"]),
                             ("default (4 controllers)", [])):
            for engine in ("compiled", "reference"):
                if engine == "reference" and QUICK:
                    continue
                t0 = time.perf_counter()
                subprocess.run(["pmarm", "reproduce", "--out", f"{tmp}/{engine}", "--engine",
                                engine, *extra], check=True, capture_output=True)
                print(f"{label:>24}, {engine:>9}: {time.perf_counter() - t0:6.1f} s wall")
        env = dict(os.environ, NUMBA_CACHE_DIR=f"{tmp}/cache")
        t0 = time.perf_counter()
        subprocess.run(["pmarm", "reproduce", "--out", f"{tmp}/cold", "--controllers", "ilbc",
                        "iilsmc", "pd"], check=True, capture_output=True, env=env)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run(["pmarm", "reproduce", "--out", f"{tmp}/warm", "--controllers", "ilbc",
                        "iilsmc", "pd"], check=True, capture_output=True, env=env)
        warm = time.perf_counter() - t0
        print(f"first run with an empty numba cache: {cold:.1f} s; the same run again: {warm:.1f} s "
              f"(compilation about {cold - warm:.0f} s, cached after)")


def sweep() -> None:
    n = 200 if QUICK else 1000
    base = Scenario.paper().replace(T=1.0)
    cases = make_cases(sample={"cases": n, "seed": 0, "disturbance.amplitude": [0.0, 1.0],
                               "ilbc.k2": [10.0, 40.0]})
    sw = Sweep(base, "ilbc", tuple(cases), trials=1)
    print(f"\n## Sweep: {n} trials of {base.T} s (ilbc, random gains and disturbances)")
    t0 = time.perf_counter()
    run_sweep(sw, scheduler="inprocess")
    one = time.perf_counter() - t0
    print(f"single process, no Dask: {one:6.1f} s = {n / one:6.1f} trials/s")
    for processes in (False, True):
        t0 = time.perf_counter()
        run_sweep(sw, processes=processes)  # embedded LocalCluster, one worker per core
        dask = time.perf_counter() - t0
        kind = "worker processes" if processes else "worker threads"
        print(f"LocalCluster, {os.cpu_count()} {kind} (start-up included): {dask:6.1f} s = "
              f"{n / dask:6.1f} trials/s")


def main() -> None:
    print(f"pmarm speed benchmark on {os.cpu_count()} cores{' (quick)' if QUICK else ''}")
    controller_latency(Scenario.paper())
    trials_per_controller()
    scaling()
    reproduce()
    sweep()


if __name__ == "__main__":
    main()
