"""Robust scale: the one home of the median-absolute-deviation to sigma factor, and a median for
the small arrays of the estimator's inner loops."""
from __future__ import annotations

import numpy as np

__all__ = ["MAD_TO_SIGMA", "median"]

#: For a normal distribution, sigma = MAD_TO_SIGMA * median |x - median x|:
#: 1 / Phi^-1(3/4) = 1.482602..., rounded to the customary four decimals.
MAD_TO_SIGMA = 1.4826


def median(x: np.ndarray) -> float:
    """``np.median`` of a 1-D array, bit for bit (the middle element, or the mean of the middle
    two; NaN if any element is NaN or the array is empty), by one ``np.partition``: a fifth of
    ``np.median``'s cost on the few hundred values of a gate."""
    x = np.asarray(x, float).reshape(-1)
    n = x.size
    if n == 0 or np.isnan(x).any():
        return float("nan")
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    p = np.partition(x, (k - 1, k))
    return float((p[k - 1] + p[k]) / 2.0)
