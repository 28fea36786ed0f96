"""What each controller tolerates from its sensors: the sensor table of docs/sensors.md.

Run: ``python benchmarks/bench_sensors.py [--trials 21] [--no-mujoco] [--controllers ...]``
(prints markdown tables; nothing is asserted -- ``tests/experiment/test_sensors.py`` asserts the
acceptance case). Every run is ``Scenario.paper_1khz()`` with default controller settings and
one sensor setting (:mod:`pmarm.sensors`):

* delay: 0, 1, 2, 3, 4, 6, 8, 10 ms, exact velocity, no noise;
* position noise: 0, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3 (m on PMAs, rad on base joints), velocity
  differentiated (100 Hz), no delay;
* the acceptance case: 3 ms, 1e-4, differentiated.

A setting is tolerated when no trial of the run ends early (``status != "ok"``); each scan
stops at the first setting that is not. Columns: the largest tolerated delay and noise, and for
the acceptance case the aborted trials and the PMA error reduction trial 1 -> last (trials
numbered from 1, as in the results).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pmarm import Scenario, metrics, run_trials
from pmarm.experiment.scenario import SensorConfig

DELAYS_MS = (0, 1, 2, 3, 4, 6, 8, 10)
NOISES = (0.0, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3)


def tolerated(sc: Scenario, controller: str, trials: int) -> tuple[bool, object]:
    ds = run_trials(sc, controller, trials=trials)
    return bool((metrics(ds)["status"].values == "ok").all()), ds


def scan(base: Scenario, controller: str, trials: int, settings) -> str:
    best = "none"
    for label, sensor in settings:
        ok, _ = tolerated(base.replace(sensor=sensor), controller, trials)
        if not ok:
            break
        best = label
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=21)
    ap.add_argument("--no-mujoco", action="store_true")
    ap.add_argument("--controllers", nargs="+",
                    default=["ilbc_practical", "ilbc", "iilsmc", "pd"])
    args = ap.parse_args()
    plants = ("analytic",) if args.no_mujoco else ("analytic", "mujoco")
    print(f"Scenario.paper_1khz(), default settings, {args.trials} trials per run\n")
    print("| controller | plant | largest delay, exact velocity | largest position noise, "
          "differentiated velocity | 3 ms + 1e-4 + differentiated: aborted trials | "
          "its PMA error, trial 1 -> last | wall |")
    print("|---|---|---|---|---|---|---|")
    for controller in args.controllers:
        for plant in plants:
            t0 = time.perf_counter()
            base = Scenario.paper_1khz().replace(plant=plant)
            delay = scan(base, controller, args.trials,
                         [(f"{d} ms", SensorConfig(delay=d * 1e-3)) for d in DELAYS_MS])
            noise = scan(base, controller, args.trials,
                         [(f"{v:g}", SensorConfig(position_noise=v, velocity="differentiated"))
                          for v in NOISES])
            sc = base.replace(sensor=SensorConfig(delay=3e-3, position_noise=1e-4,
                                                  velocity="differentiated"))
            _, ds = tolerated(sc, controller, args.trials)
            m = metrics(ds)
            aborted = int((m["status"].values != "ok").sum())
            e = m["max_s1_pma"].values
            learned = (f"{e[0]:.2e} -> {e[-1]:.2e} m ({e[0] / e[-1]:.1f}x)"
                       if np.isfinite(e[[0, -1]]).all() else "-")
            print(f"| {controller} | {plant} | {delay} | {noise} | {aborted} of {args.trials} | "
                  f"{learned} | {time.perf_counter() - t0:.0f} s |", flush=True)


if __name__ == "__main__":
    main()
