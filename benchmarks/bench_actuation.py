"""What the pneumatic actuator stage costs, and what it does to the learning (docs/actuation.md).

Run: ``python benchmarks/bench_actuation.py [--repeat 5] [--trials 21] [--no-mujoco]``
(prints markdown tables; nothing is asserted -- ``tests/experiment/test_actuation.py`` asserts
the acceptance case).

* **Cost.** One 5 s trial of ``ilbc_practical`` at 1 kHz (``Scenario.paper_1khz()``) in the
  compiled loop on the analytic plant, ideal actuators against ``actuator.kind = "pma"``
  (tau = 20 ms); best of ``--repeat`` after a warm-up run. The target is at most 1.5x.
* **Learning.** 21 trials of ``ilbc_practical`` (default settings) per actuator setting: the
  chamber's ``tau``, the driver's model of it (``tau_model``; ``compensation = "none"``), a
  slew limit and a lower supply pressure; on the analytic and the MuJoCo plant.
"""

from __future__ import annotations

import argparse
import time

from pmarm import Scenario, metrics, run_trials
from pmarm.control import make_controller
from pmarm.control.base import Memory
from pmarm.experiment.reference import build_reference
from pmarm.experiment.scenario import ActuatorConfig
from pmarm.experiment.simulate import simulate_trial
from pmarm.experiment.trials import make_plant

SETTINGS = (
    ("ideal", ActuatorConfig()),
    ("pma, tau 20 ms (default)", ActuatorConfig(kind="pma")),
    ("pma, tau 0", ActuatorConfig(kind="pma", tau=0.0)),
    ("pma, tau 50 ms", ActuatorConfig(kind="pma", tau=0.05)),
    ("pma, tau 30 ms, driver assumes 20 ms", ActuatorConfig(kind="pma", tau=0.03,
                                                            tau_model=0.02)),
    ("pma, tau 15 ms, driver assumes 20 ms", ActuatorConfig(kind="pma", tau=0.015,
                                                            tau_model=0.02)),
    ("pma, tau 20 ms, no compensation", ActuatorConfig(kind="pma", compensation="none")),
    ("pma, tau 20 ms, slew 5 MPa/s", ActuatorConfig(kind="pma", slew=5e6)),
    ("pma, tau 20 ms, p_max 0.3 MPa", ActuatorConfig(kind="pma", p_max=3e5)),
)


def trial_seconds(sc: Scenario, repeat: int) -> float:
    ref = build_reference(sc)
    best = float("inf")
    for i in range(repeat + 1):
        plant, ctrl = make_plant(sc), make_controller("ilbc_practical", sc)
        t0 = time.perf_counter()
        simulate_trial(plant, ctrl, Memory(), ref, sc, engine="compiled")
        if i:  # the first run compiles
            best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--trials", type=int, default=21)
    ap.add_argument("--no-mujoco", action="store_true")
    ap.add_argument("--cost-only", action="store_true")
    args = ap.parse_args()
    base = Scenario.paper_1khz()
    ideal = trial_seconds(base, args.repeat)
    pma = trial_seconds(base.replace(actuator=ActuatorConfig(kind="pma")), args.repeat)
    print("| one 5 s trial at 1 kHz, compiled, analytic | ideal | pma (tau 20 ms) | ratio |")
    print("|---|---|---|---|")
    print(f"| ilbc_practical | {ideal:.3f} s | {pma:.3f} s | {pma / ideal:.2f}x |\n")
    if args.cost_only:
        return
    plants = ("analytic",) if args.no_mujoco else ("analytic", "mujoco")
    print(f"ilbc_practical, default settings, {args.trials} trials, Scenario.paper_1khz()\n")
    print("| actuator | plant | aborted trials | samples at psi | RMS PMA error, trial 1 -> "
          "last | reduction | steps saturated (all trials) | peak pressure | wall |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, act in SETTINGS:
        for plant in plants:
            sc = base.replace(plant=plant, actuator=act)
            t0 = time.perf_counter()
            ds = run_trials(sc, "ilbc_practical", trials=args.trials)
            wall = time.perf_counter() - t0
            m = metrics(ds)
            r0, r1 = float(m["rms_s1_pma"][0]), float(m["rms_s1_pma"][-1])
            aborted = int((m["status"].values != "ok").sum())
            sat = int(m["saturated_steps"].sum()) if "saturated_steps" in m else "-"
            peak = f"{float(m['max_p'].max()) / 1e3:.0f} kPa" if "max_p" in m else "-"
            print(f"| {label} | {plant} | {aborted} | {int(m['psi_violations'].sum())} | "
                  f"{r0 * 1e3:.3f} -> {r1 * 1e3:.4f} mm | {r0 / r1:.1f}x | {sat} | {peak} | "
                  f"{wall:.0f} s |", flush=True)


if __name__ == "__main__":
    main()
