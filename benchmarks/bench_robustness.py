"""Learning on plants it was not tuned for: the robustness family of ``ilbc_practical``.

Run: ``python benchmarks/bench_robustness.py [--trials 21] [--no-mujoco] [--controller NAME]
[--actuator pma]``
(prints a markdown table; nothing is asserted -- ``tests/control/test_robustness.py`` asserts the
criteria). Every case runs the controller's default settings on ``Scenario.paper_1khz()`` with
one change to the plant (:func:`pmarm.experiment.robustness_family`). Trials are numbered from 1,
as in the results. Columns: peak PMA ``|s1|`` on ``[rho, T]`` at trials 1, 11 and the last, their
ratio, recorded samples with ``||s1|| >= psi``, aborted trials, max ``|u|`` at trial 2 (the first
after an update) and the last, the estimated elongation stiffness per section against the
plant's, the trials the safeguard rejected and the final learning step, and the wall time of the
run.
"""

from __future__ import annotations

import argparse
import time

from pmarm import Scenario, run_trials
from pmarm.experiment import learning_summary, robustness_family, shortfalls
from pmarm.experiment.robustness import true_elongation_stiffness


def _true(sc) -> str:
    """The plant's elongation stiffness, or "-" where its variations leave none."""
    k = true_elongation_stiffness(sc)
    return "-" if k is None else f"{k:.0f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=21)
    ap.add_argument("--controller", default="ilbc_practical")
    ap.add_argument("--no-mujoco", action="store_true")
    ap.add_argument("--actuator", choices=["ideal", "pma"], default="ideal",
                    help="pma: every case through extensor PMAs and 20 ms chambers "
                         "(docs/actuation.md)")
    args = ap.parse_args()
    last = args.trials - 1
    at = (0, min(10, last), last)  # positions; the labels number trials from 1
    print(f"{args.controller}, default settings, Scenario.paper_1khz(), {args.trials} trials\n")
    print(f"| case | PMA, trial {at[0] + 1} | trial {at[1] + 1} | trial {last + 1} | reduction | "
          f"samples at psi | aborted | max \\|u\\|: trial 2 -> {last + 1} | K_hat / true (N/m) | "
          f"rejected, final step | wall |" + (" saturated steps |" if args.actuator == "pma" else ""))
    print("|---" * (11 + (args.actuator == "pma")) + "|")
    failures = {}
    base = Scenario.paper_1khz()
    base = base.replace(actuator=base.actuator.replace(kind=args.actuator))
    for name, sc in robustness_family(base, mujoco=not args.no_mujoco).items():
        t0 = time.perf_counter()
        ds = run_trials(sc, args.controller, trials=args.trials)
        wall = time.perf_counter() - t0
        s = learning_summary(ds, at)
        e = s["e"]
        k = s["k_axial"]
        k_text = ("-" if k is None else
                  f"{', '.join(f'{v:.0f}' for v in k)} / {_true(sc)}")
        print(f"| {name} | {e[at[0]]:.2e} m | {e[at[1]]:.2e} m | {e[at[2]]:.2e} m | "
              f"{s['factor']:.1f}x | {s['psi_samples']} | {s['aborted'] or 'none'} | "
              f"{s['u'][1]:.1f} -> {s['u'][last]:.1f} N ({s['u_ratio']:.2f}) | {k_text} | "
              f"{s['rejected'] or 'none'}, {s['step']:.3g} | {wall:.1f} s |"
              + (f" {int(ds['n_saturated'].sum())} |" if "n_saturated" in ds else ""),
              flush=True)
        missed = shortfalls(s)
        if missed:
            failures[name] = missed
    print()
    for name, why in failures.items():
        print(f"{name}: {'; '.join(why)}")
    if not failures:
        print("every case: >= 10x, no sample at psi, no aborted trial after trial 3, "
              "max |u| within 1.5x of trial 2")


if __name__ == "__main__":
    main()
