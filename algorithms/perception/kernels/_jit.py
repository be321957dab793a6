"""The compile settings every kernel of this package shares: compiled once per machine and
kept on disk (``cache=True``), free of the GIL (``nogil``), and tiered (:mod:`..core.jit`):
a kernel runs as Python until compiling it pays."""
from __future__ import annotations

from ...core.jit import njit

__all__ = ["njit"]

#: the estimator's kernels; x / 0 gives inf or NaN, as numpy
_JIT = dict(cache=True, nogil=True, error_model="numpy")
#: per-dot helpers called in the loops: inlined into their callers (a call would pass the
#: camera arrays with reference counting, ~40 ns per dot, more than the dot's arithmetic)
_INLINE = dict(_JIT, inline="always")
#: the detectors' kernels
_jit = njit(cache=True, nogil=True)
