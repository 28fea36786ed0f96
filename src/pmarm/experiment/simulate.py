"""One trial: the closed loop of a controller and a plant on a reference (Fig. 8).

At every control sample ``t_k = k dt`` the runner reads the plant's ``state()``, checks the
guards on the true state, passes it through the scenario's sensor stage (:mod:`pmarm.sensors`;
exact by default), asks the controller for ``u`` from the measurement and holds it for ``dt``
(``plant.step(u, dt)``). The reconstructed reference (Eq. (50)) is built from the trial's
measured initial state. A trial ends early with a status message, never with silent NaNs:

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

from dataclasses import dataclass

import numpy as np

from ..control.barrier import blf
from ..control.base import Controller, Memory, RefSample, memory_owner
from ..control.impedance import ImpedanceFilter
from ..control.reconstruction import gammas, reconstruct
from ..sensors import Sensor
from .reference import Reference
from .scenario import Scenario

__all__ = ["TrialRecord", "simulate_trial"]


@dataclass
class TrialRecord:
    """Arrays of one trial on the sample grid: ``q, qd`` (true), ``x_ref, x_ref_d, u (T, n)``,
    ``blf (T,)``; ``status`` ("ok" or the failure message) and ``n_valid`` samples (the rest are
    zero-filled); ``q_meas, qd_meas (T, n)`` what the controller measured (``None``: the true
    state). A results file may keep less of it (:func:`.results.keep_record`)."""

    q: np.ndarray
    qd: np.ndarray
    x_ref: np.ndarray
    x_ref_d: np.ndarray
    u: np.ndarray
    blf: np.ndarray
    status: str
    n_valid: int
    q_meas: np.ndarray | None = None
    qd_meas: np.ndarray | None = None
    force: np.ndarray | None = None  # measured F_int (contact scenarios)
    x_r: np.ndarray | None = None  # the online x_r = x_d - x_e (contact scenarios)
    info: dict | None = None  # the learning update after this trial (Memory.info)
    p: np.ndarray | None = None  # (T, PMAs) chamber pressures (pneumatic actuators), Pa
    p_cmd: np.ndarray | None = None  # (T, PMAs) valve commands, Pa
    saturated: np.ndarray | None = None  # (T,) PMAs whose commanded force could not be made
    #: the figures of merit, computed on the full-rate arrays (:func:`.results.keep_record`)
    metrics: dict | None = None
    kept: bool = True  # the time series are held (False: dropped, all None)
    every: int = 1  # the arrays hold every ``every``-th control sample


def _channel(j: int, n_base: int) -> str:
    return f"SCARA joint {j + 1}" if j < n_base else f"PMA {j - n_base + 1}"


def status_message(kind: str, t: float, sc: Scenario, *, channel: int = -1, value: float = 0.0,
                   psi: float = 0.0, error: str = "") -> str:
    """The status of a trial that ended at ``t`` (shared by the Python and the compiled loop).

    ``kind``: ``"bad state"``, ``"diverged"``, ``"psi"``, ``"psi measured"``, ``"bad command"``,
    ``"u_max"`` or ``"plant"``; ``value`` is ``|s1|``, ``||s1||`` or ``|u|`` as the kind needs.
    """
    at = f"at t={t:.4f} s"
    if kind == "bad state":
        return f"non-finite state {at} on {_channel(channel, sc.n_base)}"
    if kind == "diverged":
        return (f"diverged {at}: |s1| = {value:.3g} on {_channel(channel, sc.n_base)} exceeds "
                f"divergence_bound = {sc.divergence_bound}")
    if kind == "psi":
        return f"psi reached {at}: ||s1|| = {value:.4g} >= psi = {psi:.4g}"
    if kind == "psi measured":
        return (f"psi reached by the measured error {at}: ||s1|| = {value:.4g} >= psi = "
                f"{psi:.4g} (the controller's law is undefined there)")
    if kind == "bad command":
        return f"non-finite command {at} on {_channel(channel, sc.n_base)}"
    if kind == "u_max":
        return (f"input beyond u_max {at}: |u| = {value:.3g} on {_channel(channel, sc.n_base)} "
                f"(u_max = {sc.u_max})")
    return f"plant failed {at}: {error}"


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
    controllers, offline outer loop) and gives the same record to round-off; ``"auto"`` takes
    the compiled loop where it applies.
    """
    from . import _compiled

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
    online = _OnlineOuterLoop(sc, reference, x1_0, x2_0) if sc.contact.enabled else None
    if online is None:
        xg, xgd, xgdd = reconstruct(reference.t, reference.xc, reference.xcd, reference.xcdd,
                                    x1_0, x2_0, sc.rho, sc.reconstruction)
    else:
        xg, xgd, xgdd = (np.zeros((n_samples, n)) for _ in range(3))
    bound = sc.barrier.build()
    psi = bound(reference.t)
    psid = bound.derivative(reference.t)
    rec = TrialRecord(*(np.zeros((n_samples, n)) for _ in range(5)), blf=np.zeros(n_samples),
                      status="ok", n_valid=0)
    if online is not None:
        rec.force, rec.x_r = np.zeros(n_samples), np.zeros(n_samples)
    rec.q_meas, rec.qd_meas = np.zeros((n_samples, n)), np.zeros((n_samples, n))
    rec.x_ref[:] = xg
    rec.x_ref_d[:] = xgd
    state = controller.start(memory, n_samples, sc.dt)
    # a barrier law without a floor on D is undefined once the *measured* error reaches psi
    measured_barrier = bool(controller.uses_barrier and not sc.sensor.exact
                            and not getattr(controller, "bounded_barrier", False))
    if engine != "reference" and why_not is None:
        _compiled.run_compiled(plant, controller, state, reference.t, xg, xgd, xgdd, psi, psid, sc,
                               rec, sensor, stage, measured_barrier)
        return _finish_trial(rec, controller, memory, state, owner)
    dt = sc.dt
    status = "ok"
    applied = 0
    for k in range(n_samples):
        t = float(reference.t[k])
        q, qd = plant.state()
        bad = ~(np.isfinite(q) & np.isfinite(qd))
        if bad.any():
            status = status_message("bad state", t, sc, channel=int(np.argmax(bad)))
            break
        rec.q[k], rec.qd[k] = q, qd
        q_m, qd_m = sensor.measure(k, q, qd)
        rec.q_meas[k], rec.qd_meas[k] = q_m, qd_m
        rec.n_valid = k + 1
        if online is not None:  # outer loop on the measured force (Eqs. (47)-(49))
            rec.force[k] = plant.contact_force()
            xg[k], xgd[k], xgdd[k], rec.x_r[k] = online.sample(k, rec.force[k])
            rec.x_ref[k], rec.x_ref_d[k] = xg[k], xgd[k]
        s1 = xg[k] - q
        rec.blf[k] = blf(s1, psi[k])
        worst = int(np.argmax(np.abs(s1)))
        if abs(s1[worst]) > sc.divergence_bound:
            status = status_message("diverged", t, sc, channel=worst, value=abs(s1[worst]))
            break
        if controller.uses_barrier and not float(np.sum(s1 * s1)) < psi[k] ** 2:
            status = status_message("psi", t, sc, value=float(np.linalg.norm(s1)), psi=psi[k])
            break
        if measured_barrier:
            s1_m = xg[k] - q_m
            if not float(np.sum(s1_m * s1_m)) < psi[k] ** 2:
                status = status_message("psi measured", t, sc, value=float(np.linalg.norm(s1_m)),
                                        psi=psi[k])
                break
        if k == n_samples - 1:
            break
        if online is not None:  # the contact scenario: measured force, online x_r and x_c
            xr, force = float(rec.x_r[k]), float(rec.force[k])
            xc, xcd = online.xc, online.xcd
        else:
            xr, force = float(reference.x_r[k]), None
            xc, xcd = reference.xc[k], reference.xcd[k]
        u, state = controller.step(k, t, q_m, qd_m,
                                   RefSample(xg[k], xgd[k], xgdd[k], psi[k], psid[k], xc, xcd,
                                             xr, force), state)
        bad = ~np.isfinite(u)
        if bad.any():
            status = status_message("bad command", t, sc, channel=int(np.argmax(bad)))
            break
        big = int(np.argmax(np.abs(u)))
        if abs(u[big]) > sc.u_max:
            status = status_message("u_max", t, sc, channel=big, value=abs(u[big]))
            break
        rec.u[k] = u
        applied = k + 1
        force = stage.apply(k, u, q_m, q)
        try:
            plant.step(force, dt)
        except Exception as exc:  # a plant reports its own failure: keep the partial trial
            status = status_message("plant", t, sc, error=str(exc))
            break
    finish_record(rec, applied, status, stage)
    return _finish_trial(rec, controller, memory, state, owner)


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


#: steps before the end of a trial in which an actuator's saturation is named in its status
SATURATION_WINDOW = 100


def finish_record(rec: TrialRecord, applied: int, status: str, stage=None) -> None:
    """Close a trial's record: ``u`` at the valid samples after the last applied command holds
    that command (the one still in force), the actuator stage's records, and the status -- which
    says so when a trial that lost the barrier or diverged had commanded forces its actuators
    could not make in its last :data:`SATURATION_WINDOW` steps."""
    if 0 < applied < rec.n_valid:
        rec.u[applied: rec.n_valid] = rec.u[applied - 1]
    if stage is not None:
        stage.close(applied, rec.n_valid)
        for name, value in stage.records().items():
            setattr(rec, name, value)
    if rec.saturated is not None and status.startswith(("psi reached", "diverged")):
        last = rec.saturated[max(applied - SATURATION_WINDOW, 0): applied]
        hit = int(np.count_nonzero(last))
        if hit:
            status += (f"; the actuators could not make the commanded force on {hit} of the "
                       f"last {len(last)} steps")
    rec.status = status


class _OnlineOuterLoop:
    """Impedance filter on the measured contact force, IK along the arm axis, reconstruction.

    ``x_e`` follows the measured ``F_int`` through the exact ZOH filter; ``x_r = x_d - x_e``;
    the PMA references move by ``-x_r`` along the arm axis through ``g``, the minimum-norm
    inverse of the axial row of the arm Jacobian at ``x_c(0)`` (exact for a straight arm);
    Eq. (50) is applied sample by sample with the trial's measured initial state.
    """

    def __init__(self, sc: Scenario, reference: Reference, x1_0, x2_0):
        r = sc.reference
        self.F_id = r.F_id
        self.filter = ImpedanceFilter(r.H, r.B, r.K, sc.dt)
        self.ref = reference
        arm = sc.arm_model()
        nb = sc.n_base
        row = arm.jacobian(reference.xc[0, nb:])[2]  # d(tip z)/dl in the arm base frame
        self.g = np.concatenate([np.zeros(nb), row / (row @ row)])
        self.G = gammas(reference.t, sc.rho, sc.reconstruction)
        self.x1_0, self.x2_0 = np.asarray(x1_0, float), np.asarray(x2_0, float)
        self.e0 = self.e0d = None

    def sample(self, k: int, force: float):
        f_err = self.F_id - force
        z = self.filter.step(f_err)
        xe, xed = z
        xedd = self.filter.acceleration(z, f_err)
        ref = self.ref
        xr = ref.x_d[k] - xe
        xrd = ref.x_d_derivs[0, k] - xed
        xrdd = ref.x_d_derivs[1, k] - xedd
        xc = ref.xc[k] - self.g * xr
        xcd = ref.xcd[k] - self.g * xrd
        xcdd = ref.xcdd[k] - self.g * xrdd
        self.xc, self.xcd = xc, xcd  # the desired trajectory before reconstruction, now
        if self.e0 is None:
            self.e0, self.e0d = xc - self.x1_0, xcd - self.x2_0
        G = self.G[:, :, k]
        return (xc - G[0, 0] * self.e0 - G[1, 0] * self.e0d,
                xcd - G[0, 1] * self.e0 - G[1, 1] * self.e0d,
                xcdd - G[0, 2] * self.e0 - G[1, 2] * self.e0d, xr)
