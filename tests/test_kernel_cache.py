"""Every compiled kernel is cached on disk and nothing compiles at import: a job compiles (or
loads from the cache) only kernels it calls (docs/reliability.md, 'The first run'; which of
them it compiles: tests/test_kernel_tiers.py)."""
import importlib
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCES = {"algorithms": "laserbench.algorithms", "sim": "laserbench.sim"}


def _kernel_modules() -> list[str]:
    """Modules of the source tree that define numba kernels (they mention ``njit``)."""
    out = []
    for folder, pkg in SOURCES.items():
        for f in sorted((ROOT / folder).rglob("*.py")):
            if "njit" in f.read_text() and f.name != "__init__.py":
                rel = f.relative_to(ROOT / folder).with_suffix("")
                out.append(".".join((pkg, *rel.parts)))
    return out


PROBE = """
import importlib, json, sys
from numba.core.caching import NullCache
from numba.core.registry import CPUDispatcher
out = {}
for name in sys.argv[1:]:
    mod = importlib.import_module(name)
    for attr, obj in vars(mod).items():
        if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == name:
            out[f"{name}.{attr}"] = [not isinstance(obj._cache, NullCache), len(obj.overloads)]
print(json.dumps(out))
"""


def test_every_kernel_is_cached_and_none_compiles_at_import():
    mods = _kernel_modules()
    assert len(mods) >= 15  # the perception kernels, the flight's, the sensor's, render planning
    r = subprocess.run([sys.executable, "-c", PROBE, *mods], capture_output=True, text=True,
                       timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    kernels = json.loads(r.stdout)
    assert len(kernels) >= 80
    assert [k for k, (cached, _) in kernels.items() if not cached] == []
    # importing compiled nothing: no eager signatures, no warm-up at import
    assert [k for k, (_, n) in kernels.items() if n] == []
