"""The perception's compiled loops (numba), one module per idea.

Estimator and association (re-exported for their callers by ``perception._kernels``):
``model`` (Eqs. (13)-(16) per dot, the tangent basis), ``triangulation`` (rays, beam rows, the
closed-form start), ``gauss_newton`` (Eq. (27) and the fit's covariance), ``gate`` (noise and
drift scales, the dot gate, the laser group test), ``association`` (plane hypotheses against
blobs) and ``estimate_passes`` (passes over whole frames, the first round of the gated fit).
Detectors (re-exported by ``perception._detect_kernels``): ``detection_tiles``,
``detection_background``, ``detection_difference`` and ``registration``.

Every kernel is a two-tier dispatcher (:mod:`laserbench.algorithms.core.jit`, made by ``_jit``):
it runs as Python until compiling it pays, and is then compiled once per machine and kept on
disk (``cache=True``); ``lapack`` gives both tiers the same LAPACK routines. numba
(>= 0.68) keys a cached kernel by the content of its own file only, so a kernel that inlines a
helper of another module here keeps the helper's old code after an edit of that module alone:
whoever edits a helper module clears the cache (a fresh ``NUMBA_CACHE_DIR``, or delete the
``*.nbi``/``*.nbc`` files under ``__pycache__``). Users and CI never edit the sources, so their
caches stay valid.
"""
