"""Single-section PCC kinematics: exact identities, the errata, property tests."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pmarm.kinematics import pcc

D = 0.035


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _ry(a):  # ERRATA K5: rotation about y
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def _ry_as_printed(a):  # Eq. (16) as printed: a rotation about z
    return _rz(a)


def _px(r):
    T = np.eye(4)
    T[0, 3] = r
    return T


def _sample_arcs(rng, n):
    """Arc coordinates covering the workspace and the special sets named in the acceptance."""
    k = n // 5
    theta = np.concatenate([
        rng.uniform(0, 1.5, n - 4 * k),  # general
        np.zeros(k),  # exactly straight
        rng.uniform(0, 1e-8, k),  # nearly straight
        rng.uniform(0, 1.5, k),  # l1 = l3 plane (phi = +-90 deg)
        rng.uniform(0, 1.5, k),  # l2 = l4 plane (phi = 0, 180 deg)
    ])
    phi = rng.uniform(-np.pi, np.pi, n)
    phi[n - 2 * k: n - k] = rng.choice([-np.pi / 2, np.pi / 2], k)
    phi[n - k:] = rng.choice([0.0, np.pi], k)
    L = rng.uniform(0.17, 0.26, n)
    q = pcc.arc_from_parameters(theta, phi, L)
    # make the special planes exact in the lengths
    q[n - 2 * k: n - k, 0] = 0.0
    q[n - k:, 1] = 0.0
    return q


def test_round_trip_lengths_to_pose_to_lengths_10000_samples():
    rng = np.random.default_rng(1)
    q = _sample_arcs(rng, 10_000)
    lengths = pcc.lengths_from_arc(q, D)
    p = pcc.section_transform(pcc.arc_from_lengths(lengths, D))[:, :3, 3]
    back = pcc.lengths_from_arc(pcc.arc_from_position(p), D)
    assert np.abs(back - lengths).max() <= 1e-12


def test_round_trip_position_to_lengths_to_position_10000_samples():
    rng = np.random.default_rng(2)
    x = pcc.section_transform(_sample_arcs(rng, 10_000))[:, :3, 3]
    lengths = pcc.lengths_from_arc(pcc.arc_from_position(x), D)
    again = pcc.section_transform(pcc.arc_from_lengths(lengths, D))[:, :3, 3]
    assert np.abs(again - x).max() <= 1e-12


@settings(max_examples=300, deadline=None)
@given(
    theta=st.floats(0.0, 2.5),
    phi=st.floats(-np.pi, np.pi),
    L=st.floats(0.05, 0.5),
    d=st.floats(0.005, 0.1),
)
def test_property_round_trip_over_workspace(theta, phi, L, d):
    q = pcc.arc_from_parameters(theta, phi, L)
    lengths = pcc.lengths_from_arc(q, d)
    np.testing.assert_allclose(pcc.arc_from_lengths(lengths, d), q, rtol=0, atol=1e-12)
    p = pcc.section_transform(q)[:3, 3]
    np.testing.assert_allclose(pcc.arc_from_position(p), q, rtol=0, atol=1e-11)
    _, res = pcc.project_lengths(lengths)
    assert abs(res) < 1e-14


def test_transform_matches_corrected_eq14_composition():
    rng = np.random.default_rng(3)
    for _ in range(200):
        theta, phi, L = rng.uniform(1e-3, 2.0), rng.uniform(-np.pi, np.pi), rng.uniform(0.1, 0.3)
        r = L / theta
        ref = _rz(phi) @ _px(r) @ _ry(theta) @ _px(-r) @ _rz(-phi)
        T = pcc.section_transform(pcc.arc_from_parameters(theta, phi, L))
        np.testing.assert_allclose(T, ref, atol=1e-13)


def test_printed_eq16_keeps_the_tip_in_the_base_plane():
    """ERRATA K5: with T_ry printed as a rotation about z, z of the tip is always 0."""
    rng = np.random.default_rng(4)
    zs = []
    for _ in range(50):
        theta, phi, L = rng.uniform(0.1, 2.0), rng.uniform(-np.pi, np.pi), 0.2
        r = L / theta
        T = _rz(phi) @ _px(r) @ _ry_as_printed(theta) @ _px(-r) @ _rz(-phi)
        zs.append(T[2, 3])
    assert np.abs(zs).max() == 0.0
    ours = pcc.section_transform(pcc.arc_from_parameters(1.0, 0.3, 0.2))
    assert ours[2, 3] > 0.1


def test_transform_is_se3_and_smooth_at_straight():
    q = np.array([[0.0, 0.0, 0.2], [1e-9, -2e-9, 0.2], [1e-4, 0, 0.2]])
    T = pcc.section_transform(q)
    R = T[:, :3, :3]
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-15)
    np.testing.assert_allclose(T[0, :3, 3], [0, 0, 0.2], atol=0)
    # x displacement of a tiny bend is L * theta / 2 to first order
    np.testing.assert_allclose(T[2, 0, 3], 0.2 * 1e-4 / 2, rtol=1e-8)


def test_slices_lie_on_the_arc():
    q = pcc.arc_from_parameters(1.2, 0.7, 0.25)
    kappa = np.linspace(0, 1, 21)
    T = pcc.section_transform(np.broadcast_to(q, (21, 3)), kappa)
    np.testing.assert_allclose(T[0], np.eye(4), atol=1e-15)
    np.testing.assert_allclose(T[-1], pcc.section_transform(q), atol=1e-15)
    r = 0.25 / 1.2
    centre = r * np.array([np.cos(0.7), np.sin(0.7), 0.0])
    np.testing.assert_allclose(np.linalg.norm(T[:, :3, 3] - centre, axis=1), r, rtol=1e-12)
    with pytest.raises(ValueError, match="kappa"):
        pcc.section_transform(q, 1.5)


def test_section_jacobian_matches_finite_differences():
    rng = np.random.default_rng(5)
    q = np.concatenate([_sample_arcs(rng, 200), [[0.0, 0.0, 0.2]]])
    J = pcc.section_jacobian(q)
    h = 1e-6
    T = pcc.section_transform(q)
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = h
        Tp, Tm = pcc.section_transform(q + dq), pcc.section_transform(q - dq)
        dp = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
        Om = (Tp[:, :3, :3] - Tm[:, :3, :3]) / (2 * h) @ np.swapaxes(T[:, :3, :3], 1, 2)
        w = np.stack([Om[:, 2, 1], Om[:, 0, 2], Om[:, 1, 0]], -1)
        np.testing.assert_allclose(J[:, :3, k], dp, atol=1e-8)
        np.testing.assert_allclose(J[:, 3:, k], w, atol=1e-8)


def test_printed_eq13_fails_on_the_l1_equals_l3_plane_where_the_correction_is_exact():
    """ERRATA K4: Eq. (13) is 0/0 on the plane l1 = l3 and explodes with length noise."""
    rng = np.random.default_rng(6)
    theta = rng.uniform(0.05, 1.0, 2000)
    q = pcc.arc_from_parameters(theta, np.pi / 2, 0.215)
    q[:, 0] = 0.0  # bending plane exactly through PMAs 2 and 4: l1 = l3
    lengths = pcc.lengths_from_arc(q, D)
    assert np.all(lengths[:, 0] == lengths[:, 2])
    exact = pcc.arc_parameters(pcc.arc_from_lengths(lengths, D))["theta"]
    np.testing.assert_allclose(exact, theta, atol=1e-14)
    assert not np.any(np.isfinite(pcc.printed_eq13_theta(lengths, D)))  # 0/0 or x/0
    noisy = lengths + rng.normal(0, 1e-5, lengths.shape)
    ours = pcc.arc_parameters(pcc.arc_from_lengths(noisy, D))["theta"]
    printed = pcc.printed_eq13_theta(noisy, D)
    assert np.abs(ours - theta).max() < 1e-5 / D * 3  # noise-limited
    assert np.abs(printed - theta).max() > 10.0  # the printed formula blows up


def test_printed_eq8_arctan_loses_half_the_bending_planes():
    """ERRATA K2: arctan folds phi into (-pi/2, pi/2]; atan2 does not."""
    rng = np.random.default_rng(7)
    phi = rng.uniform(-np.pi, np.pi, 4000)
    q = pcc.arc_from_parameters(0.5, phi, 0.2)
    lengths = pcc.lengths_from_arc(q, D)
    ours = pcc.arc_parameters(pcc.arc_from_lengths(lengths, D))["phi"]
    np.testing.assert_allclose(ours, phi, atol=1e-12)
    # the printed formula is not even consistent with the printed numbering up to a constant
    # rotation: its error spreads over a range of width pi
    printed = pcc.printed_eq8_phi(lengths)
    wrapped = np.angle(np.exp(1j * (printed - phi)))
    assert np.ptp(np.round(wrapped / (np.pi / 2))) >= 2


def test_projection_onto_the_manifold():
    rng = np.random.default_rng(8)
    lengths = rng.uniform(0.17, 0.26, (100, 4))
    proj, res = pcc.project_lengths(lengths)
    np.testing.assert_allclose(proj[:, 0] + proj[:, 2], proj[:, 1] + proj[:, 3], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(lengths - proj, axis=1), np.abs(res), atol=1e-15)
    np.testing.assert_allclose(pcc.arc_from_lengths(proj, D), pcc.arc_from_lengths(lengths, D),
                               atol=1e-15)


def test_arc_parameters_are_the_papers():
    q = pcc.arc_from_parameters(0.8, -2.0, 0.2)
    a = pcc.arc_parameters(q)
    assert a["theta"] == pytest.approx(0.8)
    assert a["phi"] == pytest.approx(-2.0)
    assert a["curvature"] == pytest.approx(4.0)
    assert a["radius"] == pytest.approx(0.25)
    assert pcc.arc_parameters([0.0, 0.0, 0.2])["radius"] == np.inf


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: pcc.arc_from_lengths([0.2, np.nan, 0.2, 0.2], D), "lengths must be finite"),
        (lambda: pcc.arc_from_lengths([0.2, 0.2, 0.2], D), r"lengths must have shape \(\.\.\., 4\)"),
        (lambda: pcc.arc_from_lengths([0.2] * 4, 0.0), "d must be a finite number > 0, got 0.0"),
        (lambda: pcc.arc_from_lengths([0.2] * 4, -1), "d must be a finite number > 0, got -1"),
        (lambda: pcc.arc_from_lengths(["a"] * 4, D), "lengths must be a numeric array"),
        (lambda: pcc.arc_from_position([0.0, 0.0, 0.0]), r"\|p\| > 0"),
        (lambda: pcc.lengths_from_arc([0.0, np.inf, 0.2], D), "q must be finite"),
    ],
)
def test_bad_input_names_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_scalar_section_bias_matches_differences_of_the_numpy_jacobian():
    """The closed-form ``dJ[v] v`` of the compiled kernels (straight, tiny and large bends)."""
    from pmarm.kinematics._scalar import _section_bias

    rng = np.random.default_rng(5)
    for scale in (0.0, 1e-9, 1e-3, 0.09, 0.11, 0.5, 2.0):
        for _ in range(50):
            q = np.array([*rng.normal(0.0, scale, 2), rng.uniform(0.15, 0.3)])
            v = rng.normal(0.0, 1.0, 3)
            out = np.zeros(6)
            _section_bias(q[0], q[1], q[2], v, out)
            h = 1e-5
            d1 = (pcc.section_jacobian(q + h * v) - pcc.section_jacobian(q - h * v)) / (2 * h)
            d2 = (pcc.section_jacobian(q + 2 * h * v) - pcc.section_jacobian(q - 2 * h * v)) / (4 * h)
            ref = ((4 * d1 - d2) / 3) @ v
            assert np.abs(out - ref).max() <= 1e-8 * max(np.abs(ref).max(), 1.0)
