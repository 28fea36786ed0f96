"""What every pmarm environment shares (docs/envs.md): the scenario, the action's mapping to
torques, forces or valve pressures, the seeded reset of the plant and the sensor stage, and one
control step of :class:`pmarm.experiment.stepped.SteppedArm`, the per-step sequence the device
twin runs."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .._validate import check_positive

__all__ = ["ArmEnv", "scenario_of"]


def scenario_of(scenario):
    """A :class:`~pmarm.Scenario` from one, a registered name or a scenario TOML file."""
    from ..experiment import SCENARIOS, Scenario

    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str | Path):
        if str(scenario) in SCENARIOS and not Path(scenario).exists():
            return Scenario.named(str(scenario))
        if Path(scenario).is_file():
            return Scenario.from_toml(scenario)
    raise ValueError(f"scenario must be a pmarm.Scenario, a registered name ({', '.join(SCENARIOS)}) "
                     f"or a scenario TOML file, got {scenario!r}")


class ArmEnv(gym.Env):
    """The arm of ``scenario`` one control step (``dt``, the scenario's) per ``step()``.

    * **action** ``Box(-1, 1, (n,), float32)``, channel order as the scenario's ``q`` (base
      joints, then PMAs section by section): a base joint's torque ``a * base_scale`` (N m); a
      PMA's valve pressure ``(a + 1) / 2 * p_max`` (Pa) through the pneumatic stage
      (``[actuator] kind = "pma"``), or its force ``a * force_scale`` (N) on the ideal actuator.
      The defaults (25 N, 5 N m) are about twice the peaks of the paper's learned law on the
      paper's arm; pass your own for another arm.
    * ``reset(seed=s)``: the plant's variations and the sensor's noise drawn from ``s`` as
      ``pmarm.run_trials`` draws trial 1 of a scenario with seed ``s``; each later reset
      without a seed is the next trial of that draw. The first reset without a seed takes the
      scenario's seed: every fresh copy of an environment runs the same trials.

    A subclass gives its observation space and its task: :meth:`_reset_arm` starts an episode,
    :meth:`_advance` takes one step (the plant's failure as a message, not an exception).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scenario="paper", *, force_scale: float = 25.0, base_scale: float = 5.0,
                 render_mode=None):
        from ..experiment.stepped import SteppedArm

        sc = scenario_of(scenario)
        if sc.contact.enabled:
            raise ValueError("scenario: the environments do not run the contact scenario's "
                             "force loop (contact.enabled = true)")
        force_scale = check_positive("force_scale", force_scale)
        base_scale = check_positive("base_scale", base_scale)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or one of "
                             f"{', '.join(self.metadata['render_modes'])}, got {render_mode!r}")
        self.render_mode = render_mode
        self.sc = sc
        self.dt = float(sc.dt)  #: the control step (s), as Gymnasium's MuJoCo envs expose it
        self.n, self.nb = sc.n, sc.n_base
        self.force_scale, self.base_scale = float(force_scale), float(base_scale)
        self.arm = SteppedArm(sc)
        self.action_space = spaces.Box(-1.0, 1.0, (self.n,), np.float32)
        self._seed, self._episode, self._rng = int(sc.seed), -1, None
        self._cmd = np.zeros(self.n)
        self._done = True

    def _reset_arm(self, seed, samples: int) -> None:
        """A new episode: ``seed`` checked and taken as :class:`ArmEnv` says, the trial's plant
        and a fresh sensor stage of ``samples`` samples on :attr:`arm`."""
        from ..experiment.plant import make_plant
        from ..sensors import Sensor, noise_generator

        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
                                 or seed < 0):
            raise ValueError(f"seed must be an integer >= 0 or None, got {seed!r}")
        seed = None if seed is None else int(seed)
        super().reset(seed=seed)
        if seed is not None or self._rng is None:
            self._seed = int(self.sc.seed if seed is None else seed)
            self._rng, self._episode = np.random.default_rng(self._seed), -1
        self._episode += 1
        sc = self.sc if self._seed == self.sc.seed else self.sc.replace(seed=self._seed)
        plant = make_plant(sc, self._rng, self._episode)
        sensor = Sensor(sc.sensor, self.n, samples, self.dt,
                        noise_generator(self._seed, self._episode))
        self.arm.reset(plant, sensor)
        self._done = False

    def _advance(self, action) -> str:
        """One control step under ``action``: ``""``, or the plant's own failure (the episode
        then ends, as a trial ends on it)."""
        if self._done:
            raise RuntimeError("step() after the episode ended: call reset() first")
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != (self.n,) or not np.isfinite(a).all():
            raise ValueError(f"action must be {self.n} finite numbers (clipped to [-1, 1]), got "
                             f"{action!r}"[:300])
        a = np.clip(a, -1.0, 1.0)
        cmd, nb = self._cmd, self.nb
        cmd[:nb] = a[:nb] * self.base_scale
        if self.arm.pneumatic:
            cmd[nb:] = 0.5 * (a[nb:] + 1.0) * self.sc.actuator.p_max
        else:
            cmd[nb:] = a[nb:] * self.force_scale
        if self.arm.k == 0:
            self.arm.start(cmd)
        try:
            self.arm.step(cmd)
        except Exception as exc:  # the plant's own failure ends the episode as it ends a trial
            return str(exc)
        return ""

    def _effort(self) -> float:
        """``||f||^2`` of what acted on the plant in the last step (torques, PMA forces)."""
        f = self.arm.force
        return float(f @ f)
