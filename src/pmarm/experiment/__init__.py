"""Experiments: the scenario, one trial, the iteration loop, labelled results."""

from .results import load, metrics, save
from .robustness import learning_summary, on_real_arm, robustness_family, shortfalls
from .scenario import SCENARIOS, Scenario
from .sweep import Sweep, apply_settings, load_sweep, make_cases, run_sweep
from .trials import make_plant, run_trials

__all__ = ["Scenario", "SCENARIOS", "run_trials", "make_plant", "metrics", "save", "load",
           "Sweep", "run_sweep", "make_cases", "apply_settings", "load_sweep",
           "robustness_family", "learning_summary", "shortfalls", "on_real_arm"]
