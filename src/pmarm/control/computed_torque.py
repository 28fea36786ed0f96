"""A model-based upper bound: computed torque on the analytic model (not model-free).

Every other controller of pmarm identifies what it needs from the run's own data. This one reads
the scenario's analytic model -- ``M(q)``, ``C(q, q') q'``, ``G(q)`` and the viscous damping of
:class:`pmarm.plants.AnalyticPlant` -- and cancels it, the way a controller that knew the arm
exactly would:

    e = x_g - x1,   a = x_g'' + kd e' + kp e + ki int e dt
    u = M(x1) a + C(x1, x2) x2 + G(x1) + c o x2

(Spong, Hutchinson & Vidyasagar, *Robot Modeling and Control*, ch. 8: inverse dynamics with an
outer PID on the acceleration). The lumped disturbance ``d(t)`` is not in the model; the
integral takes it. On the analytic plant the model is exact, on MuJoCo it is the analytic
model of the same arm (a mismatch). Gains are in acceleration units per channel (1/s^2, 1/s,
1/s^3), the same for every channel: a closed loop of natural frequency ``omega`` for
``kp = omega^2``, ``kd = 2 omega``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._config import Config, param
from ..plants.analytic import AnalyticPlant
from . import _kernels
from .base import Memory, RefSample
from .learning import contiguous as _c

__all__ = ["ComputedTorqueConfig", "ComputedTorque"]


class ComputedTorque:
    """One sample of the law is :func:`._kernels.ct_step` (on the analytic model's kernel,
    :mod:`pmarm.plants._kernel`), which :meth:`step` calls; the trial runs in the Python loop
    (no ``kernel()``: the model's terms in the compiled loop would add 9-14 s to its first
    compilation, for about 1 s of a warm reproduction)."""

    name = "computed_torque"
    uses_barrier = False

    def __init__(self, scenario, cfg):

        self.n = scenario.n
        self.cfg = cfg
        self.model = AnalyticPlant(scenario.arm_model(), scenario.analytic, disturbance=None,
                                   base=scenario.base.kind)
        a = scenario.analytic
        nb = scenario.n_base
        self.damping = np.r_[np.full(nb, a.scara_damping), np.full(self.n - nb, a.pma_damping)]
        self.gains = _kernels.ct_gains(cfg, self.damping, self.model.kernel_model, self.n)

    def start(self, memory: Memory, n_samples: int, dt: float) -> _kernels.CTState:
        return _kernels.CTState(integral=np.zeros(self.n), dt=float(dt))

    def step(self, k, t, x1, x2, ref: RefSample, st: _kernels.CTState):
        u = np.empty(self.n)
        _kernels.ct_step(self.gains, st, _c(x1), _c(x2), _c(ref.xg), _c(ref.xgd), _c(ref.xgdd), u)
        return u, st

    def finish(self, memory: Memory, st) -> Memory:
        return Memory({}, memory.trials + 1)


# ------------------------------------------------------------------ settings record

@dataclass(frozen=True)
class ComputedTorqueConfig(Config):
    """The model-based upper bound (``"computed_torque"``, :mod:`pmarm.control.computed_torque`):
    acceleration gains ``kp`` (1/s^2), ``kd`` (1/s), ``ki`` (1/s^3) on every channel; the
    defaults are a loop of 30 rad/s, critically damped, with a slow integral."""

    kp: float = param(900.0, check="nonneg", unit="1/s^2",
                      doc="gain on e in the commanded acceleration a = x_g'' + kd e' + kp e + "
                          "ki int e dt")
    kd: float = param(60.0, check="nonneg", unit="1/s", doc="gain on e' in a")
    ki: float = param(2700.0, check="nonneg", unit="1/s^3", doc="gain on int e dt in a")
