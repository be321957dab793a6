"""Compiled kernels that run as Python until compiling them pays: a two-tier numba dispatcher.

numba compiles a kernel the first time it is called, 0.2-4 s each on a 2-core machine, and a
job such as ``laserbench gate`` calls some 16 kernels (about 60 functions with their helpers).
On the small arrays of one frame's dots those kernels run about as fast as plain Python, so a
first run that compiles them waits ten times longer than one that does not. A kernel made with
:func:`njit` is a numba dispatcher (``cache=True``: compiled code is kept on disk) whose calls
from Python pick a tier, in this order:

1. **compiled** where this process already compiled it or the disk cache holds it for these
   argument types (loaded, never recompiled);
2. **compiled** where an argument holds at least :data:`LARGE_ELEMENTS` array elements (a
   4-megapixel frame): one call's Python run would cost about a compile;
3. **Python** (``py_func``, the same source) otherwise, timing every call; once the kernel has
   spent as long running as Python in this process as compiling it is estimated to take
   (:func:`compile_estimate_s`, from its bytecode) it is compiled (and cached) at its next
   call. This is the ski-rental rule: the time lost to Python is at most about what the
   compile costs, so a job pays at most about twice the better of the two choices made in
   hindsight, and a kernel that never gets hot is never compiled.

Inside compiled code nothing changes: a kernel calls its helpers compiled (and ``inline`` ones
are inlined), because the dispatcher is numba's own. A kernel compiled for good becomes a plain
``CPUDispatcher`` again, so its calls from Python cost what numba's do. The Python tier keeps numba's semantics
where they differ from Python's: numpy's floating-point errors are silent (``error_model``
"numpy": x / 0 is inf), and numpy scalars in the result are returned as Python scalars, as
numba boxes them. A Python run that raises (Python's float division by zero, say, where numba
gives inf) is undone (the arrays it was given are restored) and the call is made compiled.
The two tiers give the same bits: ``LASERBENCH_KERNELS=check`` runs every call in both and
raises :class:`TierMismatch` on the first difference (tests/test_kernel_tiers.py runs the
gate, every detector and the estimator that way).

``LASERBENCH_KERNELS`` (read when a kernel is first called): ``tiered`` (the default),
``compiled`` (numba's own behaviour: compile at the first call), ``check`` (with
``LASERBENCH_CHECK_UP_TO=N``: only calls whose arguments hold fewer than N elements). A kernel made with
``tier="compiled"`` is always compiled (one whose compiled arithmetic is reassociated,
``fastmath``, cannot match Python's bits). ``NUMBA_DISABLE_JIT=1`` still gives plain functions.

References: numba's dispatcher and cache (numba.core.dispatcher.Dispatcher.compile,
numba.core.caching); the ski-rental problem (Karlin, Manasse, Rudolph and Sleator, "Competitive
snoopy caching", Algorithmica 3, 1988).
"""
from __future__ import annotations

import os
import threading
import time

import numba
import numpy as np
from numba.core.compiler_lock import global_compiler_lock
from numba.core.registry import CPUDispatcher

__all__ = ["njit", "TieredDispatcher", "TierMismatch", "LARGE_ELEMENTS", "COMPILE_S",
           "bytecode_bytes", "compile_estimate_s", "tier_stats"]

#: array elements in one argument from which a call is compiled at once: 2^22 (a 4-megapixel
#: frame), where one per-pixel pass as Python takes about as long as a compile (the detector's
#: tile pass, ``tile_flags``, runs 0.18 s as Python on a 752 x 480 frame); below it the budget
#: decides, after at most one call past it
LARGE_ELEMENTS = 1 << 22
#: a kernel's compile time, estimated as ``s0 + s_per_byte * bytes``, bytes being the Python
#: bytecode of the kernel and of the tiered kernels it calls (transitively): the least-squares
#: line through the compile times of the 16 kernels a gate calls on the reference 2-core
#: machine (0.2-3.5 s; correlation 0.94; scripts/kernel_compile_costs.py and its CSV). In
#: that machine's seconds: where compiling and Python both run k times faster, a kernel runs
#: as Python up to k times longer than the break-even (and k times shorter on a slower host)
COMPILE_S = (0.27, 3.6e-4)
_MODES = ("tiered", "compiled", "check")
_ENV = "LASERBENCH_KERNELS"
#: how deep this thread is in Python-tier kernels: a kernel called from one runs as Python
#: directly (its caller times it, undoes it and checks it)
_inside = threading.local()


def _code_bytes(code) -> int:
    n = len(code.co_code)
    for c in code.co_consts:  # nested functions and comprehensions
        if hasattr(c, "co_code"):
            n += _code_bytes(c)
    return n


def bytecode_bytes(kernel, seen: set | None = None) -> int:
    """Bytes of Python bytecode in ``kernel`` and the tiered kernels it calls, each counted once:
    what numba types and lowers when it compiles ``kernel`` (:data:`COMPILE_S`)."""
    seen = set() if seen is None else seen
    if id(kernel) in seen:
        return 0
    seen.add(id(kernel))
    code = kernel.py_func.__code__
    n = _code_bytes(code)
    names = set(code.co_names)
    for c in code.co_consts:
        if hasattr(c, "co_names"):
            names.update(c.co_names)
    for name in sorted(names):
        v = kernel.py_func.__globals__.get(name)
        if _is_kernel(v):
            n += bytecode_bytes(v, seen)
    return n


def _is_kernel(v) -> bool:
    """Whether ``v`` is a kernel made by :func:`njit` (compiled for good, it is numba's own
    CPUDispatcher again)."""
    return isinstance(v, CPUDispatcher) and "_tier_fixed" in vars(v)


def compile_estimate_s(kernel) -> float:
    """The estimated compile time of ``kernel`` with its helpers, s (:data:`COMPILE_S`)."""
    s0, per_byte = COMPILE_S
    return s0 + per_byte * bytecode_bytes(kernel)


class TierMismatch(AssertionError):
    """The Python and the compiled tier of a kernel gave different results (check mode)."""


def _mode() -> str:
    mode = os.environ.get(_ENV, "tiered").strip().lower() or "tiered"
    if mode not in _MODES:
        raise ValueError(f"{_ENV}={mode!r}: expected one of {', '.join(_MODES)}")
    return mode


def _check_up_to() -> int:
    """The largest argument (elements) check mode runs in both tiers: ``LASERBENCH_CHECK_UP_TO``
    (default: every call the tiered mode may run as Python)."""
    raw = os.environ.get("LASERBENCH_CHECK_UP_TO", "")
    try:
        return int(raw) if raw else LARGE_ELEMENTS
    except ValueError:
        raise ValueError(f"LASERBENCH_CHECK_UP_TO={raw!r}: expected a whole number of "
                         "array elements") from None


def _largest(args) -> int:
    """The most array elements in one of ``args`` (tuples searched)."""
    best = 0
    for a in args:
        if isinstance(a, np.ndarray):
            best = max(best, a.size)
        elif isinstance(a, tuple):
            best = max(best, _largest(a))
    return best


def _writable(args, out: list) -> list:
    """The writeable arrays among ``args`` (tuples searched), for undoing a Python run."""
    for a in args:
        if isinstance(a, np.ndarray) and a.flags.writeable:
            out.append(a)
        elif isinstance(a, tuple):
            _writable(a, out)
    return out


def _boxed(v):
    """A result as numba returns it: numpy scalars as Python scalars, tuples element-wise."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, tuple):
        return type(v)(*map(_boxed, v)) if hasattr(v, "_fields") else tuple(map(_boxed, v))
    return v


def _copied(v):
    """A deep copy of the arrays in ``v`` (tuples, named ones too, searched)."""
    if isinstance(v, np.ndarray):
        return v.copy()
    if isinstance(v, tuple):
        items = [_copied(x) for x in v]
        return type(v)(*items) if hasattr(v, "_fields") else tuple(items)
    return v


def _same(a, b) -> bool:
    """Bit-for-bit equality of two results (arrays, scalars, tuples of them); NaN equals NaN."""
    if isinstance(a, tuple) or isinstance(b, tuple):
        return (isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b)
                and all(_same(x, y) for x, y in zip(a, b)))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return (a.shape == b.shape and a.dtype == b.dtype
                and np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes())
    if isinstance(a, float) or isinstance(b, float):
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    return a == b and type(_boxed(a)) is type(_boxed(b))


def _first_difference(a, b, path=()):
    """Where two results first differ (an index path and the two values), or None."""
    if isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            where = _first_difference(x, y, (*path, i))
            if where is not None:
                return where
        return None
    at = f"[{', '.join(map(str, path))}]"
    if _same(a, b):
        return None
    if isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape:
        bad = np.argwhere(~((a == b) | (np.isnan(a) & np.isnan(b)) if a.dtype.kind == "f"
                            else a != b))
        if len(bad):
            i = tuple(int(x) for x in bad[0])
            return f"{at} element {i}: {a[i]!r} (Python) vs {b[i]!r} (compiled)"
    return f"{at}: {a!r} (Python) vs {b!r} (compiled)"


class TieredDispatcher(CPUDispatcher):
    """numba's CPU dispatcher whose calls from Python run the Python tier until compiling pays
    (module docstring). Compiled code sees an ordinary dispatcher."""

    _tier_fixed = "tiered"  # or "compiled"
    _tier_mode = None  # "tiered", "compiled" or "check": resolved at the first call
    _python_s = 0.0  # seconds run as Python in this process
    _python_calls = 0
    _budget_s = None  # seconds it may run as Python: its estimated compile time

    def _load_cached(self, args) -> bool:
        """Whether compiled code for these argument types is in memory or loaded now from the
        disk cache (numba's Dispatcher.compile, without compiling on a miss)."""
        try:
            sig = tuple(self.typeof_pyval(a) for a in args)
            if sig in self.overloads:
                return True
            with global_compiler_lock:
                cres = self._cache.load_overload(sig, self.targetctx)
                if cres is None:
                    return False
                self._cache_hits[sig] += 1
                if not cres.objectmode:
                    self.targetctx.insert_user_function(cres.entry_point, cres.fndesc,
                                                        [cres.library])
                self.add_overload(cres)
            return True
        except Exception:  # an argument numba cannot type: let numba say so, compiled
            return True

    def _run_python(self, args):
        if not getattr(_inside, "depth", 0):
            _inside.depth, _inside.compiled_s = 0, 0.0
        _inside.depth += 1
        try:
            with np.errstate(all="ignore"):
                return self.py_func(*args)
        finally:
            _inside.depth -= 1

    def _python(self, args):
        """One call in the Python tier; ok False where it raised (its arrays restored)."""
        saved = [(a, a.copy()) for a in _writable(args, [])]
        t0 = time.perf_counter()
        try:
            out = self._run_python(args)
        except Exception:
            for a, copy in saved:
                np.copyto(a, copy)
            self._tier_mode = "compiled"
            return None, False
        finally:  # the Python time, less that of compiled kernels it called (and compiled)
            self._python_s += time.perf_counter() - t0 - _inside.compiled_s
            self._python_calls += 1
        if self._budget_s is None:
            self._budget_s = compile_estimate_s(self)
        if self._python_s >= self._budget_s:
            self._tier_mode = "compiled"
        return _boxed(out), True

    def __call__(self, *args, **kws):
        if getattr(_inside, "depth", 0):  # called by a kernel running as Python
            if self._tier_fixed != "compiled" and not kws:
                return self.py_func(*args)
            t0 = time.perf_counter()  # compiled: not the caller's Python time
            try:
                return super().__call__(*args, **kws)
            finally:
                _inside.compiled_s += time.perf_counter() - t0
        mode = self._tier_mode
        if mode is None:
            mode = "compiled" if self._tier_fixed == "compiled" else _mode()
            self._tier_mode = mode
        if mode == "compiled":
            out = super().__call__(*args, **kws)
            # for good: from now on numba's own dispatch, without this method's ~1.4 us a call
            self.__class__ = CPUDispatcher
            return out
        if kws:
            return super().__call__(*args, **kws)
        if mode == "check":
            return self._checked(args)
        if self._python_calls == 0 and self._python_s == 0.0 and (
                _largest(args) >= LARGE_ELEMENTS or self._load_cached(args)):
            self._tier_mode = "compiled"
            return self(*args)
        if self.overloads and self._load_cached(args):
            return super().__call__(*args)
        out, ok = self._python(args)
        return out if ok else self(*args)

    def _checked(self, args):
        """Both tiers on the same inputs (those the tiered mode may run as Python: none with a
        large argument); TierMismatch where the results or the arrays they wrote differ."""
        if _largest(args) >= min(LARGE_ELEMENTS, _check_up_to()):
            return super().__call__(*args)  # never run as Python in the tiered mode
        copies = _copied(args)
        try:
            py_out = _boxed(self._run_python(copies))
        except Exception:
            py_out = copies = None  # numba's semantics differ (x / 0): compiled only
        out = super().__call__(*args)
        if copies is None:
            return out
        for what, a, b in (("result", py_out, out), ("arguments after the call", copies, args)):
            where = _first_difference(a, b)
            if where is not None:
                raise TierMismatch(f"{self.py_func.__module__}.{self.py_func.__qualname__}: "
                                   f"the Python and the compiled tier differ in the {what} "
                                   f"at {where}")
        return out


def njit(fn=None, *, cache: bool = True, tier: str = "tiered", **options):
    """``numba.njit`` for laserbench's kernels: a :class:`TieredDispatcher`, cached on disk.

    ``tier``: "tiered" (module docstring) or "compiled" (always compiled, as numba.njit).
    ``options``: numba's (nogil, error_model, inline, fastmath, ...).
    """
    if tier not in ("tiered", "compiled"):
        raise ValueError(f"tier={tier!r}: expected 'tiered' or 'compiled'")

    def wrap(func):
        if numba.config.DISABLE_JIT:
            return func
        disp = TieredDispatcher(py_func=func, locals={},
                                targetoptions=dict(options, nopython=True, boundscheck=None))
        disp._tier_fixed = tier
        if cache:
            disp.enable_caching()
        return disp

    return wrap(fn) if fn is not None else wrap


def tier_stats(dispatchers) -> dict[str, dict]:
    """For each kernel (name -> dispatcher): its tier now, its Python calls and seconds."""
    out = {}
    for name, d in dispatchers.items():
        if _is_kernel(d):
            state = {k: vars(d).get(k, getattr(TieredDispatcher, k)) for k in
                     ("_tier_mode", "_python_calls", "_python_s", "_budget_s")}
            out[name] = {"tier": state["_tier_mode"], "python_calls": state["_python_calls"],
                         "python_s": state["_python_s"], "compiled": len(d.overloads),
                         "budget_s": state["_budget_s"]}
    return out
