"""One constant-curvature section driven by four PMAs.

Reference: Sec. 2.1 of Xiao et al., "Impedance Iterative Learning Backstepping Control for
Output-Constrained Multisection Continuum Arms Based on PMA", Micromachines 13 (2022) 1532,
with the corrections of ERRATA K1-K9 (``shared/ERRATA.md``).

Notation and convention (ERRATA K1)
-----------------------------------
PMA ``j`` (``j = 1..4``) sits at angle ``beta_j = (j - 1) * 90 deg`` on a circle of radius ``d``
around the backbone, i.e. at ``(d cos beta_j, d sin beta_j, 0)`` in the section's base frame.
A section bent by ``theta`` in the plane at angle ``phi`` from ``+x`` (the paper's
``(theta_i, phi_i)``), with backbone arc length ``L`` (the paper's ``l_i``), has PMA lengths

    l_j = L - theta * d * cos(beta_j - phi)                    (Eq. (4) with alpha_j = beta_j - phi)

so the section bends towards the shortest PMA. The pair ``(theta_x, theta_y) = theta (cos phi,
sin phi)`` together with ``L`` are the *exponential arc coordinates* ``q = (theta_x, theta_y, L)``.
They are linear in the lengths (ERRATA K4) and free of the singularities of Eqs. (8)-(13):

    theta_x = (l3 - l1) / (2 d),   theta_y = (l4 - l2) / (2 d),   L = (l1 + l2 + l3 + l4) / 4

The four lengths carry three degrees of freedom: on the model ``l1 + l3 = l2 + l4`` (ERRATA K9).
The maps above ignore the off-model component, which :func:`project_lengths` reports.

The section transform (Eq. (14) with the rotation about *y* of ERRATA K5) is the rotation by
``theta`` about the axis ``(-sin phi, cos phi, 0)`` with the translation

    p = L * ((1 - cos theta) / theta^2 * theta_x, (1 - cos theta) / theta^2 * theta_y,
             sin(theta) / theta)

written with even functions of ``theta`` so it is exact and smooth through the straight state
(ERRATA K7: no case split, unlike Remark 2).
"""

from __future__ import annotations

import numpy as np

from .._validate import as_float_array, check_finite, check_last_axis, check_positive

__all__ = [
    "BETA",
    "arc_from_lengths",
    "lengths_from_arc",
    "project_lengths",
    "arc_parameters",
    "arc_from_parameters",
    "section_transform",
    "section_jacobian",
    "arc_from_position",
    "lengths_jacobian",
    "printed_eq13_theta",
    "printed_eq8_phi",
]

#: PMA angles beta_j = (j - 1) * 90 deg (ERRATA K1).
BETA = np.deg2rad([0.0, 90.0, 180.0, 270.0])
_COS_B = np.round(np.cos(BETA))
_SIN_B = np.round(np.sin(BETA))

# Below this bending angle the even functions are evaluated by their Taylor series (5 terms,
# truncation < 1e-20); above it the closed forms lose at most ~eps/theta^2 = 2e-14 relative.
_SERIES_BELOW = 0.1


def _series(t2: np.ndarray, coeffs: tuple[float, ...]) -> np.ndarray:
    out = np.zeros_like(t2)
    for c in reversed(coeffs):
        out = out * t2 + c
    return out


def _even_functions(t2: np.ndarray):
    """Even functions of theta (given theta^2) used by the transform and its derivatives.

    Returns ``f1 = sin t / t``, ``f2 = (1 - cos t) / t^2``, ``f3 = (t - sin t) / t^3``,
    ``g1 = f1'(t) / t``, ``g2 = f2'(t) / t``.
    """
    t2 = np.asarray(t2)
    t = np.sqrt(t2)
    f1 = np.sinc(t / np.pi)
    f2 = 0.5 * np.sinc(t / (2.0 * np.pi)) ** 2
    small = t < _SERIES_BELOW
    safe = np.where(small, 1.0, t2)
    f3_s = _series(t2, (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800))
    g1_s = _series(t2, (-1 / 3, 1 / 30, -1 / 840, 1 / 45360, -1 / 3991680))
    g2_s = _series(t2, (-1 / 12, 1 / 180, -1 / 6720, 1 / 453600, -1 / 47900160))
    f3 = np.where(small, f3_s, (1.0 - f1) / safe)
    g1 = np.where(small, g1_s, (np.cos(t) - f1) / safe)
    g2 = np.where(small, g2_s, (f1 - 2.0 * f2) / safe)
    return f1, f2, f3, g1, g2


def _check_d(d: object) -> float:
    return check_positive("d", d)


def _lengths(name: str, lengths: object) -> np.ndarray:
    arr = as_float_array(name, lengths)
    check_last_axis(name, arr, 4, "the 4 PMA lengths of one section, in metres")
    return check_finite(name, arr)


def _arc(name: str, q: object) -> np.ndarray:
    arr = as_float_array(name, q)
    check_last_axis(name, arr, 3, "exponential arc coordinates (theta_x, theta_y, L)")
    return check_finite(name, arr)


def arc_from_lengths(lengths: object, d: float) -> np.ndarray:
    """PMA lengths -> exponential arc coordinates (ERRATA K4).

    ``lengths (..., 4) -> q (..., 3)`` with ``q = (theta_x, theta_y, L)``: rad, rad, m.
    Linear, exact, and defined everywhere (replaces Eqs. (6), (8), (10), (13)). Lengths off the
    PCC manifold are mapped as their least-squares projection (:func:`project_lengths`) would be.
    """
    d = _check_d(d)
    lengths = _lengths("lengths", lengths)
    l1, l2, l3, l4 = np.moveaxis(lengths, -1, 0)
    return np.stack(
        [(l3 - l1) / (2.0 * d), (l4 - l2) / (2.0 * d), 0.25 * (l1 + l2 + l3 + l4)], axis=-1
    )


def lengths_from_arc(q: object, d: float) -> np.ndarray:
    """Exponential arc coordinates -> PMA lengths, ``l_j = L - d (theta_x cos b_j + theta_y sin b_j)``.

    ``q (..., 3) -> lengths (..., 4)``. This is Eq. (31) in the convention of ERRATA K1.
    """
    d = _check_d(d)
    q = _arc("q", q)
    tx, ty, L = q[..., 0:1], q[..., 1:2], q[..., 2:3]
    return L - d * (tx * _COS_B + ty * _SIN_B)


def lengths_jacobian(d: float) -> np.ndarray:
    """Constant matrix ``A = dq/dl`` of :func:`arc_from_lengths`: shape (3, 4)."""
    d = _check_d(d)
    return np.array(
        [
            [-1.0 / (2 * d), 0.0, 1.0 / (2 * d), 0.0],
            [0.0, -1.0 / (2 * d), 0.0, 1.0 / (2 * d)],
            [0.25, 0.25, 0.25, 0.25],
        ]
    )


def project_lengths(lengths: object) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares projection onto the PCC manifold ``l1 + l3 = l2 + l4`` (ERRATA K9).

    ``lengths (..., 4) -> (projected (..., 4), residual (...))``. ``residual`` is the signed
    distance ``(l1 - l2 + l3 - l4) / 2`` in metres, so ``|lengths - projected| = |residual|``.
    The projection leaves the arc coordinates (and hence every transform) unchanged.
    """
    lengths = _lengths("lengths", lengths)
    n = np.array([1.0, -1.0, 1.0, -1.0]) / 2.0
    residual = lengths @ n
    return lengths - residual[..., None] * n, residual


def arc_parameters(q: object) -> dict[str, np.ndarray]:
    """Exponential arc coordinates -> the paper's arc parameters.

    ``q (..., 3) ->`` dict of arrays of shape ``(...)``: ``theta`` (bending angle, rad),
    ``phi`` (bending-plane angle from +x in (-pi, pi], rad; 0 when straight; atan2 as in
    ERRATA K2), ``curvature`` (1/m, the paper's ``k_i``), ``radius`` (m, ``inf`` when straight),
    ``L`` (backbone arc length, m).
    """
    q = _arc("q", q)
    tx, ty, L = np.moveaxis(q, -1, 0)
    theta = np.hypot(tx, ty)
    with np.errstate(divide="ignore"):
        radius = np.where(theta > 0, L / np.where(theta > 0, theta, 1.0), np.inf)
    return {
        "theta": theta,
        "phi": np.arctan2(ty, tx),
        "curvature": theta / L,
        "radius": radius,
        "L": L,
    }


def arc_from_parameters(theta: object, phi: object, L: object) -> np.ndarray:
    """``(theta, phi, L)`` each of shape (...) -> ``q (..., 3)``."""
    theta = check_finite("theta", as_float_array("theta", theta))
    phi = check_finite("phi", as_float_array("phi", phi))
    L = check_finite("L", as_float_array("L", L))
    theta, phi, L = np.broadcast_arrays(theta, phi, L)
    return np.stack([theta * np.cos(phi), theta * np.sin(phi), L], axis=-1)


def _skew(w: np.ndarray) -> np.ndarray:
    z = np.zeros_like(w[..., 0])
    return np.stack(
        [
            np.stack([z, -w[..., 2], w[..., 1]], -1),
            np.stack([w[..., 2], z, -w[..., 0]], -1),
            np.stack([-w[..., 1], w[..., 0], z], -1),
        ],
        -2,
    )


def _transform_unchecked(q: np.ndarray) -> np.ndarray:
    # R = I + f1 [w] + f2 [w]^2 with w = (-theta_y, theta_x, 0), written out entry by entry.
    tx, ty, L = q[..., 0], q[..., 1], q[..., 2]
    t2 = tx * tx + ty * ty
    f1 = np.sinc(np.sqrt(t2) / np.pi)
    f2 = 0.5 * np.sinc(np.sqrt(t2) / (2.0 * np.pi)) ** 2
    T = np.empty(q.shape[:-1] + (4, 4))
    a, b, c = f2 * tx, f2 * ty, f1 * tx
    T[..., 0, 0] = 1.0 - a * tx
    T[..., 0, 1] = -a * ty
    T[..., 0, 2] = c
    T[..., 1, 0] = -a * ty
    T[..., 1, 1] = 1.0 - b * ty
    T[..., 1, 2] = f1 * ty
    T[..., 2, 0] = -c
    T[..., 2, 1] = -f1 * ty
    T[..., 2, 2] = 1.0 - f2 * t2
    T[..., 0, 3] = L * a
    T[..., 1, 3] = L * b
    T[..., 2, 3] = L * f1
    T[..., 3, :3] = 0.0
    T[..., 3, 3] = 1.0
    return T


def section_transform(q: object, kappa: object = 1.0) -> np.ndarray:
    """Transform from a section's base plate to its slice ``kappa`` (Eq. (14), ERRATA K5, K7).

    ``q (..., 3), kappa (...) -> T (..., 4, 4)``. ``kappa = 1`` is the top plate (the paper's
    ``{O_{i+1}}``), ``kappa in [0, 1]`` the slice ``{O_i^kappa}``: by constant curvature it is
    the transform of the arc coordinates ``kappa * q``.
    """
    q = _arc("q", q)
    kappa = check_finite("kappa", as_float_array("kappa", kappa))
    if np.any((kappa < 0) | (kappa > 1)):
        raise ValueError(f"kappa must lie in [0, 1], got {kappa!r}")
    return _transform_unchecked(q * kappa[..., None])


def section_jacobian(q: object) -> np.ndarray:
    """Derivative of the top-plate pose w.r.t. ``q``, in the section's base frame.

    ``q (..., 3) -> J (..., 6, 3)``: rows 0-2 ``dp/dq``; rows 3-5 the angular velocity
    ``omega = J_l(w) dw/dq`` with ``w = (-theta_y, theta_x, 0)`` the rotation vector and
    ``J_l`` the left Jacobian of SO(3). Smooth at the straight state.
    """
    q = _arc("q", q)
    return _section_jacobian_unchecked(q)


def _section_jacobian_unchecked(q: np.ndarray) -> np.ndarray:
    tx, ty, L = q[..., 0], q[..., 1], q[..., 2]
    f1, f2, f3, g1, g2 = _even_functions(tx * tx + ty * ty)
    J = np.zeros(q.shape[:-1] + (6, 3))
    J[..., 0, 0] = L * (f2 + g2 * tx * tx)
    J[..., 1, 0] = L * g2 * tx * ty
    J[..., 2, 0] = L * g1 * tx
    J[..., 0, 1] = L * g2 * tx * ty
    J[..., 1, 1] = L * (f2 + g2 * ty * ty)
    J[..., 2, 1] = L * g1 * ty
    J[..., 0, 2] = f2 * tx
    J[..., 1, 2] = f2 * ty
    J[..., 2, 2] = f1
    w = np.stack([-ty, tx, np.zeros_like(tx)], -1)
    W = _skew(w)
    Jl = np.eye(3) + f2[..., None, None] * W + f3[..., None, None] * (W @ W)
    # dw/dtheta_x = (0, 1, 0), dw/dtheta_y = (-1, 0, 0), dw/dL = 0
    J[..., 3:, 0] = Jl[..., :, 1]
    J[..., 3:, 1] = -Jl[..., :, 0]
    return J


def arc_from_position(p: object) -> np.ndarray:
    """Closed-form single-section IK from the top-plate position (Eqs. (21)-(23), ERRATA K2, K8).

    ``p (..., 3) -> q (..., 3)``. ``theta = 2 atan2(sqrt(x^2 + y^2), z)``,
    ``phi = atan2(y, x)``, ``L = |p| theta / (2 sin(theta / 2))`` -- no division by ``cos phi``
    or ``sin theta``, exact at the straight state. Requires ``|p| > 0``.
    """
    p = as_float_array("position", p)
    check_last_axis("position", p, 3, "a top-plate position (x, y, z) in metres")
    check_finite("position", p)
    x, y, z = np.moveaxis(p, -1, 0)
    rho = np.hypot(x, y)
    norm = np.sqrt(rho * rho + z * z)
    if np.any(norm == 0):
        raise ValueError("position must be away from the section base (|p| > 0), got |p| = 0")
    theta = 2.0 * np.arctan2(rho, z)
    L = norm / np.sinc(theta / (2.0 * np.pi))
    # theta / rho, smooth as rho -> 0 (z > 0): 2 atan(rho/z)/rho = (2/z)(1 - u^2/3 + u^4/5 ...)
    u = rho / np.where(z > 0, z, 1.0)
    small = (rho < 1e-4 * np.abs(z)) & (z > 0)
    ratio = np.where(
        small,
        (2.0 / np.where(z > 0, z, 1.0)) * (1.0 - u * u / 3.0 + u**4 / 5.0),
        theta / np.where(rho > 0, rho, 1.0),
    )
    return np.stack([ratio * x, ratio * y, L], axis=-1)


def printed_eq13_theta(lengths: object, d: float) -> np.ndarray:
    """The bending angle exactly as printed in Eq. (13) -- for documentation and tests only.

    ``lengths (..., 4) -> theta (...)``. It is 0/0 on the whole plane ``l1 = l3`` (ERRATA K4);
    use :func:`arc_from_lengths` instead.
    """
    d = _check_d(d)
    lengths = _lengths("lengths", lengths)
    l1, l2, l3, l4 = np.moveaxis(lengths, -1, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (-3 * l1 + l2 + l3 + l4) * np.sqrt((l4 - l2) ** 2 + (l3 - l1) ** 2) / (
            4 * d * (l3 - l1)
        )


def printed_eq8_phi(lengths: object) -> np.ndarray:
    """The bending-plane angle exactly as printed in Eq. (8), with arctan (ERRATA K2).

    ``lengths (..., 4) -> phi (...)``. Documentation and tests only.
    """
    lengths = _lengths("lengths", lengths)
    l1, l2, l3, l4 = np.moveaxis(lengths, -1, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.arctan((l3 - l1) / (l2 - l4))
