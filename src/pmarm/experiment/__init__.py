"""Experiments: the scenario, one trial, the iteration loop, labelled results."""

from .results import load, metrics, save
from .scenario import SCENARIOS, Scenario
from .trials import make_plant, run_trials

__all__ = ["Scenario", "SCENARIOS", "run_trials", "make_plant", "metrics", "save", "load"]
