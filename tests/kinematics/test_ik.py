"""Numerical full-arm IK: exactness, limits, the stated redundancy criterion (ERRATA K10)."""

import numpy as np
import pytest

from pmarm import Arm, Section, UnreachableError

from .test_arm import random_lengths


@pytest.fixture(scope="module")
def arm():
    return Arm.paper()


def test_position_ik_500_random_reachable_targets(arm):
    lengths = random_lengths(arm, np.random.default_rng(10), 500)
    target = arm.forward(lengths)[:, :3, 3]
    sol = arm.inverse(target)
    err = np.linalg.norm(arm.forward(sol)[:, :3, 3] - target, axis=-1)
    assert err.max() <= 1e-10
    assert np.all(sol >= arm.l_min) and np.all(sol <= arm.l_max)


def test_position_ik_targets_that_need_the_limits(arm):
    """Targets near the workspace boundary: some PMAs end exactly on a limit."""
    rng = np.random.default_rng(11)
    lengths = random_lengths(arm, rng, 300)
    q = arm.arc(lengths)
    q[..., :2] *= 1.6  # bend more, then clip lengths into the limits and re-project
    bent = np.clip(arm.lengths_from_arc(q), arm.l_min, arm.l_max)
    bent = arm.lengths_from_arc(arm.arc(bent))
    ok = np.all((bent >= arm.l_min) & (bent <= arm.l_max), axis=1)
    target = arm.forward(bent[ok])[:, :3, 3]
    sol = arm.inverse(target)
    err = np.linalg.norm(arm.forward(sol)[:, :3, 3] - target, axis=-1)
    assert err.max() <= 1e-10
    assert np.all(sol >= arm.l_min) and np.all(sol <= arm.l_max)


def _kkt_residual(arm, sol, ref, target):
    """Distance of the objective gradient from the span of the active constraint gradients."""
    E = arm.lengths_matrix()
    q = arm.arc(sol).reshape(-1, 3 * arm.n_sections)
    grad = (sol - ref) @ E
    out = []
    for k in range(len(sol)):
        J = arm.jacobian_arc(q[k].reshape(-1, 3))[:3]
        active = (np.abs(sol[k] - arm.l_min) < 1e-12) | (np.abs(sol[k] - arm.l_max) < 1e-12)
        K = np.concatenate([J, E[active]])
        coef, *_ = np.linalg.lstsq(K.T, grad[k], rcond=None)
        out.append(np.linalg.norm(K.T @ coef - grad[k]) / max(np.linalg.norm(grad[k]), 1e-30))
    return np.array(out)


def test_solution_is_stationary_for_least_length_change(arm):
    lengths = random_lengths(arm, np.random.default_rng(12), 100, straight_fraction=0)
    target = arm.forward(lengths)[:, :3, 3]
    sol = arm.inverse(target)
    assert _kkt_residual(arm, sol, arm.neutral(), target).max() < 1e-6
    # and no other exact solution nearby changes the lengths less: the true lengths are a
    # solution too, so the returned one is at least as close to the reference
    assert np.all(np.linalg.norm(sol - arm.neutral(), axis=1)
                  <= np.linalg.norm(lengths - arm.neutral(), axis=1) + 1e-12)


def test_initial_that_already_solves_is_returned(arm):
    lengths = random_lengths(arm, np.random.default_rng(13), 50)
    target = arm.forward(lengths)[:, :3, 3]
    sol = arm.inverse(target, initial=lengths)
    assert np.abs(sol - lengths).max() < 1e-9


def test_pose_ik_reachable_poses(arm):
    lengths = random_lengths(arm, np.random.default_rng(14), 100)
    target = arm.forward(lengths)
    sol = arm.inverse(target)
    T = arm.forward(sol)
    assert np.abs(T[:, :3, 3] - target[:, :3, 3]).max() <= 1e-10
    assert np.abs(T[:, :3, :3] - target[:, :3, :3]).max() <= 1e-10


def test_three_section_arm():
    arm = Arm([Section(0.03, 0.1, 0.3)] * 3, [0.04, 0.04])
    lengths = random_lengths(arm, np.random.default_rng(15), 100)
    target = arm.forward(lengths)[:, :3, 3]
    sol = arm.inverse(target)
    assert np.linalg.norm(arm.forward(sol)[:, :3, 3] - target, axis=-1).max() <= 1e-10


def test_unreachable_target_reports_distance(arm):
    reach = 2 * 0.265 + 0.05
    with pytest.raises(UnreachableError) as info:
        arm.inverse([0.0, 0.0, 1.0])
    assert info.value.distance == pytest.approx(1.0 - reach, abs=1e-6)
    assert "unreachable" in str(info.value) and "m away" in str(info.value)
    # a pose whose orientation is impossible (twist about the axis without bending)
    twist = np.eye(4)
    twist[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    twist[2, 3] = 0.48
    with pytest.raises(UnreachableError):
        arm.inverse(twist)


def test_batch_keeps_leading_shape(arm):
    lengths = random_lengths(arm, np.random.default_rng(16), 6).reshape(2, 3, 8)
    sol = arm.inverse(arm.forward(lengths)[..., :3, 3])
    assert sol.shape == (2, 3, 8)


def test_bad_initial(arm):
    with pytest.raises(ValueError, match=r"initial\[\.\.\., 0\].*must lie in"):
        arm.inverse([0.0, 0.0, 0.45], initial=[0.5] * 8)
