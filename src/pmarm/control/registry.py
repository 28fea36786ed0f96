"""One descriptor per control law (:class:`Law`) and the registry of them by name (:data:`LAWS`).

A law is registered once, here: its name, class, settings record, the scenario table that holds
its settings, how it is built from a scenario, its tunable gains and its label on figures.
Every list of laws derives from the registry: the controller names
(:data:`pmarm.control.CONTROLLERS`, ``--controllers``), the settings tables of
:class:`~pmarm.experiment.scenario.Scenario` (one field per table, with the record's defaults;
its per-channel defaults and Nyquist-limited keys from the record's ``per_channel`` and
``below_nyquist``), the gains :func:`pmarm.experiment.tuning.tune` scales
(:data:`pmarm.experiment.tuning.GAINS`) and the figures' labels. docs/writing-a-law.md walks
through adding one.

The scenario's tables are made when :mod:`pmarm.experiment.scenario` is imported, from the laws
registered by then (those of this module). A law registered later (:func:`register` from your
own code) reads its settings from the scenario's ``[controllers.<name>]`` table instead, checked
against its settings record when the law is built.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from .._config import Config
from .computed_torque import ComputedTorque, ComputedTorqueConfig
from .ilbc import ILBC, ILBCConfig
from .ilc import (
    ILCPD,
    GradientILC,
    GradientILCConfig,
    ILCFeedbackConfig,
    ILCPDConfig,
    NormOptimalConfig,
    NormOptimalILC,
)
from .ilsmc import IILSMC, IILSMCConfig
from .pd import PD, PDConfig
from .practical import PracticalConfig, PracticalILBC

__all__ = ["Law", "LAWS", "register", "unregister", "get", "tables", "LawView", "on_channels",
           "on_scenario"]


def on_channels(cls: type) -> Callable[[Any, Any], Any]:
    """The build of a law that needs only the number of channels: ``cls(scenario.n,
    settings)``."""
    def build(scenario, settings):
        return cls(scenario.n, settings)

    build.__qualname__ = f"on_channels({cls.__name__})"
    return build


def on_scenario(cls: type) -> Callable[[Any, Any], Any]:
    """The build of a law that reads the scenario (the arm, the base, a shared table):
    ``cls(scenario, settings)``."""
    def build(scenario, settings):
        return cls(scenario, settings)

    build.__qualname__ = f"on_scenario({cls.__name__})"
    return build


@dataclasses.dataclass(frozen=True)
class Law:
    """One control law.

    ``name``: the registered name (``run_trials(sc, name)``, ``--controllers``); ``cls``: the
    controller class (the protocol of :mod:`.base`); ``settings``: its settings record, a
    frozen :class:`pmarm._config.Config` dataclass whose defaults are the law's; ``key``: the
    scenario table that holds them (``[practical]`` for ``"ilbc_practical"``; ``sc.practical``);
    ``build(scenario, settings) -> controller``: how it is made for a scenario, given its
    settings (:func:`on_channels` when omitted); ``gains``: the dotted scenario paths
    :func:`pmarm.experiment.tuning.tune` scales (none: the law is tuned only with explicit
    gains); ``label``: its name on figures (``name`` when empty); ``shared``: the ``(key,
    settings record)`` of tables it reads besides its own, which other laws read too (the ILC
    family's ``[ilc_feedback]``); the scenario gets each once, before the first law that reads
    it.
    """

    name: str
    cls: type
    settings: type
    key: str
    build: Callable[[Any, Any], Any] | None = None
    gains: tuple[str, ...] = ()
    label: str = ""
    shared: tuple[tuple[str, type], ...] = ()

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name and ":" not in self.name
                and self.name.strip() == self.name):
            raise ValueError(f"Law.name must be a non-empty name without ':' (that names a class "
                             f"of your own), got {self.name!r}")
        if not isinstance(self.cls, type):
            raise ValueError(f"Law.cls of {self.name!r} must be a class, got {self.cls!r}")
        for method in ("start", "step", "finish"):
            if not callable(getattr(self.cls, method, None)):
                raise ValueError(f"Law.cls of {self.name!r}: {self.cls.__name__} does not "
                                 f"implement the controller protocol (no {method}(); see "
                                 f"pmarm.control.base)")
        for key, record in ((self.key, self.settings), *self.shared):
            if not (isinstance(key, str) and key.isidentifier()):
                raise ValueError(f"the table key of {self.name!r} must be a Python identifier "
                                 f"(a TOML table and a scenario field), got {key!r}")
            if not (isinstance(record, type) and issubclass(record, Config)
                    and dataclasses.is_dataclass(record)):
                raise ValueError(f"the settings of {self.name!r} ([{key}]) must be a Config "
                                 f"dataclass (pmarm._config), got {record!r}")
            names = {f.name for f in dataclasses.fields(record)}
            for field in (*(c[0] for c in record.per_channel), *record.below_nyquist):
                if field not in names:
                    raise ValueError(f"{record.__name__}: {field!r} of its per_channel or "
                                     f"below_nyquist is not one of its fields "
                                     f"({', '.join(sorted(names))})")
        if self.build is not None and not callable(self.build):
            raise ValueError(f"Law.build of {self.name!r} must be callable(scenario, settings), "
                             f"got {self.build!r}")
        gains = tuple(self.gains)
        if not all(isinstance(g, str) and g for g in gains):
            raise ValueError(f"Law.gains of {self.name!r} must be dotted scenario paths, got "
                             f"{self.gains!r}")
        object.__setattr__(self, "gains", gains)
        object.__setattr__(self, "shared", tuple(tuple(s) for s in self.shared))
        if not self.label:
            object.__setattr__(self, "label", self.name)

    def settings_of(self, scenario) -> Config:
        """This law's settings in ``scenario``: its table ``scenario.<key>``, or, for a law
        registered after the scenario's record was made, its ``[controllers.<name>]`` table
        read by the settings record (unknown keys and bad values are errors naming them)."""
        if self.key in getattr(type(scenario), "__dataclass_fields__", {}):
            value = getattr(scenario, self.key)
            if not isinstance(value, self.settings):
                raise ValueError(f"controller {self.name!r} reads its settings from the "
                                 f"scenario's {self.key!r}, which holds a "
                                 f"{type(value).__name__}, not a {self.settings.__name__}")
            return value
        table = getattr(scenario, "controllers", {}).get(self.name, {})
        return self.settings.from_dict(table, f"controllers.{self.name}.")

    def make(self, scenario):
        """The controller for ``scenario``, configured from its settings."""
        build = self.build or on_channels(self.cls)
        return build(scenario, self.settings_of(scenario))


#: name -> :class:`Law`, in registration order (the order of every list derived from it)
LAWS: dict[str, Law] = {}


def tables() -> dict[str, type]:
    """The settings tables of the registered laws, ``{key: settings record}``, in the order
    the scenario holds them: each law's shared tables (the first time one is read), then its
    own."""
    out: dict[str, type] = {}
    for law in LAWS.values():
        for key, record in (*law.shared, (law.key, law.settings)):
            out.setdefault(key, record)
    return out


def register(law: Law) -> Law:
    """Add ``law`` to :data:`LAWS` (and return it). A name registered already, or a table key
    another law holds with another settings record, is an error."""
    if not isinstance(law, Law):
        raise ValueError(f"register takes a pmarm.control.registry.Law, got {law!r}")
    if law.name in LAWS:
        raise ValueError(f"controller {law.name!r} is registered already "
                         f"({LAWS[law.name].cls.__name__}); unregister it first")
    held = tables()
    for key, record in (*law.shared, (law.key, law.settings)):
        if key in held and held[key] is not record:
            raise ValueError(f"table [{key}] of {law.name!r} holds {held[key].__name__} for "
                             f"another law; give {law.name!r} its own key (or share the record)")
    LAWS[law.name] = law
    return law


def unregister(name: str) -> Law:
    """Remove the law ``name`` from :data:`LAWS` (and return it)."""
    try:
        return LAWS.pop(name)
    except KeyError:
        raise ValueError(f"controller {name!r} is not registered; known: "
                         f"{', '.join(LAWS)}") from None


def get(name: str) -> Law:
    """The law registered as ``name``, or one ValueError listing the known names."""
    try:
        return LAWS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(LAWS)}, or "
                         f"'package.module:Class' for your own") from None


class LawView(Mapping):
    """A read-only mapping ``name -> what(law)`` over the laws registered now (those for which
    ``keep(law)`` holds), in registration order: a list of laws that follows the registry."""

    def __init__(self, what: Callable[[Law], Any], keep: Callable[[Law], bool] = lambda law: True):
        self._what, self._keep = what, keep

    def __getitem__(self, name: str) -> Any:
        law = LAWS[name]
        if not self._keep(law):
            raise KeyError(name)
        return self._what(law)

    def __iter__(self) -> Iterator[str]:
        return iter([name for name, law in LAWS.items() if self._keep(law)])

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def __repr__(self) -> str:
        return repr(dict(self))


def _practical(scenario, settings) -> PracticalILBC:
    """``ilbc_practical`` tells the base joints from the PMAs and keeps within the PMAs'
    forces (the scenario's PMA model; ``None`` with ideal actuators) or the ideal actuators'
    force limit (``actuator.force_limit``)."""
    act = getattr(scenario, "actuator", None)
    return PracticalILBC(scenario.n, settings, n_base=scenario.n_base,
                         actuator=None if act is None else act.model(scenario.arm),
                         limit=getattr(act, "force_limit", None) or None)


_FEEDBACK = (("ilc_feedback", ILCFeedbackConfig),)

register(Law("ilbc", ILBC, ILBCConfig, "ilbc", label="proposed (ILBC)",
             gains=("ilbc.k1", "ilbc.k2", "ilbc.k3", "ilbc.gamma", "ilbc.varsigma")))
register(Law("iilsmc", IILSMC, IILSMCConfig, "iilsmc", label="IILSMC",
             gains=("iilsmc.c1", "iilsmc.k1", "iilsmc.k2", "iilsmc.gamma", "iilsmc.q")))
register(Law("pd", PD, PDConfig, "pd", label="impedance PD", gains=("pd.P", "pd.D")))
register(Law("ilbc_practical", PracticalILBC, PracticalConfig, "practical", build=_practical,
             label="ILBC, learning between trials",
             gains=("practical.k1", "practical.k2", "practical.gamma", "practical.L",
                    "practical.ki_elongation")))
register(Law("computed_torque", ComputedTorque, ComputedTorqueConfig, "computed_torque",
             build=on_scenario(ComputedTorque),  # the model-based bound reads the arm's model
             label="computed torque (model-based)",
             gains=("computed_torque.kp", "computed_torque.kd", "computed_torque.ki")))
register(Law("ilc_pd", ILCPD, ILCPDConfig, "ilc_pd", build=on_scenario(ILCPD), shared=_FEEDBACK))
register(Law("ilc_norm_optimal", NormOptimalILC, NormOptimalConfig, "ilc_norm_optimal",
             build=on_scenario(NormOptimalILC), shared=_FEEDBACK))
register(Law("ilc_gradient", GradientILC, GradientILCConfig, "ilc_gradient",
             build=on_scenario(GradientILC), shared=_FEEDBACK))
