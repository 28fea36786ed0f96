"""pmarm/Track-v0: Gymnasium's checker, reproducible resets, the action's mapping, the reward
and the episode's end (terminated with its reason, truncated at the trial's end), bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import pmarm  # noqa: E402
import pmarm.envs  # noqa: E402
from pmarm import Scenario  # noqa: E402
from pmarm.envs import IDS, TrackEnv  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def short(sc: Scenario, T: float = 0.05) -> Scenario:
    return sc.replace(T=T, rho=T / 2)


@pytest.mark.parametrize("env_id", IDS)
def test_every_registered_env_passes_gymnasium_s_checker(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id)
    assert env.unwrapped.dt == Scenario.paper().dt
    check_env(env.unwrapped, skip_render_check=True)


def test_render_draws_the_arm_and_the_checker_passes_with_it():
    """rgb_array: the arm at the current sample, as plot-arm draws it; the image changes as
    the arm moves (it sags with no force)."""
    from gymnasium.utils.env_checker import check_env

    env = gym.make("pmarm/Track-v0", render_mode="rgb_array").unwrapped
    check_env(env)
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8
    assert 0.01 < np.mean(first.min(axis=2) < 200) < 0.5  # lines on a white page
    for _ in range(300):
        env.step(np.zeros(env.n))
    assert np.mean(np.any(env.render() != first, axis=2)) > 0.005
    assert TrackEnv().render() is None
    with pytest.raises(ValueError, match="render_mode must be None or one of rgb_array"):
        TrackEnv(render_mode="human")


@pytest.mark.parametrize("file", ["pneumatic.toml", "sensor_late_noisy.toml"])
def test_the_checker_passes_through_the_stages(file):
    from gymnasium.utils.env_checker import check_env

    check_env(TrackEnv(EXAMPLES / file), skip_render_check=True)


def _rollout(env, seed, steps=40, actions=None):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        a = rng.uniform(-0.2, 0.2, env.action_space.shape) if actions is None else actions
        obs, r, term, trunc, _ = env.step(a)
        out.append(np.r_[obs, r])
        if term or trunc:
            break
    return out


def _to_the_end(env):
    """Zero action from a seeded reset until the episode ends: (steps, the last step's tuple)."""
    env.reset(seed=0)
    steps = 0
    while True:
        got = env.step(np.zeros(env.n))
        steps += 1
        if got[2] or got[3]:
            return steps, got


def test_reset_with_a_seed_is_reproducible_and_the_seed_matters():
    """The sensor's noise (and the plant's variations) come from the seed: the same seed gives
    the same episode bit for bit, another seed another one."""
    sc = Scenario.from_toml(EXAMPLES / "sensor_late_noisy.toml")
    a, b = TrackEnv(sc), TrackEnv(sc)
    first, again = _rollout(a, 7), _rollout(b, 7)
    assert len(first) == len(again)
    for x, y in zip(first, again, strict=True):
        np.testing.assert_array_equal(x, y)
    other = _rollout(b, 8)
    assert not np.array_equal(first[1], other[1])
    # a reset without a seed is the next trial of the same draw, not the first again
    nxt = _rollout(a, None)
    assert not np.array_equal(first[0], nxt[0]) or not np.array_equal(first[1], nxt[1])


def test_zero_action_lets_the_arm_fall_to_the_constraint():
    """No force: the arm sags under gravity until the true error reaches psi; the episode is
    terminated with the reason a trial's status gives, the reward 0 there."""
    env = TrackEnv()
    steps, (obs, r, term, trunc, info) = _to_the_end(env)
    assert term and not trunc and 1 < steps < env.samples - 1
    assert info["termination_reason"].startswith("psi reached at t=")
    assert r == 0.0 and info["error"] >= info["psi"]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(env.n))


def test_truncated_at_the_trial_s_last_sample():
    env = TrackEnv(short(Scenario.paper()))
    steps, (_, _, term, trunc, _) = _to_the_end(env)
    assert trunc and not term and steps == env.samples - 1


def test_the_reward_is_the_error_against_psi():
    """With the exact sensor the observation's state is the true one: the reward is
    1 - ||x_g - q||^2 / psi^2 of the observation after the step, over every channel."""
    env = TrackEnv(short(Scenario.paper()))
    obs, _ = env.reset(seed=0)
    n = env.n
    for a in (np.zeros(n), np.full(n, 0.3), np.linspace(-0.5, 0.5, n)):
        obs, r, term, trunc, info = env.step(a)
        s1 = obs[2 * n: 3 * n] - obs[:n]
        assert r == pytest.approx(1 - (np.linalg.norm(s1) / info["psi"]) ** 2, rel=1e-12)
        assert info["error"] == pytest.approx(np.linalg.norm(s1), rel=1e-12) and 0 < r < 1


def test_the_action_maps_to_torques_forces_and_pressures():
    ideal = TrackEnv(short(Scenario.paper()), force_scale=10.0, base_scale=2.0)
    ideal.reset(seed=0)
    a = np.linspace(-1, 1, ideal.n)
    *_, info = ideal.step(a)
    nb = ideal.nb
    want = np.r_[2.0 * a[:nb], 10.0 * a[nb:]]
    assert info["effort"] == pytest.approx(want @ want, rel=1e-12)
    *_, info = ideal.step(np.full(ideal.n, 5.0))  # clipped to the box
    assert info["effort"] == pytest.approx(nb * 4.0 + (ideal.n - nb) * 100.0, rel=1e-12)

    sc = short(Scenario.from_toml(EXAMPLES / "pneumatic.toml"))
    pneu = TrackEnv(sc)
    pneu.reset(seed=0)
    act = np.r_[np.zeros(nb), np.linspace(-1, 1, pneu.n - nb)]
    pneu.step(act)  # the first command: the chambers start at its pressures, then lag
    p_cmd = 0.5 * (act[nb:] + 1) * sc.actuator.p_max
    assert abs(pneu.arm.p[0] - 0.0) < 1e-9 and abs(pneu.arm.p[-1] - p_cmd[-1]) < 1e-6 * p_cmd[-1]
    np.testing.assert_allclose(pneu.arm.p, p_cmd, rtol=1e-9, atol=1e-6)


def test_the_force_limit_of_the_scenario_holds():
    """[actuator] force_limit: the ideal actuator clips what acts on the plant, as the
    simulated stage does, and says how many channels it clipped."""
    sc = short(Scenario.paper())
    sc = sc.replace(actuator=sc.actuator.replace(force_limit=(1.0,) * sc.n))
    env = TrackEnv(sc)
    env.reset(seed=0)
    *_, info = env.step(np.ones(env.n))
    assert info["saturated"] == env.n and info["effort"] == pytest.approx(env.n, rel=1e-12)
    np.testing.assert_array_equal(env.arm.force, np.ones(env.n))


def test_the_observation_is_the_sensor_s():
    """Late, noisy, differentiated: the observed lengths are not the true ones, but the
    sensor stage's (the same stage, seed and trial run again on the true states)."""
    from pmarm.sensors import Sensor, noise_generator

    sc = short(Scenario.from_toml(EXAMPLES / "sensor_late_noisy.toml"), 0.3)
    env = TrackEnv(sc)
    obs, _ = env.reset(seed=4)
    sensor = Sensor(sc.sensor, env.n, env.samples, env.dt, noise_generator(4, 0))
    n = env.n
    np.testing.assert_array_equal(obs[:2 * n], np.r_[sensor.measure(0, *env.arm.plant.state())])
    for k in range(1, 50):
        obs, *_ = env.step(np.zeros(n))
        q, qd = env.arm.plant.state()
        np.testing.assert_array_equal(obs[:2 * n], np.r_[sensor.measure(k, q, qd)])
        assert not np.allclose(obs[:n], q, rtol=0, atol=1e-6)


def test_a_replayed_trial_is_the_simulated_one():
    """The commands of two simulated trials of ilbc (pmarm.run_trials) replayed through the
    environment: the same true states, reference, psi and rewards -- the arm's step written
    once -- on a scenario whose seed and trial index matter (a stiffness spread drawn from the
    seed, a drift per trial, a disturbance phase per trial). The whole tracked trial earns more
    than an early fall."""
    sc = Scenario.paper().replace(T=1.5, seed=5)
    sc = sc.replace(variations=sc.variations.replace(stiffness_spread=0.1, stiffness_drift=0.05),
                    disturbance=sc.disturbance.replace(random_phase=True))
    ds = pmarm.run_trials(sc, "ilbc", trials=2)
    env = TrackEnv(sc.replace(seed=0))  # the seed comes from reset
    n, nb = env.n, env.nb
    scale = np.r_[np.full(nb, env.base_scale), np.full(n - nb, env.force_scale)]
    returns = []
    for trial in range(2):
        obs, info = env.reset(seed=5) if trial == 0 else env.reset()
        assert info["trial"] == trial
        u, q = ds["u"].values[trial], ds["q"].values[trial]
        total = 0.0
        for k in range(env.samples - 1):
            a = u[k] / scale
            assert np.abs(a).max() <= 1.0
            obs, r, term, trunc, info = env.step(a)
            total += r
            assert not term, info
            np.testing.assert_allclose(env.arm.plant.state()[0], q[k + 1], rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(obs[2 * n: 3 * n], ds["x_ref"].values[trial, k + 1],
                                       rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(obs[3 * n:], ds["x_ref_d"].values[trial, k + 1],
                                       rtol=1e-12, atol=1e-15)
            assert info["psi"] == pytest.approx(float(ds["psi"].values[k + 1]), rel=1e-12)
        assert trunc
        returns.append(total)
    fall = TrackEnv(sc)
    fall.reset(seed=0)
    lost, term = 0.0, False
    while not term:
        _, r, term, _, _ = fall.step(np.zeros(n))
        lost += r
    assert min(returns) > 0.8 * (env.samples - 1) and min(returns) > 3 * lost, (returns, lost)


def test_bad_input_is_refused_in_one_line():
    env = TrackEnv(short(Scenario.paper()))
    env.reset(seed=0)
    for bad in (np.zeros(3), np.full(env.n, np.nan)):
        with pytest.raises(ValueError, match=f"action must be {env.n} finite numbers "
                                             r"\(clipped to \[-1, 1\]\)"):
            env.step(bad)
    with pytest.raises(ValueError, match="scenario must be a pmarm.Scenario"):
        TrackEnv("no_such_scenario")
    with pytest.raises(ValueError, match="force_scale must be a finite number > 0, got -1.0"):
        TrackEnv(force_scale=-1)
    with pytest.raises(ValueError, match="contact"):
        TrackEnv("contact")
    with pytest.raises(ValueError, match="seed must be an integer >= 0 or None, got -3"):
        env.reset(seed=-3)
    env.reset(seed=np.int64(3))  # a numpy integer is a seed too


def test_import_pmarm_registers_the_ids_once_gymnasium_is_imported():
    import subprocess
    import sys

    code = ("import gymnasium, pmarm; from gymnasium.envs.registration import registry; "
            "print('pmarm/Track-v0' in registry)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.stdout.strip() == "True", r.stderr
    assert pmarm.envs.TrackEnv is TrackEnv
