"""Whole-arm kinematics: composition, Jacobian, batching, closed-form chain IK, bad input."""

import numpy as np
import pytest

from pmarm import Arm, Section
from pmarm.kinematics import pcc


def random_lengths(arm, rng, n, straight_fraction=0.1):
    """Random on-manifold lengths inside the limits (rejection sampling in arc coordinates)."""
    out = []
    while sum(len(o) for o in out) < n:
        theta = rng.uniform(0, 0.6, (4 * n, arm.n_sections))
        theta[: int(straight_fraction * 4 * n)] = 0.0
        phi = rng.uniform(-np.pi, np.pi, theta.shape)
        L = rng.uniform(0.18, 0.25, theta.shape)
        q = pcc.arc_from_parameters(theta, phi, L)
        lengths = arm.lengths_from_arc(q)
        ok = np.all((lengths >= arm.l_min) & (lengths <= arm.l_max), axis=1)
        out.append(lengths[ok])
    return np.concatenate(out)[:n]


def test_paper_arm_geometry():
    arm = Arm.paper()
    assert arm.n_sections == 2 and arm.n_pma == 8
    assert arm.sections[0].l_min == 0.165 and arm.sections[0].l_max == 0.265
    assert arm.connectors == (0.05,)
    T = arm.forward(arm.neutral())
    np.testing.assert_allclose(T[:3, 3], [0, 0, 2 * 0.215 + 0.05], atol=1e-15)


def test_composition_is_T1_Tm_T2_errata_k6():
    arm = Arm.paper()
    rng = np.random.default_rng(0)
    lengths = random_lengths(arm, rng, 50)
    q = arm.arc(lengths)
    Tm = np.eye(4)
    Tm[2, 3] = arm.connectors[0]
    T1, T2 = pcc.section_transform(q[:, 0]), pcc.section_transform(q[:, 1])
    np.testing.assert_allclose(arm.forward(lengths), T1 @ Tm @ T2, atol=1e-15)
    # The printed translation P1 + Pm + R1 (P1 + Pm) is not the composition.
    P1, Pm, P2, R1 = T1[:, :3, 3], Tm[:3, 3], T2[:, :3, 3], T1[:, :3, :3]
    printed = P1 + Pm + (R1 @ (P1 + Pm)[..., None])[..., 0]
    assert np.abs(printed - arm.forward(lengths)[:, :3, 3]).max() > 0.05
    np.testing.assert_allclose(P1 + (R1 @ (Pm + P2)[..., None])[..., 0],
                               arm.forward(lengths)[:, :3, 3], atol=1e-15)


def test_frames_backbone_and_batch_shapes():
    arm = Arm.paper()
    rng = np.random.default_rng(1)
    lengths = random_lengths(arm, rng, 6).reshape(2, 3, 8)
    F = arm.frames(lengths)
    assert F.shape == (2, 3, 2, 4, 4)
    np.testing.assert_allclose(F[..., -1, :, :], arm.forward(lengths))
    B = arm.backbone(lengths, np.linspace(0, 1, 5))
    assert B.shape == (2, 3, 2, 5, 4, 4)
    np.testing.assert_allclose(B[..., :, -1, :, :], F, atol=1e-15)
    np.testing.assert_allclose(B[..., 0, 0, :, :], np.broadcast_to(np.eye(4), (2, 3, 4, 4)))
    # the second section starts one connector above the first top plate
    base2 = B[..., 1, 0, :3, 3]
    np.testing.assert_allclose(base2, F[..., 0, :3, 3] + 0.05 * F[..., 0, :3, 2], atol=1e-15)


def _fd_jacobian(arm, lengths, h=1e-6):
    T = arm.forward(lengths)
    J = np.zeros(lengths.shape[:-1] + (6, arm.n_pma))
    for k in range(arm.n_pma):
        dl = np.zeros(arm.n_pma)
        dl[k] = h
        Tp, Tm = arm.forward(lengths + dl), arm.forward(lengths - dl)
        J[..., :3, k] = (Tp[..., :3, 3] - Tm[..., :3, 3]) / (2 * h)
        Om = (Tp[..., :3, :3] - Tm[..., :3, :3]) / (2 * h) @ np.swapaxes(T[..., :3, :3], -1, -2)
        J[..., 3:, k] = np.stack([Om[..., 2, 1], Om[..., 0, 2], Om[..., 1, 0]], -1)
    return J


@pytest.mark.parametrize("n_sections", [1, 2, 3])
def test_jacobian_matches_central_differences_1000_configurations(n_sections):
    s = Section(d=0.035, l_min=0.165, l_max=0.265)
    arm = Arm([s] * n_sections, [0.05] * (n_sections - 1))
    rng = np.random.default_rng(2)
    lengths = random_lengths(arm, rng, 1000, straight_fraction=0.1)
    lengths[:5] = arm.neutral()  # exactly straight
    J = arm.jacobian(lengths)
    Jfd = _fd_jacobian(arm, lengths)
    rel = np.linalg.norm(J - Jfd, axis=(-1, -2)) / np.linalg.norm(J, axis=(-1, -2))
    assert rel.max() <= 1e-6


def test_off_manifold_direction_is_in_the_null_space():
    arm = Arm.paper()
    lengths = random_lengths(arm, np.random.default_rng(3), 20)
    J = arm.jacobian(lengths)
    n = np.array([1, -1, 1, -1, 0, 0, 0, 0.0])
    np.testing.assert_allclose(J @ n, 0, atol=1e-15)
    np.testing.assert_allclose(arm.forward(lengths + 1e-3 * n), arm.forward(lengths), atol=1e-15)
    _, res = arm.project(lengths + 1e-3 * n)
    np.testing.assert_allclose(res[:, 0], 1e-3 * np.linalg.norm(n), rtol=1e-9)  # distance


def test_pose_jacobian_has_rank_five_errata_k10():
    arm = Arm.paper()
    lengths = random_lengths(arm, np.random.default_rng(4), 200, straight_fraction=0)
    s = np.linalg.svd(arm.jacobian(lengths), compute_uv=False)
    assert np.all(s[:, 4] > 1e-3) and np.all(s[:, 5] < 1e-12 * s[:, 0])


def test_closed_form_chain_ik_from_frames_is_exact():
    arm = Arm([Section(0.03, 0.1, 0.3), Section(0.025, 0.12, 0.25), Section(0.02, 0.1, 0.2)],
              [0.04, 0.02])
    lengths = random_lengths(arm, np.random.default_rng(5), 500)
    back = arm.inverse_from_frames(arm.frames(lengths))
    assert np.abs(back - lengths).max() <= 1e-12


def test_single_section_inverse_is_closed_form_and_exact():
    arm = Arm([Section(0.035, 0.165, 0.265)])
    lengths = random_lengths(arm, np.random.default_rng(6), 1000)
    back = arm.inverse(arm.forward(lengths)[:, :3, 3])
    assert np.abs(back - lengths).max() <= 1e-12


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda a: a.forward([0.2] * 7), r"lengths must have shape \(\.\.\., 8\)"),
        (lambda a: a.forward([0.2] * 7 + [np.nan]), "lengths must be finite, got nan at index 7"),
        (lambda a: a.forward([0.2] * 7 + [np.inf]), "lengths must be finite, got inf"),
        (lambda a: a.forward([0.2] * 7 + [0.3], check_limits=True),
         r"lengths\[\.\.\., 7\] \(PMA 4 of section 2\) must lie in \[0.165, 0.265\] m.*got 0.3"),
        (lambda a: a.jacobian(np.zeros((3, 5))), r"shape \(\.\.\., 8\).*got shape \(3, 5\)"),
        (lambda a: a.inverse(np.eye(4) * 2), "target must be a rigid transform in SE"),
        (lambda a: a.inverse([0.0, 0.0]), r"target must be a tip position of shape \(\.\.\., 3\)"),
        (lambda a: a.inverse([0.0, 0.0, 2.0]), r"unreachable.*1\.42 m away"),
        (lambda a: a.inverse_from_frames(np.eye(4)), r"frames must have shape \(\.\.\., 2, 4, 4\)"),
    ],
)
def test_bad_input_is_a_value_error_naming_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call(Arm.paper())


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda a: a.forward([-0.1] * 8),
         r"lengths\[\.\.\., 0\] \(PMA 1 of section 1\) must be > 0 m.*got -0.1"),
        (lambda a: a.forward([0.2] * 5 + [0.0, 0.2, 0.2]),
         r"lengths\[\.\.\., 5\] \(PMA 2 of section 2\) must be > 0 m.*got 0.0"),
        (lambda a: a.frames([[0.2] * 8, [0.2] * 7 + [-1e-3]]), r"lengths\[\.\.\., 7\].*entry \(1,\)"),
        (lambda a: a.jacobian([-0.2] * 8), r"lengths\[\.\.\., 0\] .*must be > 0 m"),
        (lambda a: a.backbone([-0.2] * 8), r"must be > 0 m"),
        (lambda a: a.project([-0.2] * 8), r"must be > 0 m"),
        (lambda a: a.inverse([0.0, 0.0, 0.45], initial=[0.2] * 7 + [-0.2]),
         r"initial\[\.\.\., 7\] \(PMA 4 of section 2\) must be > 0 m"),
        (lambda a: a.inverse_section([0.01, 0.0, 0.001], 1),
         r"position of section 2 needs its PMA 1 at -0.08812 m; a PMA length must be > 0 m"),
    ],
)
def test_non_positive_lengths_are_refused_with_or_without_limits(call, match):
    """A PMA of length <= 0 is never meaningful: FK and IK refuse it even without check_limits."""
    with pytest.raises(ValueError, match=match):
        call(Arm.paper())
    from pmarm.kinematics import forward_batch

    with pytest.raises(ValueError, match=r"lengths\[\.\.\., 2\].*must be > 0 m.*got -0.3"):
        forward_batch(Arm.paper(), [0.2, 0.2, -0.3] + [0.2] * 5)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Section(d=0.0, l_min=0.1, l_max=0.2), r"Section.d must be a finite number > 0, got 0.0"),
        (lambda: Section(d=-0.01, l_min=0.1, l_max=0.2), "Section.d must be a finite number > 0"),
        (lambda: Section(d=0.03, l_min=0.2, l_max=0.1), "l_max must be greater than l_min"),
        (lambda: Section(d=float("nan"), l_min=0.1, l_max=0.2), "Section.d"),
        (lambda: Arm([], []), "non-empty sequence of Section"),
        (lambda: Arm([Section(0.03, 0.1, 0.2)] * 2, []), "connectors must have 1 entries"),
        (lambda: Arm([Section(0.03, 0.1, 0.2)] * 2, [-0.1]), r"connectors\[0\] must be"),
    ],
)
def test_bad_geometry(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_compiled_batched_fk_matches_numpy():
    from pmarm.kinematics import forward_batch

    rng = np.random.default_rng(11)
    for arm in (Arm.paper(), Arm(sections=Arm.paper().sections[:1] * 3, connectors=(0.05, 0.02))):
        lengths = rng.uniform(0.17, 0.26, (500, arm.n_pma))
        lengths[:5] = 0.2  # straight sections
        np.testing.assert_allclose(forward_batch(arm, lengths), arm.forward(lengths), atol=1e-13)
        assert forward_batch(arm, lengths[0]).shape == (4, 4)
        with pytest.raises(ValueError, match="lengths"):
            forward_batch(arm, lengths[:, :3])


def test_compiled_tip_jacobian_matches_numpy():
    """The inverse kinematics' compiled chain (``_compiled.tip_jacobian``): the tip pose of
    :meth:`Arm.forward` and the Jacobian of :meth:`Arm.jacobian_arc`, straight and bent, one to
    three sections with unequal connectors."""
    from pmarm.kinematics._compiled import tip_jacobian

    rng = np.random.default_rng(12)
    one = Arm(sections=Arm.paper().sections[:1], connectors=())
    three = Arm(sections=Arm.paper().sections[:1] * 3, connectors=(0.05, 0.02))
    for arm in (one, Arm.paper(), three):
        n = arm.n_sections
        conn = np.asarray(list(arm.connectors) + [0.0])
        for k in range(20):
            lengths = np.full(arm.n_pma, 0.2) if k == 0 else rng.uniform(0.17, 0.26, arm.n_pma)
            q = arm.arc(lengths)
            T, J = np.empty((4, 4)), np.empty((6, 3 * n))
            tip_jacobian(np.ascontiguousarray(q.reshape(-1)), conn, T, J)
            np.testing.assert_allclose(T, arm.forward(lengths), atol=1e-14)
            np.testing.assert_allclose(J, arm.jacobian_arc(q), atol=1e-13)
