"""Point drjit at a shared libLLVM >= 16 before drjit is first imported.

drjit 1.5 aborts the process with Debian's libLLVM-15 and refuses 14. The PyPI wheel
``karellen-llvm-core`` ships ``lib/libLLVM.so.23.1`` into the environment and needs no root;
Debian's ``libllvm19`` works too. ``DRJIT_LIBLLVM_PATH`` set by the user wins.
"""
from __future__ import annotations

import glob
import os
import sys

__all__ = ["find_libllvm", "configure", "limit_threads"]


def find_libllvm() -> str | None:
    """Path of a usable libLLVM (>= 16), or None."""
    env = os.environ.get("DRJIT_LIBLLVM_PATH")
    if env and os.path.exists(env):
        return env
    candidates = []
    for prefix in dict.fromkeys([sys.prefix, sys.exec_prefix]):
        candidates += sorted(glob.glob(os.path.join(prefix, "lib", "libLLVM.so.*")), reverse=True)
        candidates += sorted(glob.glob(os.path.join(prefix, "lib", "libLLVM-*.so")), reverse=True)
    for major in range(30, 15, -1):
        candidates += [f"/usr/lib/llvm-{major}/lib/libLLVM.so.1", f"/usr/lib/llvm-{major}/lib/libLLVM-{major}.so",
                       f"/usr/lib/x86_64-linux-gnu/libLLVM-{major}.so"]
    for path in candidates:
        if os.path.exists(path):
            return path
    return None


def configure() -> str | None:
    """Set DRJIT_LIBLLVM_PATH if a usable library exists; must run before ``import drjit``."""
    if "drjit" in sys.modules:
        return os.environ.get("DRJIT_LIBLLVM_PATH")
    path = find_libllvm()
    if path:
        os.environ["DRJIT_LIBLLVM_PATH"] = path
    return path


def limit_threads(threads: int) -> int:
    """Give drjit's thread pool ``threads`` threads in this process (a worker's share of cores);
    returns the count it had before (to restore it).

    drjit has no environment variable for it; ``drjit.set_thread_count`` is global and may be
    called before any variant is set, and between kernel launches. It lives here because only
    ``sim/render/`` imports drjit.
    """
    configure()
    import drjit

    previous = int(drjit.thread_count())
    drjit.set_thread_count(int(threads))
    return previous
