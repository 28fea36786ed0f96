"""What every trial loop does at a sample, written once: the guards, the statuses and their
messages, the trial's record.

At every control sample ``t_k`` a trial loop -- the compiled one (:mod:`._compiled`) and the
Python reference (:func:`.simulate.simulate_trial`) -- runs

    check_state(q, qd)           the true state is finite                       BAD_STATE
    sensor                       the measurement the controller sees (pmarm.sensors)
    check_error(...)             |s1| <= divergence_bound                        DIVERGED
                                 ||s1|| < psi (a barrier law)                    PSI
                                 ||x_g - x1_measured|| < psi (a barrier law
                                 without a floor on D, with a real sensor)       PSI_MEASURED
                                 and D = psi^2 - s1^T s1 for the record of V_1 (Eq. (54))
    controller                   u
    check_command(u, u_max)      u finite, |u| <= u_max                          BAD_COMMAND, U_MAX
    actuator, plant              the plant's own failure                         PLANT

The guards are compiled functions (numba) that both loops call, the compiled loop on its own
arrays and the Python loop on numpy arrays, so the two end a trial at the same sample with the
same status. A trial that ends early gets :meth:`Status.message`. Both loops record ``V_1``
with :func:`log_barrier` from the ``D`` of :func:`check_error`, so the record agrees bit for bit
as the guards, the laws and the states do.
"""

from __future__ import annotations  # noqa: I001 (the cache's import comes first)

# first: numba's cache keyed on all of pmarm's compiled code, before numba or any of it
from .. import _numba_cache  # noqa: F401

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np
from numba import njit

from .._pairwise import psum

__all__ = ["Status", "Guards", "guards", "check_state", "check_error", "check_command",
           "log_barrier",
           "TrialRecord", "finish_record", "SATURATION_WINDOW"]


class Status(IntEnum):
    """How a trial ended (the compiled loop returns the number; :meth:`message` says it)."""

    OK = 0
    BAD_STATE = 1
    DIVERGED = 2
    PSI = 3
    BAD_COMMAND = 4
    U_MAX = 5
    PLANT = 6
    PSI_MEASURED = 7

    def message(self, t: float, sc, *, channel: int = -1, value: float = 0.0, psi: float = 0.0,
                error: str = "") -> str:
        """The trial's status when it ended at ``t`` on scenario ``sc``: ``"ok"``, or why it
        ended. ``value`` is ``|s1|`` (DIVERGED), ``||s1||`` (PSI, PSI_MEASURED) or ``|u|``
        (U_MAX); ``channel`` the channel it happened on; ``error`` the plant's message."""
        where = (f"SCARA joint {channel + 1}" if channel < sc.n_base
                 else f"PMA {channel - sc.n_base + 1}")
        return _MESSAGES[self].format(at=f"at t={t:.4f} s", channel=where, value=value, psi=psi,
                                      error=error, bound=sc.divergence_bound, u_max=sc.u_max)


#: each status's message, beside the statuses (``{at}``: "at t=... s")
_MESSAGES = {
    Status.OK: "ok",
    Status.BAD_STATE: "non-finite state {at} on {channel}",
    Status.DIVERGED: "diverged {at}: |s1| = {value:.3g} on {channel} exceeds divergence_bound = "
                     "{bound}",
    Status.PSI: "psi reached {at}: ||s1|| = {value:.4g} >= psi = {psi:.4g}",
    Status.BAD_COMMAND: "non-finite command {at} on {channel}",
    Status.U_MAX: "input beyond u_max {at}: |u| = {value:.3g} on {channel} (u_max = {u_max})",
    Status.PLANT: "plant failed {at}: {error}",
    Status.PSI_MEASURED: "psi reached by the measured error {at}: ||s1|| = {value:.4g} >= psi = "
                         "{psi:.4g} (the controller's law is undefined there)",
}

# plain ints for the compiled functions
OK, BAD_STATE, DIVERGED, PSI = int(Status.OK), int(Status.BAD_STATE), int(Status.DIVERGED), int(
    Status.PSI)
BAD_COMMAND, U_MAX, PLANT = int(Status.BAD_COMMAND), int(Status.U_MAX), int(Status.PLANT)
PSI_MEASURED = int(Status.PSI_MEASURED)


class Guards(NamedTuple):
    """The guards' settings for one trial (:func:`guards`): ``divergence_bound`` on ``|s1|``,
    ``u_max`` on ``|u|``, ``barrier`` (the law is undefined once ``||s1|| >= psi``) and
    ``measured_barrier`` (the same for the measured error)."""

    divergence_bound: float
    u_max: float
    barrier: bool
    measured_barrier: bool


def guards(sc, controller) -> Guards:
    """The :class:`Guards` of ``controller`` on scenario ``sc``: a barrier law without a floor
    on ``D`` (no ``bounded_barrier``) is undefined once the *measured* error reaches psi, which
    differs from the true one with a real sensor."""
    barrier = bool(controller.uses_barrier)
    return Guards(divergence_bound=float(sc.divergence_bound), u_max=float(sc.u_max),
                  barrier=barrier,
                  measured_barrier=barrier and not sc.sensor.exact
                  and not getattr(controller, "bounded_barrier", False))


@njit(cache=True)
def check_state(q, qd):
    """``(BAD_STATE, j)`` for the first channel ``j`` whose true state is not finite, else
    ``(OK, -1)``."""
    for j in range(q.shape[0]):
        if not (math.isfinite(q[j]) and math.isfinite(qd[j])):
            return BAD_STATE, j
    return OK, -1


@njit(cache=True)
def check_error(xg, q, qm, psi, g, s1, prod):
    """The guards on the error ``s1 = x_g - q`` at one sample: ``(status, channel, value, psi,
    D)`` with ``D = psi^2 - s1^T s1`` whatever the status, and ``s1`` left in its scratch
    (``s1, prod (n,)``). ``qm`` the measured state, ``g`` a :class:`Guards`. ``s1^T s1`` in
    numpy's pairwise order (``psum``), as the barrier has always been checked, bit for bit."""
    n = q.shape[0]
    worst = 0
    for j in range(n):
        s1[j] = xg[j] - q[j]
        prod[j] = s1[j] * s1[j]
        if abs(s1[j]) > abs(s1[worst]):
            worst = j
    ss = psum(prod, 0, n)
    psi2 = psi * psi
    D = psi2 - ss
    if abs(s1[worst]) > g.divergence_bound:
        return DIVERGED, worst, abs(s1[worst]), 0.0, D
    if g.barrier and not ss < psi2:
        return PSI, -1, math.sqrt(ss), psi, D
    if g.measured_barrier:
        for j in range(n):
            prod[j] = (xg[j] - qm[j]) * (xg[j] - qm[j])
        sm = psum(prod, 0, n)
        if not sm < psi2:
            return PSI_MEASURED, -1, math.sqrt(sm), psi, D
    return OK, -1, 0.0, 0.0, D


@njit(cache=True)
def log_barrier(psi, D):
    """``V_1 = 1/2 log(psi^2 / D)``, ``D = psi^2 - s1^T s1`` (Eq. (54)); ``inf`` outside the
    barrier's domain (``D <= 0``). Both loops record ``blf`` with it, from the ``D`` of
    :func:`check_error`."""
    return 0.5 * math.log(psi * psi / D) if D > 0.0 else np.inf


@njit(cache=True)
def check_command(u, u_max):
    """``(BAD_COMMAND, j, 0)`` for the first non-finite ``u[j]``, ``(U_MAX, j, |u_j|)`` when the
    largest ``|u_j|`` exceeds ``u_max``, else ``(OK, -1, 0)``."""
    big = 0
    for j in range(u.shape[0]):
        if not math.isfinite(u[j]):
            return BAD_COMMAND, j, 0.0
        if abs(u[j]) > abs(u[big]):
            big = j
    if abs(u[big]) > u_max:
        return U_MAX, big, abs(u[big])
    return OK, -1, 0.0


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
    lateness: np.ndarray | None = None  # (T,) s: how late each step started (a real-time trial)
    #: the figures of merit, computed on the full-rate arrays (:func:`.results.keep_record`)
    metrics: dict | None = None
    kept: bool = True  # the time series are held (False: dropped, all None)
    every: int = 1  # the arrays hold every ``every``-th control sample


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
