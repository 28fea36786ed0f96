"""Trajectory reconstruction (Eqs. (50)-(53), ERRATA C3)."""

import numpy as np
import pytest

from pmarm.control.reconstruction import gammas, reconstruct

RHO = 0.5


def _setup(variant, rng):
    t = np.linspace(0, 2.0, 4001)
    w = rng.uniform(0.5, 3.0, 4)
    xc = np.sin(np.outer(t, w))
    xcd = w * np.cos(np.outer(t, w))
    xcdd = -w * w * np.sin(np.outer(t, w))
    x1, x2 = rng.normal(size=4), rng.normal(size=4)
    return t, xc, xcd, xcdd, x1, x2, reconstruct(t, xc, xcd, xcdd, x1, x2, RHO, variant)


@pytest.mark.parametrize("variant", ["minimal", "gentle"])
def test_corrected_reconstruction_starts_at_the_measured_state(variant):
    rng = np.random.default_rng(0)
    t, xc, xcd, xcdd, x1, x2, (xg, xgd, xgdd) = _setup(variant, rng)
    np.testing.assert_allclose(xg[0], x1, atol=1e-15)  # x_g(0) = x1(0)
    np.testing.assert_allclose(xgd[0], x2, atol=1e-14)  # x_g'(0) = x2(0), so s2(0) = 0 (78)
    after = t >= RHO
    np.testing.assert_array_equal(xg[after], xc[after])  # x_g = x_c on [rho, T]
    np.testing.assert_array_equal(xgd[after], xcd[after])
    np.testing.assert_array_equal(xgdd[after], xcdd[after])


@pytest.mark.parametrize("variant", ["minimal", "gentle", "as_printed"])
def test_gammas_and_two_derivatives_vanish_at_rho(variant):
    # continuous up to the 2nd derivative (Eq. (51), m >= 2): the m-th derivative decays at
    # least like delta^(3 - m) as t -> rho from below
    for delta in (1e-4, 1e-6):
        G = gammas(np.array([RHO * (1 - delta)]), RHO, variant)
        for m in range(3):
            assert np.abs(G[:, m]).max() <= max(1e3 * delta ** (3 - m) / RHO**m, 1e-14)
    assert np.all(gammas(np.array([RHO, RHO + 0.1]), RHO, variant) == 0)
    G0 = gammas(np.array([0.0]), RHO, variant)
    assert G0[0, 0, 0] == 1.0 and G0[1, 0, 0] == 0.0 and G0[1, 1, 0] == pytest.approx(1.0)


def test_derivatives_are_consistent_with_the_curve():
    rng = np.random.default_rng(1)
    t, *_, (xg, xgd, xgdd) = _setup("gentle", rng)
    dt = t[1] - t[0]
    # away from the ends and from t = rho, where the third derivative jumps
    keep = (np.abs(t - RHO) > 2 * dt)[1:-1]
    np.testing.assert_allclose(np.gradient(xg, dt, axis=0)[1:-1][keep], xgd[1:-1][keep], atol=2e-5)
    np.testing.assert_allclose(np.gradient(xgd, dt, axis=0)[1:-1][keep], xgdd[1:-1][keep],
                               atol=2e-3)


def test_printed_gamma1_breaks_the_initial_velocity_errata_c3():
    rng = np.random.default_rng(2)
    t, xc, xcd, xcdd, x1, x2, (xg, xgd, _) = _setup("as_printed", rng)
    np.testing.assert_allclose(xg[0], x1, atol=1e-15)
    # x_g'(0) - x2(0) = (3 / rho) (x_c(0) - x1(0)) instead of 0
    np.testing.assert_allclose(xgd[0] - x2, 3 / RHO * (xc[0] - x1), atol=1e-12)
    assert np.abs(xgd[0] - x2).max() > 0.1


def test_gentle_halves_the_peak_second_derivative():
    t = np.linspace(0, RHO, 20001)
    peak = {v: np.abs(gammas(t, RHO, v)[0, 2]).max() for v in ("minimal", "gentle")}
    assert peak["gentle"] < 0.6 * peak["minimal"]


def test_bad_variant():
    with pytest.raises(ValueError, match="variant must be one of"):
        gammas(np.zeros(2), RHO, "cubic")
