"""``pmarm/Reach-v0``: bring the tip of a multisection PMA arm to a target point and hold it
there, one control step per ``step()`` (docs/envs.md).

The arm is :class:`~._arm.ArmEnv`'s: the scenario's plant with its variations, actuator and
sensor stages. Each episode draws a target the arm can reach -- the tip of a configuration
drawn inside the PMAs' ranges -- and lasts the scenario's ``T``; it ends ``terminated`` when a
PMA leaves its length range (the arm's ``l_min``, ``l_max``), the state is not finite or the
plant fails (``info["termination_reason"]``), ``truncated`` at ``T``.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from .._validate import check_positive
from ._arm import ArmEnv

__all__ = ["ReachEnv"]

#: the share of each PMA's length range the targets' configurations keep clear at both ends
MARGIN = 0.25
#: the largest base angle of a target's configuration (rad), on a SCARA base
BASE_ANGLE = 0.25


class ReachEnv(ArmEnv):
    """Reach a target with the tip of ``scenario``'s arm (a :class:`~pmarm.Scenario`, a
    registered name or a TOML file; default the paper's).

    * **action**: as :class:`~._arm.ArmEnv`'s (torques, forces or valve pressures).
    * **observation** ``Box(-inf, inf, (2 n + 6,), float64)``: what the sensor stage gives
      (lengths and angles, their rates: late and noisy as ``[sensor]`` says), the tip position
      the arm's kinematics give at the measured lengths and angles (m, world frame), then the
      target (m).
    * **target**: per episode, the tip of a configuration drawn from the episode's seed: each
      section one arc, its mean length uniform in the middle half of the PMAs' range
      (:data:`MARGIN` clear at both ends), bent in a uniform direction by up to what keeps its
      four PMAs in that half; on a SCARA base both angles uniform in ``+-BASE_ANGLE``;
      ``info["target_q"]`` is that configuration (one that reaches the target, not the only
      one).
    * **reward** ``1 - min(d / d_0, 1)`` per step, ``d`` the true tip's distance to the target
      (m) and ``d_0`` that distance at the episode's start (at least ``tolerance``): 1 on the
      target, 0 as far as the start or farther; 0 on the step that ends the episode early,
      which forfeits the steps left (ending early never pays: a whole episode earns up to
      ``T / dt``). ``info``: ``t``, ``distance`` (m), ``success`` (``d <= tolerance``,
      default 5 mm), ``effort`` (``||f||^2`` of what acted on the plant), ``saturated``,
      ``trial``, ``target``.
    * ``reset(seed=s)``: as :class:`~._arm.ArmEnv`'s; the target is drawn from ``s`` and the
      episode's number too, so each later reset without a seed has the next target.
    """

    def __init__(self, scenario="paper", *, force_scale: float = 25.0, base_scale: float = 5.0,
                 tolerance: float = 0.005, render_mode=None):
        from ..plants.analytic import AnalyticPlant

        super().__init__(scenario, force_scale=force_scale, base_scale=base_scale,
                         render_mode=render_mode)
        sc = self.sc
        self.tolerance = check_positive("tolerance", tolerance)  #: m
        self.samples = sc.n_steps + 1
        self.kinematics = sc.arm_model()
        # the arm's kinematics with the base: the tip of a configuration (the analytic model's
        # chain, which the MuJoCo plant is built from too)
        self._model = AnalyticPlant(self.kinematics, sc.analytic, disturbance=None,
                                    base=sc.base.kind)
        self.l_min, self.l_max = self.kinematics.l_min, self.kinematics.l_max  # (PMAs,)
        self.observation_space = spaces.Box(-np.inf, np.inf, (2 * self.n + 6,), np.float64)
        self.target = self.target_q = None

    def tip(self, q) -> np.ndarray:
        """The tip position (m, world frame) of the configuration ``q (n,)``."""
        return self._model.tip_jacobian(np.asarray(q, float))[0]

    def _draw_target(self) -> None:
        rng = np.random.default_rng((self._seed, self._episode, 0x52454143))  # "REAC"
        arm = self.kinematics
        q = np.empty(3 * arm.n_sections)
        for i, s in enumerate(arm.sections):  # one arc per section inside the middle band
            lo = s.l_min + MARGIN * (s.l_max - s.l_min)
            hi = s.l_max - MARGIN * (s.l_max - s.l_min)
            L = rng.uniform(lo, hi)
            bend = rng.uniform(0.0, min(L - lo, hi - L))  # the largest change of a PMA
            phi = rng.uniform(0.0, 2.0 * np.pi)
            q[3 * i: 3 * i + 3] = (bend / s.d * np.cos(phi), bend / s.d * np.sin(phi), L)
        lengths = arm.lengths_matrix() @ q  # l_j = L - bend cos(beta_j - phi), Eq. (31)
        base = rng.uniform(-BASE_ANGLE, BASE_ANGLE, self.nb)
        self.target_q = np.concatenate([base, lengths])
        self.target = self.tip(self.target_q)

    # -- the episode -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._reset_arm(seed, self.samples)
        self._draw_target()
        q, _ = self.arm.plant.state()
        self.start_distance = max(float(np.linalg.norm(self.tip(q) - self.target)),
                                  self.tolerance)
        return self._observation(), {"t": 0.0, "trial": self._episode,
                                     "target": self.target.copy(),
                                     "target_q": self.target_q.copy()}

    def step(self, action):
        from ..experiment.sample import OK, Status, check_state

        failed = self._advance(action)
        k = self.arm.k if not failed else self.arm.k + 1
        t = k * self.dt
        q, qd = self.arm.plant.state()
        code, chan = check_state(q, qd)
        reason = ""
        if failed:
            code, reason = Status.PLANT, Status(Status.PLANT).message(t, self.sc, error=failed)
        elif code != OK:
            reason = Status(code).message(t, self.sc, channel=chan)
        else:
            lengths = np.asarray(q, float)[self.nb:]
            out = np.flatnonzero((lengths < self.l_min) | (lengths > self.l_max))
            if out.size:
                j = int(out[0])
                code = Status.BAD_STATE  # a limit reached: said in its own words below
                reason = (f"PMA {j + 1} left its length range [{self.l_min[j]:.4g}, "
                          f"{self.l_max[j]:.4g}] m at t={t:.4f} s: {lengths[j]:.6g} m")
        terminated = code != OK
        truncated = not terminated and k >= self.samples - 1
        self._done = terminated or truncated
        d = float(np.linalg.norm(self.tip(q) - self.target)) if not failed and \
            np.isfinite(q).all() else float("nan")
        reward = 0.0 if terminated or not np.isfinite(d) else \
            1.0 - min(d / self.start_distance, 1.0)
        info = {"t": t, "distance": d, "success": bool(np.isfinite(d) and d <= self.tolerance),
                "effort": self._effort(), "saturated": int(self.arm.saturated),
                "trial": self._episode, "target": self.target.copy()}
        if terminated:
            info["termination_reason"] = reason
        return self._observation(), reward, terminated, truncated, info

    def render(self):
        """``rgb_array``: the arm as the sensor measures it and, dashed, the target's drawn
        configuration, as ``pmarm plot-arm`` draws a sample, ``(480, 480, 3)`` uint8; ``None``
        without a render mode."""
        if self.render_mode is None:
            return None
        from ..report.arm_view import state_image

        if self.target is None:
            raise RuntimeError("render() before reset()")
        q, _ = self.arm.measured
        return state_image(self.sc, q, self.target_q,
                           title=f"pmarm/Reach-v0: {self.sc.name}, t = {self.arm.k * self.dt:.3f} "
                                 f"s, target {np.round(self.target, 3).tolist()} m")

    def _observation(self) -> np.ndarray:
        q, qd = self.arm.measured
        return np.concatenate((q, qd, self.tip(q), self.target)).astype(np.float64)
