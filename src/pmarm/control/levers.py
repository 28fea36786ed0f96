"""The lever rule: per-section gains that follow the arm's geometry, never a plant parameter.

Section ``i``'s lever is ``(R_i / d_i)^1.5``, ``R_i`` the straight mid-range arm's length from
the section's base to the tip (connectors included) and ``d_i`` its PMA radius. The mass of
the section's bending mode in PMA-length coordinates grows like (outboard mass)
``(R_i / d_i)^2``; the exponent 1.5 is measured (docs/learning.md, "Long arms"). The
low-frequency damping of ``ilbc_practical`` and of the ILC family's feedback, and the cap on
``ilbc_practical``'s bending stiffness, are a constant per unit of lever.
"""

from __future__ import annotations

__all__ = ["levers", "per_lever", "DAMPING_PER_LEVER", "OUTER_DAMPING_PER_LEVER",
           "BENDING_PER_LEVER"]

#: ``ilbc_practical``'s low-frequency damping (N s/m) per unit of ``(R_i / d_i)^1.5``: section
#: ``i`` gets ``DAMPING_PER_LEVER (R_i / d_i)^1.5`` on its PMAs, ``R_i`` the straight mid-range
#: arm's length from the section's base to the tip (connectors included) and ``d_i`` its PMA
#: radius. The mass of the section's bending mode in PMA-length coordinates grows like
#: (outboard mass) ``(R_i / d_i)^2``; the exponent 1.5 is measured (docs/learning.md, "Long
#: arms"); 19.7 gives the paper arm's first section 1000 N s/m.
DAMPING_PER_LEVER = 19.7
#: the same on every section but the first (:func:`per_lever`). The whirl the damping exists for
#: is the first section's bending, the whole arm swinging on it (docs/learning.md, "Long arms");
#: an outer section's bending modes are faster, and there the damper, low-passed at
#: ``f_damping``, is mostly a stiffness ``2 pi f_damping c`` that a late measurement
#: destabilises: with 19.7 on every section, four sections behind extensor PMAs (20 ms
#: chambers) with a 2 ms late, differentiated measurement oscillated at 12-16 Hz in their outer
#: sections and ended every trial at psi; with 13.8 on the outer sections they hold, and the
#: long arms' whirl stays damped (docs/learning.md, "The real arm, all at once").
OUTER_DAMPING_PER_LEVER = 13.8
#: ``ilbc_practical``'s cap on the barrier's bending stiffness (N/m) per unit of ``(R_i /
#: d_i)^1.5``: a long arm under its tip load loses up to 13 N/m per unit in bending (the
#: open-loop stiffness of bench_modes.py), and 20 keeps the linearised loop stable at
#: ``psi_inf`` on 1-4 sections (docs/sensors.md).
BENDING_PER_LEVER = 20.0


def levers(arm) -> list[float]:
    """``(R_i / d_i)^1.5`` of every section of ``arm`` (anything with ``sections``, each with
    ``d``, ``l_min`` and ``l_max``, and ``connectors``: an
    :class:`~pmarm.experiment.scenario.ArmConfig` or a :class:`~pmarm.kinematics.Arm`):
    ``R_i`` the straight mid-range arm's length from the section's base to the tip
    (connectors included), ``d_i`` its PMA radius."""
    secs, conn = arm.sections, arm.connectors
    return [((sum(0.5 * (s.l_min + s.l_max) for s in secs[i:]) + sum(conn[i:])) / secs[i].d) ** 1.5
            for i in range(len(secs))]


def per_lever(arm, first: float, outer: float | None = None) -> list[float]:
    """A gain per section of ``arm`` by the lever rule: ``first (R_1 / d_1)^1.5`` on the first
    section and ``outer (R_i / d_i)^1.5`` on every other (``outer`` default: ``first``)."""
    outer = first if outer is None else outer
    return [(first if i == 0 else outer) * v for i, v in enumerate(levers(arm))]
