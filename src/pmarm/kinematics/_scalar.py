"""Scalar PCC section formulas for compiled code (numba): transform, Jacobian, bias.

The same maps as :mod:`.pcc` (exponential arc coordinates ``q = (theta_x, theta_y, L)``), written
with scalar loops for the compiled kernels (:mod:`pmarm.plants._kernel`, :mod:`._compiled`);
``tests`` check them against the numpy functions.
"""

from __future__ import annotations  # noqa: I001 (the cache's import comes first)

# first: numba's cache keyed on all of pmarm's compiled code, before numba or any of it
from .. import _numba_cache  # noqa: F401

import math

from numba import njit

_SERIES_BELOW = 0.1


@njit(cache=True, inline="always")
def _even(t2):
    t = math.sqrt(t2)
    if t < _SERIES_BELOW:
        f1 = 1.0 + t2 * (-1 / 6 + t2 * (1 / 120 + t2 * (-1 / 5040 + t2 * (1 / 362880))))
        f2 = 0.5 + t2 * (-1 / 24 + t2 * (1 / 720 + t2 * (-1 / 40320 + t2 * (1 / 3628800))))
        f3 = 1 / 6 + t2 * (-1 / 120 + t2 * (1 / 5040 + t2 * (-1 / 362880 + t2 / 39916800)))
        g1 = -1 / 3 + t2 * (1 / 30 + t2 * (-1 / 840 + t2 * (1 / 45360 - t2 / 3991680)))
        g2 = -1 / 12 + t2 * (1 / 180 + t2 * (-1 / 6720 + t2 * (1 / 453600 - t2 / 47900160)))
    else:
        s, c = math.sin(t), math.cos(t)
        f1 = s / t
        f2 = (1.0 - c) / t2
        f3 = (1.0 - f1) / t2
        g1 = (c - f1) / t2
        g2 = (f1 - 2.0 * f2) / t2
    return f1, f2, f3, g1, g2


@njit(cache=True)
def _section(tx, ty, L, R, p, J):
    """Local transform (R 3x3, p 3) and Jacobian J (6x3) of one section, written in place."""
    t2 = tx * tx + ty * ty
    f1, f2, f3, g1, g2 = _even(t2)
    R[0, 0] = 1.0 - f2 * tx * tx
    R[0, 1] = -f2 * tx * ty
    R[0, 2] = f1 * tx
    R[1, 0] = -f2 * tx * ty
    R[1, 1] = 1.0 - f2 * ty * ty
    R[1, 2] = f1 * ty
    R[2, 0] = -f1 * tx
    R[2, 1] = -f1 * ty
    R[2, 2] = 1.0 - f2 * t2
    p[0] = L * f2 * tx
    p[1] = L * f2 * ty
    p[2] = L * f1
    J[0, 0] = L * (f2 + g2 * tx * tx)
    J[1, 0] = L * g2 * tx * ty
    J[2, 0] = L * g1 * tx
    J[0, 1] = L * g2 * tx * ty
    J[1, 1] = L * (f2 + g2 * ty * ty)
    J[2, 1] = L * g1 * ty
    J[0, 2] = f2 * tx
    J[1, 2] = f2 * ty
    J[2, 2] = f1
    # omega = J_l(w) dw/dq, w = (-ty, tx, 0); W = [w]x, J_l = I + f2 W + f3 W^2
    # columns of J_l: dw/dtx = e_y -> J_l[:, 1]; dw/dty = -e_x -> -J_l[:, 0]
    # W = [[0, 0, tx], [0, 0, ty], [-tx, -ty, 0]]; W^2 = [[-tx^2, -tx ty, 0], [-tx ty, -ty^2, 0],
    # [0, 0, -t2]]
    J[3, 0] = -f3 * tx * ty
    J[4, 0] = 1.0 - f3 * ty * ty
    J[5, 0] = -f2 * ty
    J[3, 1] = -(1.0 - f3 * tx * tx)
    J[4, 1] = f3 * tx * ty
    J[5, 1] = f2 * tx
    J[3, 2] = 0.0  # the length does not turn the plate
    J[4, 2] = 0.0
    J[5, 2] = 0.0


@njit(cache=True, inline="always")
def _even_d(t2, f1, f2, f3, g1, g2):
    """Derivatives w.r.t. ``t2 = theta^2`` of the even functions of :func:`_even`:
    ``f1' = g1 / 2``, ``f2' = g2 / 2``, ``f3' = -(g1 / 2 + f3) / t2``,
    ``g1' = -(f1 + 3 g1) / (2 t2)``, ``g2' = (g1 - 4 g2) / (2 t2)`` (series near 0)."""
    if t2 < _SERIES_BELOW * _SERIES_BELOW:
        f3d = -1 / 120 + t2 * (2 / 5040 + t2 * (-3 / 362880 + t2 * (4 / 39916800)))
        g1d = 1 / 30 + t2 * (-2 / 840 + t2 * (3 / 45360 + t2 * (-4 / 3991680)))
        g2d = 1 / 180 + t2 * (-2 / 6720 + t2 * (3 / 453600 + t2 * (-4 / 47900160)))
    else:
        f3d = -(0.5 * g1 + f3) / t2
        g1d = -(f1 + 3.0 * g1) / (2.0 * t2)
        g2d = (g1 - 4.0 * g2) / (2.0 * t2)
    return 0.5 * g1, 0.5 * g2, f3d, g1d, g2d


@njit(cache=True)
def _section_bias(tx, ty, L, v, out):
    """``out (6,) = (d/ds J(q + s v))|_0 v`` of one section, in closed form: the derivative
    of every entry of :func:`_section`'s Jacobian along ``v``, applied to ``v``."""
    vx, vy, vL = v[0], v[1], v[2]
    t2 = tx * tx + ty * ty
    f1, f2, f3, g1, g2 = _even(t2)
    f1d, f2d, f3d, g1d, g2d = _even_d(t2, f1, f2, f3, g1, g2)
    w = 2.0 * (tx * vx + ty * vy)  # d(t2)/ds
    cross = vx * ty + tx * vy  # d(tx ty)/ds
    d00 = vL * (f2 + g2 * tx * tx) + L * (f2d * w + g2d * w * tx * tx + 2.0 * g2 * tx * vx)
    d10 = vL * g2 * tx * ty + L * (g2d * w * tx * ty + g2 * cross)
    d20 = vL * g1 * tx + L * (g1d * w * tx + g1 * vx)
    d11 = vL * (f2 + g2 * ty * ty) + L * (f2d * w + g2d * w * ty * ty + 2.0 * g2 * ty * vy)
    d21 = vL * g1 * ty + L * (g1d * w * ty + g1 * vy)
    d02 = f2d * w * tx + f2 * vx
    d12 = f2d * w * ty + f2 * vy
    d22 = f1d * w
    out[0] = d00 * vx + d10 * vy + d02 * vL
    out[1] = d10 * vx + d11 * vy + d12 * vL
    out[2] = d20 * vx + d21 * vy + d22 * vL
    d30 = -(f3d * w * tx * ty + f3 * cross)
    d40 = -(f3d * w * ty * ty + 2.0 * f3 * ty * vy)
    d50 = -(f2d * w * ty + f2 * vy)
    d31 = f3d * w * tx * tx + 2.0 * f3 * tx * vx
    d41 = f3d * w * tx * ty + f3 * cross
    d51 = f2d * w * tx + f2 * vx
    out[3] = d30 * vx + d31 * vy
    out[4] = d40 * vx + d41 * vy
    out[5] = d50 * vx + d51 * vy
