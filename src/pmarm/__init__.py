"""pmarm: multisection continuum arms driven by pneumatic muscle actuators.

Kinematics, dynamics and impedance iterative-learning backstepping control after Xiao et al.,
Micromachines 13 (2022) 1532, with the corrections listed in docs/errata.md.
"""

from .kinematics import Arm, Section, UnreachableError, pcc

__all__ = ["Arm", "Section", "UnreachableError", "pcc"]
__version__ = "0.1.0"
