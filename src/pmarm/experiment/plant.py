"""The plant a scenario describes, trial by trial (the analytic plant or MuJoCo, with the
scenario's disturbance, tip force, surface and plant variations)."""

from __future__ import annotations

import numpy as np

from ..plants.analytic import AnalyticPlant
from ..plants.base import Plant
from .scenario import Scenario

__all__ = ["make_plant"]


def make_plant(scenario: Scenario, rng: np.random.Generator | None = None, trial: int = 0
               ) -> Plant:
    """The scenario's plant (``scenario.plant``) for trial ``trial`` (from 0), with a per-trial
    disturbance phase if asked and the scenario's plant variations (``scenario.variations``:
    the arm's spreads drawn once from the seed, the drift and the random tip force of this
    trial)."""
    phase = 0.0
    if scenario.disturbance.random_phase and rng is not None:
        phase = float(rng.uniform(0.0, 2 * np.pi))
    varied = scenario.variations.plant_arguments(4 * scenario.arm.n_sections,
                                                 scenario.analytic.pma_stiffness, scenario.seed,
                                                 trial, scenario.T)
    if scenario.plant == "mujoco":
        from ..plants.mujoco import MujocoPlant

        return MujocoPlant(scenario.arm_model(), scenario.analytic,
                           disturbance=scenario.disturbance, tip_force=scenario.force,
                           disturbance_phase=phase, n_disks=scenario.mujoco_disks,
                           physics_dt=scenario.physics_dt, base=scenario.base.kind,
                           axial_rest="l_rest" if scenario.actuator.pneumatic else "nominal",
                           surface=_surface(scenario), **varied)
    return AnalyticPlant(scenario.arm_model(), scenario.analytic, disturbance=scenario.disturbance,
                         tip_force=scenario.force, physics_dt=scenario.physics_dt,
                         disturbance_phase=phase, base=scenario.base.kind, surface=_surface(scenario),
                         **varied)


def _surface(scenario: Scenario) -> tuple[float, float, float] | None:
    c = scenario.contact
    return (c.gap, c.stiffness, c.damping) if c.enabled else None
