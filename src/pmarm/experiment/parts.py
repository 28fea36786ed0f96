"""The records a scenario is made of, besides the controllers' settings: the arm and its
sections, the base, the references, the contact surface, what a results file keeps, the
barrier, the sensor and the actuator (:class:`~pmarm.experiment.scenario.Scenario` holds one
of each; the settings of every controller are beside its law in :mod:`pmarm.control`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from .._config import Config, param, rule
from ..actuators import ExtensorMcKibben, Stage
from ..control.barrier import Bound
from ..kinematics import Arm, Section
from ..kinematics.arm import PAPER_CONNECTOR, PAPER_D, PAPER_L_MAX, PAPER_L_MIN

__all__ = ["SectionConfig", "ArmConfig", "BaseConfig", "ReferenceConfig", "ContactConfig",
           "RecordConfig", "BarrierConfig", "SensorConfig", "ActuatorConfig", "HardwareConfig"]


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

    @rule
    def range_in_order(self) -> None:
        """`l_max` > `l_min`."""
        if not self.l_max > self.l_min:
            raise ValueError(f"l_max must be greater than l_min, got l_min={self.l_min}, "
                             f"l_max={self.l_max}")

    @rule
    def rest_in_range(self) -> None:
        """`l_rest` is 0 or lies in [`l_min`, `l_max`]."""
        if self.l_rest and not self.l_min <= self.l_rest <= self.l_max:
            raise ValueError(f"l_rest must lie in [l_min, l_max] = [{self.l_min:g}, "
                             f"{self.l_max:g}] m (or be 0: a quarter up the range), got "
                             f"{self.l_rest:g}")

    @rule
    def lengths_in_metres(self) -> None:
        """`d` <= 1 m and `l_max` <= 5 m: lengths are in metres (a PMA arm's section is
        centimetres to a metre; 35 for `d` is millimetres)."""
        for name, value, most in (("d", self.d, 1.0), ("l_max", self.l_max, 5.0)):
            if value > most:
                raise ValueError(f"{name} = {value:g} m: lengths are in metres ({name} of a PMA "
                                 f"section is at most {most:g} m; {value:g} mm is "
                                 f"{value / 1000:g} m)")

    rules = (range_in_order, rest_in_range, lengths_in_metres)

    def build(self) -> Section:
        return Section(self.d, self.l_min, self.l_max, self.l_rest or None)


#: keys of the ``[arm]`` shorthand for identical sections
_UNIFORM = ("n_sections", "d", "l_min", "l_max", "l_rest", "connector")


@rule
def _shorthand_not_mixed(data: dict, path: str = "") -> None:
    """the shorthand for identical sections and `[[arm.sections]]` tables are not mixed, nor
    `connector` and `connectors`."""
    short = [k for k in _UNIFORM if k in data]
    if short and "sections" in data:
        raise ValueError(f"{path}{short[0]} belongs to the shorthand for identical sections "
                         f"({', '.join(_UNIFORM)}); with [[{path}sections]] give each section's "
                         f"values in its table and the connector lengths as {path}connectors")
    if "connector" in data and "connectors" in data:
        raise ValueError(f"give {path}connector (one length) or {path}connectors (a list), not "
                         f"both")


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

    @rule
    def one_connector_between_sections(self) -> None:
        """`connectors` has one entry fewer than there are sections."""
        n = len(self.sections)
        if len(self.connectors) != n - 1:
            raise ValueError(f"connectors must have {n - 1} entries (one between each pair of "
                             f"the {n} sections), got {len(self.connectors)}")

    rules = (one_connector_between_sections,)
    table_rules = (_shorthand_not_mixed,)

    def _check(self) -> None:
        if not self.connectors:  # the default: 0.05 m between each pair
            object.__setattr__(self, "connectors", (PAPER_CONNECTOR,) * (len(self.sections) - 1))
        super()._check()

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
            _shorthand_not_mixed(data, path)
            short = {k: data[k] for k in _UNIFORM if k in data}
            rest = {k: v for k, v in data.items() if k not in _UNIFORM}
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

    # the lengths of offset, amplitude and omega are checked against the arm by Scenario
    @rule
    def axis_not_zero(self) -> None:
        """`axis` is not the zero vector."""
        if not np.linalg.norm(self.axis) > 0:
            raise ValueError(f"axis must be a non-zero vector, got {self.axis!r}")

    rules = (axis_not_zero,)

    @classmethod
    def upper_range(cls, arm: ArmConfig, n_base: int = 2, **changes) -> ReferenceConfig:
        """A joint reference extensor PMAs can push along under a load: each section's PMAs
        about ``l_min + 2/3 (l_max - l_min)`` (to the mm), bent by a quarter of the range
        (``amplitude = -(l_max - l_min) / 4``), the base joints' as the paper's (0 rad, 1
        rad); ``changes`` set other fields. The default reference (mid-range, bent by half the
        range) asks a bent arm's lower PMAs to pull once its weight and a payload straighten it
        (the ``realistic`` scenario's arm with its 0.3 kg payload: up to 11.4 N,
        :mod:`pmarm.experiment.feasibility`)."""
        if not all(hasattr(arm, a) for a in ("sections", "connectors")):
            raise ValueError(f"arm must be an ArmConfig (or an Arm), got {type(arm).__name__}")
        if isinstance(n_base, bool) or n_base not in (0, 2):
            raise ValueError(f"n_base must be 2 (SCARA joints) or 0 (a fixed base), got "
                             f"{n_base!r}")
        for key in ("offset", "amplitude"):
            if key in changes:
                raise ValueError(f"upper_range sets {key}; pass it to .replace() afterwards")
        off, amp = [0.0] * n_base, [1.0] * n_base
        for s in arm.sections:
            r = s.l_max - s.l_min
            off += [round(s.l_min + 2.0 * r / 3.0, 3)] * 4
            amp += [round(-0.25 * r, 6)] * 4
        return cls(offset=tuple(off), amplitude=tuple(amp), **changes)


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

    @rule
    def shrinks(self) -> None:
        """`psi0` >= `psi_inf`."""
        if self.psi0 < self.psi_inf:
            raise ValueError(f"psi0 must be >= psi_inf, got psi0={self.psi0}, "
                             f"psi_inf={self.psi_inf}")

    rules = (shrinks,)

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
    force_limit: tuple = param((), auto=True, check="positive_or_inf", unit="N | N m",
                               doc="kind = ideal: each channel's command clipped to [-limit, "
                                   "limit] before it acts (a plant that saturates; "
                                   "ilbc_practical and the ILC family read it and keep their "
                                   "feedforward inside it); empty = no limit")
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
        return Stage(self.model(arm), n, n_base, n_samples, dt, tau=self.tau, slew=self.slew,
                     tau_model=self.driver_lag(), limit=self.force_limit or None)



@dataclass(frozen=True)
class HardwareConfig(Config):
    """How the real-time loop (:mod:`pmarm.experiment.realtime`, docs/hardware.md) runs a
    device: when it stops the arm, and the register map of a Modbus TCP device. A simulated
    run reads none of it.

    The loop paces the control step on the monotonic clock. It calls the device's ``safe()``
    and ends the trial when no newer measurement has come for ``stale_after`` control steps,
    when ``overrun_streak`` steps in a row start more than ``late`` of a step after their time,
    on a non-finite measurement, on psi, and on Ctrl-C. Each step waits up to ``wait`` of a
    step for the device's sample of that step before it takes the newest it has.

    The Modbus map (``modbus://`` devices): input registers from ``modbus_measurements`` hold
    the measurement (sequence number as a 32-bit word pair, time stamp, lengths, velocities,
    chamber pressures; docs/hardware.md), holding registers from ``modbus_commands`` take the
    control word and the command, all values IEEE-754 float32 in two registers, high word
    first.
    """

    stale_after: float = param(3.0, check="positive", unit="steps",
                               doc="the arm is stopped when no newer measurement has come for "
                                   "this many control steps")
    wait: float = param(0.5, check="nonneg", unit="steps",
                        doc="how long a step waits for the device's sample of that step "
                            "before it takes the newest it has")
    late: float = param(0.5, check="positive", unit="steps",
                        doc="a step that starts more than this after its time is late")
    overrun_streak: int = param(20, check="count", unit="1",
                                doc="the arm is stopped after this many late steps in a row")
    priority: int = param(10, check="count0", unit="1",
                          doc="SCHED_FIFO priority of the loop during a trial, and of the twin "
                              "(1-99; 0 = the normal scheduler); where the system refuses it "
                              "the loop runs with the normal one and says so")
    start_timeout: float = param(2.0, check="positive", unit="s",
                                 doc="how long a trial waits for the device's first measurement "
                                     "after reset()")
    modbus_unit: int = param(1, check="count0", unit="1", doc="Modbus unit (slave) id")
    modbus_measurements: int = param(0, check="count0", unit="1",
                                     doc="first input register of the measurement block")
    modbus_commands: int = param(0, check="count0", unit="1",
                                 doc="first holding register of the command block (the "
                                     "control word, then the command)")

    @rule
    def limits_make_sense(self) -> None:
        """`stale_after` >= 1 step (a sample a step old is the newest there can be), `wait` <
        1 step (a step that waits longer is late), `priority` <= 99 (SCHED_FIFO's range)."""
        for name, value, ok, want in (
                ("stale_after", self.stale_after, self.stale_after >= 1, ">= 1 control step"),
                ("wait", self.wait, self.wait < 1, "< 1 control step"),
                ("priority", self.priority, self.priority <= 99, "0..99 (0: the normal "
                                                                 "scheduler)")):
            if not ok:
                raise ValueError(f"hardware.{name} must be {want}, got {value!r}")

    @rule
    def modbus_map_fits(self) -> None:
        """`modbus_unit` <= 247 and the register blocks start below 65536 (Modbus's ranges)."""
        if self.modbus_unit > 247:
            raise ValueError(f"hardware.modbus_unit must be a Modbus unit id 0..247, got "
                             f"{self.modbus_unit!r}")
        for name in ("modbus_measurements", "modbus_commands"):
            if getattr(self, name) > 65535:
                raise ValueError(f"hardware.{name} must be a register address 0..65535, got "
                                 f"{getattr(self, name)!r}")

    rules = (limits_make_sense, modbus_map_fits)
