"""The experiment configuration: one frozen, validated :class:`Scenario` per experiment.

``Scenario.paper()`` is the simulation of Sec. 5 (Table 2, Eqs. (92)-(97)) with the values the
paper leaves out chosen once, here (ERRATA S1-S3). Channels: SCARA joints 1-2, then PMA 1-8
(section 1, then section 2), as in Eqs. (95)-(96).
"""

from __future__ import annotations

import math
import numbers
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._config import Config, param
from .._io import write_atomic
from ..control.barrier import Bound
from ..kinematics import Arm, Section
from ..kinematics.arm import PAPER_CONNECTOR, PAPER_D, PAPER_L_MAX, PAPER_L_MIN
from ..plants.analytic import AnalyticParams, Disturbance, TipForce
from ..plants.mujoco import DEFAULT_DISKS
from ..sensors import delay_steps

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "SectionConfig", "ArmConfig", "BaseConfig", "ReferenceConfig", "BarrierConfig",
    "ILBCConfig", "IILSMCConfig", "PDConfig", "PracticalConfig", "ContactConfig", "SensorConfig",
    "ActuatorConfig", "ComputedTorqueConfig", "RecordConfig",
    "ILCFeedbackConfig", "ILCPDConfig", "NormOptimalConfig", "GradientILCConfig",
    "CHANNEL_DEFAULTS", "BELOW_NYQUIST", "channel_defaults",
    "Scenario", "SCENARIOS",
]

#: Per-channel settings whose default follows the arm and the base (field path, value per base
#: joint, values on the four PMAs of every section). ``("range", f)`` is ``l_min + f (l_max -
#: l_min)`` of each section, ``("span", f)`` is ``f (l_max - l_min)`` and ``("lever", c)`` is
#: ``c (R_i / d_i)^1.5`` (:func:`levers`); the lengths are the fractions of the
#: paper's arm (Eqs. (95)-(96), ERRATA S1) -- ``q0`` 0.19 m, ``x_c`` 0.215 -+ 0.05 m on
#: [0.165, 0.265] m. Gains are Table 2's (ERRATA C8 for IILSMC), repeated per section.
_W1, _W2 = math.pi / 25, math.pi / 50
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
CHANNEL_DEFAULTS = (
    ("q0", (0.0, 0.0), ("range", 0.25)),
    ("qd0", (0.0, 0.0), (0.0,) * 4),
    ("reference.offset", (0.0, 0.0), ("range", 0.5)),
    ("reference.amplitude", (1.0, 1.0), ("span", -0.5)),
    ("reference.omega", (_W2, _W2), (_W1, _W1, _W2, _W2)),
    ("iilsmc.c1", (2.0, 2.0), (3.0,) * 4),
    ("iilsmc.gamma", (1000.0, 200.0), (100.0,) * 4),
    ("iilsmc.k1", (10.0, 10.0), (8.0,) * 4),
    ("pd.P", (1e-4, 1e-4), (1e-3,) * 4),
    ("pd.D", (1e-2, 1e-2), (1e-1,) * 4),
    ("practical.L", (2.5, 2.5), (7.5,) * 4),
    ("practical.damping", (0.0, 0.0), ("lever", DAMPING_PER_LEVER)),
    ("practical.bending_stiffness", (0.0, 0.0), ("lever", BENDING_PER_LEVER)),
)

#: the frequencies (Hz) a scenario keeps below the Nyquist frequency ``1 / (2 dt)`` of its
#: control step (the zero-phase filters and the damping run on the sampled records)
BELOW_NYQUIST = ("practical.f_learn", "practical.f_feedback", "practical.f_damping",
                 "ilc_feedback.f_damping", "ilc_pd.cutoff", "ilc_norm_optimal.cutoff",
                 "ilc_norm_optimal.f_excitation", "ilc_gradient.cutoff")


def levers(arm: ArmConfig) -> list[float]:
    """``(R_i / d_i)^1.5`` of every section: ``R_i`` the straight mid-range arm's length from the
    section's base to the tip (connectors included), ``d_i`` its PMA radius."""
    secs, conn = arm.sections, arm.connectors
    return [((sum(0.5 * (s.l_min + s.l_max) for s in secs[i:]) + sum(conn[i:])) / secs[i].d) ** 1.5
            for i in range(len(secs))]


def channel_defaults(arm: ArmConfig, n_base: int) -> dict[str, tuple]:
    """The default of every per-channel setting for ``arm`` on a base with ``n_base`` joints
    (:data:`CHANNEL_DEFAULTS`): ``{field path: tuple of n_base + 4N values}``."""
    out = {}
    lever = levers(arm)
    for path, joints, pma in CHANNEL_DEFAULTS:
        values = list(joints[:n_base])
        for i, sec in enumerate(arm.sections):
            if pma[0] == "range":
                values += [sec.build().fraction(pma[1])] * 4
            elif pma[0] == "span":
                values += [round(pma[1] * (sec.l_max - sec.l_min), 12)] * 4
            elif pma[0] == "lever":
                values += [round(pma[1] * lever[i], 6)] * 4
            else:
                values += list(pma)
        out[path] = tuple(values)
    return out


def _channel_setting(sc: Scenario, path: str, changes: dict | None = None) -> tuple:
    """The per-channel setting at ``path`` (``"q0"``, ``"pd.P"``) of ``sc``, or of the table
    that ``changes`` (field name -> new value) is about to put there."""
    changes = changes or {}
    head, _, leaf = path.rpartition(".")
    if not head:
        return changes.get(leaf, getattr(sc, leaf))
    return getattr(changes.get(head, getattr(sc, head)), leaf)


def _with_channel_settings(sc: Scenario, values: dict, changes: dict) -> dict:
    """``changes`` (field name -> new value) with the per-channel ``values`` ({path: tuple})
    added: a nested path replaces its field in the table ``changes`` already holds, or in
    ``sc``'s."""
    subs: dict[str, dict] = {}
    for path, value in values.items():
        head, _, leaf = path.rpartition(".")
        if head:
            subs.setdefault(head, {})[leaf] = value
        else:
            changes[leaf] = value
    for head, leaves in subs.items():
        try:
            changes[head] = changes.get(head, getattr(sc, head)).replace(**leaves)
        except ValueError as exc:
            raise ValueError(f"{head}.{exc}") from None
    return changes


@dataclass(frozen=True)
class SectionConfig(Config):
    """One section's geometry (m): PMA pitch radius ``d``, length range ``[l_min, l_max]`` and
    the PMAs' unloaded length ``l_rest`` (0: ``l_min + 0.25 (l_max - l_min)``, the paper arm's
    0.19 m). See :class:`pmarm.kinematics.Section`."""

    d: float = param(PAPER_D, check="positive", unit="m",
                     doc="radius of the circle the section's four PMAs sit on (Sec. 2.1)")
    l_min: float = param(PAPER_L_MIN, check="positive", unit="m",
                         doc="shortest PMA length (Eq. (96): 0.215 - 0.05)")
    l_max: float = param(PAPER_L_MAX, check="positive", unit="m",
                         doc="longest PMA length (Eq. (96): 0.215 + 0.05)")
    l_rest: float = param(0.0, check="nonneg", unit="m",
                          doc="unloaded length of the section's PMAs (the plants' spring rest); "
                              "0 = a quarter of the way up the range")

    also_checked = ("`l_max` > `l_min`.",
                    "`l_rest` is 0 or lies in [`l_min`, `l_max`].")

    def _check(self) -> None:
        if not self.l_max > self.l_min:
            raise ValueError(f"l_max must be greater than l_min, got l_min={self.l_min}, "
                             f"l_max={self.l_max}")
        if self.l_rest and not self.l_min <= self.l_rest <= self.l_max:
            raise ValueError(f"l_rest must lie in [l_min, l_max] = [{self.l_min:g}, "
                             f"{self.l_max:g}] m (or be 0: a quarter up the range), got "
                             f"{self.l_rest:g}")

    def build(self) -> Section:
        return Section(self.d, self.l_min, self.l_max, self.l_rest or None)


#: keys of the ``[arm]`` shorthand for identical sections
_UNIFORM = ("n_sections", "d", "l_min", "l_max", "l_rest", "connector")


@dataclass(frozen=True)
class ArmConfig(Config):
    """The arm: ``sections`` (one ``[[arm.sections]]`` table each, base to tip) joined by
    rigid ``connectors`` (m, one between each pair; empty: 0.05 m each).

    A TOML file may instead describe identical sections with ``n_sections``, ``d``, ``l_min``,
    ``l_max``, ``l_rest`` and ``connector`` (:meth:`uniform`).
    """

    sections: tuple = param((SectionConfig(), SectionConfig()), check=None, item=SectionConfig,
                            item_label="section",
                            doc="the sections, base to tip: one [[arm.sections]] table each, at "
                                "least one (default: two of the paper's)")
    connectors: tuple = param((), check="nonneg", auto=True, unit="m",
                              doc="rigid connector lengths, one between each pair of sections "
                                  "(N - 1 entries); empty = 0.05 m each")

    also_checked = ("`connectors` has one entry fewer than there are sections.",
                    "the shorthand for identical sections and `[[arm.sections]]` tables are not "
                    "mixed, nor `connector` and `connectors`.")

    def _check(self) -> None:
        n = len(self.sections)
        if not self.connectors:
            object.__setattr__(self, "connectors", (PAPER_CONNECTOR,) * (n - 1))
        if len(self.connectors) != n - 1:
            raise ValueError(f"connectors must have {n - 1} entries (one between each pair of "
                             f"the {n} sections), got {len(self.connectors)}")

    @property
    def n_sections(self) -> int:
        return len(self.sections)

    @classmethod
    def uniform(cls, n_sections: int = 2, *, d: float = PAPER_D, l_min: float = PAPER_L_MIN,
                l_max: float = PAPER_L_MAX, l_rest: float = 0.0,
                connector: float = PAPER_CONNECTOR) -> ArmConfig:
        """``n_sections`` identical sections joined by connectors of one length."""
        if isinstance(n_sections, bool) or not isinstance(n_sections, int) or n_sections < 1:
            raise ValueError(f"n_sections must be a whole number >= 1, got {n_sections!r}")
        sec = SectionConfig(d=d, l_min=l_min, l_max=l_max, l_rest=l_rest)
        if not (isinstance(connector, numbers.Real) and math.isfinite(connector)
                and connector >= 0):
            raise ValueError(f"connector must be a finite number >= 0, got {connector!r}")
        return cls(sections=(sec,) * n_sections, connectors=(float(connector),) * (n_sections - 1))

    @classmethod
    def from_dict(cls, data, path: str = ""):
        if isinstance(data, dict) and any(k in data for k in _UNIFORM):
            short = {k: data[k] for k in _UNIFORM if k in data}
            rest = {k: v for k, v in data.items() if k not in _UNIFORM}
            if "sections" in rest:
                raise ValueError(f"{path}{next(iter(short))} belongs to the shorthand for "
                                 f"identical sections ({', '.join(_UNIFORM)}); with "
                                 f"[[{path}sections]] give each section's values in its table "
                                 f"and the connector lengths as {path}connectors")
            if "connector" in short and "connectors" in rest:
                raise ValueError(f"give {path}connector (one length) or {path}connectors (a "
                                 f"list), not both")
            try:
                base = cls.uniform(**short)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{path}{exc}") from None
            data = {"sections": [sc.to_dict() for sc in base.sections],
                    "connectors": rest.pop("connectors", list(base.connectors)), **rest}
        try:
            return super().from_dict(data, path)
        except ValueError as exc:
            if str(exc).startswith(f"unknown setting {path}"):
                raise ValueError(f"{exc}; or the shorthand for identical sections: "
                                 f"{', '.join(_UNIFORM)}") from None
            raise

    def build(self) -> Arm:
        return Arm(tuple(s.build() for s in self.sections), self.connectors)


@dataclass(frozen=True)
class BaseConfig(Config):
    """What the arm stands on: ``"scara"`` (Sec. 5: a 2-DOF SCARA whose joints are the first two
    channels; its links in ``analytic``) or ``"fixed"`` (Fig. 1: the arm base is the world
    frame; the channels are the PMAs alone)."""

    kind: str = param("scara", check=None, choices=("scara", "fixed"), unit="-",
                      doc="a 2-DOF SCARA whose joints are channels 1-2 (Sec. 5, Remark 11), or "
                          "a fixed base (Fig. 1)")

    @property
    def n_joints(self) -> int:
        return 2 if self.kind == "scara" else 0


@dataclass(frozen=True)
class ReferenceConfig(Config):
    """Desired trajectories.

    ``mode = "joint"`` (the paper's simulation): ``x_c = offset + amplitude sin(omega t)`` per
    channel (Eqs. (95)-(96)); the impedance loop is evaluated and recorded (Figs. 14-15).
    ``mode = "cartesian"``: the tip follows ``p_0 + x_r(t) axis`` in the arm base frame
    (``p_0`` the tip at ``x_c(0)``), ``x_r = x_d - x_e`` (Eq. (49)), and inverse kinematics at
    ``ik_rate`` Hz (cubic spline in between) gives the PMA references; the SCARA channels keep
    their joint references.
    """

    mode: str = param("joint", check=None, choices=("joint", "cartesian"), unit="-",
                      doc="joint: x_c per channel (Eqs. (95)-(96)); cartesian: the PMA "
                          "references from inverse kinematics of x_r (Eq. (49))")
    offset: tuple = param((), auto=True, unit="m | rad",
                          doc="x_c's offset per channel (Eq. (96): 0.215 m); empty = 0 rad on "
                              "base joints, mid-range on the PMAs")
    amplitude: tuple = param((), auto=True, unit="m | rad",
                             doc="x_c's amplitude per channel (Eqs. (95)-(96): 1 rad, -0.05 m); "
                                 "empty = 1 rad on base joints, -(l_max - l_min) / 2 on the "
                                 "PMAs")
    omega: tuple = param((), check="nonneg", auto=True, unit="rad/s",
                         doc="x_c's angular frequency per channel; empty = Eqs. (95)-(96): pi/50 "
                             "on base joints, pi/25 on PMAs 1-2 and pi/50 on PMAs 3-4 of every "
                             "section")
    xd_a0: float = param(-0.03537, unit="m", doc="a0 of the tip command x_d(t), Eq. (92)")
    xd_a1: float = param(0.04735, unit="m", doc="a1 of x_d(t), Eq. (92)")
    xd_b1: float = param(0.04688, unit="m", doc="b1 of x_d(t), Eq. (92)")
    xd_w: float = param(5.7702, check="nonneg", unit="rad/s", doc="w of x_d(t), Eq. (92)")
    axis: tuple = param((0.0, 0.0, 1.0), length=3, unit="1",
                        doc="direction of x_d in the arm base frame (any length)")
    F_id: float = param(3.0, unit="N", doc="ideal static balance force F_id, Eq. (47) (Sec. 5: 3)")
    H: float = param(0.22, check="positive", unit="N s^2/m",
                     doc="impedance inertia H, Eq. (47) (Sec. 5: 0.22)")
    B: float = param(15.0, check="positive", unit="N s/m",
                     doc="impedance damping B, Eq. (47) (Sec. 5: 15)")
    K: float = param(100.0, check="positive", unit="N/m",
                     doc="impedance stiffness K, Eq. (47) (Sec. 5: 100)")
    ik_rate: float = param(100.0, check="positive", unit="Hz",
                           doc="inverse-kinematics samples per second in cartesian mode (a cubic "
                               "spline in between)")

    also_checked = ("`axis` is not the zero vector.",)

    def _check(self) -> None:
        # the lengths of offset, amplitude and omega are checked against the arm by Scenario
        if not np.linalg.norm(self.axis) > 0:
            raise ValueError(f"axis must be a non-zero vector, got {self.axis!r}")


@dataclass(frozen=True)
class ContactConfig(Config):
    """A compliant surface under the tip (either plant): the measured contact force is the
    ``F_int`` of the impedance outer loop (Eqs. (47)-(49)), closed online at every control
    step. The tip is commanded along the arm axis by ``x_r = x_d - x_e`` (``x`` counted away
    from the surface, as in Remark 8), mapped to PMA lengths by the minimum-norm inverse of the
    axial row of the arm Jacobian at ``x_c(0)``."""

    enabled: bool = param(False, check=None, unit="-",
                          doc="put the surface under the tip and close the impedance loop on "
                              "its measured force")
    gap: float = param(0.0, unit="m",
                       doc="distance of the surface below the straight mid-range arm's tip")
    stiffness: float = param(2000.0, check="positive", unit="N/m",
                             doc="stiffness of the surface")
    damping: float = param(20.0, check="nonneg", unit="N s/m",
                           doc="damping of the surface")


@dataclass(frozen=True)
class RecordConfig(Config):
    """What a results file keeps of every trial (:mod:`pmarm.experiment.results`).

    ``every``: the time series are kept at every ``every``-th control sample (``t = 0, every
    dt, ..., T``); ``trials``: whose time series are kept -- ``"all"``, ``"first_last"`` (the
    first and the last trial) or ``"last"``. Every trial keeps its status, the samples it ran,
    its learning diagnostics and its figures of merit (:func:`~pmarm.experiment.results.metrics`),
    which are computed at the full control rate while it runs, whatever is kept."""

    every: int = param(1, check="count", unit="1",
                       doc="keep every k-th control sample of the time series (1 = all); the "
                           "figures of merit count every sample")
    trials: str = param("all", check=None, choices=("all", "first_last", "last"), unit="-",
                        doc="trials whose time series are kept; every trial keeps its status, "
                            "figures of merit and learning diagnostics")

    def keeps(self, k: int, done: int) -> bool:
        """Trial position ``k`` (from 0) of ``done`` trials keeps its time series."""
        if self.trials == "all":
            return True
        return k == done - 1 or (self.trials == "first_last" and k == 0)


@dataclass(frozen=True)
class BarrierConfig(Config):
    """``psi(t) = (psi0 - psi_inf) exp(-rate t) + psi_inf`` (Table 2: exp(-2t) + 0.01)."""

    psi0: float = param(1.01, check="positive", unit="m | rad",
                        doc="psi(0), the bound on ||s1|| at t = 0 (Eq. (54); Table 2: 1.01)")
    rate: float = param(2.0, check="nonneg", unit="1/s",
                        doc="decay rate of psi(t) (Table 2: 2)")
    psi_inf: float = param(0.01, check="positive", unit="m | rad",
                           doc="psi's final value, the bound on ||s1|| late in a trial "
                               "(Table 2: 0.01)")

    also_checked = ("`psi0` >= `psi_inf`.",)

    def _check(self) -> None:
        if self.psi0 < self.psi_inf:
            raise ValueError(f"psi0 must be >= psi_inf, got psi0={self.psi0}, "
                             f"psi_inf={self.psi_inf}")

    def build(self) -> Bound:
        return Bound(self.psi0, self.rate, self.psi_inf)


@dataclass(frozen=True)
class SensorConfig(Config):
    """What the controller measures (:mod:`pmarm.sensors`, docs/sensors.md).

    ``delay`` (s, a whole number of control steps) before the controller sees a sample;
    ``position_noise`` and ``velocity_noise`` the standard deviations of white Gaussian noise
    (m and m/s on PMA lengths, rad and rad/s on base joints); ``velocity``: ``"exact"`` (the
    plant's velocity, plus its noise) or ``"differentiated"`` (a backward difference of the
    measured positions through a first-order low-pass at ``velocity_cutoff`` Hz); ``quantum``
    the positions' resolution (0: none). The default measures the true state at once.
    """

    delay: float = param(0.0, check="nonneg", unit="s",
                         doc="delay before the controller sees a sample (a whole number of "
                             "control steps)")
    position_noise: float = param(0.0, check="nonneg", unit="m | rad",
                                  doc="standard deviation of white Gaussian noise on the measured "
                                      "positions")
    velocity: str = param("exact", check=None, choices=("exact", "differentiated"), unit="-",
                          doc="exact: the plant's velocity (plus its noise); differentiated: a "
                              "backward difference of the measured positions, low-passed")
    velocity_cutoff: float = param(100.0, check="positive", unit="Hz",
                                   doc="cut-off of the first-order low-pass of the differentiated "
                                       "velocity")
    velocity_noise: float = param(0.0, check="nonneg", unit="m/s | rad/s",
                                  doc="standard deviation of white Gaussian noise on the measured "
                                      "velocities")
    quantum: float = param(0.0, check="nonneg", unit="m | rad",
                           doc="resolution of the measured positions (rounded to it); 0 = none")

    @property
    def exact(self) -> bool:
        """True when the controller sees the true state at once."""
        return (self.delay == 0 and self.position_noise == 0 and self.velocity == "exact"
                and self.velocity_noise == 0 and self.quantum == 0)


@dataclass(frozen=True)
class ActuatorConfig(Config):
    """What turns the controller's command into force on the PMAs (:mod:`pmarm.actuators`,
    docs/actuation.md).

    ``kind = "ideal"``: the command is the generalised force, applied as is (the paper's
    reproduction). ``"pma"``: each PMA is an :class:`~pmarm.actuators.ExtensorMcKibben` fed
    through a chamber: the force command becomes the pressure that makes it (clipped to
    ``[0, p_max]``), the chamber follows the valve with a lag ``tau`` and a slew limit, and the
    plant gets the muscle's force at the chamber's pressure. The driver inverts a lag of
    ``tau_model`` (0: the chamber's ``tau``) with ``compensation = "inverse"``. The braid's
    ``thread_length`` and ``turns`` (0: the defaults 0.50 m and 7.5 turns, scaled by the arm's
    longest PMA over 0.265 m) set its force; with ``"pma"`` a section whose ``l_rest`` is 0
    rests at its ``l_min`` (an extensor at 0 Pa is at its shortest).
    """

    kind: str = param("ideal", check=None, choices=("ideal", "pma"), unit="-",
                      doc="ideal: the command is the force; pma: extensor McKibben PMAs fed "
                          "through lagged chambers")
    p_max: float = param(6e5, check="positive", unit="Pa",
                         doc="the supply's gauge pressure (the commanded pressure is clipped to "
                             "[0, p_max])")
    tau: float = param(0.02, check="nonneg", unit="s", doc="time constant of each chamber's lag")
    slew: float = param(math.inf, check="positive_or_inf", unit="Pa/s",
                        doc="slew limit of each chamber's pressure; inf = no limit")
    compensation: str = param("inverse", check=None, choices=("inverse", "none"), unit="-",
                              doc="inverse: the driver inverts a lag of tau_model; none: it "
                                  "inverts no lag")
    tau_model: float = param(0.0, check="nonneg", unit="s",
                             doc="the lag the driver inverts; 0 = tau")
    thread_length: float = param(0.0, check="nonneg", unit="m",
                                 doc="length b of the braid's threads; 0 = 0.50 m x l_max / 0.265 "
                                     "m (the arm's longest l_max)")
    turns: float = param(0.0, check="nonneg", unit="1",
                         doc="turns N of the braid's threads; 0 = 7.5 x l_max / 0.265 m")
    rubber_stiffness: float = param(0.0, check="nonneg", unit="N/m",
                                    doc="the bladder's elastic stiffness (the plants carry the "
                                        "PMA's own, analytic.pma_stiffness)")
    rubber_rest: float = param(0.0, check="nonneg", unit="m",
                               doc="the bladder's slack length; 0 = the arm's shortest l_min")
    end_length: float = param(0.0, check="nonneg", unit="m",
                              doc="length held by the end caps, where the braid cannot change "
                                  "its radius (Tondu & Lopez's end effect)")

    @property
    def pneumatic(self) -> bool:
        return self.kind == "pma"

    def model(self, arm: ArmConfig):
        """The PMA model on ``arm``'s lengths (``None`` for the ideal actuator)."""
        if not self.pneumatic:
            return None
        from ..actuators import ExtensorMcKibben

        lo = min(sec.l_min for sec in arm.sections)
        hi = max(sec.l_max for sec in arm.sections)
        scale = hi / PAPER_L_MAX
        try:
            return ExtensorMcKibben(thread_length=self.thread_length or 0.50 * scale,
                                    turns=self.turns or 7.5 * scale, p_max=self.p_max,
                                    length_range=(lo, hi), rubber_stiffness=self.rubber_stiffness,
                                    rubber_rest=self.rubber_rest or None,
                                    end_length=self.end_length)
        except ValueError as exc:
            raise ValueError(f"actuator.{exc}") from None

    def driver_lag(self) -> float:
        """The lag the driver inverts (s; 0: none)."""
        if self.compensation == "none":
            return 0.0
        return self.tau_model or self.tau

    def stage(self, arm: ArmConfig, n: int, n_base: int, n_samples: int, dt: float):
        """One trial's :class:`pmarm.actuators.Stage`."""
        from ..actuators import Stage

        return Stage(self.model(arm), n, n_base, n_samples, dt, tau=self.tau, slew=self.slew,
                     tau_model=self.driver_lag())


_SWITCH = ("tanh", "sign")


@dataclass(frozen=True)
class ILBCConfig(Config):
    """The paper's controller (Eqs. (54)-(66), Table 2) and its unstated options (ERRATA C6-C7).

    ``variant = "corrected"`` uses ``+Q1`` in Eq. (58) (ERRATA C1); ``"as_printed"`` the
    printed ``-Q1``. ``lead``: update the stored parameter at ``t_{n-1}`` with ``s2(t_n)``
    (C6). ``dhat``: the adaptive estimate at the start of a trial, ``"carry"`` (the previous
    trial's final value) or ``"reset"`` (0). ``switching``: ``sgn(s2)`` or ``tanh(s2/eps)``.
    """

    k1: float = param(10.0, check="positive", unit="1/(m^2 s)",
                      doc="gain of the barrier term k1 D s1 in z1, Eq. (58), D = psi^2 - ||s1||^2 "
                          "(Table 2: 10)")
    k2: float = param(20.0, check="positive", unit="N s/m | N m s/rad",
                      doc="gain on s2 in u, Eq. (64) (Table 2: 20)")
    k3: float = param(0.5, check="nonneg", unit="N | N m",
                      doc="gain of the switching term k3 sw(s2) in u, Eq. (64) (Table 2: 0.5)")
    Q1: float = param(2.0, check="nonneg", unit="1/s",
                      doc="auxiliary gain Q1 s1 in z1, Eq. (58) (Table 2: 2; ERRATA C1-C2)")
    gamma: float = param(0.2, check="nonneg", unit="N/m | N m/rad",
                         doc="adaptive step, d_hat' = gamma s2, Eq. (66) (Table 2: 0.2)")
    varsigma: float = param(0.5, check="nonneg", unit="N s/m per |Phi|^2",
                            doc="learning step, zeta_k = zeta_{k-1} + varsigma Phi s2^T, Eq. (65) "
                                "(Table 2: 0.5); Phi mixes units: varsigma ||Phi||^2 is a "
                                "velocity gain (ERRATA C6)")
    variant: str = param("corrected", check=None, choices=("corrected", "as_printed"), unit="-",
                         doc="corrected: +Q1 in Eq. (58) (ERRATA C1); as_printed: -Q1")
    lead: bool = param(False, check=None, unit="-",
                       doc="update the stored parameter at t_{n-1} with s2(t_n) (ERRATA C6)")
    dhat: str = param("carry", check=None, choices=("carry", "reset"), unit="-",
                      doc="d_hat at the start of a trial: the previous trial's final value, or 0 "
                          "(ERRATA C7)")
    switching: str = param("tanh", check=None, choices=_SWITCH, unit="-",
                           doc="sw(s2) in Eq. (64): tanh(s2 / eps) or sgn(s2) (ERRATA C7)")
    eps: float = param(1e-3, check="positive", unit="m/s | rad/s",
                       doc="boundary layer of tanh(s2 / eps)")


@dataclass(frozen=True)
class IILSMCConfig(Config):
    """Baseline IILSMC (Eq. (98)). The printed gain vectors have 9 or 8 entries for 10 channels
    (ERRATA C8): padded by repeating the PMA value; the adaptive law uses the printed gamma."""

    c1: tuple = param((), check="nonneg", auto=True, unit="1/s",
                      doc="slope of the sliding surface s = c1 e1 + e2 per channel, Eq. (98); "
                          "empty = 2 per SCARA joint, 3 per PMA")
    q: float = param(1.0, check="nonneg", unit="N s/m per |I|^2",
                     doc="learning step, xi_k = xi_{k-1} + q I s^T, Eq. (98) (printed: 1)")
    gamma: tuple = param((), check="nonneg", auto=True, unit="N/m | N m/rad",
                         doc="adaptive step per channel, d_hat' = gamma s (the printed law omits "
                             "it, ERRATA C8); empty = 1000 and 200 on SCARA joints 1 and 2, 100 "
                             "per PMA")
    k1: tuple = param((), check="nonneg", auto=True, unit="N s/m | N m s/rad",
                      doc="gain on s in u per channel, Eq. (98); empty = 10 per SCARA joint, 8 "
                          "per PMA")
    k2: float = param(2.0, check="nonneg", unit="N | N m",
                      doc="gain of the switching term k2 sw(s) in u, Eq. (98) (printed: 2)")
    lead: bool = param(False, check=None, unit="-",
                       doc="update the stored parameter at t_{n-1} with s(t_n) (as ilbc.lead)")
    dhat: str = param("carry", check=None, choices=("carry", "reset"), unit="-",
                      doc="d_hat at the start of a trial: the previous trial's final value, or 0")
    switching: str = param("tanh", check=None, choices=_SWITCH, unit="-",
                           doc="sw(s) in Eq. (98): tanh(s / eps) or sgn(s) (printed: sgn)")
    eps: float = param(1e-3, check="positive", unit="m/s | rad/s",
                       doc="boundary layer of tanh(s / eps)")


@dataclass(frozen=True)
class PracticalConfig(Config):
    """ILBC with learning between trials (``"ilbc_practical"``, docs/learning.md).

    Backstepping gains as Table 2; ``L`` the learning gain per channel (must stay below
    ``2 k2``); ``damping`` (N s/m per channel) and ``f_damping`` (Hz) the low-frequency damping
    of the velocity error (docs/learning.md, "Long arms"); ``beta`` the share of the feedback
    force folded into the feedforward,
    ``f_learn`` and ``f_feedback`` the cut-offs (Hz) of the zero-phase filters on the two parts
    of the update.

    The barrier's stiffness at ``s1 = 0`` is capped at ``barrier_stiffness`` (N/m; ``inf`` is the
    paper's ``1/psi^2``) and on each section's bending directions at ``bending_stiffness`` (per
    channel, the lever rule); ``ki_elongation`` and ``ki_bending`` (N/(m s)) integrate each
    section's elongation and bending errors (docs/sensors.md: the design that stands a late,
    noisy measurement).

    Each section's elongation stiffness ``K_hat`` (N/m per PMA): ``stiffness = "identify"``
    (default) estimates it from the run's own data (:mod:`pmarm.control.identify`), seeded by
    ``k_axial`` when that is > 0 and otherwise by the first trial's own data, within
    ``k_bounds``, from section-mean length changes of at least ``excitation`` m (RMS);
    ``"fixed"`` uses ``k_axial`` throughout (0 turns the term off).

    The safeguard (``safeguard = true``, :mod:`pmarm.control.safeguard`) rejects a trial that
    ends early or whose peak ``||s1||`` exceeds ``worse`` times the best trial's: the next trial
    starts from the best trial's memory with the learning step multiplied by ``shrink``; after
    ``regrow`` accepted trials in a row the step grows back by ``1/shrink`` (0: never).
    """

    k1: float = param(10.0, check="positive", unit="1/(m^2 s)",
                      doc="gain of the barrier term k1 D s1 in z1 (Eq. (58), as ilbc.k1)")
    k2: float = param(5.0, check="positive", unit="N s/m | N m s/rad",
                      doc="gain on s2 in the feedback (Eq. (64))")
    k3: float = param(0.5, check="nonneg", unit="N | N m",
                      doc="gain of the switching term k3 tanh(s2 / eps) (Eq. (64))")
    Q1: float = param(2.0, check="nonneg", unit="1/s",
                      doc="auxiliary gain Q1 s1 in z1 (Eq. (58), +Q1: ERRATA C1-C2)")
    gamma: float = param(100.0, check="nonneg", unit="N/m | N m/rad",
                         doc="adaptive step, d_hat' = gamma s2 (Eq. (66))")
    eps: float = param(0.05, check="positive", unit="m/s | rad/s",
                       doc="width of tanh(s2 / eps)")
    ki_elongation: float = param(2000.0, check="nonneg", unit="N/(m s)",
                                 doc="integral gain on each section's elongation error (the mean "
                                     "of its four PMA errors)")
    ki_bending: float = param(500.0, check="nonneg", unit="N/(m s)",
                              doc="integral gain on each section's two bending errors")
    barrier_stiffness: float = param(300.0, check="positive_or_inf", unit="N/m | N m/rad",
                                     doc="the cap K_b on the barrier's stiffness 1/psi^2 at "
                                         "s1 = 0; inf = the paper's barrier (docs/sensors.md)")
    bending_stiffness: tuple = param((), check="nonneg", auto=True, unit="N/m",
                                     doc="the cap per channel on the barrier's stiffness in each "
                                         "section's bending directions (no effect on base "
                                         "joints); empty = 0 on base joints, "
                                         "20 (R_i / d_i)^1.5 on the PMAs of section i")
    L: tuple = param((), check="nonneg", auto=True, unit="N s/m | N m s/rad",
                     doc="learning gain per channel on s2 in the update between trials (each "
                         "< 2 k2); empty = 2.5 per SCARA joint, 7.5 per PMA")
    damping: tuple = param((), check="nonneg", auto=True, unit="N s/m | N m s/rad",
                           doc="low-frequency damping c per channel; empty = 0 on base joints, "
                               "19.7 (R_i / d_i)^1.5 on the PMAs of section i")
    f_damping: float = param(1.0, check="positive", unit="Hz",
                             doc="cut-off of the damping: a damper c below it, a stiffness "
                                 "2 pi f_damping c above")
    beta: float = param(0.5, check="nonneg", unit="1",
                        doc="share of the trial's feedback force folded into the next "
                            "feedforward")
    stiffness: str = param("identify", check=None, choices=("identify", "fixed"), unit="-",
                           doc="each section's elongation stiffness K_hat: identified from the "
                               "run's own data, or k_axial throughout")
    k_axial: float = param(0.0, check="nonneg", unit="N/m",
                           doc="K_hat per PMA: the value used (fixed) or the first guess (identify; "
                               "0 = from the first trial)")
    k_bounds: tuple = param((0.0, 1e5), check="nonneg", length=2, unit="N/m",
                            doc="[low, high] bounds of the identified K_hat")
    excitation: float = param(1e-4, check="positive", unit="m",
                              doc="the least variation (RMS) of a section's low-passed mean "
                                  "length for the identification to use it")
    f_learn: float = param(20.0, check="positive", unit="Hz",
                           doc="cut-off of the zero-phase filter on the learning part of the "
                               "update")
    f_feedback: float = param(1.0, check="positive", unit="Hz",
                              doc="cut-off of the zero-phase filter on the folded feedback "
                                  "(and the identification's signals)")
    safeguard: bool = param(True, check=None, unit="-",
                            doc="reject a trial that ends early or gets much worse, and go back to "
                                "the best trial's memory")
    worse: float = param(1.5, check="positive", unit="1",
                         doc="a trial whose peak ||s1|| exceeds worse times the best trial's is "
                             "rejected")
    shrink: float = param(0.5, check="positive", unit="1",
                          doc="factor on the learning step after a rejected trial")
    regrow: int = param(0, check="count0", unit="1",
                        doc="accepted trials in a row before the step grows back by 1/shrink; "
                            "0 = never")

    also_checked = ("`beta` < 2.",
                    "every entry of `L` < 2 `k2`.",
                    "`k_bounds` is [low, high] with low < high.",
                    "`worse` > 1.",
                    "`shrink` < 1.",
                    "with `stiffness = \"identify\"` a `k_axial` > 0 lies in `k_bounds`.")

    def _check(self) -> None:
        if not self.beta < 2:
            raise ValueError(
                f"beta must be < 2, got {self.beta:g}: where the feedback dominates the loop's "
                f"static stiffness (late in the trial) the folded feedback scales the error by "
                f"1 - beta per trial (docs/learning.md)"
            )
        for j, v in enumerate(self.L):
            if not v < 2 * self.k2:
                raise ValueError(
                    f"L[{j}] must be < 2*k2 = {2 * self.k2:g}, got {v:g}: the learning update "
                    f"converges only below twice the velocity gain k2 (the map from feedforward "
                    f"error to s2 is output-passive with gain k2; docs/learning.md)"
                )
        lo, hi = self.k_bounds
        if not lo < hi:
            raise ValueError(f"k_bounds must be [low, high] with low < high (N/m), got "
                             f"{list(self.k_bounds)}")
        if not self.worse > 1:
            raise ValueError(f"worse must be > 1 (a trial is rejected when its peak error exceeds "
                             f"worse times the best trial's), got {self.worse:g}")
        if self.stiffness == "identify" and self.k_axial > 0 and not lo <= self.k_axial <= hi:
            raise ValueError(f"k_axial (the first guess of the identified stiffness) must lie in "
                             f"k_bounds = {list(self.k_bounds)} N/m, got {self.k_axial:g}")
        if not self.shrink < 1:
            raise ValueError(f"shrink must be in (0, 1) (the factor on the learning step after a "
                             f"rejected trial), got {self.shrink:g}")


@dataclass(frozen=True)
class PDConfig(Config):
    """Baseline impedance PD (Eq. (97)): ``u = P e + D e'``."""

    P: tuple = param((), check="nonneg", auto=True, unit="N/m | N m/rad",
                     doc="stiffness per channel, Eq. (97); empty = 1e-4 per SCARA joint, 1e-3 per "
                         "PMA")
    D: tuple = param((), check="nonneg", auto=True, unit="N s/m | N m s/rad",
                     doc="damping per channel, Eq. (97); empty = 1e-2 per SCARA joint, 1e-1 per "
                         "PMA")


@dataclass(frozen=True)
class ComputedTorqueConfig(Config):
    """The model-based upper bound (``"computed_torque"``, :mod:`pmarm.control.computed_torque`):
    acceleration gains ``kp`` (1/s^2), ``kd`` (1/s), ``ki`` (1/s^3) on every channel; the
    defaults are a loop of 30 rad/s, critically damped, with a slow integral."""

    kp: float = param(900.0, check="nonneg", unit="1/s^2",
                      doc="gain on e in the commanded acceleration a = x_g'' + kd e' + kp e + "
                          "ki int e dt")
    kd: float = param(60.0, check="nonneg", unit="1/s", doc="gain on e' in a")
    ki: float = param(2700.0, check="nonneg", unit="1/s^3", doc="gain on int e dt in a")


@dataclass(frozen=True)
class ILCFeedbackConfig(Config):
    """The one stabilising feedback of the ILC family (``ilc_pd``, ``ilc_norm_optimal``,
    ``ilc_gradient``; :mod:`pmarm.control.ilc`, docs/ilc.md):
    ``u_fb = kp o e + kd o e' + c o P v_f`` with ``e = x_g - x1`` per channel, ``kp, kd`` one
    value for the base joints and one for the PMAs, and the low-frequency damping of each
    section's bending directions of ``ilbc_practical`` (``c = damping_per_lever (R_i /
    d_i)^1.5`` on section ``i``, the lever rule; ``f_damping`` its cut-off). Fixed gains, no
    plant parameter."""

    kp_pma: float = param(2000.0, check="nonneg", unit="N/m",
                          doc="the feedback's stiffness kp on every PMA")
    kd_pma: float = param(20.0, check="nonneg", unit="N s/m",
                          doc="the feedback's damping kd on every PMA")
    kp_base: float = param(200.0, check="nonneg", unit="N m/rad",
                           doc="the feedback's stiffness kp on every base joint")
    kd_base: float = param(20.0, check="nonneg", unit="N m s/rad",
                           doc="the feedback's damping kd on every base joint")
    damping_per_lever: float = param(DAMPING_PER_LEVER, check="nonneg", unit="N s/m",
                                     doc="bending damping c per unit of (R_i / d_i)^1.5 on the "
                                         "PMAs of section i")
    f_damping: float = param(1.0, check="positive", unit="Hz",
                             doc="cut-off of the bending damping (as practical.f_damping)")


@dataclass(frozen=True)
class ILCPDConfig(Config):
    """PD-type ILC (``"ilc_pd"``, the model-free law of MATLAB's Iterative Learning Control
    block, per channel): ``u_ff,k+1(t) = Q[u_ff,k(t) + g_p e_k(t+1) + g_d (e_k(t+1) - e_k(t))]``
    with ``g_p = gain_p kp``, ``g_d = gain_d kp`` (shares of the feedback's stiffness) and
    ``Q`` a zero-phase Butterworth low-pass at ``cutoff`` Hz (docs/ilc.md)."""

    gain_p: float = param(0.5, check="nonneg", unit="1",
                          doc="g_p = gain_p kp, the update's gain on e_k(t+1)")
    gain_d: float = param(0.0, check="nonneg", unit="1",
                          doc="g_d = gain_d kp, the update's gain on e_k(t+1) - e_k(t)")
    cutoff: float = param(2.0, check="positive", unit="Hz", doc="cut-off of the Q filter")


@dataclass(frozen=True)
class NormOptimalConfig(Config):
    """Norm-optimal ILC (``"ilc_norm_optimal"``, Amann, Owens & Rogers 1996; docs/ilc.md):
    ``u_ff,k+1 = u_ff,k + gain Q[(G^T G + w I)^{-1} G^T e_k]``, ``w = weight / kp_pma^2``, on
    the lifted closed loop ``G`` of a linear arm ``M x'' + C x' + K x = u`` in PMA-length
    coordinates and the family's feedback. The arm is identified from the run's own trials
    (``model = ""``): trial 2 adds a band-limited excitation of ``excitation`` N RMS per PMA (a
    tenth, N m, per base joint) below ``f_excitation`` Hz (``seed``), and the pair (1, 2) is
    fitted (``refit``: every later pair too); or it is read from an ``.npz`` file with arrays
    ``M, C, K`` (``model`` its path). ``cutoff`` Hz: ``Q``, a zero-phase low-pass on the update
    (and the band of the fit); ``cg_iterations`` bounds the conjugate-gradient solve."""

    gain: float = param(1.0, check="nonneg", unit="1", doc="step on the norm-optimal update")
    weight: float = param(0.1, check="positive", unit="1",
                          doc="input weight w = weight / kp_pma^2")
    cutoff: float = param(10.0, check="positive", unit="Hz",
                          doc="cut-off of Q (and the band of the fit)")
    excitation: float = param(4.0, check="positive", unit="N",
                              doc="RMS of trial 2's excitation per PMA (a tenth of it, in N m, on "
                                  "each base joint)")
    f_excitation: float = param(5.0, check="positive", unit="Hz",
                                doc="band of the excitation")
    model: str = param("", check=None, unit="-",
                       doc="'' = identify from the run's trials; or the path of an .npz with "
                           "arrays M, C, K (n x n)")
    refit: bool = param(False, check=None, unit="-",
                        doc="add every later pair of trials to the fit")
    cg_iterations: int = param(200, check="count", unit="1",
                               doc="at most this many conjugate-gradient iterations per update")
    seed: int = param(0, check="count0", unit="1", doc="seed of the excitation signal")


@dataclass(frozen=True)
class GradientILCConfig(Config):
    """Model-free gradient ILC (``"ilc_gradient"``, Huo et al.; docs/ilc.md): per iteration a
    nominal rollout with ``u_ff,k`` and two with ``u_ff,k +- alpha kp o rev(e_k)``; the
    gradient ``G^T e_k`` is the time-reversed half difference of their errors, and
    ``u_ff,k+1 = Q[u_ff,k + (gain / alpha) kp o rev((e_- - e_+) / 2)]`` (``Q`` at ``cutoff``
    Hz)."""

    gain: float = param(1.0, check="nonneg", unit="1", doc="step on the gradient update")
    alpha: float = param(0.5, check="positive", unit="1",
                         doc="size of the perturbation rollouts, a share of kp")
    cutoff: float = param(10.0, check="positive", unit="Hz", doc="cut-off of the Q filter")


@dataclass(frozen=True)
class Scenario(Config):
    """Everything one experiment needs; built once, validated once.

    Times in seconds. ``dt`` is the control step, ``physics_dt`` the plant's integration step
    (``dt`` must be an integer multiple of it). ``q0, qd0``: the physical initial state of every
    trial (ERRATA S1: the paper's ``x1(0) = 0`` would mean zero-length PMAs).
    """

    name: str = param("paper", check=None, unit="-",
                      doc="the scenario's name, in progress lines and results")
    T: float = param(5.0, check="positive", unit="s", doc="length of a trial (Table 2: 5)")
    dt: float = param(5e-4, check="positive", unit="s",
                      doc="control step: the controller samples and holds its command for dt")
    physics_dt: float = param(5e-4, check="positive", unit="s",
                              doc="the plant's integration step")
    trials: int = param(10, check="count", unit="1",
                        doc="trials (iterations of the learning; Table 2: 10)")
    rho: float = param(0.5, check="positive", unit="s",
                       doc="end time of the trajectory reconstruction, Eqs. (50)-(51) "
                           "(Table 2: 0.5)")
    seed: int = param(0, check="count0", unit="1",
                      doc="seed of the run's random draws (the disturbance's phase, sensor "
                          "noise)")
    reconstruction: str = param("minimal", check=None,
                                choices=("minimal", "gentle", "as_printed"), unit="-",
                                doc="Gamma_1, Gamma_2 of Eqs. (52)-(53): minimal (ERRATA C3), "
                                    "gentle (half the peak x_g''), or as printed")
    plant: str = param("analytic", check=None, choices=("analytic", "mujoco"), unit="-",
                       doc="the analytic Euler-Lagrange model (Eqs. (32)-(33)) or MuJoCo")
    mujoco_disks: int = param(DEFAULT_DISKS, check="count", unit="1",
                              doc="disks per section of the MuJoCo model (docs/arms.md)")
    contact: ContactConfig = param(ContactConfig(), check=None)
    base: BaseConfig = param(BaseConfig(), check=None)
    arm: ArmConfig = param(ArmConfig(), check=None)
    analytic: AnalyticParams = param(AnalyticParams(), check=None)
    q0: tuple = param((), auto=True, unit="m | rad",
                      doc="initial position of every trial per channel (ERRATA S1); empty = 0 rad "
                          "on base joints, a quarter up each section's range on the PMAs")
    qd0: tuple = param((), auto=True, unit="m/s | rad/s",
                       doc="initial velocity of every trial per channel; empty = 0")
    reference: ReferenceConfig = param(ReferenceConfig(), check=None)
    force: TipForce = param(TipForce(), check=None)
    disturbance: Disturbance = param(Disturbance(), check=None)
    barrier: BarrierConfig = param(BarrierConfig(), check=None)
    sensor: SensorConfig = param(SensorConfig(), check=None)
    actuator: ActuatorConfig = param(ActuatorConfig(), check=None)
    ilbc: ILBCConfig = param(ILBCConfig(), check=None)
    iilsmc: IILSMCConfig = param(IILSMCConfig(), check=None)
    pd: PDConfig = param(PDConfig(), check=None)
    practical: PracticalConfig = param(PracticalConfig(), check=None)
    computed_torque: ComputedTorqueConfig = param(ComputedTorqueConfig(), check=None)
    ilc_feedback: ILCFeedbackConfig = param(ILCFeedbackConfig(), check=None)
    ilc_pd: ILCPDConfig = param(ILCPDConfig(), check=None)
    ilc_norm_optimal: NormOptimalConfig = param(NormOptimalConfig(), check=None)
    ilc_gradient: GradientILCConfig = param(GradientILCConfig(), check=None)
    controllers: dict = param({}, check=None, unit="-",
                              doc='settings of your own controllers: [controllers."module:Class"] '
                                  "tables, passed to the class as keyword arguments")
    divergence_bound: float = param(1.0, check="positive", unit="m | rad",
                                    doc="a trial has diverged when some |s1| exceeds this")
    u_max: float = param(1e4, check="positive", unit="N | N m",
                         doc="a trial stops when some |u| exceeds this")
    record: RecordConfig = param(RecordConfig(), check=None)

    also_checked = (
        "every per-channel setting (" + ", ".join(f"`{path}`" for path, _, _ in CHANNEL_DEFAULTS)
        + ") has one entry per channel: the base joints (2 with `base.kind = \"scara\"`, none "
        "with `\"fixed\"`), then 4 per section.",
        "`dt` divides `T`: `T / dt` is a whole number of control steps.",
        "`dt` is a whole multiple (1 or more) of `physics_dt`.",
        "`rho` < `T` (the reconstruction ends inside the trial) and `rho` >= 2 `dt`.",
        "`q0` of every PMA lies in its section's [`l_min`, `l_max`]; with `reference.mode = "
        "\"joint\"` so does every PMA's `reference.offset` +- `reference.amplitude` (the "
        "amplitude counts where `reference.omega` > 0).",
        "`ilbc.Q1` (with `ilbc.variant = \"corrected\"`) and `practical.Q1` >= sup|psi'/psi| = "
        "`barrier.rate` (`barrier.psi0` - `barrier.psi_inf`) / `barrier.psi0` (ERRATA C2; 1.98 "
        "for Table 2).",
        "with `actuator.kind = \"pma\"`: `actuator.end_length` < the arm's shortest `l_min`, "
        "and the braid extends over the whole length range, `actuator.thread_length` (or its "
        "default) > sqrt(3) (the longest `l_max` - `actuator.end_length`); with "
        "`actuator.compensation = \"inverse\"` the lag the driver inverts (`tau_model`, 0: "
        "`tau`) is not too long for the chamber's: a(`tau`) / a(`tau_model`) <= 1.5, "
        "a(x) = 1 - exp(-`dt` / x), a(0) = 1.",
        "`sensor.delay` is a whole number of control steps and shorter than `T`.",
        "`record.every` divides the trial's control steps `T / dt` (the kept samples end at "
        "`T`).",
        ", ".join(f"`{path}`" for path in BELOW_NYQUIST)
        + " are below the Nyquist frequency 1 / (2 `dt`).",
    )

    # ------------------------------------------------------------------ validation
    @property
    def n_base(self) -> int:
        """Base joints among the channels: 2 (SCARA) or 0 (fixed base)."""
        return self.base.n_joints

    @property
    def n(self) -> int:
        """Channels: the base joints, then PMA 1..4N."""
        return self.n_base + 4 * self.arm.n_sections

    @property
    def n_steps(self) -> int:
        """Control steps per trial; samples per trial are ``n_steps + 1``."""
        return int(round(self.T / self.dt))

    def _layout(self) -> str:
        N = self.arm.n_sections
        pmas = f"4 PMAs x {N} section{'s' if N > 1 else ''}"
        return f"2 SCARA joints + {pmas}" if self.n_base else f"{pmas} on a fixed base"

    def _fill_channels(self) -> None:
        """Give every empty per-channel setting its default for this arm and base."""
        empty = {path: value for path, value in channel_defaults(self.arm, self.n_base).items()
                 if not _channel_setting(self, path)}
        for name, value in _with_channel_settings(self, empty, {}).items():
            object.__setattr__(self, name, value)

    def _check(self) -> None:
        self._fill_channels()
        n = self.n
        for name, _, _ in CHANNEL_DEFAULTS:
            value = _channel_setting(self, name)
            if len(value) != n:
                raise ValueError(f"{name} must have {n} entries ({self._layout()}), got "
                                 f"{len(value)}")
        steps = self.T / self.dt
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise ValueError(f"dt must divide T: T / dt = {self.T} / {self.dt} = {steps:.6g} is "
                             f"not a whole number of control steps")
        if self.n_steps % self.record.every:
            raise ValueError(f"record.every must divide the trial's {self.n_steps} control "
                             f"steps (T / dt), so that the recorded samples end at T, got "
                             f"{self.record.every}")
        sub = self.dt / self.physics_dt
        if round(sub) < 1 or abs(sub - round(sub)) > 1e-9 * max(sub, 1.0):
            raise ValueError(f"dt must be an integer multiple of physics_dt: dt / physics_dt = "
                             f"{self.dt} / {self.physics_dt} = {sub:.6g}")
        if not self.rho < self.T:
            raise ValueError(f"rho must be smaller than T (reconstruction ends inside the trial), "
                             f"got rho={self.rho}, T={self.T}")
        if not self.rho >= 2 * self.dt:
            raise ValueError(f"rho must span at least two control steps, got rho={self.rho}, "
                             f"dt={self.dt}")
        # no check of psi0 against ||x_c(0) - q0||: the barrier acts on s1 = x_g - x1, and the
        # reconstruction (Eq. (50), every variant) starts x_g at the measured x1(0), s1(0) = 0
        self._check_ranges()
        sup = self.barrier.build().sup_log_rate()
        for name, cfg in (("ilbc", self.ilbc), ("practical", self.practical)):
            if getattr(cfg, "variant", "corrected") == "corrected" and cfg.Q1 < sup * (1 - 1e-12):
                raise ValueError(
                    f"{name}.Q1 must be >= sup|psi'/psi| = {sup:.4g} for the barrier to hold "
                    f"(ERRATA C2), got {cfg.Q1}"
                )
        if self.actuator.pneumatic:  # the stage's own checks: the braid, the chamber, the driver
            from ..actuators import stage_params

            a = self.actuator
            model = a.model(self.arm)
            try:
                stage_params(model, self.n_base, self.dt, a.tau, a.slew, a.driver_lag())
            except ValueError as exc:
                raise ValueError(f"actuator.{exc}") from None
        delay_steps(self.sensor.delay, self.dt)
        if not self.sensor.delay < self.T:
            raise ValueError(f"sensor.delay must be shorter than the trial (T = {self.T} s), got "
                             f"{self.sensor.delay}")
        nyquist = 0.5 / self.dt
        for path in BELOW_NYQUIST:
            head, _, leaf = path.partition(".")
            f = getattr(getattr(self, head), leaf)
            if not f < nyquist:
                raise ValueError(f"{path} must be below the Nyquist frequency 1/(2 dt) = "
                                 f"{nyquist:g} Hz, got {f:g}")

    def _check_ranges(self) -> None:
        """``q0`` and the joint reference of every PMA inside its section's length range."""
        nb = self.n_base
        r = self.reference
        for j in range(4 * self.arm.n_sections):
            c = nb + j
            sec = self.arm.sections[j // 4]
            lo, hi = sec.l_min, sec.l_max
            where = f"(PMA {j + 1}, section {j // 4 + 1})"
            tol = 1e-9 * hi
            if not lo - tol <= self.q0[c] <= hi + tol:
                raise ValueError(f"q0[{c}] {where} must lie in the section's range [l_min, "
                                 f"l_max] = [{lo:g}, {hi:g}] m, got {self.q0[c]:g}")
            if r.mode != "joint":
                continue
            swing = abs(r.amplitude[c]) if r.omega[c] > 0 else 0.0
            a, b = r.offset[c] - swing, r.offset[c] + swing
            if not (lo - tol <= a and b <= hi + tol):
                raise ValueError(
                    f"reference.offset[{c}] +- reference.amplitude[{c}] {where} spans "
                    f"[{a:g}, {b:g}] m, outside the section's range [l_min, l_max] = "
                    f"[{lo:g}, {hi:g}] m"
                )

    # ------------------------------------------------------------------ constructors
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

    def with_sections(self, n_sections: int) -> Scenario:
        """The same scenario on an arm of ``n_sections`` copies of its first section (and first
        connector).

        Every per-channel setting that holds its default takes the new arm's default; one given
        explicitly keeps its base-joint entries and repeats the first section's four PMA entries
        for each section (so Eq. (96)'s pattern repeats along the arm).
        """
        if isinstance(n_sections, bool) or not isinstance(n_sections, int) or n_sections < 1:
            raise ValueError(f"n_sections must be a whole number >= 1, got {n_sections!r}")
        nb = self.n_base
        conn = self.arm.connectors[0] if self.arm.connectors else PAPER_CONNECTOR
        arm = ArmConfig(sections=(self.arm.sections[0],) * n_sections,
                        connectors=(conn,) * (n_sections - 1))
        values = {}
        for path, default in channel_defaults(self.arm, nb).items():
            v = _channel_setting(self, path)
            values[path] = (() if v == default  # a default: the new arm's
                            else tuple(v[:nb]) + tuple(v[nb:nb + 4]) * n_sections)
        return Config.replace(self, **_with_channel_settings(self, values, {"arm": arm}))

    def replace(self, **changes) -> Scenario:
        """A copy with some fields changed (validated again). When ``arm`` or ``base`` changes,
        every per-channel setting that held its default for the old arm takes the default of the
        new one; settings given explicitly stay and must fit the new arm."""
        if "arm" in changes or "base" in changes:
            held = {path: () for path, default in channel_defaults(self.arm, self.n_base).items()
                    if _channel_setting(self, path, changes) == default}
            changes = _with_channel_settings(self, held, changes)
        return Config.replace(self, **changes)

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
    def named(cls, name: str) -> Scenario:
        """A registered scenario by name (see :data:`SCENARIOS`)."""
        try:
            return SCENARIOS[name]()
        except KeyError:
            raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from None

    @classmethod
    def from_dict(cls, data, path: str = ""):
        # scenario files written before each section had its own rest length
        analytic = data.get("analytic") if isinstance(data, dict) else None
        if isinstance(analytic, dict) and "pma_rest_length" in analytic:
            data = dict(data)
            analytic = dict(analytic)
            rest = analytic.pop("pma_rest_length")
            arm = dict(data.get("arm", {}))
            if "sections" in arm and isinstance(arm["sections"], list):
                arm["sections"] = [dict(sec, l_rest=sec.get("l_rest") or rest)
                                   if isinstance(sec, dict) else sec for sec in arm["sections"]]
            elif "sections" not in arm:
                arm.setdefault("l_rest", rest)
            data["analytic"], data["arm"] = analytic, arm
            try:
                return super().from_dict(data, path)
            except ValueError as exc:
                raise ValueError(f"{exc} (this file's analytic.pma_rest_length = {rest!r} is "
                                 f"every section's l_rest)") from None
        return super().from_dict(data, path)

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> Scenario:
        """Load from TOML; missing keys take the paper's values, unknown keys are errors."""
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as exc:
            raise ValueError(f"scenario file {str(p)!r} cannot be read: {exc.strerror}") from None
        return cls.from_toml_text(text, f"scenario file {str(p)!r}")

    @classmethod
    def from_toml_text(cls, text: str, what: str = "scenario text") -> Scenario:
        """Parse TOML text (as :meth:`toml` writes it, or partial) into a scenario."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{what} is not valid TOML: {exc}") from None
        return cls.from_dict(data)

    def toml(self) -> str:
        """The scenario as TOML text (every setting, so it reloads to an equal scenario)."""
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    def simulation_toml(self) -> str:
        """The TOML of what the trials' results depend on: :meth:`toml` without ``[record]``
        (what a results file keeps of them). Checkpoints and sweeps compare runs by it, so
        those written before ``[record]`` existed still match."""
        import tomli_w

        data = self.to_dict()
        data.pop("record")
        return tomli_w.dumps(data)

    @staticmethod
    def same_simulation(a: str, b: str) -> bool:
        """Whether two scenarios' TOML texts describe the same trials (:meth:`simulation_toml`);
        a text that no longer parses is compared as it is."""
        if a == b:
            return True
        try:
            return (Scenario.from_toml_text(a).simulation_toml()
                    == Scenario.from_toml_text(b).simulation_toml())
        except ValueError:
            return False

    def to_toml(self, path: str | os.PathLike) -> None:
        """Write atomically (temporary file, fsync, rename)."""
        write_atomic(Path(path), self.toml().encode())

    def arm_model(self) -> Arm:
        """The arm; with pneumatic actuators a section without an ``l_rest`` rests at its
        ``l_min`` (an extensor at 0 Pa is at its shortest; ``ActuatorConfig``)."""
        if self.actuator.pneumatic:
            return Arm(tuple(Section(s.d, s.l_min, s.l_max, s.l_rest or s.l_min)
                             for s in self.arm.sections), self.arm.connectors)
        return self.arm.build()


SCENARIOS = {"paper": Scenario.paper, "paper_1khz": Scenario.paper_1khz,
             "paper_tuned": Scenario.paper_tuned, "contact": Scenario.contact_demo,
             "contact_analytic": Scenario.contact_analytic}
