"""Sums in numpy's pairwise order, for compiled code (numba).

``np.sum`` of a contiguous float64 vector adds in blocks of up to 128 terms (8 running sums)
and splits longer vectors in two recursively. The compiled laws (:mod:`pmarm.control._kernels`)
and the trial's guards (:mod:`pmarm.experiment.sample`) sum ``s1^T s1`` and ``zeta^T Phi`` this
way, the order of the numpy code they replaced, so their results stay those of earlier
versions bit for bit.
"""

from __future__ import annotations  # noqa: I001 (the cache's import comes first)

# first: numba's cache keyed on all of pmarm's compiled code, before numba or any of it
from . import _numba_cache  # noqa: F401

import numpy as np
from numba import njit

__all__ = ["psum"]


@njit(cache=True, no_cpython_wrapper=True)
def _block(a, lo, n):
    """numpy's pairwise-sum leaf (``n <= 128``): 8 running sums, then the rest in order."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True, inline="always")
def _split(n):
    n2 = n // 2
    return n2 - n2 % 8


@njit(cache=True, no_cpython_wrapper=True)
def _pairwise(a, lo, n):
    """numpy's pairwise recursion above one block, ``pw(a, n) = pw(a, n2) + pw(a + n2, n - n2)``,
    ``n2`` half of ``n`` rounded down to a multiple of 8, evaluated with an explicit stack
    (numba's cache cannot hold recursive functions, numba issue #6713): each segment's two halves
    are summed, then added left + right, as numpy adds them."""
    seg_lo = np.empty(64, np.int64)
    seg_n = np.empty(64, np.int64)
    split = np.zeros(64, np.bool_)
    vals = np.empty(64)
    seg_lo[0], seg_n[0] = lo, n
    top, nv = 1, 0
    while top > 0:
        t = top - 1
        if seg_n[t] <= 128:
            vals[nv] = _block(a, seg_lo[t], seg_n[t])
            nv += 1
            top -= 1
        elif not split[t]:
            split[t] = True
            n2 = _split(seg_n[t])
            # the right half below the left one: the left is summed first
            seg_lo[top], seg_n[top], split[top] = seg_lo[t] + n2, seg_n[t] - n2, False
            seg_lo[top + 1], seg_n[top + 1], split[top + 1] = seg_lo[t], n2, False
            top += 2
        else:
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            top -= 1
    return vals[0]


@njit(cache=True)
def psum(a, lo, n):
    """``sum(a[lo:lo + n])`` in numpy's pairwise order (``np.sum`` of a contiguous float64
    vector): the laws sum in the order of the numpy transcriptions they replaced, so their
    results stay those of earlier versions bit for bit."""
    if n <= 128:
        return _block(a, lo, n)
    return _pairwise(a, lo, n)
