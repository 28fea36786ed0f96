"""One trial: the closed loop of a controller and a plant on a reference (Fig. 8).

At every control sample ``t_k = k dt`` the runner reads the plant's ``state()``, checks the
guards on the true state (:mod:`.sample`, the functions the compiled loop calls too), passes it
through the scenario's sensor stage (:mod:`pmarm.sensors`; exact by default), asks the
controller for ``u`` from the measurement and holds it for ``dt`` (``plant.step(u, dt)``). The
reconstructed reference (Eq. (50)) is built from the trial's measured initial state. A trial
ends early with a status message, never with silent NaNs:

* ``psi reached at t=...``: ``||s1|| >= psi`` under a controller whose law is undefined there
  (``psi reached by the measured error at t=...``: the error the controller measures, with a
  late or noisy sensor, under a barrier law without a floor on ``D``);
* ``diverged at t=...``: some ``|s1|`` exceeds ``scenario.divergence_bound``;
* ``non-finite state/command at t=... on channel j``; ``input beyond u_max at t=...``;
* ``plant failed at t=...: <error>``.

Arrays hold no NaN: samples after the end are 0 and ``n_valid`` (the dataset's ``valid`` mask)
says which are real; ``u`` at the last valid sample repeats the command in force (the last one
applied); ``blf`` is ``inf`` at a sample outside the barrier's domain.
"""

from __future__ import annotations

import numpy as np

from ..control.base import Controller, Memory, RefSample, memory_owner
from ..control.outer import online_records, online_sample
from ..control.reconstruction import reconstruct
from ..sensors import Sensor
from . import _compiled
from .reference import Reference
from .sample import (
    OK,
    SATURATION_WINDOW,
    Status,
    TrialRecord,
    check_command,
    check_error,
    check_state,
    finish_record,
    guards,
    log_barrier,
)
from .scenario import Scenario

__all__ = ["TrialRecord", "simulate_trial", "status_message", "SATURATION_WINDOW"]

#: the statuses by the names of the string form of :func:`status_message`
_KINDS = {"bad state": Status.BAD_STATE, "diverged": Status.DIVERGED, "psi": Status.PSI,
          "psi measured": Status.PSI_MEASURED, "bad command": Status.BAD_COMMAND,
          "u_max": Status.U_MAX, "plant": Status.PLANT}


def status_message(kind: str, t: float, sc: Scenario, **details) -> str:
    """The status of a trial that ended at ``t``, by the name of its kind (``"bad state"``,
    ``"diverged"``, ``"psi"``, ``"psi measured"``, ``"bad command"``, ``"u_max"``,
    ``"plant"``): :meth:`.sample.Status.message`, which says it for both trial loops."""
    if kind not in _KINDS:
        raise ValueError(f"kind must be one of {', '.join(map(repr, _KINDS))}, got {kind!r}")
    return _KINDS[kind].message(t, sc, **details)


ENGINES = ("auto", "compiled", "reference")


def check_engine(engine: object) -> str:
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    return engine


def simulate_trial(plant, controller: Controller, memory: Memory, reference: Reference,
                   scenario: Scenario, *, engine: str = "auto",
                   rng: np.random.Generator | None = None) -> tuple[TrialRecord, Memory]:
    """Run one trial; returns its record and the memory for the next trial.

    ``rng`` draws the sensor noise (``scenario.sensor``), and is needed only when it has noise.
    ``engine``: ``"reference"`` runs the loop below in Python (any plant, any controller);
    ``"compiled"`` runs it in one numba loop (:mod:`._compiled`: analytic plant, registered
    controllers, either outer loop) and gives the same record bit for bit; ``"auto"`` takes
    the compiled loop where it applies.
    """
    check_engine(engine)
    why_not = _compiled.supports(plant, controller, scenario)
    if engine == "compiled" and why_not is not None:
        raise ValueError(f"engine='compiled' cannot run this trial: {why_not}")
    sc = scenario
    n_samples = len(reference.t)
    n = sc.n
    owner = memory_owner(controller, n, sc.n_base)
    memory.check_owner(owner)
    plant.reset(np.asarray(sc.q0, float), np.asarray(sc.qd0, float))
    sensor = Sensor(sc.sensor, n, n_samples, sc.dt, rng)
    x1_0, x2_0 = sensor.fresh().measure(0, *plant.state())  # what the controller starts from
    stage = sc.actuator.stage(sc.arm, n, sc.n_base, n_samples, sc.dt)
    online = online_records(sc, reference, x1_0, x2_0) if sc.contact.enabled else None
    if online is None:
        xg, xgd, xgdd = reconstruct(reference.t, reference.xc, reference.xcd, reference.xcdd,
                                    x1_0, x2_0, sc.rho, sc.reconstruction)
    else:
        xg, xgd, xgdd = (np.zeros((n_samples, n)) for _ in range(3))
    if reference.barrier != sc.barrier:
        raise ValueError(f"reference was built for the barrier {reference.barrier}, the scenario has "
                         f"{sc.barrier}: build it from this scenario (build_reference(scenario))")
    psi, psid = reference.psi, reference.psid
    rec = TrialRecord(*(np.zeros((n_samples, n)) for _ in range(5)), blf=np.zeros(n_samples),
                      status="ok", n_valid=0)
    if online is not None:
        rec.force, rec.x_r = np.zeros(n_samples), np.zeros(n_samples)
    rec.q_meas, rec.qd_meas = np.zeros((n_samples, n)), np.zeros((n_samples, n))
    rec.x_ref[:] = xg
    rec.x_ref_d[:] = xgd
    state = controller.start(memory, n_samples, sc.dt)
    if engine != "reference" and why_not is None:
        _compiled.run_compiled(plant, controller, state, reference.t, xg, xgd, xgdd, psi, psid, sc,
                               rec, sensor, stage, online)
        return _finish_trial(rec, controller, memory, state, owner)
    dt = sc.dt
    g = guards(sc, controller)
    s1, prod = np.empty(n), np.empty(n)  # the guards' scratch
    status = "ok"
    applied = 0
    for k in range(n_samples):
        t = float(reference.t[k])
        q, qd = plant.state()
        q, qd = np.ascontiguousarray(q, float), np.ascontiguousarray(qd, float)
        code, chan = check_state(q, qd)
        if code != OK:
            status = Status(code).message(t, sc, channel=chan)
            break
        rec.q[k], rec.qd[k] = q, qd
        q_m, qd_m = sensor.measure(k, q, qd)
        rec.q_meas[k], rec.qd_meas[k] = q_m, qd_m
        rec.n_valid = k + 1
        if online is not None:  # outer loop on the measured force (Eqs. (47)-(50))
            rec.force[k] = plant.contact_force()
            rec.x_r[k] = online_sample(k, float(rec.force[k]), *online, xg[k], xgd[k], xgdd[k])
            rec.x_ref[k], rec.x_ref_d[k] = xg[k], xgd[k]
        code, chan, value, bound, D = check_error(np.ascontiguousarray(xg[k]), q, q_m,
                                                  float(psi[k]), g, s1, prod)
        rec.blf[k] = log_barrier(float(psi[k]), D)  # the compiled loop's record
        if code != OK:
            status = Status(code).message(t, sc, channel=chan, value=value, psi=bound)
            break
        if k == n_samples - 1:
            break
        if online is not None:  # the contact scenario: measured force, online x_r and x_c
            xr, force = float(rec.x_r[k]), float(rec.force[k])
            xc, xcd = online[1].xc[0].copy(), online[1].xc[1].copy()
        else:
            xr, force = float(reference.x_r[k]), None
            xc, xcd = reference.xc[k], reference.xcd[k]
        u, state, status = command(controller, k, t, q_m, qd_m,
                                   RefSample(xg[k], xgd[k], xgdd[k], psi[k], psid[k], xc, xcd,
                                             xr, force), state, g, sc)
        if status != "ok":
            break
        rec.u[k] = u
        applied = k + 1
        force = stage.apply(k, u, q_m, q)
        try:
            plant.step(force, dt)
        except Exception as exc:  # a plant reports its own failure: keep the partial trial
            status = Status.PLANT.message(t, sc, error=str(exc))
            break
    finish_record(rec, applied, status, stage)
    return _finish_trial(rec, controller, memory, state, owner)


def command(controller: Controller, k: int, t: float, q_m, qd_m, ref: RefSample, state, g,
            sc: Scenario):
    """The controller's command at sample ``k`` and its guard (:func:`.sample.check_command`):
    ``(u, state, status)``, ``status`` ``"ok"`` or why the trial ends here. Both Python loops
    (this module's and the real-time one) call it."""
    u, state = controller.step(k, t, q_m, qd_m, ref, state)
    u = np.ascontiguousarray(u, float)
    code, chan, value = check_command(u, g.u_max)
    return u, state, "ok" if code == OK else Status(code).message(t, sc, channel=chan,
                                                                    value=value)


def _finish_trial(rec: TrialRecord, controller: Controller, memory: Memory, state, owner: str
                  ) -> tuple[TrialRecord, Memory]:
    """The controller's update after the trial; what it reports of it goes in the record, and
    the memory says who wrote it (``owner``). A controller with ``ended(state, status)`` is told
    first how the trial ended."""
    ended = getattr(controller, "ended", None)
    if callable(ended):
        ended(state, rec.status)
    new = controller.finish(memory, state)
    info = getattr(new, "info", None)
    if info and new is not memory and info is not memory.info:
        rec.info = dict(info)
    # a new object: the memory the caller passed in (which finish() may return) keeps its owner
    return rec, Memory(new.arrays, new.trials, new.info, owner)
