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

import numpy as np
from gymnasium import spaces

from ._arm import ArmEnv

__all__ = ["TrackEnv"]


class TrackEnv(ArmEnv):
    """Track the reference of ``scenario`` (a :class:`~pmarm.Scenario`, a registered name or a
    TOML file; default the paper's).

    * **action**: as :class:`~._arm.ArmEnv`'s (torques, forces or valve pressures).
    * **observation** ``Box(-inf, inf, (4 n,), float64)``: what the sensor stage gives (lengths
      and angles, their rates: late and noisy as the scenario's ``[sensor]`` says), then the
      reconstructed reference ``x_g`` and its rate at the same sample.
    * **reward** ``1 - ||s1||^2 / psi^2`` per step with ``s1 = x_g - q`` the true error over
      every channel, the norm psi bounds (1 on the reference, 0 at the constraint; 0 on the
      step that ends the episode early, which forfeits the steps left: a whole trial tracked
      earns up to ``T / dt``); ``info``: ``t``, ``error`` (``||s1||``, m), ``psi``,
      ``effort`` (``||f||^2`` of what acted on the plant: torques and PMA forces, SI units),
      ``saturated`` (channels the ideal actuator's ``force_limit`` clipped), ``trial``.
    * ``reset(seed=s)``: as :class:`~._arm.ArmEnv`'s (the trials of ``pmarm.run_trials``).
    """

    def __init__(self, scenario="paper", *, force_scale: float = 25.0, base_scale: float = 5.0,
                 render_mode=None):
        from ..experiment.reference import build_reference
        from ..experiment.sample import Guards

        super().__init__(scenario, force_scale=force_scale, base_scale=base_scale,
                         render_mode=render_mode)
        sc = self.sc
        self.reference = build_reference(sc)
        self.samples = len(self.reference.t)
        # the true error against psi and the divergence bound, as a trial's guards
        self._guards = Guards(divergence_bound=float(sc.divergence_bound),
                              u_max=float(sc.u_max), barrier=True, measured_barrier=False)
        self.observation_space = spaces.Box(-np.inf, np.inf, (4 * self.n,), np.float64)
        self._s1, self._prod = np.empty(self.n), np.empty(self.n)
        self._xg = self._xgd = None

    # -- the episode -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        from ..control.reconstruction import reconstruct

        self._reset_arm(seed, self.samples)
        q, qd = self.arm.measured
        ref = self.reference
        self._xg, self._xgd, _ = reconstruct(ref.t, ref.xc, ref.xcd, ref.xcdd,
                                             np.asarray(q, float), np.asarray(qd, float),
                                             self.sc.rho, self.sc.reconstruction)
        return self._observation(), {"t": 0.0, "trial": self._episode}

    def step(self, action):
        from ..experiment.sample import OK, Status, check_error, check_state

        failed = self._advance(action)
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
        info = {"t": t, "error": e, "psi": psi, "effort": self._effort(),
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
