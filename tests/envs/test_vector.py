"""pmarm/Track-v0's vector entry point: N arms equal N single environments bit for bit,
through next-step autoresets; seeds per arm; bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import pmarm.envs  # noqa: E402,F401
from pmarm import Scenario  # noqa: E402
from pmarm.envs import TrackEnv, TrackVectorEnv  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def noisy() -> Scenario:
    """Late, noisy sensor and a stiffness spread drawn from the seed; 0.4 s trials."""
    sc = Scenario.from_toml(EXAMPLES / "sensor_late_noisy.toml").replace(T=0.4, rho=0.2)
    return sc.replace(variations=sc.variations.replace(stiffness_spread=0.1))


def test_make_vec_gives_the_vector_env():
    v = gym.make_vec("pmarm/Track-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(v, TrackVectorEnv) and v.num_envs == 4
    assert v.dt == Scenario.paper().dt
    assert v.action_space.shape == (4, v.single_action_space.shape[0])
    assert v.observation_space.shape == (4, v.single_observation_space.shape[0])


def test_the_vector_env_is_n_single_envs_bit_for_bit():
    """Three arms with random actions for more steps than an episode lasts (every arm ends
    and is reset at the next step, Gymnasium's next-step autoreset): observations, rewards
    and ends equal three single environments seeded 11, 12, 13."""
    sc, n_envs = noisy(), 3
    vec = TrackVectorEnv(n_envs, sc)
    singles = [TrackEnv(sc) for _ in range(n_envs)]
    obs, _ = vec.reset(seed=11)
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=11 + i)
        np.testing.assert_array_equal(obs[i], o)
    rng = np.random.default_rng(1)
    ended = np.zeros(n_envs, bool)
    resets = 0
    for _ in range(int(1.6 * singles[0].samples)):
        a = rng.uniform(-0.3, 0.3, vec.action_space.shape)
        obs, r, term, trunc, _ = vec.step(a)
        for i, env in enumerate(singles):
            if ended[i]:
                o, _ = env.reset()
                want = (o, 0.0, False, False)
                resets += 1
            else:
                want = env.step(a[i])[:4]
            np.testing.assert_array_equal(obs[i], want[0])
            assert (r[i], term[i], trunc[i]) == want[1:], i
        ended = term | trunc
    assert resets >= n_envs  # every arm came round at least once


def test_seeds_per_arm():
    sc = noisy()
    v = TrackVectorEnv(2, sc)
    first, _ = v.reset()  # the scenario's seed + i: the arms differ
    assert not np.array_equal(first[0], first[1])
    again, _ = TrackVectorEnv(2, sc).reset(seed=[sc.seed, sc.seed + 1])
    np.testing.assert_array_equal(first, again)


def test_bad_input_is_refused_in_one_line():
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1, got 0"):
        TrackVectorEnv(0)
    v = TrackVectorEnv(2, noisy())
    with pytest.raises(ValueError, match="seed must be an integer, None or 2 seeds"):
        v.reset(seed=[1, 2, 3])
    v.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 10\)"):
        v.step(np.zeros(10))
