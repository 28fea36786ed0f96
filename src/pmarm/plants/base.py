"""The plant protocol: what a controller may see of the system it drives.

A plant is hardware-shaped: ``reset(q0, qd0)``, ``step(u, dt)``, ``state() -> (q, qd)``. A
simulator, a physics engine or a real arm fit the same slot. Controllers read only ``state()``
-- never a plant's M, C or G (the paper's unknown-model assumption, Sec. 2.2).

Coordinates (Eqs. (95)-(96)): ``q = [SCARA angle 1, SCARA angle 2, PMA 1..4 of section 1, PMA
1..4 of section 2, ...]`` in rad and metres (the PMAs alone on a fixed base); ``u`` is the
generalised force on each coordinate (N m for the SCARA joints, N along each PMA).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .._validate import as_float_array, check_finite, check_last_axis, check_positive

__all__ = ["Plant", "substeps", "channel_vector", "BASES", "check_base", "base_joints"]

#: what an arm can stand on: a 2-DOF SCARA (Sec. 5) or a fixed base (Fig. 1)
BASES = ("scara", "fixed")


def check_base(base: object) -> str:
    if base not in BASES:
        raise ValueError(f"base must be one of {', '.join(map(repr, BASES))}, got {base!r}")
    return base


def base_joints(base: str) -> int:
    """Channels of the base before the PMAs: 2 on the SCARA, 0 on a fixed base."""
    return 2 if check_base(base) == "scara" else 0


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


def substeps(dt: object, physics_dt: float) -> int:
    """Number of physics steps in a control step ``dt``; refuses a ``dt`` that is not an
    integer multiple of ``physics_dt`` (a control step must hold whole physics steps)."""
    dt = check_positive("dt", dt)
    ratio = dt / physics_dt
    n_sub = int(round(ratio))
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"dt must be an integer multiple of the physics step {physics_dt!r} s, "
                         f"got dt = {dt!r} s ({ratio:.6g} physics steps)")
    return n_sub


def channel_vector(name: str, value: object, n: int) -> np.ndarray:
    """``value`` as a finite vector of the plant's ``n`` channels, or a ValueError naming it."""
    arr = check_finite(name, as_float_array(name, value))
    check_last_axis(name, arr, n, "base joint angles (if any) then PMA lengths")
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a vector of shape ({n},), got {arr.shape}")
    return arr
