"""Printed against tuned gains, on the nominal plant and the robustness family.

Run: ``python benchmarks/bench_comparison.py [--no-mujoco] [--trials N] [--workers W]``
(prints markdown tables; nothing is asserted). For every case of
:func:`pmarm.experiment.robustness_family` built on ``Scenario.paper()`` (the printed gains) and
on ``Scenario.paper_tuned()`` (the gains of the equal-effort tuning on the nominal plant,
:mod:`pmarm.experiment.tuning`), each of ``ilbc``, ``iilsmc``, ``pd`` and ``ilbc_practical``
runs the scenario's 10 trials, and the model-based bound ``computed_torque`` one trial (it does
not learn; tuned gains only). Columns: the last trial's RMS and peak PMA ``|s1|`` on
``[rho, T]``, RMS SCARA ``|s1|``, the total variation of the PMA inputs per channel and second
(chattering), samples at ``psi`` over all trials, and how the last trial ended.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

from pmarm import Scenario, metrics, run_trials
from pmarm.experiment import robustness_family

LEARNERS = ("ilbc", "iilsmc", "pd", "ilbc_practical")


def row(sc, controller, trials):
    t0 = time.perf_counter()
    ds = run_trials(sc, controller, trials=trials)
    m = metrics(ds)
    last = m.isel(trial=-1)
    n_pma = sc.n - sc.n_base
    status = str(last.status.values)
    return {"rms": 1e3 * float(last.rms_s1_pma), "peak": 1e3 * float(last.max_s1_pma),
            "scara": 1e3 * float(last.rms_s1_scara),
            "tv": float(last.tv_u_pma) / (n_pma * sc.T), "psi": int(m.psi_violations.sum()),
            "status": "ok" if status == "ok" else status.split(":")[0],
            "wall": time.perf_counter() - t0}


def fmt(r):
    if r["status"] != "ok":
        return f"{r['status']} | - | - | - | {r['psi']}"
    return (f"{r['rms']:.3f} | {r['peak']:.3f} | {r['scara']:.3f} | {r['tv']:.3g} | "
            f"{r['psi']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-mujoco", action="store_true")
    ap.add_argument("--trials", type=int, default=None)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    families = {g: robustness_family(b, mujoco=not args.no_mujoco)
                for g, b in (("printed", Scenario.paper()), ("tuned", Scenario.paper_tuned()))}
    jobs = []
    for case in families["printed"]:
        for c in LEARNERS:
            for g in ("printed", "tuned"):
                jobs.append((case, c, g, families[g][case], args.trials))
        jobs.append((case, "computed_torque", "tuned", families["tuned"][case], 1))
    t0 = time.perf_counter()
    with ThreadPoolExecutor(args.workers) as pool:
        out = dict(zip([(j[0], j[1], j[2]) for j in jobs],
                       pool.map(lambda j: row(j[3], j[1], j[4]), jobs), strict=True))
    print("RMS and peak PMA |s1| on [rho, T] (mm), RMS SCARA |s1| (mrad), chattering: total "
          "variation of u per PMA and second (N/s), samples at psi (all trials); last trial\n")
    print("| plant | controller | gains | RMS PMA | peak PMA | RMS SCARA | TV u (N/s) | >=psi |")
    print("|---|---|---|---|---|---|---|---|")
    for case in families["printed"]:
        for c in (*LEARNERS, "computed_torque"):
            for g in ("printed", "tuned"):
                if (case, c, g) in out:
                    label = f"{c} (model-based)" if c == "computed_torque" else c
                    print(f"| {case} | {label} | {g} | {fmt(out[(case, c, g)])} |")
    print(f"\n{len(jobs)} runs in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
