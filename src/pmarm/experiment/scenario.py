"""The experiment configuration: one frozen, validated :class:`Scenario` per experiment.

``Scenario.paper()`` is the simulation of Sec. 5 (Table 2, Eqs. (92)-(97)) with the values the
paper leaves out chosen once, here (ERRATA S1-S3). Channels: SCARA joints 1-2, then PMA 1-8
(section 1, then section 2), as in Eqs. (95)-(96).

The scenario is written by concern: this module holds the record itself and re-exports the
rest under the names it always had -- the records it is made of (:mod:`.parts`), the settings
of every controller (beside each law in :mod:`pmarm.control`; one table per registered law,
:mod:`pmarm.control.registry`), the per-channel defaults (:mod:`.channels`), the checks
across fields (:mod:`.rules`) and the registered scenarios (:mod:`.named`).
"""

from __future__ import annotations

import inspect
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from .._config import Config, param
from .._io import write_atomic
from ..control.computed_torque import ComputedTorqueConfig
from ..control.ilbc import ILBCConfig
from ..control.ilc import GradientILCConfig, ILCFeedbackConfig, ILCPDConfig, NormOptimalConfig
from ..control.ilsmc import IILSMCConfig
from ..control.levers import BENDING_PER_LEVER, DAMPING_PER_LEVER, levers  # noqa: F401 (kept here)
from ..control.pd import PDConfig
from ..control.practical import PracticalConfig
from ..control.registry import tables as law_tables
from ..kinematics import Arm, Section
from ..kinematics.arm import PAPER_CONNECTOR
from ..plants.analytic import AnalyticParams, Disturbance, TipForce
from ..plants.mujoco import DEFAULT_DISKS
from ..plants.variations import PlantVariations
from .channels import BELOW_NYQUIST, CHANNEL_DEFAULTS, channel_defaults
from .channels import channel_setting as _channel_setting
from .channels import with_channel_settings as _with_channel_settings
from .named import REGISTERED, NamedScenarios
from .parts import (
    _UNIFORM,  # noqa: F401 (the [arm] shorthand's keys, kept here)
    ActuatorConfig,
    ArmConfig,
    BarrierConfig,
    BaseConfig,
    ContactConfig,
    HardwareConfig,
    RecordConfig,
    ReferenceConfig,
    SectionConfig,
    SensorConfig,
)
from .rules import RULES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "SectionConfig", "ArmConfig", "BaseConfig", "ReferenceConfig", "BarrierConfig",
    "ILBCConfig", "IILSMCConfig", "PDConfig", "PracticalConfig", "ContactConfig", "SensorConfig",
    "ActuatorConfig", "ComputedTorqueConfig", "RecordConfig", "HardwareConfig",
    "ILCFeedbackConfig", "ILCPDConfig", "NormOptimalConfig", "GradientILCConfig",
    "CHANNEL_DEFAULTS", "BELOW_NYQUIST", "channel_defaults",
    "Scenario", "SCENARIOS",
]

def _law_tables(after: str):
    """A class decorator: the record gets one field per settings table of the registered laws
    (:func:`pmarm.control.registry.tables`, in its order), named by the table's key and holding
    its record's defaults, after its own field ``after`` (before :func:`dataclass` makes the
    fields)."""
    def add(cls):
        own = inspect.get_annotations(cls)
        laws = law_tables()
        clash = sorted(set(laws) & set(own))
        if clash:
            raise TypeError(f"the settings table [{clash[0]}] of a registered law has the name "
                            f"of a field of {cls.__name__}; give the law another key")
        annotations = {}
        for name, kind in own.items():
            annotations[name] = kind
            if name == after:
                for key, record in laws.items():
                    annotations[key] = record
                    setattr(cls, key, param(record(), check=None))
        cls.__annotations__ = annotations
        return cls

    return add


@dataclass(frozen=True)
@_law_tables(after="actuator")
class Scenario(NamedScenarios, Config):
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
    variations: PlantVariations = param(PlantVariations(), check=None)
    barrier: BarrierConfig = param(BarrierConfig(), check=None)
    sensor: SensorConfig = param(SensorConfig(), check=None)
    actuator: ActuatorConfig = param(ActuatorConfig(), check=None)
    # here: one table per registered law, [ilbc], [iilsmc], [pd], [practical], ...
    # (pmarm.control.registry.tables(); added by _law_tables)
    controllers: dict = param({}, check=None, unit="-",
                              doc='settings of your own controllers: [controllers."module:Class"] '
                                  "tables, passed to the class as keyword arguments")
    divergence_bound: float = param(1.0, check="positive", unit="m | rad",
                                    doc="a trial has diverged when some |s1| exceeds this")
    u_max: float = param(1e4, check="positive", unit="N | N m",
                         doc="a trial stops when some |u| exceeds this")
    record: RecordConfig = param(RecordConfig(), check=None)
    hardware: HardwareConfig = param(HardwareConfig(), check=None)

    rules = RULES  # the checks across fields (pmarm.experiment.rules)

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
        super()._check()  # rules, in order

    # ------------------------------------------------------------------ changes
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




#: the registered scenarios by name (:mod:`.named`): name -> constructor
SCENARIOS = {name: getattr(Scenario, constructor) for name, constructor in REGISTERED.items()}
