"""The bound psi(t), the log-BLF, and the impedance filter (Eqs. (47)-(49), (54))."""

import numpy as np
import pytest
from scipy.signal import lti, step

from pmarm.control import Bound, ImpedanceFilter, blf


def test_table2_bound_and_q1_errata_c2():
    psi = Bound(1.01, 2.0, 0.01)  # exp(-2 t) + 0.01
    t = np.linspace(0, 5, 11)
    np.testing.assert_allclose(psi(t), np.exp(-2 * t) + 0.01)
    np.testing.assert_allclose(psi.derivative(t), -2 * np.exp(-2 * t))
    tt = np.linspace(0, 10, 100001)
    sup = np.abs(psi.derivative(tt) / psi(tt)).max()
    assert psi.sup_log_rate() == pytest.approx(sup, rel=1e-12)
    assert psi.sup_log_rate() == pytest.approx(1.980, abs=5e-4)  # Table 2's Q1 = 2 meets it


def test_blf_domain():
    s1 = np.array([[0.0, 0.0], [0.3, 0.4], [0.6, 0.8], [1.0, 1.0]])
    v = blf(s1, 1.0)
    assert v[0] == 0.0
    assert v[1] == pytest.approx(0.5 * np.log(1 / (1 - 0.25)))
    assert np.isinf(v[2]) and np.isinf(v[3])  # never a log of a non-positive number


def test_impedance_filter_is_the_exact_zoh_discretisation():
    H, B, K, dt = 0.22, 15.0, 100.0, 1e-3
    f = ImpedanceFilter(H, B, K, dt)
    out = f.run(np.full(3001, 1.0))  # unit step of F_id - F_int
    t = np.arange(3001) * dt
    _, y = step(lti([1.0], [H, B, K]), T=t)
    np.testing.assert_allclose(out[:, 0], y, atol=1e-9)
    assert out[-1, 0] == pytest.approx(1.0 / K, rel=1e-9)  # x_e -> (F_id - F_int) / K
    # Remark 8: F_int > F_id gives x_e < 0
    assert ImpedanceFilter(H, B, K, dt).run(np.full(100, -2.0))[-1, 0] < 0


def test_printed_eqs_92_to_94_are_mutually_inconsistent():
    """docs/errata.md E1: x_r (94) cannot equal x_d (92) - x_e (93): x_d oscillates at 5.77
    rad/s with amplitude 0.067 m, x_r at 0.153 rad/s, and x_e (93) has no oscillation."""
    t = np.linspace(0, 5, 5001)
    xd = -0.03537 + 0.04735 * np.cos(5.7702 * t) + 0.04688 * np.sin(5.7702 * t)
    xe = -0.00668 * np.exp(0.05365 * t) + 0.006695 * np.exp(-7.35 * t)
    xr = -0.02467 + 0.02465 * np.cos(0.1532 * t) + 0.07891 * np.sin(0.1532 * t)
    assert np.abs(xd - xe - xr).max() > 0.05


def test_impedance_rejects_bad_coefficients():
    with pytest.raises(ValueError, match="impedance H must be a finite number > 0"):
        ImpedanceFilter(0.0, 15.0, 100.0, 1e-3)
