"""The compiled trial loop: controller step + analytic plant step + recording in one numba loop.

:func:`pmarm.experiment.simulate.simulate_trial` is the readable reference: it calls the
controller's Python ``step()`` and the plant's ``step()`` at every sample. This module runs the
same loop -- the same guards in the same order (:mod:`.sample`), the same control laws
(:mod:`pmarm.control._kernels`, the functions the controllers' ``step()`` call), the same sensor
and actuator stages, the same RK4 kernel of the analytic plant -- without leaving compiled
code, and gives back the same :class:`~.sample.TrialRecord`. It applies when the plant is an
:class:`~pmarm.plants.AnalyticPlant` and the controller provides ``kernel(state)``, the outer
loop offline or, in a contact scenario, online on the measured force (the same
:func:`pmarm.control.outer.online_sample` as the Python loop); ``simulate_trial(engine="auto")``
picks it then. The
controller's per-sample records (``ilbc_practical``'s and the ILC family's ``rec``) are written
by :func:`~pmarm.control._kernels.control_step` inside the loop.

numba caches :func:`trial_loop` with the functions it calls compiled in; every pmarm function's
cache is keyed on all of pmarm's compiled modules (:mod:`pmarm._numba_cache`), so a change to
any of them compiles the loop again (docs/performance.md).
"""

from __future__ import annotations  # noqa: I001 (the cache's import comes first)

# first: numba's cache keyed on all of pmarm's compiled code, before numba or any of it
from .. import _numba_cache  # noqa: F401

import numpy as np
from numba import njit

from ..actuators import actuate
from ..control._kernels import control_step
from ..control.outer import no_online, online_sample
from ..plants import _kernel
from ..plants.analytic import AnalyticPlant, not_positive_definite
from ..plants.base import substeps
from ..sensors import sense
from .sample import (
    OK,
    PLANT,
    Status,
    check_command,
    check_error,
    check_state,
    finish_record,
    guards,
    log_barrier,
)

__all__ = ["supports", "run_compiled"]


def supports(plant, controller, scenario) -> str | None:
    """``None`` when the compiled loop can run this trial, else the reason it cannot."""
    if type(plant) is not AnalyticPlant:
        return f"the plant is a {type(plant).__name__}, not an AnalyticPlant"
    if not callable(getattr(controller, "kernel", None)):
        return f"controller {getattr(controller, 'name', type(controller).__name__)!r} has no kernel()"
    return None


@njit(cache=True, nogil=True)
def trial_loop(kind, laws, states, t_grid, xg, xgd, xgdd, psi, psid, q0, qd0, dt, n_sub, model,
               g, sensor, sensor_st, stage, stage_st, online, online_st, rec_q, rec_qd, rec_qm,
               rec_qdm, rec_u, rec_blf, rec_force, rec_xr):
    """One trial; fills the records and returns ``(status, k, channel, a, b, n_valid, applied,
    steps, plant_t, q, qd)`` (``status`` a :class:`~.sample.Status` number). ``kind, laws,
    states`` the controller's (:func:`~pmarm.control._kernels.control_step`), ``g`` the
    :class:`~.sample.Guards`, ``sensor, sensor_st`` the sensor stage's records
    (:func:`pmarm.sensors.sense`), ``stage, stage_st`` the actuator stage's
    (:func:`pmarm.actuators.actuate`), ``online, online_st`` the outer loop's on a measured
    contact force (:func:`pmarm.control.outer.online_sample`: it writes ``xg[k], xgd[k],
    xgdd[k]`` at each sample, and ``rec_force``, ``rec_xr`` record the force and ``x_r``)."""
    n_samples = t_grid.shape[0]
    n = q0.shape[0]
    q = q0.copy()
    qd = qd0.copy()
    work = _kernel.make_work(model.n_sec, n)
    scratch = np.empty((7, n))
    u = np.zeros(n)
    force = np.zeros(n)
    qm = np.empty(n)
    qdm = np.empty(n)
    s1 = np.empty(n)
    prod = np.empty(n)
    code, k_end, chan, a, b = OK, n_samples - 1, -1, 0.0, 0.0
    n_valid = 0
    applied = 0
    steps = 0
    t_plant = 0.0
    for k in range(n_samples):
        k_end = k
        code, chan = check_state(q, qd)
        if code != OK:
            break
        sense(k, q, qd, dt, sensor, sensor_st, qm, qdm)
        for j in range(n):
            rec_q[k, j] = q[j]
            rec_qd[k, j] = qd[j]
            rec_qm[k, j] = qm[j]
            rec_qdm[k, j] = qdm[j]
        n_valid = k + 1
        if online.on:  # the outer loop on the measured force (Eqs. (47)-(50))
            f = _kernel.contact_force_at(q, qd, model, work)
            rec_force[k] = f
            rec_xr[k] = online_sample(k, f, online, online_st, xg[k], xgd[k], xgdd[k])
        code, chan, a, b, D = check_error(xg[k], q, qm, psi[k], g, s1, prod)
        rec_blf[k] = log_barrier(psi[k], D)
        if code != OK:
            break
        if k == n_samples - 1:
            break
        control_step(kind, laws, states, k, qm, qdm, xg[k], xgd[k], xgdd[k], psi[k], psid[k], dt,
                     u)
        steps += 1
        code, chan, a = check_command(u, g.u_max)
        if code != OK:
            break
        for j in range(n):
            rec_u[k, j] = u[j]
        applied = k + 1
        actuate(k, u, qm, q, stage, stage_st, force)
        if not _kernel.rk4_into(t_plant, q, qd, force, dt, n_sub, model, work, scratch):
            code = PLANT
            break
        t_plant += dt
    return code, k_end, chan, a, b, n_valid, applied, steps, t_plant, q, qd


_SAID = []  # the first-compile notice, once per process
_ASIDE: list = []  # the process compiling the trial loop for this one (compile_aside)


def _cache_folder():
    """The folder numba caches the trial loop in: the one its cache locator chose (beside the
    module, or a user folder when the install cannot be written), else ``NUMBA_CACHE_DIR`` or
    beside the module."""
    import os
    from pathlib import Path

    try:
        return Path(trial_loop._cache._cache_path)  # numba's FunctionCache (not public API)
    except (AttributeError, TypeError):
        where = os.environ.get("NUMBA_CACHE_DIR")
        return Path(where) if where else Path(__file__).parent / "__pycache__"


def _cached() -> bool:
    """Whether this process has the trial loop, or numba's cache holds it for the code this
    process runs (an index written for an edited source holds nothing for it)."""
    if getattr(trial_loop, "signatures", True):  # a plain function under NUMBA_DISABLE_JIT
        return True
    try:  # numba's index of the loop's cache, {} when missing or stale (not public API)
        return bool(trial_loop._cache._cache_file._load_index())
    except Exception:  # another numba, or an index it cannot read: the index file decides
        folder = _cache_folder()
        return folder.is_dir() and any(folder.rglob("_compiled.trial_loop-*.nbi"))


def compile_aside() -> str | None:
    """Start compiling the trial loop in a second process when numba's cache does not hold it
    yet (first use on this install); a notice to print then, else None.

    The process has its own interpreter lock: what this one runs in Python meanwhile (trials
    on MuJoCo, of computed torque, with the contact loop) no longer shares one with numba's
    compiler. The first compiled trial waits for it, then loads the loop from the cache it
    wrote (the same machine code as a compile here: the results are bit for bit the same); if
    it fails, that trial compiles the loop itself. ``pmarm reproduce`` calls this before its
    folders start."""
    import atexit
    import subprocess

    if _ASIDE or _SAID or _cached():
        return None
    # in a session of its own, so that a Ctrl-C, which stops the run after its current trial,
    # lets the compile that trial waits for finish
    proc = python_here(COMPILE_HERE, stderr=subprocess.DEVNULL, start_new_session=True)
    _ASIDE.append(proc)
    atexit.register(_stop_aside)
    _SAID.append(True)
    return ("compiling the trial loop with numba in a second process (first run only, about 40 s "
            "on 2 cores; cached for every later run)")


def python_here(code: str, **popen):
    """A Python process (``subprocess.Popen``, ``popen`` its further arguments) that runs
    ``code`` with the pmarm this process imported: its folder first on ``PYTHONPATH`` (the path
    numba's cache folder is derived from, links kept) and as the working folder, so that no
    pmarm in the caller's working folder comes first; stdin and stdout closed."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    package = Path(__file__).absolute().parents[2]
    path = os.pathsep.join(p for p in (str(package), os.environ.get("PYTHONPATH")) if p)
    return subprocess.Popen([sys.executable, "-c", code], cwd=package, stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": path},
                            **popen)


#: what :func:`compile_aside`'s process runs: one short compiled trial (every trial has the
#: loop's one signature), which caches the loop
COMPILE_HERE = ("from pmarm.experiment import Scenario, run_trials; run_trials(Scenario.paper()"
                ".replace(T=0.2, rho=0.1, trials=1), 'pd', engine='compiled')")


def _wait_aside() -> None:
    """Wait for :func:`compile_aside`'s process, once; the trial then loads the loop it cached."""
    for proc in list(_ASIDE):  # every controller's thread may ask at once
        proc.wait()
    _ASIDE.clear()


def _stop_aside() -> None:
    """At exit: a compile nobody waits for any more is stopped (a process killed without its
    exit handlers leaves it to finish, which only writes the cache)."""
    for proc in _ASIDE:
        if proc.poll() is None:
            proc.terminate()
            proc.wait()


def compile_notice(plant, controller, scenario) -> str | None:
    """A one-line notice when this trial is about to compile the trial loop (first use on
    this install: numba writes it to its cache, later runs load it in a moment), else None."""
    if _SAID or supports(plant, controller, scenario) is not None or _cached():
        return None
    _SAID.append(True)
    return ("compiling the trial loop with numba (first run only, about 40 s on 2 cores; cached for "
            "every later run)")


def run_compiled(plant: AnalyticPlant, controller, state, t_grid, xg, xgd, xgdd, psi, psid,
                 scenario, rec, sensor, stage, online=None) -> None:
    """Run the trial in the compiled loop, filling ``rec`` (a TrialRecord) and ``state``;
    ``sensor`` is the trial's :class:`pmarm.sensors.Sensor` (at the start of the trial),
    ``stage`` its :class:`pmarm.actuators.Stage`, ``online`` the records of an outer loop on a
    measured force (:func:`pmarm.control.outer.online_records`; None: offline, ``xg`` given)."""
    sc = scenario
    _wait_aside()
    kind, laws, states = controller.kernel(state)
    q0, qd0 = plant.state()
    c = np.ascontiguousarray
    xg, xgd, xgdd = c(xg, float), c(xgd, float), c(xgdd, float)
    if online is None:
        prm, st = no_online(q0.shape[0])
        force = x_r = np.zeros(1)
    else:
        prm, st = online
        force, x_r = rec.force, rec.x_r
    out = trial_loop(kind, laws, states, c(t_grid, float), xg, xgd, xgdd,
                     c(psi, float), c(psid, float), q0, qd0, float(sc.dt),
                     substeps(sc.dt, plant.physics_dt), plant.kernel_model,
                     guards(sc, controller), sensor.prm, sensor.st, stage.prm, stage.st, prm, st,
                     rec.q, rec.qd, rec.q_meas, rec.qd_meas, rec.u, rec.blf, force, x_r)
    if online is not None:  # the references the outer loop made, sample by sample
        rec.x_ref[:] = xg
        rec.x_ref_d[:] = xgd
    code, k_end, chan, a, b, n_valid, applied, steps, plant_t, q, qd = out
    done = getattr(controller, "kernel_done", None)
    if done is not None:
        done(state, steps)
    plant._q, plant._qd, plant._t = q, qd, plant_t  # the plant where the loop left it
    rec.n_valid = int(n_valid)
    status = Status(code).message(float(t_grid[k_end]), sc, channel=chan, value=a, psi=b,
                                  error=not_positive_definite(plant_t) if code == PLANT else "")
    finish_record(rec, int(applied), status, stage)
