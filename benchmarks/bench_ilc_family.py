"""The ILC family against the paper's law and ilbc_practical, on the robustness family.

Run: ``python benchmarks/bench_ilc_family.py [--no-mujoco] [--protocol] [--cases NAME ...]
[--controllers NAME ...] [--iterations 30]`` (prints markdown tables; asserts nothing).

Every learner runs with its default settings, unchanged, on ``Scenario.paper_1khz()`` and on
each plant of :func:`pmarm.experiment.robustness_family` (``--protocol`` adds the analytic plant
with PMAs twice as stiff behind the plant protocol: a wrapper object, so the Python trial loop
runs it). Figures: RMS and peak PMA ``|s1|`` on ``[rho, T]`` (``metrics(ds)``) of trial 1 and of
the last trial, the reduction of each, the comparison's other figures of the last counted trial
(final PMA error, RMS SCARA error, effort and chattering of the PMA inputs, the rate of the
last update), the trials to a 10x lower RMS (``-``: not
within the run; counting every trial, the excitation trial of ``ilc_norm_optimal`` too),
aborted trials, samples at ``psi`` over the run, and the largest ``|u|``. For
``ilc_gradient`` trial means *iteration*: its nominal rollouts only (``3 N + 1`` trials for
``N`` iterations); the other laws run ``N`` trials.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pmarm import Scenario, metrics, run_trials
from pmarm.experiment import robustness_family
from pmarm.experiment.trials import make_plant

LEARNERS = ("ilc_pd", "ilc_norm_optimal", "ilc_gradient", "ilbc_practical", "ilbc")


class WrappedPlant:
    """A plant of one's own behind the protocol (``reset, step, state``): here the analytic
    model, so the figures compare, but a different type, so the Python loop runs it."""

    def __init__(self, inner):
        self.inner = inner
        self.n = inner.n

    def reset(self, q0, qd0):
        self.inner.reset(q0, qd0)

    def step(self, u, dt):
        self.inner.step(u, dt)

    def state(self):
        return self.inner.state()


def curve(ds):
    """Per counted trial (gradient: per iteration): rms, peak, where (trial or iteration
    number), and the metrics."""
    m = metrics(ds)
    keep = ds["role"].values == "nominal" if "role" in ds else np.ones(ds.sizes["trial"], bool)
    where = ds["iteration"].values[keep] if "iteration" in ds else ds["trial"].values[keep]
    return m["rms_s1_pma"].values[keep], m["max_s1_pma"].values[keep], where, m


def row(name, ds, wall):
    r, p, where, m = curve(ds)
    hit = where[np.nonzero(r <= r[0] / 10)[0]]
    aborted = [int(k) for k, s in zip(ds["trial"].values, ds["status"].values, strict=True)
               if s != "ok"]  # trial numbers, from 1
    u = float(np.nanmax(np.fmax(m["max_u_pma"].values, m["max_u_scara"].values)))
    keep = ds["role"].values == "nominal" if "role" in ds else np.ones(ds.sizes["trial"], bool)
    last = m.isel(trial=np.nonzero(keep)[0][-1])  # the last counted trial: the comparison's
    n_pma = int((ds["group"].values == "pma").sum())
    T = float(ds["time"].values[-1])
    rate = (r[-1] / r[-2]) if r.size > 1 else float("nan")  # per counted trial (iteration)
    return (f"| {name} | {r[0] * 1e3:.3f} | {r[-1] * 1e3:.4f} | {r[0] / r[-1]:.1f}x | "
            f"{p[0] * 1e3:.3f} | {p[-1] * 1e3:.4f} | {p[0] / p[-1]:.1f}x | "
            f"{float(last.final_s1_pma) * 1e3:.4f} | {float(last.rms_s1_scara) * 1e3:.4f} | "
            f"{float(last.effort_pma):.0f} | {float(last.tv_u_pma) / (n_pma * T):.3g} | "
            f"{rate:.3f} | "
            f"{int(hit[0]) if hit.size else '-'} | {aborted or 'none'} | "
            f"{int(m['psi_violations'].sum())} | {u:.1f} | {wall:.0f} s |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-mujoco", action="store_true")
    ap.add_argument("--protocol", action="store_true")
    ap.add_argument("--cases", nargs="*")
    ap.add_argument("--controllers", nargs="*", default=list(LEARNERS))
    ap.add_argument("--iterations", type=int, default=30)
    a = ap.parse_args()
    cases = robustness_family(Scenario.paper_1khz(), mujoco=not a.no_mujoco)
    plants = {name: (sc, None) for name, sc in cases.items()}
    if a.protocol:
        base = Scenario.paper_1khz()
        stiff = base.replace(analytic=base.analytic.replace(
            pma_stiffness=2 * base.analytic.pma_stiffness))
        plants["own plant (protocol), PMA stiffness x2"] = (base, WrappedPlant(make_plant(stiff)))
    if a.cases:
        plants = {k: v for k, v in plants.items() if k in a.cases}
    head = ("| controller | RMS PMA trial 1 (mm) | last | reduction | peak PMA trial 1 (mm) | "
            "last | reduction | final PMA, last (mm) | RMS SCARA, last (mrad) | "
            "effort PMA, last (N^2 s) | TV u PMA, last (N/s per PMA) | rate, last | "
            "trials to 10x RMS | aborted | samples at psi | max \\|u\\| | "
            "wall |\n" + "|---" * 17 + "|")
    for case, (sc, plant) in plants.items():
        print(f"\n**{case}** ({a.iterations} trials; ilc_gradient: iterations, "
              f"{3 * a.iterations + 1} trials)\n\n{head}", flush=True)
        for name in a.controllers:
            trials = 3 * a.iterations + 1 if name == "ilc_gradient" else a.iterations
            t = time.perf_counter()
            ds = run_trials(sc, name, plant=plant, trials=trials)
            print(row(name, ds, time.perf_counter() - t), flush=True)


if __name__ == "__main__":
    main()
