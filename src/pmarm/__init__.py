"""pmarm: multisection continuum arms driven by pneumatic muscle actuators.

Kinematics, dynamics and impedance iterative-learning backstepping control after Xiao et al.,
Micromachines 13 (2022) 1532, with the corrections listed in docs/errata.md.
"""

# first: numba's cache keyed on all of pmarm's compiled code, before any of it is defined
from . import _numba_cache  # noqa: F401, I001
from ._version import __version__
from .control import Memory
from .experiment import Scenario, Sweep, load, metrics, run_sweep, run_trials, save
from .kinematics import Arm, Section, UnreachableError, pcc
from .pipeline import RunResult, reproduce, run
from .plants import AnalyticPlant, Plant

__all__ = ["Arm", "Section", "UnreachableError", "pcc", "Scenario", "run_trials", "metrics",
           "save", "load", "Memory", "Plant", "AnalyticPlant", "Sweep", "run_sweep", "reproduce",
           "run", "RunResult", "__version__"]
