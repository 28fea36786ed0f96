"""The extensor McKibben model (pmarm.actuators, docs/actuation.md): virtual work, the inverse,
and bad parameters."""

from __future__ import annotations

import numpy as np
import pytest

from pmarm.actuators import ExtensorMcKibben

L = np.linspace(0.165, 0.265, 41)


def test_force_is_the_pressure_times_dV_dl_of_the_braid_volume():
    """Virtual work, p dV = F dl, checked by the complex-step derivative of the volume (exact
    to round-off); in the tension convention of Chou & Hannaford this is -p dV/dl."""
    m = ExtensorMcKibben()
    h = 1e-30
    dV = np.imag(m.volume(L + 1j * h)) / h
    for p in (1e4, 2e5, 6e5):
        np.testing.assert_allclose(m.force(p, L), p * dV, rtol=1e-12, atol=0)
    # the braid's geometry: V = pi r^2 l
    np.testing.assert_allclose(m.volume(L), np.pi * m.radius(L) ** 2 * L, rtol=1e-12)


def test_the_extensor_pushes_more_with_more_pressure_and_less_when_long():
    m = ExtensorMcKibben()
    p = np.linspace(0.0, m.p_max, 7)[:, None]
    F = m.force(p, L[None, :])
    assert np.all(np.diff(F, axis=0) > 0) and np.all(F[1:] > 0)
    assert np.all(np.diff(F[-1]) < 0)  # dV/dl falls with length
    np.testing.assert_allclose(m.force(m.p_max, [0.165, 0.265]), [142.9, 33.4], atol=0.1)
    np.testing.assert_allclose(m.radius([0.165, 0.265]), [10.0e-3, 9.0e-3], atol=0.05e-3)


def test_pressure_for_inverts_force_where_feasible_and_flags_both_ends():
    m = ExtensorMcKibben(rubber_stiffness=200.0, rubber_rest=0.165)
    lo, hi = m.force_range(L)
    F = np.stack([lo - 1.0, lo, 0.5 * (lo + hi), hi, hi + 1.0])  # (5, 41) against L (41,)
    p, ok = m.pressure_for(F, L)
    assert not ok[0].any() and not ok[-1].any()  # below 0 Pa, above p_max
    assert ok[1:4].all()
    np.testing.assert_allclose(m.force(p[1:4], L), F[1:4], rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(p[0], 0.0)
    np.testing.assert_array_equal(p[-1], m.p_max)
    assert np.all((p >= 0) & (p <= m.p_max))


def test_rubber_and_end_effects_change_the_force_as_documented():
    plain = ExtensorMcKibben()
    rubber = ExtensorMcKibben(rubber_stiffness=300.0, rubber_rest=0.17)
    np.testing.assert_allclose(rubber.force(2e5, L), plain.force(2e5, L) - 300.0 * (L - 0.17),
                               rtol=1e-12)
    ends = ExtensorMcKibben(end_length=0.02)
    np.testing.assert_allclose(ends.force(2e5, L), plain.force(2e5, L - 0.02), rtol=1e-12)


@pytest.mark.parametrize("kwargs, match", [
    (dict(p_max=0.0), "p_max must be > 0, got 0.0"),
    (dict(p_max=-1e5), "p_max must be > 0"),
    (dict(p_max=float("nan")), "p_max must be a finite number, got nan"),
    (dict(turns=float("inf")), "turns must be a finite number, got inf"),
    (dict(thread_length=0.4), r"thread_length must be > sqrt\(3\) \(l_max - end_length\) = "
                              r"0.459 m for the braid to extend"),
    (dict(rubber_stiffness=-1.0), "rubber_stiffness must be >= 0"),
    (dict(length_range=(0.3, 0.2)), "length_range must be"),
    (dict(end_length=0.2), "length_range must be"),
    (dict(p_max="high"), "p_max must be a number, got 'high'"),
])
def test_bad_parameters_are_one_line_errors_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match) as info:
        ExtensorMcKibben(**kwargs)
    assert "\n" not in str(info.value)


def test_the_force_figure_draws_five_pressures():
    from pmarm.report.figures import actuator_force

    fig = actuator_force(ExtensorMcKibben())
    lines = fig.axes[0].get_lines()
    assert len(lines) == 5
    np.testing.assert_allclose(lines[-1].get_ydata()[0], 142.9, atol=0.1)
