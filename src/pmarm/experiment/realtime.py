"""One trial against a device, in real time: the loop of :mod:`.simulate` with the plant and the
sensor stage replaced by an arm (or its twin) behind the :class:`Device` protocol
(docs/hardware.md).

At every control step ``k`` the loop waits on the monotonic clock for ``t0 + k dt``, takes the
device's newest measurement (waiting up to ``hardware.wait`` of a step for the sample of that
step), checks it, runs the guards of :mod:`.sample` on the measured error, asks the controller
for ``u``, turns it into what the device takes -- valve pressures through the driver of
:mod:`pmarm.actuators` (:func:`~pmarm.actuators.drive`, the function the simulated stage runs)
or forces -- and writes it. Each step's lateness (how long after ``t0 + k dt`` it started) is
recorded.

A trial ends as a simulated one does (``psi reached``, ``diverged``, a bad command; the record
is kept and the learning goes on), and the arm is made safe (``device.safe()``) at its end. It
is *stopped* -- ``device.safe()`` at once, the trial not kept, :class:`DeviceStopped` raised --
on a measurement that is missing, stale (none newer for ``hardware.stale_after`` steps: that
long on the clock, or that many steps in a row whose wait ended without one) or not finite, on
``hardware.overrun_streak`` late steps in a row, on a device that fails, and on Ctrl-C
(``stop()`` true, or a KeyboardInterrupt).
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import time
from collections.abc import Callable
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from ..actuators import chamber, drive, force_limit, saturate, stage_params
from ..control.base import Controller, Memory, RefSample, memory_owner
from ..control.reconstruction import reconstruct
from ..sensors import Sensor
from .parts import SensorConfig
from .reference import Reference
from .sample import (
    OK,
    Status,
    TrialRecord,
    check_command,
    check_error,
    finish_record,
    guards,
    log_barrier,
)
from .scenario import Scenario
from .simulate import _finish_trial, command

__all__ = ["Device", "Measurement", "DeviceStopped", "device_trial", "check_device",
           "sleep_until", "scheduling"]

clock = time.monotonic  # one clock for every process of a machine (CLOCK_MONOTONIC)


class Measurement(NamedTuple):
    """One sample of a device: ``t`` its time stamp (s, on the device's clock; a newer sample
    has a larger ``t``), ``q (n,)`` the base joints' angles (rad) then the PMAs' lengths (m),
    ``qd (n,)`` their rates (or ``None``: the loop differentiates ``q`` as the sensor stage's
    ``velocity = "differentiated"`` does), ``p (PMAs,)`` the chambers' gauge pressures (Pa;
    ``None`` when the device has no pressure sensors: the driver then takes the chambers'
    pressures its own model of them gives), ``seq`` the device's sample counter (a new sample
    has a larger one; -1: none, then ``t`` says which is newer), ``vented`` whether the device
    says its muscles are vented (its own stop or watchdog: the loop then stops the trial)."""

    t: float
    q: np.ndarray
    qd: np.ndarray | None = None
    p: np.ndarray | None = None
    seq: int = -1
    vented: bool = False

    def newer(self, other: Measurement | None) -> bool:
        """Whether this sample came after ``other`` (by ``seq``, or by ``t`` without one)."""
        if other is None:
            return True
        if self.seq >= 0 and other.seq >= 0:
            return self.seq > other.seq
        return self.t > other.t


@runtime_checkable
class Device(Protocol):
    """An arm as the real-time loop drives it. ``write(command)`` takes one array ``(n,)``:
    the base joints' torques (N m), then per PMA the valve pressure (Pa, a pneumatic scenario)
    or the force (N, the ideal actuator). ``read()`` returns the newest :class:`Measurement`
    at once (``None`` before the first). ``safe()`` vents the muscles and zeroes the motors;
    ``close()`` lets the device go. A device may also have ``reset(trial)``: bring the arm to
    the scenario's initial state before trial ``trial`` (from 0), returning once it is there."""

    def read(self) -> Measurement | None: ...

    def write(self, command: np.ndarray) -> None: ...

    def safe(self) -> None: ...

    def close(self) -> None: ...


def check_device(device: object) -> None:
    """A ValueError naming what ``device`` lacks of the :class:`Device` protocol."""
    for attr in ("read", "write", "safe", "close"):
        if not callable(getattr(device, attr, None)):
            raise ValueError(f"device must implement the device protocol (read, write, safe, "
                             f"close); {type(device).__name__} has no {attr}()")


class DeviceStopped(Exception):
    """The real-time loop stopped the arm: ``reason`` (one line), ``trial`` (from 0), the
    step ``k`` and trial time ``t`` at which it was seen, ``detected`` and ``safe_at`` (the
    monotonic clock when the loop saw it and when it called ``device.safe()``), ``record``
    the trial's samples until then (not a kept trial) and ``interrupted`` (Ctrl-C)."""

    def __init__(self, reason: str, *, trial: int, k: int, t: float, detected: float,
                 safe_at: float, record: TrialRecord, interrupted: bool = False,
                 t0: float = math.nan):
        super().__init__(reason)
        self.reason, self.trial, self.k, self.t = reason, trial, k, t
        self.detected, self.safe_at, self.t0 = detected, safe_at, t0
        self.record, self.interrupted = record, interrupted

    def summary(self) -> dict:
        """What a results folder keeps of the stop (``<controller>_stopped.json``): the
        monotonic clock (s) at the trial's step 0 (``t0``), when the loop saw the reason
        (``detected``) and when it called ``safe()`` (``safe_at``)."""
        return {"reason": self.reason, "trial": self.trial + 1, "step": self.k, "t": self.t,
                "t0": self.t0, "detected": self.detected, "safe_at": self.safe_at,
                "interrupted": self.interrupted}


def scheduling(priority: int) -> tuple[object, str]:
    """Ask for the real-time scheduler (``SCHED_FIFO`` at ``priority``, 1-99; 0: leave it)
    for this thread: ``(what to restore, one line saying what it got)``. Where the system
    refuses it (not root, no ``CAP_SYS_NICE`` or ``rtprio`` limit), nothing changes and the line
    says so: on a loaded machine the loop's steps and the twin's ticks are then later (docs/
    hardware.md, "Timing")."""
    if not priority:
        return None, "the normal scheduler ([hardware] priority = 0)"
    if not hasattr(os, "sched_setscheduler"):
        return None, "the normal scheduler (this system has no SCHED_FIFO)"
    priority = min(int(priority), os.sched_get_priority_max(os.SCHED_FIFO))
    try:
        old = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return None, (f"the normal scheduler: SCHED_FIFO {priority} refused ({exc.strerror}; "
                      f"root, CAP_SYS_NICE or an rtprio limit grants it)")
    return old, f"SCHED_FIFO priority {priority}"


def restore(old) -> None:
    """Undo :func:`scheduling`."""
    if old is not None:
        try:
            os.sched_setscheduler(0, old[0], old[1])
        except OSError:
            pass


def sleep_until(target: float) -> float:
    """Wait on the monotonic clock until ``target``: sleep while more than 0.3 ms are left,
    then spin; returns the clock when it woke (at least ``target``)."""
    now = clock()
    left = target - now
    if left > 3e-4:
        time.sleep(left - 2e-4)
    now = clock()
    while now < target:
        now = clock()
    return now


class _Late(Exception):
    """A reason to stop the arm, raised inside one step."""


def _finite(values) -> bool:
    return values is None or bool(np.isfinite(values).all())


class _DeviceFailed(Exception):
    """The device (or its link) raised: the reason to stop, with the device's own error."""


def _call(fn, *args):
    """A call to the device; whatever it raises becomes :class:`_DeviceFailed`."""
    try:
        return fn(*args)
    except (KeyboardInterrupt, DeviceStopped):
        raise
    except Exception as exc:
        raise _DeviceFailed(f"the device failed: {type(exc).__name__}: {exc}") from exc


def _fresh(device, last, deadline: float):
    """The device's newest measurement, waiting until ``deadline`` for one newer than
    ``last``; ``(measurement or None, it is newer)``."""
    m = _call(device.read)
    while (m is None or not m.newer(last)) and clock() < deadline:
        time.sleep(2e-5)
        m = _call(device.read)
    return m, m is not None and m.newer(last)


def _warm(controller, memory, n_samples, dt, x1, x2, reference, xg, xgd, xgdd, g, pma, nb):
    """One step of the controller and the guards on a state thrown away, before the clock
    starts: whatever they compile or load on first use is done outside the trial's steps."""
    n = x1.shape[0]
    st = controller.start(memory.copy(), n_samples, dt)
    u, _ = controller.step(0, 0.0, x1, x2, RefSample(xg[0], xgd[0], xgdd[0], reference.psi[0],
                                                     reference.psid[0], reference.xc[0],
                                                     reference.xcd[0], float(reference.x_r[0]),
                                                     None), st)
    *_, D = check_error(np.ascontiguousarray(xg[0]), x1, x1, float(reference.psi[0]), g,
                        np.empty(n), np.empty(n))
    log_barrier(float(reference.psi[0]), D)
    check_command(np.ascontiguousarray(u, float), g.u_max)
    saturate(np.ascontiguousarray(u, float), np.zeros(0), np.empty(n))
    if pma is not None:
        m = n - nb
        chamber(0.0, 1.0, dt, 0.02, math.inf)
        drive(np.ascontiguousarray(u[nb:], float), np.ascontiguousarray(x1[nb:]), np.zeros(m),
              pma, 1.0, np.empty(m), np.empty(m, np.bool_))


def device_trial(device, controller: Controller, memory: Memory, reference: Reference,
                 scenario: Scenario, *, trial: int = 0,
                 stop: Callable[[], bool] | None = None) -> tuple[TrialRecord, Memory]:
    """Run trial ``trial`` (from 0) of ``controller`` on ``device`` in real time; returns its
    record (with ``lateness``, s, per step) and the memory for the next trial, as
    :func:`.simulate.simulate_trial` does. Raises :class:`DeviceStopped` (after
    ``device.safe()``) when the arm had to be stopped; ``stop()`` is asked before the arm
    moves and at every step. An error of the controller's own calls ``safe()`` and is raised
    as it is."""
    check_device(device)
    sc = scenario
    if sc.contact.enabled:
        raise ValueError("the real-time loop does not run the contact scenario's online outer "
                         "loop (it needs a force sensor in the measurement)")
    hw = sc.hardware
    n, nb, dt = sc.n, sc.n_base, float(sc.dt)
    m_pma = n - nb
    n_samples = len(reference.t)
    owner = memory_owner(controller, n, nb)
    memory.check_owner(owner)
    if reference.barrier != sc.barrier:
        raise ValueError(f"reference was built for the barrier {reference.barrier}, the scenario has "
                         f"{sc.barrier}: build it from this scenario (build_reference(scenario))")
    pneumatic = sc.actuator.pneumatic
    if pneumatic:  # the driver, as the simulated stage runs it (the chamber is the device's)
        tau_model = sc.actuator.driver_lag()
        prm = stage_params(sc.actuator.model(sc.arm), nb, dt, tau_model, math.inf, tau_model)
        p_model = np.zeros(m_pma)  # the chambers as the driver models them, without sensors
    limit = force_limit(sc.actuator.force_limit or None, n) if not pneumatic else np.zeros(0)
    rec = TrialRecord(*(np.zeros((n_samples, n)) for _ in range(5)), blf=np.zeros(n_samples),
                      status="ok", n_valid=0)
    rec.q_meas, rec.qd_meas = rec.q, rec.qd  # on an arm the state is what it measures
    rec.lateness = np.zeros(n_samples)
    if pneumatic:
        rec.p, rec.p_cmd = np.zeros((n_samples, m_pma)), np.zeros((n_samples, m_pma))
    if pneumatic or limit.size:
        rec.saturated = np.zeros(n_samples, np.int64)
    g = guards(sc, controller)
    g = g._replace(measured_barrier=False)  # the measured state is the state
    s1, prod = np.empty(n), np.empty(n)
    diff = None  # a device without velocities: the sensor stage's differentiating filter
    state = None
    k, t, t0 = 0, 0.0, math.nan
    last, arrived, m0 = None, clock(), None
    streak, missed, status, applied = 0, 0, "ok", 0
    ok = np.empty(m_pma, np.bool_)
    cmd = np.empty(n)
    collecting, sched = gc.isenabled(), None

    def stopped(reason: str, detected: float, interrupted: bool = False) -> DeviceStopped:
        safe_at = clock()
        try:
            device.safe()
        except Exception as exc:  # the stop's reason stays the first one
            reason += f"; safe() failed too: {exc}"
        rec.status = f"stopped at t={t:.4f} s: {reason}"
        return DeviceStopped(reason, trial=trial, k=k, t=t, detected=detected, safe_at=safe_at,
                             record=rec, interrupted=interrupted, t0=t0)

    def asked() -> None:
        if stop is not None and stop():
            raise stopped("interrupted (Ctrl-C)", clock(), True)

    try:
        asked()
        reset = getattr(device, "reset", None)
        if callable(reset):
            _call(reset, trial)
        asked()
        start = clock()
        m0, fresh = _fresh(device, None, start + hw.start_timeout)
        if not fresh:
            raise _Late(f"no measurement from the device within start_timeout = "
                        f"{hw.start_timeout:g} s")
        if m0.qd is None:
            diff = Sensor(SensorConfig(velocity="differentiated",
                                       velocity_cutoff=sc.sensor.velocity_cutoff), n, n_samples,
                          dt)
        x1_0 = np.asarray(m0.q, float)
        x2_0 = np.zeros(n) if m0.qd is None else np.asarray(m0.qd, float)
        if x1_0.shape != (n,) or x2_0.shape != (n,) or not (_finite(x1_0) and _finite(x2_0)):
            raise _Late(f"the device's first measurement is not {n} finite lengths and rates "
                        f"(q shape {x1_0.shape})")
        # the reference reconstructed from the arm's first measurement, Eqs. (50)-(53)
        xg, xgd, xgdd = reconstruct(reference.t, reference.xc, reference.xcd, reference.xcdd,
                                    x1_0, x2_0, sc.rho, sc.reconstruction)
        rec.x_ref[:] = xg
        rec.x_ref_d[:] = xgd
        psi, psid = reference.psi, reference.psid
        _warm(controller, memory, n_samples, dt, x1_0, x2_0, reference, xg, xgd, xgdd, g,
              prm.pma if pneumatic else None, nb)
        state = controller.start(memory, n_samples, dt)
        asked()
        gc.collect()  # no collection pause inside the trial: its arrays free themselves
        gc.disable()
        sched, _ = scheduling(hw.priority)
        _call(device.read)  # what came while it warmed up, read now rather than in the first step
        t0 = arrived = clock()  # the step-0 sample is the newest the device has (m0 at least)
        for k in range(n_samples):
            t = float(reference.t[k])
            target = t0 + k * dt
            woke = sleep_until(target)
            rec.lateness[k] = woke - target
            asked()
            streak = streak + 1 if rec.lateness[k] > hw.late * dt else 0
            if streak >= hw.overrun_streak:
                raise _Late(f"{streak} control steps in a row started more than "
                            f"{hw.late:g} of a step late (the last {1e3 * rec.lateness[k]:.2f} "
                            f"ms)")
            # the step's sample is awaited until wait of a step, but never past the moment the
            # newest one becomes stale: a dead device is stopped at stale_after steps exactly
            stale_at = arrived + hw.stale_after * dt
            window = target + hw.wait * dt
            m, fresh = _fresh(device, last, min(window, stale_at))
            now = clock()
            # a step missed its sample only if it could wait for it: the steps a late loop runs
            # back to back to catch up find none newer from a healthy device, and do not count
            missed = 0 if fresh else missed + (woke < window)
            if fresh:
                last, arrived = m, now
            else:
                m = last if last is not None else m0  # nothing newer: the newest there is
                if now >= stale_at or missed >= math.ceil(hw.stale_after):
                    raise _Late(f"no new measurement for {1e3 * (now - arrived):.2f} ms, "
                                f"{missed} steps (stale_after = {hw.stale_after:g} steps)")
            if m.vented and k > 0:
                raise _Late("the device vented the muscles itself (its own stop or watchdog)")
            q = np.asarray(m.q, float)
            if not (_finite(q) and _finite(m.qd) and _finite(m.p)):
                raise _Late("the device's measurement is not finite")
            if diff is not None:
                q_m, qd_m = diff.measure(k, q, np.zeros(n))
            else:
                q_m, qd_m = q, np.asarray(m.qd, float)
            rec.q[k], rec.qd[k] = q_m, qd_m
            if pneumatic:
                p_now = p_model if m.p is None else np.ascontiguousarray(m.p, float)
                rec.p[k] = p_now
            rec.n_valid = k + 1
            code, chan, value, bound, D = check_error(np.ascontiguousarray(xg[k]), rec.q[k],
                                                      rec.q[k], float(psi[k]), g, s1, prod)
            rec.blf[k] = log_barrier(float(psi[k]), D)  # V_1, Eq. (54)
            if code != OK:
                status = Status(code).message(t, sc, channel=chan, value=value, psi=bound)
                break
            if k == n_samples - 1:
                break
            u, state, status = command(controller, k, t, rec.q[k], rec.qd[k],
                                       RefSample(xg[k], xgd[k], xgdd[k], psi[k], psid[k],
                                                 reference.xc[k], reference.xcd[k],
                                                 float(reference.x_r[k]), None), state, g, sc)
            if status != "ok":
                break
            rec.u[k] = u
            cmd[:nb] = u[:nb]
            if pneumatic:
                if k == 0 and m.p is None:  # the held chambers start at the first command
                    drive(u[nb:], np.ascontiguousarray(rec.q[k, nb:]), p_now, prm.pma, 1.0,
                          p_model, ok)
                    rec.p[0] = p_model
                # at k = 0 no lead: the pressure of the command itself (as the stage starts)
                rec.saturated[k] = drive(u[nb:], np.ascontiguousarray(rec.q[k, nb:]), p_now,
                                         prm.pma, 1.0 if k == 0 else prm.a_model, cmd[nb:], ok)
                rec.p_cmd[k] = cmd[nb:]
                if m.p is None:  # the model's chambers over the step, as the driver inverts
                    for j in range(m_pma):
                        p_model[j] = chamber(p_model[j], cmd[nb + j], dt, tau_model,
                                             math.inf)[0]
            else:  # the ideal actuator within its limit, as the simulated stage clips it
                clipped = saturate(u, limit, cmd)
                if limit.size:
                    rec.saturated[k] = clipped
            _call(device.write, cmd.copy())
            applied = k + 1
        _call(device.safe)  # between trials the arm is vented
    except DeviceStopped:
        raise
    except (_Late, _DeviceFailed) as why:
        raise stopped(str(why), clock()) from None
    except KeyboardInterrupt:
        raise stopped("interrupted (Ctrl-C)", clock(), True) from None
    except BaseException:  # the controller's own error: the arm safe first, then the error
        with contextlib.suppress(Exception):
            device.safe()
        raise
    finally:
        restore(sched)
        if collecting:
            gc.enable()
    if pneumatic and 0 < applied < rec.n_valid:  # the valve command still in force
        rec.p_cmd[applied: rec.n_valid] = rec.p_cmd[applied - 1]
    finish_record(rec, applied, status)
    return _finish_trial(rec, controller, memory, state, owner)
