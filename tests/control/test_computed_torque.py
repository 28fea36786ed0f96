"""The model-based upper bound: computed torque cancels the analytic model exactly."""

from __future__ import annotations

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm.control import make_controller
from pmarm.control.base import Memory, RefSample
from pmarm.plants.analytic import AnalyticPlant


@pytest.mark.parametrize("base", ["scara", "fixed"])
def test_the_command_gives_the_asked_acceleration_on_the_model(base):
    """Without the disturbance the analytic plant's q'' is the outer loop's a: every term of
    M a + C q' + G + c q' is there (a term removed or a sign flipped breaks it)."""
    sc = Scenario.paper_1khz().replace(base=Scenario().base.replace(kind=base))
    plant = AnalyticPlant(sc.arm_model(), sc.analytic, disturbance=None, base=base)
    ctrl = make_controller("computed_torque", sc)
    rng = np.random.default_rng(3)
    nb = sc.n_base
    q = np.r_[rng.uniform(-0.3, 0.3, nb), rng.uniform(0.18, 0.24, sc.n - nb)]
    qd = rng.normal(0, 0.1, sc.n)
    st = ctrl.start(Memory(), 10, sc.dt)
    ref = RefSample(q, qd, rng.normal(0, 1, sc.n), 0.1, 0.0)  # e = e' = 0: a = x_g''
    u, st = ctrl.step(0, 0.0, q, qd, ref, st)
    np.testing.assert_allclose(plant.acceleration(0.0, q, qd, u), ref.xgdd, atol=1e-9)


def test_with_the_exact_model_high_gains_track_to_the_disturbances_integral():
    sc = Scenario.paper_1khz().replace(T=2.0)
    fast = sc.replace(computed_torque=sc.computed_torque.replace(kp=1e4, kd=200.0, ki=1e5))
    m_fast = metrics(run_trials(fast, "computed_torque", trials=1))
    m_slow = metrics(run_trials(sc, "computed_torque", trials=1))
    assert float(m_fast["rms_s1_pma"][0]) < 5e-4 < float(m_slow["rms_s1_pma"][0])
    no_integral = fast.replace(computed_torque=fast.computed_torque.replace(ki=0.0))
    m_pd = metrics(run_trials(no_integral, "computed_torque", trials=1))
    assert float(m_pd["rms_s1_pma"][0]) > 3 * float(m_fast["rms_s1_pma"][0])
