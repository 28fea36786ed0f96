"""The arm of a scenario as a device: its plant, its chambers and its sensor stage stepped in
real time (``pmarm serve-arm``, docs/hardware.md).

Per trial the twin builds the plant the simulation would build for that trial (the same
variations, disturbance phase and sensor noise from the scenario's seed) and holds it at the
initial state, publishing the measurement of sample 0, until the first command comes. Its
clock then starts on that command: at each tick ``k`` (every ``dt``) it publishes the
measurement of sample ``k`` -- the sensor stage of :mod:`pmarm.sensors` on the true state, the
chambers' pressures -- and steps the arm over ``dt`` under the newest command: valve pressures
through the chambers of :func:`pmarm.actuators.pressurise` (the function the simulated stage
runs), or forces. A command that arrives after the tick is applied at the next one, as on a
real arm: the loop sees one step more delay than the simulation of the same scenario.
After ``safe()`` the valves vent (command 0 Pa, no torque) and the arm keeps moving under
gravity; ``reset(trial)`` holds it again at the initial state. A watchdog vents the arm by
itself when a running trial gets no command for :attr:`Twin.watchdog` ticks (a loop that died),
as a valve terminal's own watchdog does; its measurements then say so (``vented``).
"""

from __future__ import annotations

import gc
import math
import select

import numpy as np

from ..experiment.plant import make_plant
from ..experiment.realtime import clock, sleep_until
from ..experiment.scenario import Scenario
from ..experiment.stepped import SteppedArm
from ..sensors import Sensor, noise_generator

__all__ = ["Twin", "HOLD", "RUN", "SAFE", "FAULTS", "wait_for"]

HOLD, RUN, SAFE = 0, 1, 2  # the twin's modes, as its measurements say them

#: how long (s) a running trial may go without a command before the twin vents by itself
WATCHDOG = 0.05

#: faults a twin can be told to make (tests, demos): from a trial time on, every measurement's
#: lengths are NaN (``nan``), or it sends nothing more (``silent``)
FAULTS = ("nan", "silent")


class Twin:
    """One scenario's arm in real time; :meth:`tick` is one control step. ``fault`` (one of
    :data:`FAULTS`) from trial time ``fault_at`` (s) on, in trial ``fault_trial`` (from 0)
    or, ``None``, in every trial."""

    def __init__(self, scenario: Scenario, *, fault: str | None = None, fault_at: float = 0.0,
                 fault_trial: int | None = None):
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a pmarm.Scenario, got {type(scenario).__name__}")
        if scenario.contact.enabled:
            raise ValueError("the twin does not model the contact scenario's force sensor")
        if fault is not None and fault not in FAULTS:
            raise ValueError(f"fault must be one of {', '.join(FAULTS)} or None, got {fault!r}")
        self.sc = sc = scenario
        if not (math.isfinite(fault_at) and fault_at >= 0):
            raise ValueError(f"fault_at must be a trial time >= 0 s, got {fault_at!r}")
        if fault_trial is not None and (isinstance(fault_trial, bool) or not isinstance(
                fault_trial, int) or fault_trial < 0):
            raise ValueError(f"fault_trial must be a trial index >= 0 or None, got "
                             f"{fault_trial!r}")
        self.fault, self.fault_at, self.fault_trial = fault, float(fault_at), fault_trial
        self.arm = SteppedArm(sc)
        self.n, self.nb, self.dt, self.m = sc.n, sc.n_base, float(sc.dt), self.arm.m
        self.pneumatic = self.arm.pneumatic
        self.samples = self.arm.samples
        self.cmd = np.zeros(self.n)
        self.trial, self.mode = -1, SAFE
        #: ticks without a command after which a running trial vents by itself: 50 ms (a
        #: loop that died; a host that holds a live loop back some milliseconds is not one)
        #: or 3 stale_after steps, the longer
        self.watchdog = max(math.ceil(WATCHDOG / self.dt - 1e-9),
                            math.ceil(3 * sc.hardware.stale_after))
        self.quiet = 0
        self.reset(0)
        self.mode = SAFE
        self.tick()  # every compiled step loaded now, not in a trial's first step
        self.reset(0)
        self.mode = SAFE  # until a loop asks for a trial

    def reset(self, trial: int) -> None:
        """Hold the arm at the scenario's initial state for trial ``trial`` (from 0): the
        plant of that trial, a fresh sensor stage, vented chambers."""
        sc = self.sc
        rng = np.random.default_rng(sc.seed)
        for i in range(int(trial) + 1):  # the draws of the trials before it, as run_trials makes
            plant = make_plant(sc, rng, i)
        self.arm.reset(plant, Sensor(sc.sensor, self.n, self.samples, self.dt,
                                     noise_generator(sc.seed, int(trial))))
        self.trial, self.mode = int(trial), HOLD
        self.cmd[:] = 0.0

    @property
    def k(self) -> int:
        """The current sample (control steps since the trial started)."""
        return self.arm.k

    @property
    def p(self) -> np.ndarray:
        return self.arm.p

    def hold(self, trial: int) -> None:
        """Hold trial ``trial``'s initial state (:meth:`reset`), unless it holds it already
        (a loop asks again until it sees it); the garbage of the trial before is collected
        here, between trials, as the transports run with the collector off."""
        if self.trial != int(trial) or self.mode != HOLD:
            self.reset(trial)
            gc.collect()

    def safe(self) -> None:
        """Vent: no pressure, no torque, from now on until the next :meth:`reset`."""
        self.mode = SAFE
        self.cmd[:] = 0.0

    def command(self, u) -> bool:
        """Take the newest command ``(n,)``; in HOLD the first one starts the trial (the
        chambers at its pressures, as the simulated stage starts). Returns whether it started
        the trial. Ignored after :meth:`safe`."""
        u = np.asarray(u, float)
        if u.shape != (self.n,) or self.mode == SAFE:
            return False
        self.cmd[:] = u
        self.quiet = 0
        if self.mode == HOLD:
            self.arm.start(u)
            self.mode = RUN
            return True
        return False

    def measurement(self) -> tuple[float, np.ndarray, np.ndarray, np.ndarray] | None:
        """``(t, q, qd, p)`` of the current sample (``None``: the fault ``silent``)."""
        t = self.k * self.dt
        q, qd = self.arm.measured
        if (self.fault is not None and t >= self.fault_at and self.mode == RUN
                and self.fault_trial in (None, self.trial)):
            if self.fault == "silent":
                return None
            q = np.full_like(q, math.nan)
        return t, q, qd, self.p[: self.m].copy()

    def tick(self) -> None:
        """One control step of the arm under the newest command (RUN, SAFE); the next
        sample's measurement. HOLD does not move."""
        if self.mode == HOLD:
            return
        if self.mode == RUN:
            self.quiet += 1
            if self.quiet > self.watchdog:
                self.safe()
        self.arm.step(self.cmd)


def wait_for(socks, tick: float) -> list:
    """Wait for the next ``tick`` (monotonic clock) or a socket of ``socks`` to read, whichever
    comes first; the sockets ready. ``select`` wakes up to 0.4 ms late, so the last 0.25 ms
    before a tick are spun."""
    left = tick - clock()
    if left > 3e-4:
        return select.select(socks, [], [], left - 2.5e-4)[0]
    sleep_until(tick)
    return select.select(socks, [], [], 0.0)[0]
