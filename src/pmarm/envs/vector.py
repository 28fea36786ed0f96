"""``pmarm/Track-v0`` and ``pmarm/Reach-v0`` as Gymnasium vector environments
(``gymnasium.make_vec("pmarm/Track-v0", num_envs=N, vectorization_mode="vector_entry_point")``,
docs/envs.md): N arms of one scenario, each a single environment with its own seed, stepped in
turn within one call. Their trajectories are those of N single environments seeded ``seed,
seed + 1, ...`` bit for bit (tests/envs/test_vector.py).
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .reach import ReachEnv
from .track import TrackEnv

__all__ = ["ArmVectorEnv", "TrackVectorEnv", "ReachVectorEnv"]


class ArmVectorEnv(VectorEnv):
    """``num_envs`` arms of ``scenario``, each a :attr:`single` environment (the keywords are
    its own). An arm
    whose episode ended is reset at the next ``step()`` (Gymnasium's next-step autoreset: that
    step returns its first observation, reward 0, neither terminated nor truncated).
    ``reset(seed=s)`` seeds arm ``i`` with ``s + i`` (a list: one seed per arm); the first
    reset without a seed takes the scenario's ``seed + i``, so the arms differ."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    single = TrackEnv  #: the environment of one arm

    def __init__(self, num_envs: int = 1, scenario="paper", **kwargs):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or \
                num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if kwargs.get("render_mode") is not None:
            raise ValueError(f"render_mode must be None for the vector environment, got "
                             f"{kwargs['render_mode']!r}")
        self.num_envs = int(num_envs)
        self.envs = [self.single(scenario, **kwargs) for _ in range(self.num_envs)]
        first = self.envs[0]
        self.dt = first.dt  #: the control step (s)
        self.single_action_space = first.action_space
        self.single_observation_space = first.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.render_mode = None
        self._ended = np.zeros(self.num_envs, bool)
        self._seeded = False

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        n = self.num_envs
        if seed is None:
            seeds = [None] * n if self._seeded else \
                [self.envs[0].sc.seed + i for i in range(n)]
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an integer, None or {n} seeds (one per arm), "
                                 f"got {len(seeds)}")
        self._seeded = True
        obs, infos = [], {}
        for i, (env, s) in enumerate(zip(self.envs, seeds, strict=True)):
            o, info = env.reset(seed=s, options=options)
            obs.append(o)
            infos = self._add_info(infos, info, i)
        self._ended[:] = False
        return np.stack(obs), infos

    def step(self, actions):
        actions = np.asarray(actions)
        n = self.num_envs
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape} (num_envs, "
                             f"channels), got {actions.shape}")
        obs = np.empty(self.observation_space.shape)
        rewards = np.zeros(n)
        terminated, truncated = np.zeros(n, bool), np.zeros(n, bool)
        infos: dict = {}
        for i, env in enumerate(self.envs):
            if self._ended[i]:  # next-step autoreset
                obs[i], info = env.reset()
            else:
                obs[i], rewards[i], terminated[i], truncated[i], info = env.step(actions[i])
            infos = self._add_info(infos, info, i)
        self._ended = terminated | truncated
        return obs, rewards, terminated, truncated, infos


class TrackVectorEnv(ArmVectorEnv):
    """``pmarm/Track-v0``'s vector entry point: :class:`ArmVectorEnv` of
    :class:`~.track.TrackEnv`."""

    single = TrackEnv


class ReachVectorEnv(ArmVectorEnv):
    """``pmarm/Reach-v0``'s vector entry point: :class:`ArmVectorEnv` of
    :class:`~.reach.ReachEnv`."""

    single = ReachEnv
