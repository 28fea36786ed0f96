"""The robustness family: one scenario on plants it was not tuned for, and what learning did.

:func:`robustness_family` perturbs the plant of a scenario one way at a time -- the PMAs' axial
stiffness x0.15, x0.3, x3; every mass x0.5, x2; the PMA damping x0.3, x3; the lumped
disturbance x3; a disturbance whose phase changes from trial to trial; the variations of a real
arm (:data:`VARIATIONS`: a payload, PMAs that differ, hardening springs with dry friction, a
stiffness that drifts, all of them together, a tip force that never repeats) -- and adds the
MuJoCo plant. Nothing of the controller changes between cases: that is the point.

:func:`learning_summary` reduces a run to the figures docs/learning.md tabulates (peak PMA
error on ``[rho, T]`` at chosen trials, samples at ``psi``, aborted trials, the input's growth,
the stiffness estimates) and :func:`shortfalls` lists the learning criteria a run misses.
:func:`true_elongation_stiffness` is what the plant is built with, for reporting only:
controllers never see it.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..plants.variations import PlantVariations
from .results import metrics, trial_numbers
from .scenario import Scenario

__all__ = ["robustness_family", "learning_summary", "shortfalls", "true_elongation_stiffness",
           "on_real_arm", "VARIATIONS"]


def robustness_family(base: Scenario | None = None, *, mujoco: bool = True,
                      variations: bool = True) -> dict[str, Scenario]:
    """``{case name: scenario}``: ``base`` (default ``Scenario.paper_1khz()``) and its plant
    perturbed one way at a time; ``variations`` adds the plant variations of a real arm
    (:data:`VARIATIONS`), ``mujoco`` the physics-engine plant."""
    b = Scenario.paper_1khz() if base is None else base
    if not isinstance(b, Scenario):
        raise ValueError(f"base must be a pmarm.Scenario or None, got {type(b).__name__}")
    a, d = b.analytic, b.disturbance
    cases = {"nominal": b}
    for f in (0.15, 0.3, 3.0):
        cases[f"PMA stiffness x{f:g}"] = b.replace(analytic=a.replace(
            pma_stiffness=f * a.pma_stiffness))
    for f in (0.5, 2.0):
        cases[f"masses x{f:g}"] = b.replace(analytic=a.replace(mass_scale=f * a.mass_scale))
    for f in (0.3, 3.0):
        cases[f"PMA damping x{f:g}"] = b.replace(analytic=a.replace(
            pma_damping=f * a.pma_damping))
    cases["disturbance x3"] = b.replace(disturbance=d.replace(
        offset=3 * d.offset, slope=3 * d.slope, amplitude=3 * d.amplitude))
    cases["disturbance phase per trial"] = b.replace(disturbance=d.replace(
        amplitude=0.2, frequency=1.3, random_phase=True))
    if variations:  # what a real arm adds (PlantVariations), one at a time, then together
        for name, v in VARIATIONS.items():
            cases[name] = b.replace(variations=v)
    if mujoco:
        cases["MuJoCo plant"] = b.replace(plant="mujoco")
    return cases


#: the plant variations of :func:`robustness_family` (:class:`~pmarm.plants.PlantVariations`):
#: a tool at the tip, muscles that differ, springs that harden and braids that rub, an arm that
#: stiffens 1 % per trial, all of these together, and a tip force that never repeats
VARIATIONS = {
    "payload 0.4 kg": PlantVariations(payload_mass=0.4, payload_inertia=(2e-4, 2e-4, 4e-4)),
    "PMA spread: stiffness +-20 %, rest +-5 mm": PlantVariations(stiffness_spread=0.2,
                                                                  rest_spread=0.005),
    "hardening springs h = 2, dry friction 1.5 N": PlantVariations(hardening=2.0, friction=1.5),
    "stiffness drift +1 %/trial": PlantVariations(stiffness_drift=0.01),
    "all of these together": PlantVariations(
        payload_mass=0.4, payload_inertia=(2e-4, 2e-4, 4e-4), stiffness_spread=0.2,
        rest_spread=0.005, hardening=2.0, friction=1.5, stiffness_drift=0.01),
    "random tip force 0.3 N, 2 Hz (never repeats)": PlantVariations(
        tip_force_std=(0.3, 0.3, 0.3), tip_force_bandwidth=2.0),
}


def on_real_arm(sc: Scenario, delay: float | None = None) -> Scenario:
    """``sc``'s arm and base with everything the ``realistic`` scenario adds to its own arm:
    extensor PMAs through 20 ms chambers, a late, noisy, differentiated measurement (``delay``
    s; default 3 ms, 2 ms on four sections or more), the 0.3 kg payload, dry friction and PMAs
    that differ, on the offsets and amplitudes extensors can push along
    (:meth:`~.parts.ReferenceConfig.upper_range`; the reference's other settings kept)."""
    if not isinstance(sc, Scenario):
        raise ValueError(f"sc must be a pmarm.Scenario, got {type(sc).__name__}")
    real = Scenario.named("realistic")
    if delay is None:
        delay = 0.002 if sc.arm.n_sections >= 4 else real.sensor.delay
    up = type(sc.reference).upper_range(sc.arm, sc.n_base)
    return sc.replace(actuator=real.actuator, variations=real.variations,
                      sensor=real.sensor.replace(delay=delay),
                      reference=sc.reference.replace(offset=up.offset, amplitude=up.amplitude))


def true_elongation_stiffness(sc: Scenario) -> float | None:
    """The static stiffness of a section's elongation per PMA (N/m) that the scenario's plant
    is built with: the PMA spring, plus on MuJoCo a quarter of each section's axial joint
    (a section's slide shared by its four PMAs). For reporting only. ``None`` where the plant's
    variations leave no one stiffness to compare with (spread, hardening, friction, drift)."""
    v = sc.variations
    if (v.stiffness_scale or v.stiffness_spread or v.hardening or v.friction
            or v.stiffness_drift):
        return None
    k = sc.analytic.pma_stiffness
    if sc.plant == "mujoco":
        from ..plants.mujoco import AXIAL_STIFFNESS

        k += AXIAL_STIFFNESS / 4
    return float(k)


def learning_summary(ds: xr.Dataset, at: tuple[int, ...] = (0, 10, 20)) -> dict:
    """The learning figures of one run (``run_trials`` output).

    ``at`` are *positions* of trials in the run, from 0 like ``isel(trial=...)`` (the default
    ``(0, 10, 20)`` is trials 1, 11 and 21 of a 21-trial run). ``e`` the peak PMA ``|s1|`` on
    ``[rho, T]`` at those positions (keyed by them), ``factor`` (first over last of them),
    ``psi_samples``, ``aborted`` (trial numbers, from 1 like the ``trial`` coordinate), ``u`` max
    ``|u|`` per trial (an array by position), ``u_ratio`` (at ``at[-1]`` over trial 2, position 1:
    the first trial after an update), ``rejected`` (numbers, from 1, of the trials the learner
    rejected), ``step`` (the last learning step) and ``k_axial`` (the last stiffness estimate
    per section) where the controller reports them."""
    m = metrics(ds)
    n = ds.sizes["trial"]
    bad = [k for k in at if not 0 <= k < n]
    if bad:
        raise ValueError(f"at must be positions of trials in the run (0..{n - 1}: trials 1..{n}), "
                         f"got {bad}")
    number = ds["trial"].values if "trial" in ds.coords else trial_numbers(n)  # from 1
    e = m["max_s1_pma"].values
    u = np.fmax(m["max_u_pma"].values, m["max_u_scara"].values)
    out = {
        "e": {k: float(e[k]) for k in at},
        "factor": float(e[at[0]] / e[at[-1]]),
        "psi_samples": int(m["psi_violations"].sum()),
        "aborted": [int(k) for k, s in zip(number, ds["status"].values, strict=True) if s != "ok"],
        "u": u,
        "u_ratio": float(u[at[-1]] / u[1]) if n > 1 else float("nan"),
        "rejected": [], "step": float("nan"), "k_axial": None,
    }
    if "learning" in ds:
        out["rejected"] = [int(k) for k, s in zip(number, ds["learning"].values, strict=True)
                           if s != "learned"]
    if "learning_step" in ds:
        out["step"] = float(ds["learning_step"].values[-1])
    if "k_axial" in ds:
        out["k_axial"] = ds["k_axial"].values[-1].copy()
    return out


def shortfalls(summary: dict, *, factor: float = 10.0, u_growth: float = 1.5,
               abort_after: int = 3) -> list[str]:
    """The learning criteria a :func:`learning_summary` misses (empty when it meets them all):
    a reduction of at least ``factor``, no sample at ``psi``, no aborted trial after trial
    ``abort_after`` (a trial number, from 1: the first three trials may end early), max ``|u|``
    of the last trial at most ``u_growth`` times trial 2's."""
    out = []
    if not summary["factor"] >= factor:
        out.append(f"error reduced {summary['factor']:.3g}x, fewer than {factor:g}x")
    if summary["psi_samples"]:
        out.append(f"{summary['psi_samples']} samples at psi")
    late = [k for k in summary["aborted"] if k > abort_after]
    if late:
        out.append(f"aborted trials after trial {abort_after}: {late}")
    if not summary["u_ratio"] <= u_growth:
        out.append(f"max |u| grew {summary['u_ratio']:.3g}x over trial 2 (limit {u_growth:g}x)")
    return out
