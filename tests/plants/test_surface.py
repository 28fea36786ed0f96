"""The analytic plant's compliant floor: the force law, the force in the dynamics, bad input."""

import numpy as np
import pytest

from pmarm import Arm
from pmarm.plants import AnalyticPlant
from pmarm.plants._kernel import surface_force


def test_the_floor_pushes_by_its_stiffness_and_damping_and_never_pulls():
    on = np.array([1.0, -0.5, 4000.0, 30.0])  # floor at y = -0.5 m
    assert surface_force(-0.49, -1.0, on) == 0.0  # above the floor: no force
    assert surface_force(-0.502, 0.0, on) == pytest.approx(4000.0 * 0.002)
    assert surface_force(-0.502, -0.1, on) == pytest.approx(4000.0 * 0.002 + 30.0 * 0.1)
    assert surface_force(-0.502, 1.0, on) == 0.0  # leaving fast: the floor does not pull
    assert surface_force(-0.6, 0.0, np.array([0.0, -0.5, 4000.0, 30.0])) == 0.0  # off


def _pressed(arm, surface):
    plant = AnalyticPlant(arm, surface=surface)
    q = np.concatenate([[0.1, -0.2], arm.neutral() + 0.01])  # 1 cm below the mid-range tip
    qd = np.r_[0.3, -0.1, 0.02 * np.sin(np.arange(arm.n_pma))]
    return plant, q, qd


def test_the_measured_force_is_the_force_the_dynamics_apply():
    """acc(with floor) - acc(without) = M^-1 J_y^T F, F = contact_force() at that state."""
    arm = Arm.paper()
    plant, q, qd = _pressed(arm, (0.0, 5000.0, 20.0))
    free, _, _ = _pressed(arm, None)
    plant.reset(q, qd)
    F = plant.contact_force()
    tip, J = plant.tip_jacobian(q)
    assert tip[1] < -(2 * 0.215 + 0.05)  # below the floor
    assert F == pytest.approx(5000.0 * (-(2 * 0.215 + 0.05) - tip[1]) - 20.0 * (J[1] @ qd))
    assert F > 1.0
    u = np.linspace(-1, 1, plant.n)
    diff = plant.acceleration(0.0, q, qd, u) - free.acceleration(0.0, q, qd, u)
    np.testing.assert_allclose(diff, np.linalg.solve(plant.mass_matrix(q), J[1] * F),
                               rtol=1e-9, atol=1e-9)
    assert free.contact_force() == 0.0


def test_the_floor_holds_the_tip_that_presses_it():
    """Pressing down with 30 N per PMA: without a floor the tip settles 7.5 cm below the
    mid-range tip; with the floor it stays within 2 mm of it, pressed (the arm, pushed along its
    axis on a frictionless floor, buckles sideways: only the height is held)."""
    arm = Arm.paper()
    floor = -(2 * 0.215 + 0.05)
    heights, forces = {}, {}
    for surface in (None, (0.0, 5000.0, 20.0)):
        plant = AnalyticPlant(arm, surface=surface, base="fixed")
        plant.reset(arm.neutral(), np.zeros(arm.n_pma))
        y, F = [], []
        for _ in range(6000):
            plant.step(np.full(arm.n_pma, 30.0), 5e-4)
            y.append(plant.tip_jacobian(plant.state()[0])[0][1])
            F.append(plant.contact_force())
        heights[surface is None], forces[surface is None] = np.array(y[-1000:]), np.array(F[-1000:])
    assert np.all(np.abs(heights[False] - floor) < 2e-3) and forces[False].min() > 1.0
    assert heights[True].max() < floor - 0.07 and forces[True].max() == 0.0


@pytest.mark.parametrize("surface, match", [
    ((0.0, 0.0, 1.0), "stiffness > 0"), ((0.0, 100.0, -1.0), "damping >= 0"),
    ((np.nan, 100.0, 1.0), "finite"), ((0.0, 100.0), "surface must be .gap, stiffness, damping."),
    ("floor", "surface must be"),
])
def test_a_bad_surface_is_refused_by_name(surface, match):
    with pytest.raises(ValueError, match=match):
        AnalyticPlant(surface=surface)
