"""Plants: the systems controllers drive, behind the :class:`Plant` protocol."""

from .analytic import AnalyticParams, AnalyticPlant, Disturbance, TipForce
from .base import Plant
from .variations import PlantVariations

__all__ = ["Plant", "AnalyticPlant", "AnalyticParams", "Disturbance", "TipForce",
           "PlantVariations"]
