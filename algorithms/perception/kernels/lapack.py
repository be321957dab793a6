"""The kernels' LAPACK calls, the same routines in both tiers (:mod:`...core.jit`).

numba's ``np.linalg.inv``, ``eigh`` and ``eigvalsh`` call SciPy's LAPACK (``dgetrf`` and
``dgetri``; ``dsyevd`` on the lower triangle), numpy's call its own build, whose last bits can
differ. A kernel calls :func:`inv`, :func:`eigh` and :func:`eigvalsh` from here instead: in
compiled code they are numba's ``np.linalg`` functions (an ``overload``), run as Python they
call the same SciPy routines the same way, so a kernel's two tiers agree bit for bit
(tests/test_kernel_tiers.py).
"""
from __future__ import annotations

import numpy as np
from numba.extending import overload
from scipy.linalg import lapack

__all__ = ["inv", "eigh", "eigvalsh"]


def _checked(a: np.ndarray) -> np.ndarray:
    if not np.isfinite(a).all():
        raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
    return np.asfortranarray(a, dtype=np.float64)


def inv(a: np.ndarray) -> np.ndarray:
    """np.linalg.inv of a square float64 matrix by LU (dgetrf, dgetri), as numba's."""
    lu, piv, info = lapack.dgetrf(_checked(a))
    if info == 0:
        lu, info = lapack.dgetri(lu, piv)
    if info > 0:
        raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
    return lu


def _syevd(a: np.ndarray, vectors: bool) -> tuple[np.ndarray, np.ndarray]:
    w, v, info = lapack.dsyevd(_checked(a), compute_v=int(vectors), lower=1)
    if info > 0:
        raise ValueError("Internal algorithm failed to converge.")
    return w, v


def eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """np.linalg.eigh of a symmetric float64 matrix (dsyevd, lower triangle), as numba's."""
    return _syevd(a, True)


def eigvalsh(a: np.ndarray) -> np.ndarray:
    """np.linalg.eigvalsh of a symmetric float64 matrix (dsyevd, lower triangle), as numba's."""
    return _syevd(a, False)[0]


@overload(inv)
def _inv_compiled(a):
    return lambda a: np.linalg.inv(a)


@overload(eigh)
def _eigh_compiled(a):
    return lambda a: np.linalg.eigh(a)


@overload(eigvalsh)
def _eigvalsh_compiled(a):
    return lambda a: np.linalg.eigvalsh(a)
