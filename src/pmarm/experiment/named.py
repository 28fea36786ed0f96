"""The registered scenarios, by name (:data:`~pmarm.experiment.scenario.SCENARIOS`): the
paper's simulation and its variants, as constructors of
:class:`~pmarm.experiment.scenario.Scenario` (which inherits them from :class:`NamedScenarios`:
``Scenario.paper()``, ``Scenario.named("contact")``). The first paragraph of each docstring is
the scenario's line in ``pmarm scenario --list`` and docs/scenario.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._defaults import REGISTERED
from .parts import ContactConfig

if TYPE_CHECKING:
    from .scenario import Scenario

__all__ = ["NamedScenarios", "REGISTERED"]


class NamedScenarios:
    """The constructors of the registered scenarios (a base of ``Scenario``)."""

    @classmethod
    def paper(cls) -> Scenario:
        """The paper's simulation (Sec. 5, Table 2, Eqs. (92)-(97)), with the values it leaves
        out chosen in :mod:`pmarm.experiment.scenario` (ERRATA S1-S3; docs/reproduction.md)."""
        return cls()

    @classmethod
    def paper_1khz(cls) -> Scenario:
        """The paper's scenario at a 1 kHz control rate, the plant in 0.5 ms substeps, 30 trials
        (for ``"ilbc_practical"``, docs/learning.md)."""
        return cls(name="paper_1khz", dt=1e-3, physics_dt=5e-4, trials=30)
    @classmethod
    def contact_demo(cls) -> Scenario:
        """The arm held straight above a compliant surface (5000 N/m) on the MuJoCo plant,
        pressing with the ideal static balance force ``F_id = 3 N`` through the online
        impedance loop, 8 trials of ``"ilbc_practical"``.

        The switching term ``k3 tanh(s2/eps)`` is off (``practical.k3 = 0``): against the
        contact it chatters at a third of the sampling rate (about 1 N at 333 Hz). So is the
        elongation term (``practical.stiffness = "fixed"``, ``k_axial = 0``): it assumes a
        reference that repeats, but here the reference follows the measured force, and the
        stretch learned in the free first trial presses the pad from t = 0.2 s in the second; the
        reference then retracts and the peak PMA error stayed at 21-26 mm in trials 4-8
        (without it: 27 mm -> 2 mm by trial 8; both measured with the law before its
        delay-tolerant design, docs/sensors.md).
        """
        base = cls()
        n = base.n
        return base.replace(
            name="contact", plant="mujoco", trials=8,
            reference=base.reference.replace(amplitude=(0.0,) * n, xd_a0=0.0, xd_a1=0.0,
                                             xd_b1=0.0),
            force=base.force.replace(on_plant=False),
            contact=ContactConfig(enabled=True, stiffness=5000.0),
            practical=base.practical.replace(k3=0.0, stiffness="fixed", k_axial=0.0),
        )

    @classmethod
    def contact_analytic(cls) -> Scenario:
        """``contact`` (:meth:`contact_demo`) on the analytic plant: the tip presses a
        Kelvin-Voigt floor of 5000 N/m and 20 N s/m (:class:`~pmarm.plants.AnalyticPlant`'s
        ``surface``), the impedance loop closed online on its measured force."""
        return cls.contact_demo().replace(name="contact_analytic", plant="analytic")

    @classmethod
    def paper_tuned(cls) -> Scenario:
        """The paper's scenario with every controller's gains tuned with equal effort on it
        (:mod:`pmarm.experiment.tuning`: the same compass search, cost and budget of 40 runs
        for each; docs/reproduction.md). The gains are in ``paper_tuned.toml`` beside this
        module, as ``pmarm tune`` wrote them."""
        from importlib import resources

        text = resources.files(__package__).joinpath("paper_tuned.toml").read_text()
        return cls.from_toml_text(text, "the packaged paper_tuned.toml")

    @classmethod
    def realistic(cls) -> Scenario:
        """A lab's arm, every effect at once: three tapered sections on the SCARA base
        (``examples/arms/three_sections_scara.toml``), extensor PMAs through 20 ms chambers,
        lengths measured 3 ms late with 0.1 mm of noise and differentiated velocity, a 0.3 kg
        tool at the tip, 1 N of dry friction in every PMA, stiffness +-15 % and rest length
        +-3 mm from PMA to PMA (one draw from the seed); 1 kHz, 21 trials
        (``examples/realistic.toml``).

        It is what a real arm asks of a controller: the reference keeps to what extensors can
        make (:meth:`~.parts.ReferenceConfig.upper_range`), and the default ``ilbc_practical``
        and the ILC family learn on it (docs/learning.md, "The real arm, all at once").
        """
        from ..plants.variations import PlantVariations
        from .parts import ArmConfig, ReferenceConfig, SectionConfig

        base = cls()
        arm = ArmConfig(sections=(SectionConfig(d=0.04, l_min=0.18, l_max=0.30),
                                  SectionConfig(d=0.035, l_min=0.165, l_max=0.265),
                                  SectionConfig(d=0.028, l_min=0.14, l_max=0.22)),
                        connectors=(0.05, 0.04))
        # the upper part of each section's range, bent by a quarter of it: an extensor cannot
        # pull, and on the default reference (mid-range, bent by half of it) the bent arm's own
        # weight and the payload need up to 11.4 N of pull from the first section's PMAs 1-2
        # (pmarm.experiment.feasibility); here every PMA keeps >= 13 N of push in hand
        ref = ReferenceConfig.upper_range(arm)
        return cls(
            name="realistic", dt=1e-3, physics_dt=5e-4, trials=21, arm=arm, reference=ref,
            actuator=base.actuator.replace(kind="pma"),
            sensor=base.sensor.replace(delay=0.003, position_noise=1e-4,
                                       velocity="differentiated"),
            variations=PlantVariations(payload_mass=0.3, payload_inertia=(1.5e-4, 1.5e-4, 3e-4),
                                       friction=1.0, stiffness_spread=0.15, rest_spread=0.003),
        )

    @classmethod
    def named(cls, name: str) -> Scenario:
        """A registered scenario by name (see :data:`SCENARIOS`)."""
        try:
            return getattr(cls, REGISTERED[name])()
        except KeyError:
            raise ValueError(f"unknown scenario {name!r}; known: {', '.join(REGISTERED)}") from None
