"""The lever rule: per-section gains that follow the arm's geometry, never a plant parameter.

Section ``i``'s lever is ``(R_i / d_i)^1.5``, ``R_i`` the straight mid-range arm's length from
the section's base to the tip (connectors included) and ``d_i`` its PMA radius. The mass of
the section's bending mode in PMA-length coordinates grows like (outboard mass)
``(R_i / d_i)^2``; the exponent 1.5 is measured (docs/learning.md, "Long arms"). The
low-frequency damping of ``ilbc_practical`` and of the ILC family's feedback, and the cap on
``ilbc_practical``'s bending stiffness, are a constant per unit of lever.
"""

from __future__ import annotations

__all__ = ["levers", "DAMPING_PER_LEVER", "BENDING_PER_LEVER"]

#: ``ilbc_practical``'s low-frequency damping (N s/m) per unit of ``(R_i / d_i)^1.5``: section
#: ``i`` gets ``DAMPING_PER_LEVER (R_i / d_i)^1.5`` on its PMAs, ``R_i`` the straight mid-range
#: arm's length from the section's base to the tip (connectors included) and ``d_i`` its PMA
#: radius. The mass of the section's bending mode in PMA-length coordinates grows like
#: (outboard mass) ``(R_i / d_i)^2``; the exponent 1.5 is measured (docs/learning.md, "Long
#: arms"); 19.7 gives the paper arm's first section 1000 N s/m.
DAMPING_PER_LEVER = 19.7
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
