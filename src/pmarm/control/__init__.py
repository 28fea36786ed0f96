"""Controllers (Sec. 3) behind one protocol, and the registry by name."""

from .barrier import Bound, blf
from .base import Controller, Memory, RefSample
from .ilbc import ILBC
from .ilsmc import IILSMC
from .impedance import ImpedanceFilter
from .pd import PD
from .practical import PracticalILBC
from .reconstruction import reconstruct

__all__ = ["Controller", "Memory", "RefSample", "ILBC", "IILSMC", "PD", "PracticalILBC",
           "ImpedanceFilter",
           "Bound", "blf", "reconstruct", "CONTROLLERS", "make_controller"]

#: name -> (class, attribute of the Scenario holding its settings)
CONTROLLERS = {"ilbc": (ILBC, "ilbc"), "iilsmc": (IILSMC, "iilsmc"), "pd": (PD, "pd"),
               "ilbc_practical": (PracticalILBC, "practical")}


def make_controller(name: str, scenario) -> Controller:
    """Controller ``name`` configured from ``scenario`` (one clear error for unknown names)."""
    try:
        cls, attr = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}") from None
    if getattr(cls, "uses_actuator", False):  # laws that keep within the PMAs' forces
        act = getattr(scenario, "actuator", None)
        return cls(scenario.n, getattr(scenario, attr), n_base=scenario.n_base,
                   actuator=None if act is None else act.model(scenario.arm))
    if getattr(cls, "needs_base", False):  # laws that tell base joints from PMAs
        return cls(scenario.n, getattr(scenario, attr), n_base=scenario.n_base)
    return cls(scenario.n, getattr(scenario, attr))
