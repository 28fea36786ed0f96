"""The sensor stage between any plant and the controller (docs/sensors.md).

A real PMA arm measures lengths with draw-wire or optical sensors, gets velocities by
differentiating them, and sees its own state some milliseconds late. The trial loop hands the
controller ``sense(true state)`` instead of the true state; the results keep both (``q, qd``
true; ``q_meas, qd_meas`` measured), and the barrier is checked on the true error.

At sample ``k`` (control step ``dt``), per channel:

    p_k  = Q(q_k + n_k),            n_k ~ N(0, position_noise^2),  Q = rounding to ``quantum``
    v_k  = qd_k + m_k                              (velocity = "exact")
    w_k  = w_{k-1} + a ((p_k - p_{k-1}) / dt - w_{k-1}),  w_0 = 0,  v_k = w_k + m_k
                                                   (velocity = "differentiated")
    a    = 1 - exp(-2 pi f_v dt)                   (a first-order low-pass at ``velocity_cutoff``)
    measured at k: (p, v) of sample k - d, d = delay / dt; the first sample before that

with ``m_k ~ N(0, velocity_noise^2)``. The differentiating filter is a backward difference
through a one-pole low-pass (exact pole), the usual way hardware gets a velocity from a length
sensor; it starts at rest. Noise is white and Gaussian, drawn before the trial from its own stream
of the scenario's seed (:func:`noise_generator`), so a trial is replayed exactly from the seed
and both engines see the same samples.
Units: m and m/s on PMA lengths, rad and rad/s on base joints.
"""

from __future__ import annotations  # noqa: I001 (the cache's import comes first)

# first: numba's cache keyed on all of pmarm's compiled code, before numba or any of it
from . import _numba_cache  # noqa: F401

import math
from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = ["Sensor", "SensorParams", "SensorState", "sense", "noise_generator", "delay_steps"]


def delay_steps(delay: float, dt: float) -> int:
    """``delay / dt`` as a whole number of control steps, or a ValueError naming
    ``sensor.delay`` (the scenario's check and :class:`Sensor` share it)."""
    steps = delay / dt
    if abs(steps - round(steps)) > 1e-9 * max(steps, 1.0):
        raise ValueError(f"sensor.delay must be a whole number of control steps: delay / dt = "
                         f"{delay!r} / {dt!r} = {steps!r} (nearest: {round(steps) * dt!r} s)")
    return int(round(steps))


def noise_generator(seed: int, trial: int) -> np.random.Generator:
    """The generator of trial ``trial``'s sensor noise: its own stream of the scenario's seed
    (``SeedSequence(seed, spawn_key=(1, trial))``), apart from the plant's draws, so turning
    noise on changes nothing else in the run, and a resumed run draws what it would have."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(1, int(trial))))


class SensorParams(NamedTuple):
    """One trial's sensor stage as :func:`sense` takes it (built by :class:`Sensor`): ``delay``
    in control steps ``d``; ``differentiated`` (the velocity from the positions, else the true
    one plus noise); ``a = 1 - exp(-2 pi velocity_cutoff dt)``; ``quantum`` (0: none);
    ``noise_q, noise_v (samples, n)`` the trial's noise samples."""

    delay: int
    differentiated: bool
    a: float
    quantum: float
    noise_q: np.ndarray
    noise_v: np.ndarray


class SensorState(NamedTuple):
    """The stage's state in a trial (updated in place): ``buf (d + 1, 2, n)`` the delay line
    (position, velocity), ``last (n,)`` the previous measured position, ``velocity (n,)`` the
    differentiating filter."""

    buf: np.ndarray
    last: np.ndarray
    velocity: np.ndarray


@njit(cache=True)
def sense(k, q, qd, dt, prm, st, out_q, out_qd):
    """Sample ``k`` of the sensor stage, shared by the Python and the compiled trial loop.

    ``prm`` a :class:`SensorParams`, ``st`` a :class:`SensorState`. Writes the measurement the
    controller sees into ``out_q, out_qd``.
    """
    n = q.shape[0]
    d = prm.delay
    a = prm.a
    quantum = prm.quantum
    buf, last, vel = st.buf, st.last, st.velocity
    slot = k % (d + 1)
    for j in range(n):
        pk = q[j] + prm.noise_q[k, j]
        if quantum > 0.0:
            pk = quantum * math.floor(pk / quantum + 0.5)
        if prm.differentiated:
            if k == 0:
                vel[j] = 0.0
            else:
                vel[j] += a * ((pk - last[j]) / dt - vel[j])
            last[j] = pk
            vk = vel[j] + prm.noise_v[k, j]
        else:
            vk = qd[j] + prm.noise_v[k, j]
        buf[slot, 0, j] = pk
        buf[slot, 1, j] = vk
    src = (k - d) % (d + 1) if k >= d else 0
    for j in range(n):
        out_q[j] = buf[src, 0, j]
        out_qd[j] = buf[src, 1, j]


class Sensor:
    """One trial's sensor stage for ``n`` channels and ``n_samples`` samples, from a
    :class:`~pmarm.experiment.scenario.SensorConfig`; ``rng`` draws the noise (needed only when
    the configuration has noise)."""

    def __init__(self, cfg, n: int, n_samples: int, dt: float,
                 rng: np.random.Generator | None = None):
        self.cfg = cfg
        self.dt = float(dt)
        # samples later than the trial's last never arrive
        d = min(delay_steps(cfg.delay, dt), max(int(n_samples) - 1, 0))
        a = 1.0 - math.exp(-2.0 * math.pi * cfg.velocity_cutoff * dt)
        noisy = cfg.position_noise > 0 or cfg.velocity_noise > 0
        if noisy and rng is None:
            raise ValueError(f"rng must be a numpy Generator for a sensor with noise "
                             f"(position_noise={cfg.position_noise!r}, "
                             f"velocity_noise={cfg.velocity_noise!r}), got None")
        noise_q = np.zeros((n_samples, n))
        noise_v = np.zeros((n_samples, n))
        if cfg.position_noise > 0:
            noise_q = cfg.position_noise * rng.standard_normal((n_samples, n))
        if cfg.velocity_noise > 0:
            noise_v = cfg.velocity_noise * rng.standard_normal((n_samples, n))
        self.prm = SensorParams(delay=int(d), differentiated=cfg.velocity == "differentiated",
                                a=float(a), quantum=float(cfg.quantum), noise_q=noise_q,
                                noise_v=noise_v)
        self.st = self._empty(d, n)

    @staticmethod
    def _empty(d: int, n: int) -> SensorState:
        return SensorState(buf=np.zeros((d + 1, 2, n)), last=np.zeros(n), velocity=np.zeros(n))

    @property
    def noise_q(self) -> np.ndarray:
        return self.prm.noise_q

    @property
    def noise_v(self) -> np.ndarray:
        return self.prm.noise_v

    def fresh(self) -> Sensor:
        """A copy at the start of the trial (same noise samples, empty delay line)."""
        out = object.__new__(Sensor)
        out.__dict__.update(self.__dict__)
        out.st = self._empty(self.prm.delay, self.st.last.shape[0])
        return out

    def measure(self, k: int, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the controller sees at sample ``k`` (call once per sample, in order)."""
        out_q = np.empty(q.shape[0])
        out_qd = np.empty(q.shape[0])
        sense(k, np.ascontiguousarray(q, float), np.ascontiguousarray(qd, float), self.dt,
              self.prm, self.st, out_q, out_qd)
        return out_q, out_qd
