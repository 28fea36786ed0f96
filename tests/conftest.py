"""Test-session set-up: with an empty numba cache and several xdist workers, pmarm's compiled
code is compiled once, in two processes side by side, before the workers start; each worker
then loads it from the cache instead of compiling all of it again itself (the trial loop and
the kernels the Python reference path calls: about 45 s each on 2 cores)."""

from __future__ import annotations

import subprocess
import sys
import time

#: the kernels the Python path calls (plant step, laws, contact, computed torque): short
#: reference-engine trials of each
PYTHON_PATH = """
from pmarm.experiment import Scenario, run_trials
sc = Scenario.paper().replace(T=0.2, rho=0.1, trials=1)
for name in ("ilbc", "iilsmc", "pd", "ilbc_practical", "computed_torque"):
    run_trials(sc, name, engine="reference")
run_trials(Scenario.contact_analytic().replace(T=0.2, rho=0.1, trials=1), "ilbc_practical",
           engine="reference")
"""
#: the rest, beside the trial loop (the two processes take about as long): the plant's energy
#: and acceleration, the batched forward kinematics, the inverse kinematics' chain
OTHERS = """
import numpy as np
from pmarm import Arm, Scenario
from pmarm.experiment.trials import make_plant
from pmarm.kinematics import forward_batch
plant = make_plant(Scenario.paper())
q, qd = plant.state()
plant.energy(q, qd)
plant.acceleration(0.0, q, qd, np.zeros_like(q))
forward_batch(Arm.paper(), np.full((2, 8), 0.2))
Arm.paper().inverse(Arm.paper().forward([0.20, 0.21, 0.23, 0.22] + [0.215] * 4)[:3, 3])
"""


def pytest_configure(config) -> None:
    if hasattr(config, "workerinput"):  # an xdist worker: the controller did it
        return
    workers = getattr(config.option, "numprocesses", None)
    if not isinstance(workers, int) or workers < 2 or getattr(config.option, "dist", "no") == "no":
        return
    if config.option.collectonly or any("::" in arg for arg in config.args):
        return  # named tests: they compile what they use
    from pmarm.experiment import _compiled

    if _compiled._cached():
        return
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    say = reporter.write_line if reporter is not None else (
        lambda line: sys.__stderr__.write(line + "\n"))
    t0 = time.perf_counter()
    say("pmarm: empty numba cache; compiling the trial loop and the Python path's kernels once, "
        "side by side, for every worker")
    procs = [_compiled.python_here(code, stderr=subprocess.PIPE, text=True)
             for code in (_compiled.COMPILE_HERE + "\n" + OTHERS, PYTHON_PATH)]
    for proc in procs:  # a failure leaves the compiling to the tests that need it
        _, err = proc.communicate()
        if proc.returncode != 0:
            say(f"pmarm: the compile before the workers failed; they compile themselves:\n"
                f"{err[-2000:]}")
    say(f"pmarm: compiled in {time.perf_counter() - t0:.0f} s")
