"""The median of a kernel's values by selection: np.median's value, exactly, from a loop that
numba compiles in a fraction of a second (its own np.median compiles a selection and a
partition for seconds, paid by every kernel that calls it on a fresh cache)."""
from __future__ import annotations

import math

import numpy as np

from ._jit import _JIT, njit

__all__ = ["median"]


@njit(**_JIT)
def _select(s, k):
    """The k-th smallest value of ``s`` (1-D float64, reordered in place: Hoare's selection;
    afterwards every value before index k is at most it)."""
    lo, hi = 0, s.shape[0] - 1
    while lo < hi:
        pivot = s[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while s[i] < pivot:
                i += 1
            while s[j] > pivot:
                j -= 1
            if i <= j:
                s[i], s[j] = s[j], s[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return s[k]


@njit(**_JIT)
def median(a):
    """np.median of ``a`` (M,) float64, M > 0: the middle value, or the mean of the two middle
    ones; NaN when any value is NaN (as numpy)."""
    M = a.shape[0]
    s = np.empty(M)
    for i in range(M):
        if a[i] != a[i]:
            return math.nan
        s[i] = a[i]
    h = M // 2
    b = _select(s, h)
    if M % 2:
        return b
    lo = s[0]
    for i in range(1, h):
        lo = max(lo, s[i])
    return (lo + b) / 2.0
