"""pmarm/Reach-v0: Gymnasium's checker, the target (reachable, inside the ranges, drawn from
the seed), the observation's tip, the reward's distance, the episode's ends, the vector env
bit for bit, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import pmarm.envs  # noqa: E402,F401
from pmarm import Scenario  # noqa: E402
from pmarm.envs import ReachEnv, ReachVectorEnv  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def short(sc: Scenario, T: float = 0.05) -> Scenario:
    return sc.replace(T=T, rho=T / 2)


@pytest.mark.parametrize("scenario", ["paper", EXAMPLES / "pneumatic.toml",
                                      EXAMPLES / "arms" / "three_sections_fixed.toml"])
def test_the_checker_passes(scenario):
    from gymnasium.utils.env_checker import check_env

    env = ReachEnv(scenario)
    assert env.observation_space.shape == (2 * env.n + 6,)
    check_env(env, skip_render_check=True)


def test_render_draws_the_arm_and_the_target_s_configuration():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("pmarm/Reach-v0", render_mode="rgb_array").unwrapped
    check_env(env)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (480, 480, 3) and img.dtype == np.uint8
    assert ReachEnv().render() is None


def test_the_target_is_the_tip_of_a_configuration_inside_the_ranges():
    """Per seed and episode: a configuration with each section one arc, its lengths in the
    middle half of their ranges, the base within +-0.25 rad; the target is its tip (the arm's
    forward kinematics on a fixed base)."""
    for file in ("three_sections_fixed.toml", "one_section_scara.toml"):
        env = ReachEnv(EXAMPLES / "arms" / file)
        arm = env.kinematics
        seen = []
        for seed in (0, 1, None, None):
            _, info = env.reset(seed=seed)
            q = info["target_q"]
            lengths = q[env.nb:]
            span = env.l_max - env.l_min
            assert np.all(lengths >= env.l_min + 0.25 * span - 1e-12)
            assert np.all(lengths <= env.l_max - 0.25 * span + 1e-12)
            np.testing.assert_allclose(arm.lengths_from_arc(arm.arc(lengths)), lengths,
                                       atol=1e-15)
            assert np.all(np.abs(q[:env.nb]) <= 0.25)
            np.testing.assert_array_equal(info["target"], env.tip(q))
            x, y, z = arm.forward(lengths)[:3, 3]  # the arm's own forward kinematics
            if env.nb == 0:  # no base: in the plant's world frame, the arm hanging along -Y
                np.testing.assert_allclose(env.tip(q), [x, -z, y], atol=1e-12)
            else:  # on the SCARA: links a1, a2 turning about Y, the arm from the flange
                m = env._model.kernel_model
                t1, t12 = q[0], q[0] + q[1]
                flange = (m.a1 * np.array([np.cos(t1), 0.0, -np.sin(t1)])
                          + m.a2 * np.array([np.cos(t12), 0.0, -np.sin(t12)]))
                c, s_ = np.cos(t12), np.sin(t12)
                np.testing.assert_allclose(env.tip(q), flange + [c * x + s_ * y, -z,
                                                                 -s_ * x + c * y], atol=1e-12)
            seen.append(info["target"])
        assert len({tuple(t) for t in seen}) == 4  # every episode another target
        again = ReachEnv(EXAMPLES / "arms" / file)
        np.testing.assert_array_equal(again.reset(seed=1)[1]["target"], seen[1])


def test_the_observation_and_the_reward():
    """Exact sensor: the observation is the true state, the tip at it and the target; the
    reward is 1 - d / d_0 of the true tip's distance d, d_0 the one at the start."""
    env = ReachEnv(short(Scenario.paper()))
    obs, info = env.reset(seed=3)
    n = env.n
    np.testing.assert_array_equal(obs[2 * n + 3:], info["target"])
    d0 = np.linalg.norm(obs[2 * n:2 * n + 3] - obs[2 * n + 3:])
    assert env.start_distance == pytest.approx(d0, rel=1e-12) and d0 > env.tolerance
    for a in (np.zeros(n), np.full(n, 0.3), np.linspace(-0.5, 0.5, n)):
        obs, r, term, trunc, info = env.step(a)
        q, _ = env.arm.plant.state()
        np.testing.assert_array_equal(obs[:n], q)
        np.testing.assert_array_equal(obs[2 * n:2 * n + 3], env.tip(q))
        d = np.linalg.norm(obs[2 * n:2 * n + 3] - obs[2 * n + 3:])
        assert info["distance"] == pytest.approx(d, rel=1e-12)
        assert r == pytest.approx(1.0 - min(d / d0, 1.0), rel=1e-12, abs=1e-15) and 0 <= r <= 1
        assert info["success"] == (d <= env.tolerance)


def test_at_the_target_s_configuration_the_step_is_a_success():
    """The arm put at rest in the target's configuration: one step later (0.5 ms, no force: the
    unbalanced arm has moved 25 um on the paper's) its tip is within 0.1 mm of the target, a
    success with a reward of about 0; from the start it was not."""
    for scenario in (Scenario.paper(), EXAMPLES / "arms" / "three_sections_fixed.toml"):
        env = ReachEnv(scenario)
        _, info = env.reset(seed=5)
        _, r0, _, _, start = env.step(np.zeros(env.n))
        assert not start["success"] and start["distance"] > 0.005
        env.reset(seed=5)
        env.arm.plant.reset(info["target_q"], np.zeros(env.n))
        _, r, term, _, at = env.step(np.zeros(env.n))
        assert at["success"] and at["distance"] < 1e-4 and 0.99 < r <= 1.0 and not term
        assert r > r0


def test_the_episode_ends():
    env = ReachEnv(short(Scenario.paper()))
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, term, trunc, _ = env.step(np.zeros(env.n))
        steps += 1
        if term or trunc:
            break
    assert trunc and not term and steps == env.samples - 1
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(env.n))
    # a PMA pushed out of its range: terminated, the reason names it
    env = ReachEnv(Scenario.paper())
    env.reset(seed=0)
    a = np.r_[np.zeros(env.nb), np.ones(env.n - env.nb)]
    rewards = []
    for _ in range(env.samples - 1):
        _, r, term, trunc, info = env.step(a)
        rewards.append(r)
        if term or trunc:
            break
    assert term, info
    assert info["termination_reason"].startswith("PMA ") and "left its length range" in \
        info["termination_reason"]
    # the step that ends it early earns 0, every other in [0, 1]: ending early never pays
    assert rewards[-1] == 0.0 and all(0.0 <= r <= 1.0 for r in rewards)


def test_the_vector_env_is_n_single_envs_bit_for_bit():
    sc = short(Scenario.paper(), 0.1)
    vec = gym.make_vec("pmarm/Reach-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       scenario=sc)
    assert isinstance(vec, ReachVectorEnv)
    singles = [ReachEnv(sc) for _ in range(2)]
    obs, _ = vec.reset(seed=4)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=4 + i)[0])
    rng = np.random.default_rng(2)
    ended = np.zeros(2, bool)
    for _ in range(int(1.5 * singles[0].samples)):
        a = rng.uniform(-0.3, 0.3, vec.action_space.shape)
        obs, r, term, trunc, _ = vec.step(a)
        for i, env in enumerate(singles):
            want = (env.reset()[0], 0.0, False, False) if ended[i] else env.step(a[i])[:4]
            np.testing.assert_array_equal(obs[i], want[0])
            assert (r[i], term[i], trunc[i]) == want[1:]
        ended = term | trunc


def test_bad_input_is_refused_in_one_line():
    for bad, words in ((0.0, "a finite number > 0, got 0.0"), (True, "a real number, got True"),
                       ("0.01", "a real number, got '0.01'"),
                       (float("nan"), "a finite number > 0, got nan")):
        with pytest.raises(ValueError, match=f"tolerance must be {words}"):
            ReachEnv(tolerance=bad)
    with pytest.raises(ValueError, match="force_scale must be a real number, got True"):
        ReachEnv(force_scale=True)
    assert ReachEnv(tolerance=np.float32(0.01)).tolerance == pytest.approx(0.01)
    with pytest.raises(ValueError, match="contact"):
        ReachEnv("contact")
    env = ReachEnv(short(Scenario.paper()))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(env.n))
    env.reset(seed=0)
    for bad in (np.zeros(2), "abc", [None] * env.n):
        with pytest.raises(ValueError, match=f"action must be {env.n} finite numbers"):
            env.step(bad)
    with pytest.raises(ValueError, match="seed must be an integer >= 0 or None"):
        env.reset(seed=-1)
