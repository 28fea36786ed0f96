"""pmarm: multisection continuum arms driven by pneumatic muscle actuators.

Kinematics, dynamics and impedance iterative-learning backstepping control after Xiao et al.,
Micromachines 13 (2022) 1532, with the corrections listed in docs/errata.md.

``import pmarm`` imports only the version: every other name of ``__all__`` is imported from its
module on first use (PEP 562), so that ``pmarm --version`` and ``--help`` do not wait for numba,
scipy and xarray. Each module with compiled code imports :mod:`pmarm._numba_cache` itself,
before numba compiles any of it.
"""

import importlib as _importlib

from ._version import __version__

__all__ = ["Arm", "Section", "UnreachableError", "pcc", "Scenario", "run_trials", "metrics",
           "save", "load", "Memory", "Plant", "AnalyticPlant", "PlantVariations", "Sweep",
           "run_sweep", "reproduce", "run", "RunResult", "__version__"]

#: where each lazy name of ``__all__`` comes from: name -> module (relative to pmarm)
_LAZY = {
    "Memory": ".control",
    **dict.fromkeys(("Scenario", "Sweep", "load", "metrics", "run_sweep", "run_trials", "save"),
                    ".experiment"),
    **dict.fromkeys(("Arm", "Section", "UnreachableError", "pcc"), ".kinematics"),
    **dict.fromkeys(("RunResult", "reproduce", "run"), ".pipeline"),
    **dict.fromkeys(("AnalyticPlant", "Plant", "PlantVariations"), ".plants"),
}
#: the modules that ``import pmarm`` made attributes of the package when it imported them all:
#: still attributes (``pmarm.experiment.tuning`` after ``import pmarm``), imported on first use
_SUBMODULES = frozenset({"actuators", "control", "experiment", "kinematics", "pipeline", "plants",
                         "sensors", "_config", "_io", "_numba_cache", "_pairwise", "_records",
                         "_validate"})


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(_importlib.import_module(_LAZY[name], __name__), name)
    elif name in _SUBMODULES:
        value = _importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # once: later lookups find it without this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if "gymnasium" in __import__("sys").modules:  # its ids, for gymnasium.make (docs/envs.md)
    _importlib.import_module(".envs", __name__)
