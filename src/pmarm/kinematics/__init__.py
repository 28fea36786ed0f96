"""Piecewise-constant-curvature kinematics of PMA-driven arms (Sec. 2.1, ERRATA K1-K11)."""

from . import pcc
from ._compiled import forward_batch
from .arm import Arm, Section, UnreachableError

__all__ = ["Arm", "Section", "UnreachableError", "pcc", "forward_batch"]
