"""Train a PPO agent (stable-baselines3) on ``pmarm/Track-v0`` for a few minutes and compare its
tracking with pmarm's learning controllers on the same reference, in one table.

Run (the RL library is an extra; a CPU build of torch is enough)::

    python -m pip install -e '.[rl]'
    python examples/rl_track.py --minutes 3

The scenario is the paper's (two sections on the SCARA, ideal actuator, exact sensor, its
reference and psi(t)) with 1.5 s trials. The agent trains on episodes of ``pmarm/Track-v0``
(reward ``1 - ||s1||^2 / psi^2`` per step, an episode ends where the error reaches psi), then
runs one deterministic episode; ``ilbc_practical`` and ``ilc_norm_optimal`` run 10 trials each,
learning from trial to trial, and their last trial is measured the same way: the RMS and peak
PMA error ``x_g - q`` on ``[rho, T]``, and where the run ended.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def pma_errors(xg: np.ndarray, q: np.ndarray, t: np.ndarray, rho: float, nb: int):
    """RMS and peak ``|x_g - q|`` over the PMA channels on ``[rho, T]`` of the samples that
    ran (m)."""
    keep = (t >= rho) & np.isfinite(q).all(axis=1)
    e = (xg - q)[keep][:, nb:]
    if not e.size:
        return float("nan"), float("nan")
    return float(np.sqrt(np.mean(e ** 2))), float(np.abs(e).max())


def episode(env, policy, seed: int = 0):
    """One episode of ``policy`` (``obs -> action``) on ``env`` (a ``pmarm/Track-v0`` with the
    exact sensor, whose observation is the true ``q``, ``q'`` and the reference ``x_g``,
    ``x_g'``): the reference, the state and the time of each sample, how it ended."""
    n = env.action_space.shape[0]
    obs, _ = env.reset(seed=seed)
    xg, q, t = [obs[2 * n:3 * n]], [obs[:n]], [0.0]
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        xg.append(obs[2 * n:3 * n])
        q.append(obs[:n])
        t.append(info["t"])
        if terminated or truncated:
            how = info["termination_reason"].split(":")[0] if terminated else "the trial's end"
            return np.array(xg), np.array(q), np.array(t), how


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=3.0, help="PPO's training time (wall)")
    ap.add_argument("--trials", type=int, default=10, help="trials of each learning controller")
    args = ap.parse_args()
    if not args.minutes > 0 or args.trials < 1:
        raise SystemExit("--minutes must be > 0 and --trials >= 1")
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
    except ImportError:
        raise SystemExit("this example needs stable-baselines3: python -m pip install -e '.[rl]'") \
            from None
    import gymnasium as gym

    import pmarm.envs  # noqa: F401 (registers the ids)
    from pmarm import Scenario, run_trials

    sc = Scenario.paper().replace(T=1.5, rho=0.5)
    nb = sc.n_base

    class Budget(BaseCallback):
        """Stop training after the wall-clock budget."""

        def __init__(self, seconds: float):
            super().__init__()
            self.end = time.monotonic() + seconds

        def _on_step(self) -> bool:
            return time.monotonic() < self.end

    env = gym.make("pmarm/Track-v0", scenario=sc)
    model = PPO("MlpPolicy", env, n_steps=3000, batch_size=500, learning_rate=3e-4, seed=0,
                verbose=0)
    t0 = time.monotonic()
    print(f"training PPO for {args.minutes:g} min on pmarm/Track-v0 ({sc.name}, T = {sc.T} s, "
          f"dt = {sc.dt} s)")
    model.learn(total_timesteps=10**9, callback=Budget(60.0 * args.minutes))
    steps = model.num_timesteps
    trained = time.monotonic() - t0
    test = gym.make("pmarm/Track-v0", scenario=sc)
    xg, q, t, ended = episode(test, lambda o: model.predict(o, deterministic=True)[0])
    rows = [("PPO (stable-baselines3)", f"{steps} steps in {trained:.0f} s",
             *pma_errors(xg, q, t, sc.rho, nb), ended, float(t[-1]))]
    for name in ("ilbc_practical", "ilc_norm_optimal"):
        t1 = time.monotonic()
        ds = run_trials(sc, name, trials=args.trials)
        last = ds.isel(trial=-1)
        n_valid = int(last["n_valid"])
        tt = ds["time"].values[:n_valid]
        status = str(last["status"].values)
        rows.append((name, f"{args.trials} trials in {time.monotonic() - t1:.1f} s",
                     *pma_errors(last["x_ref"].values[:n_valid], last["q"].values[:n_valid], tt,
                                 sc.rho, nb),
                     "the trial's end" if status == "ok" else status.split(":")[0],
                     float(tt[-1])))
    print(f"\nthe same reference ({sc.name}, T = {sc.T} s), PMA error x_g - q on [rho, T] = "
          f"[{sc.rho}, {sc.T}] s of the last episode / trial:\n")
    print("| controller | learned from | RMS (mm) | peak (mm) | ended at | t (s) |")
    print("|---|---|---|---|---|---|")
    for name, learned, rms, peak, how, t_end in rows:
        err = (f"{1e3 * rms:.3f} | {1e3 * peak:.3f}" if np.isfinite(rms)
               else "- | - (it ended before rho)")
        print(f"| {name} | {learned} | {err} | {how} | {t_end:.3f} |")


if __name__ == "__main__":
    main()
