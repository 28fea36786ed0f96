"""What the kinematics refuse: targets out of reach, and arrays that are not rigid transforms.

Shared by :mod:`.arm` and :mod:`.ik` (which :mod:`.arm` calls), so neither imports the other's
callers.
"""

from __future__ import annotations

import numpy as np

from .._validate import as_float_array, check_finite, describe

__all__ = ["UnreachableError", "check_poses"]


class UnreachableError(ValueError):
    """A target the arm cannot reach; ``distance`` is how far the closest solution found is."""

    def __init__(self, message: str, distance: float):
        super().__init__(message)
        self.distance = distance


def check_poses(name: str, value: object, atol: float = 1e-9) -> np.ndarray:
    """Validated array of homogeneous transforms (..., 4, 4) in SE(3)."""
    T = check_finite(name, as_float_array(name, value))
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {T.shape}")
    flat = T.reshape(-1, 4, 4)
    R = flat[:, :3, :3]
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
    bottom = np.abs(flat[:, 3, :] - [0, 0, 0, 1]).max(axis=-1)
    det = np.linalg.det(R)
    bad = np.flatnonzero((err > atol) | (bottom > atol) | (det <= 0))
    if bad.size:
        k = int(bad[0])
        where = f"entry {np.unravel_index(k, T.shape[:-2])} " if T.ndim > 2 else ""
        raise ValueError(
            f"{name} must be a rigid transform in SE(3) (orthonormal rotation with det +1, last "
            f"row [0, 0, 0, 1]); {where}has |R^T R - I| = {err[k]:.3g}, det R = {det[k]:.6g}, "
            f"last row {describe(flat[k, 3])}"
        )
    return T
