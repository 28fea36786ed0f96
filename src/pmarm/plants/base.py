"""The plant protocol: what a controller may see of the system it drives.

A plant is hardware-shaped: ``reset(q0, qd0)``, ``step(u, dt)``, ``state() -> (q, qd)``. A
simulator, a physics engine or a real arm fit the same slot. Controllers read only ``state()``
-- never a plant's M, C or G (the paper's unknown-model assumption, Sec. 2.2).

Coordinates (Eqs. (95)-(96)): ``q = [SCARA angle 1, SCARA angle 2, PMA 1..4 of section 1, PMA
1..4 of section 2, ...]`` in rad and metres; ``u`` is the generalised force on each coordinate
(N m for the SCARA joints, N along each PMA).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Plant"]


@runtime_checkable
class Plant(Protocol):
    """Minimal interface of a controllable plant with ``n`` actuated coordinates."""

    n: int

    def reset(self, q0: np.ndarray, qd0: np.ndarray) -> None:
        """Put the plant in state ``(q0, qd0)`` and set its clock to 0."""

    def step(self, u: np.ndarray, dt: float) -> None:
        """Apply the generalised force ``u`` (held constant) for ``dt`` seconds."""

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured ``(q, qd)``, each of shape ``(n,)``."""
