"""The analytic Euler-Lagrange plant: Properties 1-2, energy, derivatives, kinematics, inputs."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pmarm import Arm
from pmarm.control.practical import elongation
from pmarm.experiment.scenario import ArmConfig
from pmarm.plants import AnalyticParams, AnalyticPlant, Disturbance, TipForce


def random_state(rng, arm, speed=0.1):
    lengths, _ = arm.project(rng.uniform(0.19, 0.24, arm.n_pma))
    q = np.concatenate([rng.uniform(-np.pi, np.pi, 2), lengths])
    return q, rng.normal(0.0, speed, q.size)


def central_difference(f, q, h=1e-6):
    """``d f / d q`` by central differences, one column per coordinate (a vector for scalar f)."""
    return np.stack([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(q.size)], axis=-1)


@pytest.fixture(scope="module")
def conservative():
    return AnalyticPlant(params=AnalyticParams(pma_damping=0.0, scara_damping=0.0))


def test_plant_kinematics_match_the_arm(conservative):
    rng = np.random.default_rng(0)
    arm = Arm.paper()
    for _ in range(20):
        q, _ = random_state(rng, arm)
        tip, _ = conservative.tip_jacobian(q)
        c1, s1 = np.cos(q[0]), np.sin(q[0])
        c12, s12 = np.cos(q[0] + q[1]), np.sin(q[0] + q[1])
        flange = 0.25 * np.array([c1, 0, -s1]) + 0.20 * np.array([c12, 0, -s12])
        R = np.array([[c12, s12, 0], [0, 0, -1], [-s12, c12, 0]])  # arm z along world -Y
        np.testing.assert_allclose(tip, flange + R @ arm.forward(q[2:])[:3, 3], atol=1e-14)


def test_tip_jacobian_matches_finite_differences(conservative):
    rng = np.random.default_rng(1)
    q, _ = random_state(rng, Arm.paper())
    _, J = conservative.tip_jacobian(q)
    fd = central_difference(lambda x: conservative.tip_jacobian(x)[0], q)
    np.testing.assert_allclose(J, fd, atol=1e-8)


def test_mass_matrix_symmetric_positive_definite(conservative):
    """Property 1 (Eq. (34))."""
    rng = np.random.default_rng(2)
    for _ in range(200):
        q, _ = random_state(rng, Arm.paper())
        M = conservative.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, atol=1e-15)
        assert np.linalg.eigvalsh(M).min() > 1e-3


def test_the_rigid_body_inertia_is_positive_semidefinite_and_scales_with_mass():
    """Without the added diagonal (the PMAs' axial masses, the rotors' inertia) the mass matrix
    is the rigid bodies' own: positive semidefinite, not zero, and linear in every mass."""
    rng = np.random.default_rng(4)
    p1 = AnalyticParams(pma_axial_mass=1e-9, scara_rotor_inertia=0.0)
    p2 = p1.replace(mass_scale=2.0)
    one, two = AnalyticPlant(params=p1), AnalyticPlant(params=p2)
    for _ in range(20):
        q, _ = random_state(rng, Arm.paper())
        M1, M2 = one.mass_matrix(q), two.mass_matrix(q)
        extra = np.diag([0.0, 0.0] + [1e-9] * 8)
        rigid = M1 - extra
        w = np.linalg.eigvalsh(rigid)
        assert w.min() > -1e-12 * w.max() and w.max() > 0.1
        np.testing.assert_allclose(M2 - 2 * extra, 2 * rigid, rtol=1e-10, atol=1e-14)


def test_mdot_minus_2c_is_skew_and_c_qd_is_the_bias(conservative):
    """Property 2 (Eq. (35)): with Mdot from an independent finite difference along qd."""
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, qd = random_state(rng, Arm.paper(), speed=0.3)
        h = 1e-6
        Mdot = (conservative.mass_matrix(q + h * qd) - conservative.mass_matrix(q - h * qd)) / (2 * h)
        C = conservative.coriolis(q, qd)
        S = Mdot - 2 * C
        assert np.linalg.norm(S + S.T) <= 1e-6 * np.linalg.norm(S)
        b = conservative.bias(q, qd)
        assert np.linalg.norm(C @ qd - b) <= 1e-6 * np.linalg.norm(b)


def test_christoffel_matrix_matches_an_independent_difference_of_M(conservative):
    rng = np.random.default_rng(4)
    q, qd = random_state(rng, Arm.paper(), speed=0.3)
    C = conservative.coriolis(q, qd)
    h = 1e-5  # another step than the plant's
    dM = np.stack([(conservative.mass_matrix(q + h * e) - conservative.mass_matrix(q - h * e))
                   / (2 * h) for e in np.eye(10)], axis=-1)
    ref = np.zeros((10, 10))
    for i in range(10):
        for j in range(10):
            ref[i, j] = sum(0.5 * (dM[i, j, k] + dM[i, k, j] - dM[j, k, i]) * qd[k]
                            for k in range(10))
    assert np.abs(C - ref).max() <= 1e-6 * np.abs(ref).max()


def test_gravity_is_the_gradient_of_the_potential(conservative):
    rng = np.random.default_rng(5)
    for _ in range(10):
        q, _ = random_state(rng, Arm.paper())
        fd = central_difference(conservative.potential, q)
        G = conservative.gravity(q)
        assert np.abs(G - fd).max() <= 1e-6 * np.abs(G).max()


def moved_and_drift(plant, q, qd, T):
    """Integrate the unforced plant for ``T`` s (DOP853, tight tolerances): how far it moved
    and the largest change of its total energy."""
    n = plant.n
    u = np.zeros(n)

    def f(t, y):
        return np.concatenate([y[n:], plant.acceleration(t, y[:n], y[n:], u)])

    sol = solve_ivp(f, (0.0, T), np.concatenate([q, qd]), method="DOP853", rtol=1e-12,
                    atol=1e-14)
    assert sol.success
    E0 = plant.energy(q, qd)
    return (np.abs(sol.y[:n, -1] - q).max(),
            max(abs(plant.energy(y[:n], y[n:]) - E0) for y in sol.y.T))


def test_energy_is_conserved_without_damping_disturbance_and_input(conservative):
    rng = np.random.default_rng(6)
    q, qd = random_state(rng, Arm.paper(), speed=0.05)
    moved, drift = moved_and_drift(conservative, q, qd, 2.0)
    assert moved > 1e-3  # the arm really moved
    assert drift <= 1e-8


def test_gravity_stretches_a_hanging_arm_and_a_pushing_tip_compresses_it():
    arm = Arm.paper()
    q = np.concatenate([[0.0, 0.0], arm.neutral()])
    free = AnalyticPlant(params=AnalyticParams(pma_stiffness=0.0))
    a = free.acceleration(0.0, q, np.zeros(10), np.zeros(10))
    assert np.all(a[2:] > 0)  # world -Y is the arm's +z
    push = AnalyticPlant(params=AnalyticParams(pma_stiffness=0.0, gravity=0.0),
                         tip_force=TipForce(mean=5.0, amplitude=0.0))
    a = push.acceleration(0.0, q, np.zeros(10), np.zeros(10))
    assert np.all(a[2:] < 0)


def _static_stiffness(plant, q, force):
    """``d(G - J^T f)/dq``, ``f = (0, force, 0)`` on the tip."""
    def load(x):
        _, J = plant.tip_jacobian(x)
        return plant.gravity(x) - J.T @ np.array([0.0, force, 0.0])

    return central_difference(load, q)


@pytest.mark.parametrize("n_sections", [1, 2, 3])
def test_elongation_stiffness_is_the_pma_stiffness_whatever_the_load(n_sections):
    """A section's four PMAs lengthening together (the elongation that ``ilbc_practical``'s
    ``k_axial`` learns, ``E`` of :func:`pmarm.control.practical.elongation`) meet the springs
    alone, ``E K E = k E``: gravity and a tip force of fixed direction do work linear in it, in
    any configuration. Bending is softened by a pushing tip until it is negative on two or more
    sections (docs/learning.md)."""
    arm = ArmConfig.uniform(n_sections).build()
    plant = AnalyticPlant(arm=arm, params=AnalyticParams(pma_stiffness=450.0))
    straight = np.concatenate([[0.0, 0.0], arm.neutral()])
    bent = random_state(np.random.default_rng(n_sections), arm)[0]
    for q in (straight, bent):
        for force in (0.0, 9.0):
            K = _static_stiffness(plant, q, force)
            for i in range(n_sections):
                v = np.zeros(q.size)
                v[2 + 4 * i:6 + 4 * i] = 1.0
                np.testing.assert_allclose(elongation(K @ v), 450.0 * v, atol=1e-4)
                if q is straight:  # and there it is an eigenvector
                    np.testing.assert_allclose(K @ v, 450.0 * v, atol=1e-4)
    bend = np.linalg.eigvalsh(_static_stiffness(plant, straight, 9.0)[2:, 2:])
    assert (bend.min() < 0) == (n_sections >= 2)


def test_disturbance_of_table_2_enters_with_a_minus_sign():
    d = Disturbance()
    t = np.array([0.0, 1.0, 3.0])
    np.testing.assert_allclose(d(t, 10)[:, 4], 0.1 * (t + np.sin(0.1 * t)) + 2)
    arm = Arm.paper()
    q = np.concatenate([[0.0, 0.0], arm.neutral()])
    base = AnalyticPlant(params=AnalyticParams(gravity=0.0, pma_stiffness=0.0))
    dist = AnalyticPlant(params=AnalyticParams(gravity=0.0, pma_stiffness=0.0), disturbance=d)
    M = base.mass_matrix(q)
    diff = dist.acceleration(1.0, q, np.zeros(10), np.zeros(10)) - base.acceleration(
        1.0, q, np.zeros(10), np.zeros(10))
    np.testing.assert_allclose(M @ diff, -d(1.0, 10), rtol=1e-10)


def test_step_checks_its_inputs_and_holds_the_protocol():
    plant = AnalyticPlant(physics_dt=1e-4)
    q0 = np.concatenate([[0.0, 0.0], Arm.paper().neutral()])
    plant.reset(q0, np.zeros(10))
    plant.step(np.zeros(10), 3e-4)
    q, qd = plant.state()
    assert q.shape == (10,) and qd.shape == (10,) and plant.time == pytest.approx(3e-4)
    with pytest.raises(ValueError, match="integer multiple of the physics step"):
        plant.step(np.zeros(10), 1.5e-4)
    with pytest.raises(ValueError, match=r"u must have shape \(\.\.\., 10\)"):
        plant.step(np.zeros(9), 1e-4)
    with pytest.raises(ValueError, match="u must be finite"):
        plant.step(np.full(10, np.nan), 1e-4)
    with pytest.raises(ValueError, match="dt must be a finite number > 0"):
        plant.step(np.zeros(10), -1.0)


def test_a_fixed_base_is_the_scara_arm_with_its_joints_locked():
    """On a fixed base the channels are the PMAs alone and the arm hangs from the world origin:
    at zero joint angles its mass matrix and gravity are the PMA block of the SCARA plant's
    (translation does not change them), and its tip is the SCARA tip moved back by the links."""
    rng = np.random.default_rng(11)
    scara = AnalyticPlant(params=AnalyticParams(pma_damping=0.0, scara_damping=0.0))
    fixed = AnalyticPlant(params=AnalyticParams(pma_damping=0.0, scara_damping=0.0),
                          base="fixed")
    assert fixed.n == 8 and fixed.n_base == 0 and scara.n_base == 2
    lengths, _ = Arm.paper().project(rng.uniform(0.19, 0.24, 8))
    q = np.concatenate([[0.0, 0.0], lengths])
    np.testing.assert_allclose(fixed.mass_matrix(lengths), scara.mass_matrix(q)[2:, 2:],
                               rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(fixed.gravity(lengths), scara.gravity(q)[2:], rtol=1e-12,
                               atol=1e-12)
    tip_f, J_f = fixed.tip_jacobian(lengths)
    tip_s, J_s = scara.tip_jacobian(q)
    np.testing.assert_allclose(tip_f + [sum(AnalyticParams().scara_link_lengths), 0, 0], tip_s,
                               atol=1e-12)
    np.testing.assert_allclose(J_f, J_s[:, 2:], atol=1e-12)
    with pytest.raises(ValueError, match="base must be one of 'scara', 'fixed', got 'wall'"):
        AnalyticPlant(base="wall")


def test_energy_is_conserved_on_a_fixed_base():
    plant = AnalyticPlant(arm=ArmConfig.uniform(3).build(),
                          params=AnalyticParams(pma_damping=0.0), base="fixed")
    rng = np.random.default_rng(12)
    q, _ = plant.arm.project(rng.uniform(0.19, 0.24, 12))
    moved, drift = moved_and_drift(plant, q, rng.normal(0.0, 0.05, 12), 1.0)
    assert moved > 1e-3
    assert drift <= 1e-8


def test_each_section_springs_about_its_own_rest_length():
    from pmarm.kinematics import Section

    arm = Arm((Section(0.035, 0.165, 0.265, l_rest=0.2), Section(0.03, 0.12, 0.2)), (0.05,))
    plant = AnalyticPlant(arm, AnalyticParams(gravity=0.0, pma_stiffness=400.0), base="fixed")
    lengths = np.array([0.2] * 4 + [0.14] * 4)  # both at rest: 0.2 m, and 0.12 + 0.25 * 0.08
    np.testing.assert_allclose(plant.gravity(lengths), 0.0, atol=1e-12)
    G = plant.gravity(lengths + 0.01)
    np.testing.assert_allclose(G, 400.0 * 0.01, rtol=1e-9)


@pytest.mark.parametrize("base", ["scara", "fixed"])
def test_dynamics_is_the_equation_the_acceleration_solves(base):
    """``dynamics(q, qd)`` (``M``, ``C qd``, ``G``: the terms computed torque cancels) against
    the simulation's acceleration, a separate kernel (``accel_into``) that solves
    ``M qdd = u - C qd - G - D qd`` without a disturbance: the residual at round-off, for random
    states and inputs; a sign flipped or a term left out of either is off by orders."""
    from pmarm.plants.analytic import AnalyticParams

    params = AnalyticParams()
    plant = AnalyticPlant(params=params, disturbance=None, base=base)
    nb = 2 if base == "scara" else 0
    damping = np.r_[np.full(nb, params.scara_damping), np.full(8, params.pma_damping)]
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, qd = random_state(rng, Arm.paper())
        if base == "fixed":
            q, qd = q[2:], qd[2:]
        u = rng.normal(0.0, 5.0, q.shape[0])
        M, h, G = plant.dynamics(q, qd)
        assert M.shape == (q.shape[0],) * 2 and h.shape == G.shape == q.shape
        qdd = plant.acceleration(0.0, q, qd, u)
        rhs = u - h - G - damping * qd
        np.testing.assert_allclose(M @ qdd, rhs, rtol=0, atol=1e-11 * np.abs(rhs).max())
        for got, want in ((M, plant.mass_matrix(q)), (h, plant.bias(q, qd)),
                          (G, plant.gravity(q))):
            assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
