"""The impedance outer loop closed on a measured force, on the analytic plant's floor."""

import numpy as np

from pmarm.control import ImpedanceFilter
from pmarm.experiment import Scenario, metrics, run_trials


def test_the_analytic_floor_closes_the_impedance_loop_online():
    """The measured floor force drives x_e through the impedance filter at every step, and the
    force settles at F_id (|F - F_id| < 0.2 N after 3 s; the floor's static force is F_id
    only if the loop is closed: open, the arm presses with whatever its reference gives)."""
    sc = Scenario.contact_analytic().replace(trials=2)
    assert sc.plant == "analytic" and sc.contact.enabled
    ds = run_trials(sc, "ilbc_practical")
    assert list(ds["status"].values) == ["ok", "ok"]
    F = ds["F_measured"].values
    assert F[0, 0] == 0.0 and F[0].max() > 1.0  # the tip reached the floor and pressed on it
    r = sc.reference
    x_e = ImpedanceFilter(r.H, r.B, r.K, sc.dt).run(r.F_id - F[1])[:, 0]
    np.testing.assert_allclose(ds["x_r_measured"].values[1], -x_e, atol=1e-15)
    late = ds["time"].values >= 3.0
    assert np.abs(F[:, late] - r.F_id).max() < 0.2
    m = metrics(ds)
    assert np.all(m["rms_force_error"].values < 0.5) and np.all(m["psi_violations"].values == 0)


def test_without_the_force_loop_the_floor_force_is_not_f_id():
    """The same run with the impedance stiffness made huge (x_e ~ 0: the loop open) presses
    with a force set by the reference alone, far from F_id."""
    sc = Scenario.contact_analytic().replace(trials=1, T=3.0)
    stiff = sc.replace(reference=sc.reference.replace(K=sc.reference.K * 1e6))
    F = run_trials(stiff, "ilbc_practical")["F_measured"].values[0]
    assert abs(F[-500:].mean() - sc.reference.F_id) > 1.0
