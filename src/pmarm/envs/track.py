"""``pmarm/Track-v0``: follow a scenario's reference with a multisection PMA arm, one control
step per ``step()`` (docs/envs.md).

The arm is the scenario's plant (analytic or MuJoCo, its plant variations, the actuator and
sensor stages) stepped by :class:`pmarm.experiment.stepped.SteppedArm`, the per-step sequence
the device twin runs. An episode is one trial: the reference is the scenario's (the paper's
Eqs. (92)-(96) through the outer loop) reconstructed from the arm's measured initial state
(Eqs. (50)-(53)), as the controllers get it; it ends ``terminated`` when the true PMA-space
error reaches psi (Eq. (56)'s constraint), the arm diverges or its state is not finite
(``info["termination_reason"]`` says which, as a trial's status does), and ``truncated`` at the
trial's last sample.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["TrackEnv"]


def _scenario(scenario):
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


class TrackEnv(gym.Env):
    """Track the reference of ``scenario`` (a :class:`~pmarm.Scenario`, a registered name or a
    TOML file; default the paper's).

    * **action** ``Box(-1, 1, (n,), float32)``, channel order as the scenario's ``q`` (base
      joints, then PMAs section by section): a base joint's torque ``a * base_scale`` (N m); a
      PMA's valve pressure ``(a + 1) / 2 * p_max`` (Pa) through the pneumatic stage
      (``[actuator] kind = "pma"``), or its force ``a * force_scale`` (N) on the ideal actuator.
      The defaults (25 N, 5 N m) are about twice the peaks of the paper's learned law on the
      paper's arm; pass your own for another arm.
    * **observation** ``Box(-inf, inf, (4 n,), float64)``: what the sensor stage gives (lengths
      and angles, their rates: late and noisy as the scenario's ``[sensor]`` says), then the
      reconstructed reference ``x_g`` and its rate at the same sample.
    * **reward** ``1 - ||s1||^2 / psi^2`` per step with ``s1 = x_g - q`` the true error over
      every channel, the norm psi bounds (1 on the reference, 0 at the constraint; 0 on the
      step that ends the episode early, which forfeits the steps left: a whole trial tracked
      earns up to ``T / dt``); ``info``: ``t``, ``error`` (``||s1||``, m), ``psi``,
      ``effort`` (``||f||^2`` of what acted on the plant: torques and PMA forces, SI units),
      ``saturated`` (channels the ideal actuator's ``force_limit`` clipped), ``trial``.
    * ``reset(seed=s)``: the plant's variations and the sensor's noise drawn from ``s`` as
      ``pmarm.run_trials`` draws trial 1 of a scenario with seed ``s``; each later reset
      without a seed is the next trial of that draw. The first reset without a seed takes the
      scenario's seed: every fresh copy of an environment runs the same trials.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scenario="paper", *, force_scale: float = 25.0, base_scale: float = 5.0,
                 render_mode=None):
        from ..experiment.reference import build_reference
        from ..experiment.sample import Guards
        from ..experiment.stepped import SteppedArm

        sc = _scenario(scenario)
        if sc.contact.enabled:
            raise ValueError("scenario: the tracking environment does not run the contact "
                             "scenario's force loop (contact.enabled = true)")
        for name, value in (("force_scale", force_scale), ("base_scale", base_scale)):
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a number > 0, got {value!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or one of "
                             f"{', '.join(self.metadata['render_modes'])}, got {render_mode!r}")
        self.render_mode = render_mode
        self.sc = sc
        self.dt = float(sc.dt)  #: the control step (s), as Gymnasium's MuJoCo envs expose it
        self.n, self.nb = sc.n, sc.n_base
        self.force_scale, self.base_scale = float(force_scale), float(base_scale)
        self.reference = build_reference(sc)
        self.samples = len(self.reference.t)
        self.arm = SteppedArm(sc)
        # the true error against psi and the divergence bound, as a trial's guards
        self._guards = Guards(divergence_bound=float(sc.divergence_bound),
                              u_max=float(sc.u_max), barrier=True, measured_barrier=False)
        self.action_space = spaces.Box(-1.0, 1.0, (self.n,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (4 * self.n,), np.float64)
        self._seed, self._episode, self._rng = int(sc.seed), -1, None
        self._s1, self._prod = np.empty(self.n), np.empty(self.n)
        self._cmd = np.zeros(self.n)
        self._xg = self._xgd = None
        self._done = True

    # -- the episode -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        from ..control.reconstruction import reconstruct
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
        sensor = Sensor(sc.sensor, self.n, self.samples, self.dt,
                        noise_generator(self._seed, self._episode))
        self.arm.reset(plant, sensor)
        q, qd = self.arm.measured
        ref = self.reference
        self._xg, self._xgd, _ = reconstruct(ref.t, ref.xc, ref.xcd, ref.xcdd,
                                             np.asarray(q, float), np.asarray(qd, float),
                                             sc.rho, sc.reconstruction)
        self._done = False
        return self._observation(), {"t": 0.0, "trial": self._episode}

    def step(self, action):
        from ..experiment.sample import OK, Status, check_error, check_state

        if self._done:
            raise RuntimeError("step() after the episode ended: call reset() first")
        a = np.asarray(action, dtype=float)
        if a.shape != (self.n,) or not np.isfinite(a).all():
            raise ValueError(f"action must be {self.n} finite numbers (clipped to [-1, 1]), got "
                             f"{np.asarray(action).tolist()!r}")
        a = np.clip(a, -1.0, 1.0)
        cmd, nb = self._cmd, self.nb
        cmd[:nb] = a[:nb] * self.base_scale
        if self.arm.pneumatic:
            cmd[nb:] = 0.5 * (a[nb:] + 1.0) * self.sc.actuator.p_max
        else:
            cmd[nb:] = a[nb:] * self.force_scale
        if self.arm.k == 0:
            self.arm.start(cmd)
        failed = ""
        try:
            self.arm.step(cmd)
        except Exception as exc:  # the plant's own failure ends the episode as it ends a trial
            failed = str(exc)
        k = self.arm.k if not failed else self.arm.k + 1
        t = float(self.reference.t[min(k, self.samples - 1)])
        q, qd = self.arm.plant.state()
        code, chan = check_state(q, qd)
        psi = float(self.reference.psi[min(k, self.samples - 1)])
        value, bound = 0.0, psi
        if failed:
            code = Status.PLANT
        elif code == OK:
            code, chan, value, bound, _ = check_error(
                np.ascontiguousarray(self._xg[k]), np.ascontiguousarray(q, float),
                np.ascontiguousarray(q, float), psi, self._guards, self._s1, self._prod)
        # ||s1|| over every channel, the norm psi bounds (Eq. (56)); NaN for a state not finite
        e = float(np.linalg.norm(self._s1)) if code not in (Status.BAD_STATE, Status.PLANT) \
            else float("nan")
        terminated = code != OK
        truncated = not terminated and k >= self.samples - 1
        self._done = terminated or truncated
        reward = 0.0 if terminated else 1.0 - (e / psi) ** 2
        f = self.arm.force
        info = {"t": t, "error": e, "psi": psi, "effort": float(f @ f),
                "saturated": int(self.arm.saturated), "trial": self._episode}
        if terminated:
            info["termination_reason"] = Status(code).message(t, self.sc, channel=chan,
                                                              value=value, psi=bound,
                                                              error=failed)
        return self._observation(), reward, terminated, truncated, info

    def render(self):
        """``rgb_array``: the arm as the sensor measures it and the reference at the current
        sample, drawn as ``pmarm plot-arm`` draws a sample, ``(480, 480, 3)`` uint8; ``None``
        without a render mode."""
        if self.render_mode is None:
            return None
        from ..report.arm_view import state_image

        if self._xg is None:
            raise RuntimeError("render() before reset()")
        k = min(self.arm.k, self.samples - 1)
        q, _ = self.arm.measured
        return state_image(self.sc, q, self._xg[k],
                           title=f"pmarm/Track-v0: {self.sc.name}, t = {k * self.dt:.3f} s")

    def _observation(self) -> np.ndarray:
        k = min(self.arm.k, self.samples - 1)
        q, qd = self.arm.measured
        return np.concatenate((q, qd, self._xg[k], self._xgd[k])).astype(np.float64)
