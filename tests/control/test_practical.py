"""ILBC with learning between trials at 1 kHz (docs/learning.md)."""

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials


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


def test_input_settles_instead_of_growing(nominal):
    """The learned input converges: after trial 10, max|u| stays within 10% of trial 10's."""
    m = metrics(nominal)
    u = np.maximum(m["max_u_pma"].values, m["max_u_scara"].values)
    assert np.all(u[10:] <= 1.1 * u[10])
    assert np.all(np.isfinite(u))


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
    assert float(m["max_s1_pma"][0] / m["max_s1_pma"][20]) > 2.0, label


def test_learning_gain_must_stay_below_twice_k2():
    sc = Scenario.paper_1khz()
    with pytest.raises(ValueError, match=r"L\[2\] must be < 2\*k2 = 40, got 40"):
        sc.replace(practical=sc.practical.replace(L=(10.0, 10.0) + (40.0,) * 8))
    with pytest.raises(ValueError, match="f_learn must be below the Nyquist frequency"):
        sc.replace(practical=sc.practical.replace(f_learn=600.0))


def test_an_aborted_trial_teaches_nothing():
    sc = Scenario.paper_1khz().replace(T=1.0, u_max=2.0)  # the guard fires early
    ds = run_trials(sc, "ilbc_practical", trials=2)
    assert all(str(s).startswith("input beyond u_max") for s in ds["status"].values)
    np.testing.assert_array_equal(ds["q"].values[0], ds["q"].values[1])
    assert not np.any(ds.attrs["memory"].arrays["u_ff"])
