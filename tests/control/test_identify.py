"""Identification of each section's elongation stiffness from the run's own data."""

import numpy as np
import pytest

from pmarm.control.identify import StiffnessFit, pair_sums, section_mean, trial_slope

T = np.linspace(0.0, 5.0, 5001)[:, None]


def exogenous(seed=0):
    """A force no controller knows: offset, ramp and sines, per section (2 sections)."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(4, 2))
    return 2 + a[0] + 0.3 * a[1] * T + a[2] * np.sin(4.7 * T) + a[3] * np.sin(0.3 * T + 1)


def motion(scale, seed=1):
    rng = np.random.default_rng(seed)
    return 0.2 + scale * (np.tanh(3 * T) * rng.uniform(0.5, 1.5, 2)
                          + 0.2 * np.sin(1.1 * T + rng.uniform(0, 6, 2)))


def test_section_mean_averages_each_sections_four_pmas():
    x = np.arange(14.0)[None].repeat(3, axis=0)
    np.testing.assert_allclose(section_mean(x), [[3.5, 7.5, 11.5]] * 3)
    assert section_mean(np.ones((5, 7, 10))).shape == (5, 7, 2)


def two_trials(k, f):
    """The fit after two trials of ``E u = k E x + f(t)``: the sources, estimate and state."""
    fit = StiffnessFit((0.0, 1e5), 1e-4)
    x0, x1 = motion(0.02, 1), motion(0.01, 2)
    first, src0, state = fit.update({}, np.zeros(2), k * x0 + f, x0, seeded=False)
    k_hat, src1, state = fit.update(state, first, k * x1 + f, x1, seeded=False)
    return fit, (src0, src1), k_hat, state, x0, x1


def test_a_pair_of_trials_cancels_the_force_it_does_not_know():
    """``E u = k E x + f(t)`` in both trials, ``f`` unknown: the pair gives ``k`` exactly."""
    k = np.array([75.0, 1500.0])
    _, sources, k_hat, state, x0, x1 = two_trials(k, exogenous())
    assert sources == ("trial", "pairs")  # first the trial's own slope, biased by f
    assert int(state["k_count"]) == len(T)
    np.testing.assert_allclose(k_hat, k, rtol=1e-9)
    num, den, count = pair_sums((k * (x1 - x0))[:10], (x1 - x0)[:10])
    np.testing.assert_allclose(num / den, k)
    assert count == 10


def test_pairs_accumulate_so_a_small_noisy_pair_hardly_moves_the_estimate():
    k = np.array([500.0, 500.0])
    f = exogenous()
    fit, _, _, state, _, x1 = two_trials(k, f)
    noise = np.random.default_rng(3).normal(scale=0.05, size=x1.shape)  # N, not explained by x
    x2 = x1 + 2e-4 * np.sin(2 * T)
    k_hat, _, _ = fit.update(state, np.zeros(2), k * x2 + f + noise, x2, seeded=False)
    np.testing.assert_allclose(k_hat, k, rtol=2e-3)


def test_the_first_trial_slope_has_an_intercept():
    x = motion(0.02)
    slope, ok = trial_slope(300.0 * x - 57.0, x, 1e-4)
    np.testing.assert_allclose(slope, 300.0)
    assert ok.all()


def test_too_little_motion_keeps_the_estimate_and_bounds_clip_it():
    fit = StiffnessFit((10.0, 1000.0), 1e-3)
    still = 0.2 + 1e-5 * np.sin(T) * np.ones(2)
    k_hat, src, state = fit.update({}, np.array([123.0, 45.0]), 300 * still, still, seeded=False)
    assert src == "kept"
    np.testing.assert_array_equal(k_hat, [123.0, 45.0])
    k_hat, src, _ = fit.update(state, k_hat, 300 * still[::-1], still[::-1], seeded=False)
    assert src == "kept"  # a pair that moved too little
    np.testing.assert_array_equal(k_hat, [123.0, 45.0])
    x0, x1 = motion(0.02, 1), motion(0.01, 2)
    fit = StiffnessFit((10.0, 1000.0), 1e-4)
    first, src, state = fit.update({}, np.array([700.0, 700.0]), 5000 * x0, x0, seeded=True)
    assert src == "given"
    np.testing.assert_array_equal(first, [700.0, 700.0])  # a given first value is used as is
    k_hat, src, _ = fit.update(state, first, 5000 * x1 - 2 * x1, x1, seeded=True)
    np.testing.assert_allclose(k_hat, [1000.0, 1000.0])
    assert src == "pairs (clipped to k_bounds)"
    k_hat, src, _ = fit.update({}, np.zeros(2), -50 * x0, x0, seeded=False)
    np.testing.assert_allclose(k_hat, [10.0, 10.0])
    assert src == "trial (clipped to k_bounds)"


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_estimate_follows_the_sign_of_the_data(sign):
    """A wrong sign in the fit (a plausible bug) would flip this."""
    fit = StiffnessFit((-1e5, 1e5), 1e-4)
    x0, x1 = motion(0.02, 1), motion(0.01, 2)
    _, _, state = fit.update({}, np.zeros(2), sign * 400 * x0, x0, seeded=False)
    k_hat, _, _ = fit.update(state, np.zeros(2), sign * 400 * x1, x1, seeded=False)
    np.testing.assert_allclose(k_hat, sign * 400.0)
