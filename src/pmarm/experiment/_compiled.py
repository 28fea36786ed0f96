"""The compiled trial loop: controller step + analytic plant step + recording in one numba loop.

:func:`pmarm.experiment.simulate.simulate_trial` is the readable reference: it calls the
controller's Python ``step()`` and the plant's ``step()`` at every sample. This module runs the
same loop -- the same guards in the same order, the same control laws
(:mod:`pmarm.control._kernels`), the same RK4 kernel of the analytic plant -- without leaving
compiled code, and gives back the same :class:`TrialRecord`. It applies when the plant is an
:class:`~pmarm.plants.AnalyticPlant`, the controller provides ``kernel(state)`` and the outer loop
is offline (no contact scenario); ``simulate_trial(engine="auto")`` picks it then. The
controller's per-sample records (``R``: the rows of ``ilbc_practical``'s ``_State.rec``) are
written by :func:`~pmarm.control._kernels.control_step` inside the loop (the ILC family of
:mod:`pmarm.control.ilc` records its error, feedback and command there too).

numba caches :func:`trial_loop` with the kernels it calls compiled in; its cache is keyed on
this file only, so a change to a kernel's arrays must come with a change here (or a cleared
``__pycache__``), or a stale loop runs against the new arrays (docs/performance.md).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..actuators import actuate
from ..control._kernels import control_step, psum
from ..plants import _kernel
from ..plants.analytic import AnalyticPlant, not_positive_definite
from ..plants.base import substeps
from ..sensors import sense
from .simulate import finish_record, status_message

__all__ = ["supports", "run_compiled"]

OK, BAD_STATE, DIVERGED, PSI, BAD_COMMAND, U_MAX, PLANT, PSI_MEASURED = range(8)


def supports(plant, controller, scenario) -> str | None:
    """``None`` when the compiled loop can run this trial, else the reason it cannot."""
    if type(plant) is not AnalyticPlant:
        return f"the plant is a {type(plant).__name__}, not an AnalyticPlant"
    if not callable(getattr(controller, "kernel", None)):
        return f"controller {getattr(controller, 'name', type(controller).__name__)!r} has no kernel()"
    if scenario.contact.enabled:
        return "the contact scenario runs its outer loop online"
    return None


@njit(cache=True, nogil=True)
def trial_loop(kind, p, v, Zp, Z, dhat, phi_last, R, UFF, t_grid, xg, xgd, xgdd, psi, psid,
               q0, qd0, dt, n_sub, model, div_bound, u_max, uses_barrier, measured_barrier, sp,
               noise_q, noise_v, sbuf, sst, aprm, ast, rec_p, rec_pc, rec_sat, rec_q, rec_qd,
               rec_qm, rec_qdm, rec_u, rec_blf):
    """One trial; fills the records and returns ``(code, k, channel, a, b, n_valid, applied,
    steps, plant_t, q, qd)``; the codes are those of :data:`_KINDS`. ``sp ... sst`` are the
    sensor stage's (:func:`pmarm.sensors.sense`), ``aprm ... rec_sat`` the actuator stage's
    (:func:`pmarm.actuators.actuate`)."""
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
        for j in range(n):
            if not (math.isfinite(q[j]) and math.isfinite(qd[j])):
                code, chan = BAD_STATE, j
                break
        if code != OK:
            break
        sense(k, q, qd, dt, sp, noise_q, noise_v, sbuf, sst, qm, qdm)
        for j in range(n):
            rec_q[k, j] = q[j]
            rec_qd[k, j] = qd[j]
            rec_qm[k, j] = qm[j]
            rec_qdm[k, j] = qdm[j]
        n_valid = k + 1
        worst = 0
        for j in range(n):
            s1[j] = xg[k, j] - q[j]
            prod[j] = s1[j] * s1[j]
            if abs(s1[j]) > abs(s1[worst]):
                worst = j
        ss = psum(prod, 0, n)
        psi2 = psi[k] * psi[k]
        D = psi2 - ss
        rec_blf[k] = 0.5 * math.log(psi2 / D) if D > 0.0 else np.inf
        if abs(s1[worst]) > div_bound:
            code, chan, a = DIVERGED, worst, abs(s1[worst])
            break
        if uses_barrier and not ss < psi2:
            code, a, b = PSI, math.sqrt(ss), psi[k]
            break
        if measured_barrier:
            for j in range(n):
                prod[j] = (xg[k, j] - qm[j]) * (xg[k, j] - qm[j])
            sm = psum(prod, 0, n)
            if not sm < psi2:
                code, a, b = PSI_MEASURED, math.sqrt(sm), psi[k]
                break
        if k == n_samples - 1:
            break
        control_step(kind, k, qm, qdm, xg[k], xgd[k], xgdd[k], psi[k], psid[k], dt, p, v, Zp, Z,
                     dhat, phi_last, R, UFF, u)
        steps += 1
        big = 0
        for j in range(n):
            if not math.isfinite(u[j]):
                code, chan = BAD_COMMAND, j
                break
            if abs(u[j]) > abs(u[big]):
                big = j
        if code != OK:
            break
        if abs(u[big]) > u_max:
            code, chan, a = U_MAX, big, abs(u[big])
            break
        for j in range(n):
            rec_u[k, j] = u[j]
        applied = k + 1
        actuate(k, u, qm, q, aprm, ast, force, rec_p, rec_pc, rec_sat)
        if not _kernel.rk4_into(t_plant, q, qd, force, dt, n_sub, model, work, scratch):
            code = PLANT
            break
        t_plant += dt
    return code, k_end, chan, a, b, n_valid, applied, steps, t_plant, q, qd


#: ``status_message`` kinds of the loop's result codes (``OK`` has none)
_KINDS = (None, "bad state", "diverged", "psi", "bad command", "u_max", "plant",
          "psi measured")


_SAID = []  # the first-compile notice, once per process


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


def compile_notice(plant, controller, scenario) -> str | None:
    """A one-line notice when this trial is about to compile the trial loop (first use on
    this install: numba writes it to its cache, later runs load it in a moment), else None."""
    if _SAID or supports(plant, controller, scenario) is not None or trial_loop.signatures:
        return None
    folder = _cache_folder()
    if folder.is_dir() and any(folder.rglob("_compiled.trial_loop-*.nbi")):
        return None
    _SAID.append(True)
    return ("compiling the trial loop with numba (first run only, about 40 s on 2 cores; cached for "
            "every later run)")


def run_compiled(plant: AnalyticPlant, controller, state, t_grid, xg, xgd, xgdd, psi, psid,
                 scenario, rec, sensor, stage, measured_barrier: bool = False) -> None:
    """Run the trial in the compiled loop, filling ``rec`` (a TrialRecord) and ``state``;
    ``sensor`` is the trial's :class:`pmarm.sensors.Sensor` (at the start of the trial),
    ``stage`` its :class:`pmarm.actuators.Stage`;
    ``measured_barrier``: also end the trial when the measured error reaches ``psi``."""
    sc = scenario
    kind, p, v, Zp, Z, dhat, phi_last, R, UFF = controller.kernel(state)
    q0, qd0 = plant.state()
    c = np.ascontiguousarray
    out = trial_loop(kind, c(p, float), c(v, float), c(Zp), Z, dhat, phi_last, R, c(UFF),
                     c(t_grid, float), c(xg), c(xgd), c(xgdd), c(psi, float), c(psid, float),
                     q0, qd0, float(sc.dt), substeps(sc.dt, plant.physics_dt),
                     plant.kernel_model, float(sc.divergence_bound), float(sc.u_max),
                     bool(controller.uses_barrier), bool(measured_barrier),
                     *sensor.kernel_args(), *stage.kernel_args(), rec.q, rec.qd,
                     rec.q_meas, rec.qd_meas, rec.u, rec.blf)
    code, k_end, chan, a, b, n_valid, applied, steps, plant_t, q, qd = out
    done = getattr(controller, "kernel_done", None)
    if done is not None:
        done(state, steps)
    plant._q, plant._qd, plant._t = q, qd, plant_t  # the plant where the loop left it
    rec.n_valid = int(n_valid)
    status = "ok" if code == OK else status_message(
        _KINDS[code], float(t_grid[k_end]), sc, channel=chan, value=a, psi=b,
        error=not_positive_definite(plant_t))
    finish_record(rec, int(applied), status, stage)
