"""The impedance outer loop run online on a measured force (Sec. 3.1, Eqs. (47)-(50)).

In a contact scenario the force the tip feels is known only as the trial runs, so the outer
loop runs sample by sample: ``x_e`` follows the measured ``F_int`` through the exact ZOH filter
of :class:`~.impedance.ImpedanceFilter`, ``x_r = x_d - x_e`` (Eqs. (48)-(49)); the PMA references
move by ``-x_r`` along the arm axis through ``g``, the minimum-norm inverse of the axial row of
the arm Jacobian at ``x_c(0)`` (exact for a straight arm), and Eq. (50) reconstructs ``x_g`` with
the trial's measured initial state.

:func:`online_sample` is that sample, written once: the Python loop
(:func:`pmarm.experiment.simulate.simulate_trial`) and the compiled trial loop both call it, on
the records :func:`online_records` builds (:func:`no_online` where a trial has no online loop).
"""

from __future__ import annotations  # noqa: I001 (the cache's import comes first)

# first: numba's cache keyed on all of pmarm's compiled code, before numba or any of it
from .. import _numba_cache  # noqa: F401

from typing import NamedTuple

import numpy as np
from numba import njit

from .impedance import ImpedanceFilter
from .reconstruction import gammas

__all__ = ["OnlineParams", "OnlineState", "online_records", "no_online", "online_sample"]


class OnlineParams(NamedTuple):
    """What the online outer loop of one trial reads (``N`` samples, ``n`` channels)."""
    on: bool                 # an online outer loop (a contact scenario)
    F_id: float              # the desired contact force (N)
    Ad: np.ndarray           # (2, 2) the filter's ZOH state matrix
    bd: np.ndarray           # (2,) its input vector
    A1: np.ndarray           # (2,) the second row of the continuous filter's A: x_e'' = A1 z + b1 f
    b1: float
    g: np.ndarray            # (n,) the channels' share of a tip move along the arm axis
    x_d: np.ndarray          # (3, N) x_d and its first two derivatives
    xc: np.ndarray           # (3, N, n) x_c, x_c', x_c'' before the outer loop moves them
    G: np.ndarray            # (2, 3, N) Gamma_1, Gamma_2 and their derivatives (Eq. (50))
    x1_0: np.ndarray         # (n,) the measured initial state
    x2_0: np.ndarray


class OnlineState(NamedTuple):
    """What it carries from a sample to the next, in place: the filter's state ``z = (x_e,
    x_e')``, the initial errors ``e0, e0d`` (set at the first sample, ``started[0]``), and
    ``xc (2, n)``: the desired ``x_c, x_c'`` of the current sample after the outer loop."""
    z: np.ndarray
    e0: np.ndarray
    e0d: np.ndarray
    started: np.ndarray
    xc: np.ndarray


def online_records(sc, reference, x1_0, x2_0) -> tuple[OnlineParams, OnlineState]:
    """The records of a contact scenario's trial (``sc``, its ``reference``, the measured
    initial state)."""
    r = sc.reference
    filt = ImpedanceFilter(r.H, r.B, r.K, sc.dt)
    arm = sc.arm_model()
    nb = sc.n_base
    row = arm.jacobian(reference.xc[0, nb:])[2]  # d(tip z)/dl in the arm base frame
    g = np.concatenate([np.zeros(nb), row / (row @ row)])
    c = np.ascontiguousarray
    prm = OnlineParams(True, float(r.F_id), c(filt.Ad), c(filt.bd), c(filt.A[1]), float(filt.b[1]),
                       c(g), c(np.vstack([reference.x_d[None], reference.x_d_derivs])),
                       c(np.stack([reference.xc, reference.xcd, reference.xcdd])),
                       c(gammas(reference.t, sc.rho, sc.reconstruction)),
                       c(np.asarray(x1_0, float)), c(np.asarray(x2_0, float)))
    n = g.shape[0]
    return prm, OnlineState(np.zeros(2), np.zeros(n), np.zeros(n), np.zeros(1, np.bool_),
                            np.zeros((2, n)))


def no_online(n: int) -> tuple[OnlineParams, OnlineState]:
    """Placeholders of the records' types for a trial without an online outer loop."""
    z1, z2 = np.zeros(1), np.zeros((1, 1))
    prm = OnlineParams(False, 0.0, np.zeros((2, 2)), np.zeros(2), np.zeros(2), 0.0, z1, z2,
                       np.zeros((3, 1, 1)), np.zeros((2, 3, 1)), z1, z1)
    return prm, OnlineState(np.zeros(2), z1, z1, np.zeros(1, np.bool_), z2)


@njit(cache=True)
def online_sample(k, force, prm, st, xg, xgd, xgdd):
    """Sample ``k`` of the outer loop on the measured contact force ``force``: writes ``x_g,
    x_g', x_g''`` into ``xg, xgd, xgdd (n,)`` and ``x_c, x_c'`` into ``st.xc``, advances the
    filter, and returns ``x_r`` (Eqs. (47)-(50))."""
    f_err = prm.F_id - force
    z = st.z
    xe, xed = z[0], z[1]  # the filter's value now, before it steps (ImpedanceFilter.step)
    z[0] = prm.Ad[0, 0] * xe + prm.Ad[0, 1] * xed + prm.bd[0] * f_err
    z[1] = prm.Ad[1, 0] * xe + prm.Ad[1, 1] * xed + prm.bd[1] * f_err
    xedd = prm.A1[0] * xe + prm.A1[1] * xed + prm.b1 * f_err
    xr = prm.x_d[0, k] - xe
    xrd = prm.x_d[1, k] - xed
    xrdd = prm.x_d[2, k] - xedd
    n = xg.shape[0]
    first = not st.started[0]
    st.started[0] = True
    G = prm.G
    for j in range(n):
        xc = prm.xc[0, k, j] - prm.g[j] * xr
        xcd = prm.xc[1, k, j] - prm.g[j] * xrd
        xcdd = prm.xc[2, k, j] - prm.g[j] * xrdd
        st.xc[0, j] = xc
        st.xc[1, j] = xcd
        if first:
            st.e0[j] = xc - prm.x1_0[j]
            st.e0d[j] = xcd - prm.x2_0[j]
        e0, e0d = st.e0[j], st.e0d[j]
        xg[j] = xc - G[0, 0, k] * e0 - G[1, 0, k] * e0d
        xgd[j] = xcd - G[0, 1, k] * e0 - G[1, 1, k] * e0d
        xgdd[j] = xcdd - G[0, 2, k] * e0 - G[1, 2, k] * e0d
    return xr
