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

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["Sensor", "sense", "noise_generator", "delay_steps"]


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


@njit(cache=True)
def sense(k, q, qd, dt, p, noise_q, noise_v, buf, st, out_q, out_qd):
    """Sample ``k`` of the sensor stage, shared by the Python and the compiled trial loop.

    ``p = [delay steps d, differentiated (0/1), a, quantum]``; ``noise_q, noise_v (samples, n)``;
    ``buf (d + 1, 2, n)`` the delay line; ``st (2, n)`` the previous measured position and the
    filtered velocity. Writes the measurement the controller sees into ``out_q, out_qd``.
    """
    n = q.shape[0]
    d = int(p[0])
    diff = p[1] != 0.0
    a = p[2]
    quantum = p[3]
    slot = k % (d + 1)
    for j in range(n):
        pk = q[j] + noise_q[k, j]
        if quantum > 0.0:
            pk = quantum * math.floor(pk / quantum + 0.5)
        if diff:
            if k == 0:
                st[1, j] = 0.0
            else:
                st[1, j] += a * ((pk - st[0, j]) / dt - st[1, j])
            st[0, j] = pk
            vk = st[1, j] + noise_v[k, j]
        else:
            vk = qd[j] + noise_v[k, j]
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
        self.p = np.array([d, cfg.velocity == "differentiated", a, cfg.quantum], float)
        noisy = cfg.position_noise > 0 or cfg.velocity_noise > 0
        if noisy and rng is None:
            raise ValueError(f"rng must be a numpy Generator for a sensor with noise "
                             f"(position_noise={cfg.position_noise!r}, "
                             f"velocity_noise={cfg.velocity_noise!r}), got None")
        self.noise_q = np.zeros((n_samples, n))
        self.noise_v = np.zeros((n_samples, n))
        if cfg.position_noise > 0:
            self.noise_q = cfg.position_noise * rng.standard_normal((n_samples, n))
        if cfg.velocity_noise > 0:
            self.noise_v = cfg.velocity_noise * rng.standard_normal((n_samples, n))
        self.buf = np.zeros((d + 1, 2, n))
        self.st = np.zeros((2, n))

    def kernel_args(self) -> tuple:
        """``p, noise_q, noise_v, buf, st`` of :func:`sense`, for the compiled loop."""
        return self.p, self.noise_q, self.noise_v, self.buf, self.st

    def fresh(self) -> Sensor:
        """A copy at the start of the trial (same noise samples, empty delay line)."""
        out = object.__new__(Sensor)
        out.__dict__.update(self.__dict__)
        out.buf = np.zeros_like(self.buf)
        out.st = np.zeros_like(self.st)
        return out

    def measure(self, k: int, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the controller sees at sample ``k`` (call once per sample, in order)."""
        out_q = np.empty(q.shape[0])
        out_qd = np.empty(q.shape[0])
        sense(k, np.ascontiguousarray(q, float), np.ascontiguousarray(qd, float), self.dt,
              self.p, self.noise_q, self.noise_v, self.buf, self.st, out_q, out_qd)
        return out_q, out_qd
