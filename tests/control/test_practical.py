"""ILBC with learning between trials at 1 kHz (docs/learning.md)."""

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm.control.base import Memory
from pmarm.control.practical import PracticalILBC, elongation


@pytest.fixture(scope="module")
def nominal():
    return run_trials(Scenario.paper_1khz(), "ilbc_practical", trials=21)


def test_preset_is_the_paper_at_1khz():
    sc = Scenario.paper_1khz()
    assert sc.dt == 1e-3 and sc.dt / sc.physics_dt == 2 and sc.trials >= 30
    assert sc.ilbc == Scenario.paper().ilbc and sc.reference == Scenario.paper().reference


def test_no_sample_reaches_psi_in_any_trial(nominal):
    s1 = (nominal["x_ref"] - nominal["q"]).values
    assert np.all(np.linalg.norm(s1, axis=-1) < nominal["psi"].values)
    assert list(nominal["status"].values) == ["ok"] * 21


def test_error_at_trial_20_is_ten_times_lower(nominal):
    m = metrics(nominal)["max_s1_pma"].values
    assert m[0] / m[20] >= 10.0


def max_input(m):
    return np.maximum(m["max_u_pma"].values, m["max_u_scara"].values)


def test_input_does_not_grow_after_trial_1(nominal):
    """max|u| of every later trial stays within 10% of trial 1's (the elongation term learns the
    force the PMAs' stretch needs in one trial; without it the input grew 29%, docs/learning.md)."""
    u = max_input(metrics(nominal))
    assert np.all(np.isfinite(u))
    assert np.all(u[2:] <= 1.1 * u[1])


def test_without_the_elongation_term_the_input_grows():
    """The measured reason for ``k_axial``: learning from s2 and the feedback alone lets trial 1
    apply far less than the converged input."""
    sc = Scenario.paper_1khz()
    ds = run_trials(sc.replace(practical=sc.practical.replace(k_axial=0.0)), "ilbc_practical",
                    trials=8)
    u = max_input(metrics(ds))
    assert u[7] > 1.2 * u[1]


@pytest.mark.parametrize("label, change", [
    ("mass x0.8", {"analytic": {"mass_scale": 0.8}}),
    ("mass x1.2", {"analytic": {"mass_scale": 1.2}}),
    ("trial-varying disturbance",
     {"disturbance": {"amplitude": 0.2, "frequency": 1.3, "random_phase": True}}),
])
def test_robustness(label, change):
    base = Scenario.paper_1khz()
    key, fields = next(iter(change.items()))
    sc = base.replace(**{key: getattr(base, key).replace(**fields)})
    ds = run_trials(sc, "ilbc_practical", trials=21)
    m = metrics(ds)
    assert int(m["psi_violations"].sum()) == 0, label
    assert float(m["max_s1_pma"][0] / m["max_s1_pma"][20]) >= 10.0, label
    u = max_input(m)
    assert np.all(u[2:] <= 1.1 * u[1]), label


def test_learning_gain_must_stay_below_twice_k2():
    sc = Scenario.paper_1khz()
    with pytest.raises(ValueError, match=r"L\[2\] must be < 2\*k2 = 40, got 40"):
        sc.replace(practical=sc.practical.replace(L=(10.0, 10.0) + (40.0,) * 8))
    with pytest.raises(ValueError, match=r"beta must be < 2, got 2: .* 1 - beta per trial"):
        sc.replace(practical=sc.practical.replace(beta=2.0))
    with pytest.raises(ValueError, match="f_learn must be below the Nyquist frequency"):
        sc.replace(practical=sc.practical.replace(f_learn=600.0))


def test_elongation_gain_must_stay_below_twice_the_pma_stiffness():
    sc = Scenario.paper_1khz()
    with pytest.raises(ValueError, match=r"practical.k_axial must be < 2\*analytic.pma_stiffness "
                                         r"= 1000 N/m, got 1000"):
        sc.replace(practical=sc.practical.replace(k_axial=1000.0))
    with pytest.raises(ValueError, match="k_axial"):
        sc.replace(practical=sc.practical.replace(k_axial=-1.0))
    soft = sc.replace(analytic=sc.analytic.replace(pma_stiffness=0.0),
                      practical=sc.practical.replace(k_axial=0.0))
    assert soft.practical.k_axial == 0.0


def test_elongation_is_the_mean_of_each_sections_pmas():
    s1 = np.array([[0.3, -0.2, 1.0, 2.0, 3.0, 6.0, 1.0, -1.0, 1.0, -1.0]])
    np.testing.assert_allclose(elongation(s1), [[0, 0, 3, 3, 3, 3, 0, 0, 0, 0]])
    assert elongation(np.ones((5, 7, 14))).shape == (5, 7, 14)


def test_update_learns_elongation_not_bending():
    """With only s1 recorded, the update is ``k_axial E s1`` (low-passed): a section's uniform
    stretch error is learned at k_axial, a bending error (zero mean per section) not at all."""
    sc = Scenario.paper_1khz()
    ctl = PracticalILBC(sc.n, sc.practical)
    for pattern, expect in (([1.0] * 4 + [0.0] * 4, [500.0] * 4 + [0.0] * 4),
                            ([1.0, -1.0, 1.0, -1.0, 2.0, 0.0, -2.0, 0.0], [0.0] * 8)):
        st = ctl.start(Memory({}, 0), 1001, 1e-3)
        st.s1[:] = np.r_[0.0, 0.0, pattern] * 1e-3
        st.steps = 1000
        u_ff = ctl.finish(Memory({}, 0), st).arrays["u_ff"]
        np.testing.assert_allclose(u_ff[100:-100], np.tile(np.r_[0.0, 0.0, expect], (801, 1)) * 1e-3,
                                   atol=1e-9)


def test_channels_must_be_scara_plus_four_per_section():
    with pytest.raises(ValueError, match="n must be 2 SCARA joints \\+ 4 PMAs per section"):
        PracticalILBC(7, Scenario.paper_1khz().practical)


def test_an_aborted_trial_teaches_nothing():
    sc = Scenario.paper_1khz().replace(T=1.0, u_max=2.0)  # the guard fires early
    ds = run_trials(sc, "ilbc_practical", trials=2)
    assert all(str(s).startswith("input beyond u_max") for s in ds["status"].values)
    np.testing.assert_array_equal(ds["q"].values[0], ds["q"].values[1])
    assert not np.any(ds.attrs["memory"].arrays["u_ff"])
