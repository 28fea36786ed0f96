"""Can the actuators make what the reference asks? A check of a scenario before it runs.

An extensor PMA pushes and cannot pull; a limited actuator stops at its limit. A reference whose
lengths need a pull (a bent arm whose weight and payload straighten it, lengths near the
springs' rest) cannot be tracked by any controller: the error it leaves is the force that is
missing over the arm's stiffness, and a tightening ``psi`` ends the trial there. This module
computes the generalised force the reference needs on the scenario's plant model,

    u_need(t) = M(x_c) x_c'' + C(x_c, x_c') x_c' + G(x_c) + d(t) - J^T F(t)   (Sec. 2.2)

(``G`` with the PMA springs, the payload and the spreads of ``[variations]``, ``d`` the lumped
disturbance, ``F`` a prescribed tip force on the plant and trial 1's random one; no dry
friction, no feedback), and compares it with what the actuators make at the reference's
lengths: ``[F(0 Pa, l), F(p_max, l)]`` per PMA for ``[actuator] kind = "pma"``,
``[-limit, limit]`` for an ideal actuator with a ``force_limit``. The model is the analytic
plant's, whatever ``scenario.plant`` is (MuJoCo's arm differs by a few percent). It follows
``x_c``, the reference the trial converges to; over ``[0, rho]`` the controllers follow the
reconstruction from the initial state, which it does not check.

The trial loop reports the result in one line before the first trial (:func:`notice`);
:func:`reference_feasibility` gives the numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.envelope import pma_range
from .plant import make_plant
from .results import channel_names
from .scenario import Scenario

__all__ = ["Feasibility", "reference_feasibility", "notice", "actuator_range", "short_channels"]


@dataclass(frozen=True)
class Feasibility:
    """``t (S,)`` the samples checked; ``need, low, high (S, n)``: the force the reference needs
    and the least and most the actuators make there (``-inf, inf`` where nothing limits, as on
    the base joints); ``names (n,)`` the channels (``scara1``, ``pma1``, ...)."""

    t: np.ndarray
    need: np.ndarray
    low: np.ndarray
    high: np.ndarray
    names: tuple

    @property
    def shortfall(self) -> np.ndarray:
        """``(S, n)``: how far ``need`` lies outside ``[low, high]`` (N or N m; 0 inside),
        negative below ``low`` (a pull an extensor cannot make), positive above ``high``."""
        return np.where(self.need < self.low, self.need - self.low,
                        np.where(self.need > self.high, self.need - self.high, 0.0))

    @property
    def feasible(self) -> bool:
        return not bool(np.any(self.shortfall))

    def summary(self, worst: int = 3) -> str:
        """One line: ``"feasible"``, or the channels short of force, the worst first."""
        s = self.shortfall
        if not np.any(s):
            return "feasible"
        per = np.abs(s).max(axis=0)
        order = [j for j in np.argsort(-per) if per[j] > 0]
        parts = []
        for j in order[:worst]:
            i = int(np.abs(s[:, j]).argmax())
            verb = "down to" if s[i, j] < 0 else "up to"
            parts.append(f"{self.names[j]} needs {verb} {self.need[i, j]:.3g} at t = "
                         f"{self.t[i]:.2f} s, where it makes {self.low[i, j]:.3g}.."
                         f"{self.high[i, j]:.3g}")
        share = 100.0 * np.mean(np.any(s != 0, axis=1))
        more = f" (and {len(order) - worst} more)" if len(order) > worst else ""
        return (f"{len(order)} of {len(self.names)} channels short of force over "
                f"{share:.0f} % of the trial: " + "; ".join(parts) + more)


def _model_plant(scenario: Scenario):
    sc = scenario if scenario.plant == "analytic" else scenario.replace(plant="analytic")
    return make_plant(sc, None, 0)


def reference_feasibility(scenario: Scenario, every: float = 0.01, plant=None,
                          reference=None) -> Feasibility | None:
    """The force the scenario's reference needs against what its actuators make, at every
    ``every`` seconds of the trial (``None`` when nothing limits the actuators: an ideal
    actuator without ``force_limit``). ``plant``: a plant with ``mass_matrix(q)`` and
    ``acceleration(t, q, qd, u)`` to use instead of the scenario's analytic model; ``reference``: the
    :class:`~.reference.Reference` if it is built already."""
    _scenario(scenario)
    if isinstance(every, bool) or not (isinstance(every, int | float | np.floating)
                                       and np.isfinite(every) and 0 < every <= scenario.T):
        raise ValueError(f"every must be a positive number of seconds up to the trial's T = "
                         f"{scenario.T:g}, got {every!r}")
    if plant is not None and not _has_model_terms(plant):
        raise ValueError(f"plant must have mass_matrix(q) and acceleration(t, q, qd, u) (the "
                         f"analytic plant's model terms), got {type(plant).__name__}")
    model = scenario.actuator.model(scenario.arm)
    if model is None and not scenario.actuator.force_limit:
        return None
    if reference is None:
        from .reference import build_reference

        reference = build_reference(scenario)
    plant = _model_plant(scenario) if plant is None else plant
    step = max(1, int(round(every / scenario.dt)))
    idx = np.arange(0, reference.t.shape[0], step)
    need = np.array([_need(plant, reference.t[i], reference.xc[i], reference.xcd[i],
                           reference.xcdd[i]) for i in idx])
    low, high = actuator_range(scenario, reference.xc[idx], model)
    return Feasibility(reference.t[idx], need, low, high,
                       tuple(channel_names(scenario.n, scenario.n_base)))


def _has_model_terms(plant) -> bool:
    """Whether ``plant`` has the model terms the check evaluates the need with."""
    return all(callable(getattr(plant, a, None)) for a in ("mass_matrix", "acceleration"))


def _scenario(scenario) -> None:
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a pmarm.Scenario, got {type(scenario).__name__}")


def _states(name: str, x, n: int) -> np.ndarray:
    a = np.atleast_2d(np.asarray(x, float))
    if a.ndim != 2 or a.shape[1] != n:
        raise ValueError(f"{name} must be (samples, {n}): one column per channel of the "
                         f"scenario, got shape {np.shape(x)}")
    return a


def actuator_range(scenario: Scenario, q: np.ndarray, model=None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``low, high (S, n)``: the least and most force (N, N m) the scenario's actuators make at
    the states ``q (S, n)``: ``[F(0 Pa, l), F(p_max, l)]`` on each extensor PMA at its length
    (within the model's length range, as the driver takes it), ``[-limit, limit]`` with an ideal
    actuator's ``force_limit``, ``-inf, inf`` elsewhere. ``model``: the scenario's PMA model,
    if it is built already."""
    _scenario(scenario)
    act = scenario.actuator
    model = act.model(scenario.arm) if model is None else model
    n, nb = scenario.n, scenario.n_base
    q = _states("q", q, n)
    low, high = np.full(q.shape, -np.inf), np.full(q.shape, np.inf)
    if model is not None:
        low[:, nb:], high[:, nb:] = pma_range(model, q[:, nb:])
    elif act.force_limit:
        lim = np.broadcast_to(np.asarray(act.force_limit, float), (n,))
        low[:], high[:] = -lim, lim
    return low, high


def short_channels(scenario: Scenario, u: np.ndarray, q: np.ndarray, model=None) -> str:
    """Which channels a trial commanded beyond what the actuators make, and on what share of
    its steps: ``"pma3 12 %, pma4 8 %"`` (the worst first, at most four; ``""`` for none).
    ``u (S, n)`` the commands, ``q (S, n)`` the measured states they were made at (the lengths
    the pneumatic driver converts at)."""
    low, high = actuator_range(scenario, q, model)
    u = _states("u", u, scenario.n)
    if u.shape != low.shape:
        raise ValueError(f"u and q must have the same samples, got {u.shape[0]} and "
                         f"{low.shape[0]}")
    tol = 1e-6 * np.maximum(1.0, np.abs(u))
    share = np.mean((u < low - tol) | (u > high + tol), axis=0)
    names = channel_names(scenario.n, scenario.n_base)
    worst = [j for j in np.argsort(-share, kind="stable") if share[j] > 0][:4]
    return ", ".join(f"{names[j]} {100 * share[j]:.3g} %" for j in worst)


def _need(plant, t, q, qd, qdd) -> np.ndarray:
    """The input that gives ``qdd`` at ``(t, q, qd)``: the plant's acceleration is affine in
    its input, ``q'' = M^-1 (u - C q' - G - d(t) + J^T F(t))``, so ``u = M (qdd - q''(u = 0))``
    -- every force the plant applies at that instant (springs, gravity, payload, the
    disturbance, a prescribed tip force; its dry friction as its state stands)."""
    return plant.mass_matrix(q) @ (qdd - plant.acceleration(t, q, qd, np.zeros_like(q)))


def notice(scenario: Scenario, plant=None, reference=None) -> str | None:
    """The line the trial loop prints before the first trial when the reference needs force the
    actuators cannot make (``None`` when it does not, when nothing limits them, or when
    ``plant`` has no model terms to check with)."""
    if plant is not None and not _has_model_terms(plant):
        return None
    f = reference_feasibility(scenario, plant=plant, reference=reference)
    if f is None or f.feasible:
        return None
    hints = []
    if scenario.actuator.pneumatic:
        if np.any(f.shortfall < 0):
            hints.append("an extensor PMA cannot pull: raise those PMAs' reference "
                         "(reference.offset, a smaller bend) or lighten the payload")
        if np.any(f.shortfall > 0):
            hints.append("past p_max: raise actuator.p_max or ask those PMAs for less (a shorter "
                         "reference, a lighter payload)")
    else:
        hints.append("raise actuator.force_limit or ask those channels for less")
    hint = "; ".join(hints)
    hint = f" {hint[0].upper()}{hint[1:]}."
    return (f"warning: the reference needs force the actuators cannot make (the model's "
            f"M x_c'' + C x_c' + G + d - J^T F along x_c; no controller can track it there): "
            f"{f.summary()}.{hint}")
