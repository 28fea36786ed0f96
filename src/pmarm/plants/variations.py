"""What makes a real arm differ from its nominal model, as scenario data (``[variations]``).

A lab's arm carries a tool, its muscles are not alike (stiffness and rest length spread from
one PMA to the next), their elasticity hardens away from rest (stretched or squeezed), their braids rub (dry
friction), they age from one trial to the next (a stiffness that drifts), and the world pushes
on the tip in ways that never repeat. :class:`PlantVariations` holds all of it; every field's
default is the nominal arm, so a scenario without ``[variations]`` is the plant as before, bit
for bit. :meth:`PlantVariations.plant_arguments` turns it into the arguments of
:class:`~pmarm.plants.AnalyticPlant` (and of :class:`~pmarm.plants.mujoco.MujocoPlant` where
MuJoCo has the notion) for one trial: the spreads are drawn once from the scenario's seed (the
same arm in every trial), the random tip force per trial from its own stream of the seed.
Everything runs inside the plant's kernel, so the compiled trial loop and the Python loop
simulate it alike (docs/scenario.md lists the keys).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._config import Config, param, rule

__all__ = ["PlantVariations", "variation_generator", "random_tip_force"]

#: spawn keys of the seed's streams: sensor noise uses (1, trial)
_SPREAD_STREAM = 2
_FORCE_STREAM = 3


def variation_generator(seed: int, trial: int | None = None) -> np.random.Generator:
    """The generator of the arm's spreads (``trial=None``: drawn once per scenario) or of
    trial ``trial``'s random tip force: streams of the scenario's seed of their own
    (``SeedSequence(seed, spawn_key=(2,))``, ``(3, trial)``), apart from the plant's and the
    sensor's draws, so turning a variation on changes nothing else."""
    key = (_SPREAD_STREAM,) if trial is None else (_FORCE_STREAM, int(trial))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=key))


def random_tip_force(std, bandwidth: float, T: float, rng: np.random.Generator
                     ) -> tuple[np.ndarray, float]:
    """A band-limited random force on ``[0, T]``: ``(samples (m, 3), dt)``, each world axis
    white Gaussian noise through a 2nd-order Butterworth low-pass at ``bandwidth`` Hz, scaled
    so that its stationary standard deviation is ``std[axis]`` N, sampled every
    ``1 / (20 bandwidth)`` s (the kernel interpolates linearly). The filter runs ``5 /
    bandwidth`` s before ``t = 0``, so the force is stationary from the start."""
    from scipy.signal import butter, sosfilt

    std = np.asarray(std, float)
    step = 1.0 / (20.0 * bandwidth)
    lead = int(math.ceil(5.0 / (bandwidth * step)))
    m = int(math.ceil(T / step)) + 2
    sos = butter(2, bandwidth, fs=1.0 / step, output="sos")
    impulse = np.zeros(20 * lead)
    impulse[0] = 1.0
    gain = math.sqrt(float(np.sum(sosfilt(sos, impulse) ** 2)))  # output std per unit input
    white = rng.standard_normal((lead + m, 3))
    out = sosfilt(sos, white, axis=0)[lead:] * (std / gain)
    return np.ascontiguousarray(out), step


@dataclass(frozen=True)
class PlantVariations(Config):
    """How the simulated arm differs from its nominal model (``[variations]``; every default is
    the nominal arm). Per-PMA settings hold 4 entries per section (PMA 1..4N), or nothing for
    the same value on every PMA."""

    payload_mass: float = param(0.0, check="nonneg", unit="kg",
                                doc="a payload fixed at the tip plate's centre (a tool)")
    payload_inertia: tuple = param((0.0, 0.0, 0.0), check="nonneg", length=3, unit="kg m^2",
                                   doc="the payload's principal inertia about its centre, in the "
                                       "tip plate's frame (x, y in the plate, z along its normal)")
    stiffness_scale: tuple = param((), auto=True, check="positive", unit="1",
                                   doc="per-PMA factor on analytic.pma_stiffness; empty = 1 on "
                                       "every PMA")
    stiffness_spread: float = param(0.0, check="nonneg", unit="1",
                                    doc="each PMA's stiffness times 1 + a uniform draw in "
                                        "[-spread, spread], drawn once from the seed (< 1)")
    rest_offset: tuple = param((), auto=True, check="finite", unit="m",
                               doc="per-PMA shift of the rest length from its section's l_rest; "
                                   "empty = 0")
    rest_spread: float = param(0.0, check="nonneg", unit="m",
                               doc="each PMA's rest length plus a uniform draw in [-spread, "
                                   "spread], drawn once from the seed")
    hardening: float = param(0.0, check="nonneg", unit="1",
                             doc="h of the hardening spring k(l) = k (1 + h xi^2), xi = (l - "
                                 "l_rest) / (l_max - l_rest); 0 = linear (analytic plant only)")
    friction: float = param(0.0, check="nonneg", unit="N",
                            doc="Coulomb level F_c of each PMA's dry friction (Dahl model, its "
                                "state carried through the trial); 0 = none")
    friction_stiffness: float = param(2e4, check="positive", unit="N/m",
                                      doc="pre-sliding stiffness sigma_0 of the dry friction "
                                          "(F_c / sigma_0 of travel before it slides)")
    stiffness_drift: float = param(0.0, check="finite", unit="1",
                                   doc="every PMA's stiffness times (1 + drift)^(k - 1) in trial "
                                       "k: an arm that ages between trials (> -1)")
    tip_force_std: tuple = param((0.0, 0.0, 0.0), check="nonneg", length=3, unit="N",
                                 doc="standard deviation of a band-limited random force on the "
                                     "tip along world X, Y, Z, drawn anew in every trial "
                                     "(never repeats); 0 = none")
    tip_force_bandwidth: float = param(2.0, check="positive", unit="Hz",
                                       doc="bandwidth of the random tip force (2nd-order "
                                           "Butterworth)")

    @rule
    def spread_below_one(self) -> None:
        """`stiffness_spread` < 1 and `stiffness_drift` > -1 (a stiffness stays positive)."""
        if not self.stiffness_spread < 1:
            raise ValueError(f"stiffness_spread must be < 1 (a PMA's stiffness stays positive), "
                             f"got {self.stiffness_spread!r}")
        if not self.stiffness_drift > -1:
            raise ValueError(f"stiffness_drift must be > -1 (a PMA's stiffness stays positive), "
                             f"got {self.stiffness_drift!r}")

    @rule
    def a_payload_is_a_body(self) -> None:
        """`payload_inertia` is that of a body: each principal moment at most the sum of the
        other two, and none without `payload_mass` > 0."""
        a, b, c = self.payload_inertia
        if any(self.payload_inertia) and not self.payload_mass > 0:
            raise ValueError(f"payload_inertia = {list(self.payload_inertia)} needs a "
                             f"payload_mass > 0")
        tol = 1e-12 * (a + b + c)
        if a > b + c + tol or b > a + c + tol or c > a + b + tol:
            raise ValueError(f"payload_inertia = {list(self.payload_inertia)} is no body's: each "
                             f"principal moment must be at most the sum of the other two")

    rules = (spread_below_one, a_payload_is_a_body)

    def stiffness(self, k: float, n_pma: int, seed: int, trial: int) -> np.ndarray:
        """Each PMA's stiffness (N/m) in trial ``trial`` (from 0) for a nominal ``k``."""
        scale = np.asarray(self.stiffness_scale or (1.0,) * n_pma, float)
        draw = variation_generator(seed).uniform(-1.0, 1.0, (2, n_pma))[0]
        return k * scale * (1.0 + self.stiffness_spread * draw) * (
            1.0 + self.stiffness_drift) ** int(trial)

    def rest_shift(self, n_pma: int, seed: int) -> np.ndarray:
        """Each PMA's rest-length shift (m)."""
        offset = np.asarray(self.rest_offset or (0.0,) * n_pma, float)
        draw = variation_generator(seed).uniform(-1.0, 1.0, (2, n_pma))[1]
        return offset + self.rest_spread * draw

    def plant_arguments(self, n_pma: int, k: float, seed: int, trial: int, T: float) -> dict:
        """The keyword arguments of :class:`~pmarm.plants.AnalyticPlant` for trial ``trial``
        (from 0) of an arm of ``n_pma`` PMAs with nominal stiffness ``k``, a trial of ``T``
        seconds; ``{}`` for the nominal arm."""
        out: dict = {}
        if self.stiffness_scale or self.stiffness_spread or self.stiffness_drift:
            out["pma_stiffness"] = self.stiffness(k, n_pma, seed, trial)
        if self.rest_offset or self.rest_spread:
            out["rest_offset"] = self.rest_shift(n_pma, seed)
        if self.hardening:
            out["hardening"] = self.hardening
        if self.payload_mass or any(self.payload_inertia):
            out["payload"] = (self.payload_mass, self.payload_inertia)
        if self.friction:
            out["friction"] = (self.friction, self.friction_stiffness)
        if any(self.tip_force_std):
            out["random_force"] = random_tip_force(self.tip_force_std, self.tip_force_bandwidth,
                                                   T, variation_generator(seed, trial))
        return out
