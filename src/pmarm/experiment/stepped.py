"""A scenario's arm stepped one control step at a time under a command held over the step: the
plant side of the simulated loop's sample, for code that is handed the arm a step at a time
rather than a whole trial -- the device twin (:mod:`pmarm.hardware.twin`) and the Gymnasium
environments (:mod:`pmarm.envs`).

Each step: valve pressures through the chambers of :func:`pmarm.actuators.pressurise` (the
function the simulated pneumatic stage runs) or forces as they are, the plant's dynamics over
``dt`` (Sec. 2.2, M(q) q'' + C(q, q') q' + G(q) + d(t) = u), then the sensor stage
(:mod:`pmarm.sensors`) on the true state at the next sample. Stepped in lock step with a
controller, it gives the simulated trial bit for bit (tests/hardware/test_realtime.py).
"""

from __future__ import annotations

import numpy as np

from ..actuators import force_limit, pressurise, saturate, stage_params

__all__ = ["SteppedArm"]


class SteppedArm:
    """The arm of ``scenario`` one control step at a time: :meth:`reset` with a trial's plant
    and sensor stage, :meth:`start` with the first command (the chambers at its pressures, as
    the simulated stage starts), then :meth:`step` per control step. ``measured`` is the
    sensor's ``(q, qd)`` of sample ``k``; ``p (PMAs,)`` the chambers' pressures (Pa)."""

    def __init__(self, scenario):
        sc = scenario
        self.sc = sc
        self.n, self.nb, self.dt = sc.n, sc.n_base, float(sc.dt)
        self.m = self.n - self.nb
        self.pneumatic = sc.actuator.pneumatic
        self.samples = sc.n_steps + 1
        if self.pneumatic:
            self.prm = stage_params(sc.actuator.model(sc.arm), self.nb, self.dt, sc.actuator.tau,
                                    sc.actuator.slew, 0.0)
        #: the ideal actuator's force limit per channel (empty: none; [actuator] force_limit)
        self.limit = (np.zeros(0) if self.pneumatic else
                      force_limit(sc.actuator.force_limit or None, self.n))
        self.saturated = 0  # channels the ideal actuator clipped in the last step
        self.p = np.zeros(max(self.m, 1))
        self.force = np.zeros(self.n)
        self.plant = self.sensor = self.measured = None
        self.k = 0

    def reset(self, plant, sensor) -> None:
        """Trial start: ``plant`` (a :class:`~pmarm.plants.Plant`) at the scenario's initial
        state, ``sensor`` (a fresh :class:`~pmarm.sensors.Sensor`), vented chambers."""
        plant.reset(np.asarray(self.sc.q0, float), np.asarray(self.sc.qd0, float))
        self.plant, self.sensor, self.k = plant, sensor, 0
        self.p[:] = 0.0
        self.measured = sensor.measure(0, *plant.state())

    def start(self, cmd: np.ndarray) -> None:
        """The first command of a trial: the chambers start at its valve pressures."""
        if self.pneumatic:
            self.p[: self.m] = cmd[self.nb:]

    def step(self, cmd: np.ndarray) -> None:
        """One control step under ``cmd (n,)`` (base torques, then valve pressures in Pa or
        PMA forces in N), held over the step; then the measurement of the next sample (after
        the trial's samples the sensor stage repeats its last: its noise is drawn per trial).
        ``force`` is then what acted on the plant. A plant's own failure is raised as it is
        (the sample is not advanced)."""
        q, qd = self.plant.state()
        nb = self.nb
        if self.pneumatic:
            self.force[:nb] = cmd[:nb]
            pressurise(np.ascontiguousarray(cmd[nb:]), np.ascontiguousarray(q, float), self.prm,
                       self.p, self.force)
        else:  # the ideal actuator, within its force limit as the simulated stage has it
            self.saturated = saturate(np.ascontiguousarray(cmd, float), self.limit, self.force)
        self.plant.step(self.force, self.dt)
        self.k += 1
        self.measured = self.sensor.measure(min(self.k, self.samples - 1), *self.plant.state())
