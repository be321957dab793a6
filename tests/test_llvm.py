"""Finding a libLLVM for drjit, and the renderer's fallback when there is none."""
import os
import re
import subprocess
import sys

from laserbench.sim.render import llvm


def test_the_venv_ships_a_libllvm_of_16_or_newer():
    path = llvm.find_libllvm()
    assert path is not None and os.path.exists(path)
    # libLLVM.so.23.1, libLLVM-19.so or libLLVM.so.1 under /usr/lib/llvm-19/lib
    m = re.search(r"llvm-(\d+)/|LLVM-(\d+)\.so|LLVM\.so\.(\d+)\.", os.path.realpath(path))
    assert m, path
    assert int(next(g for g in m.groups() if g)) >= 16


def test_without_libllvm_the_renderer_warns_once_and_uses_scalar_rgb():
    # A fresh interpreter: the variant is process-global, and drjit must not have been imported.
    code = ("import laserbench.sim.render.llvm as L; L.find_libllvm = lambda: None; "
            "import os; os.environ.pop('DRJIT_LIBLLVM_PATH', None); "
            "import laserbench.sim.render.backend as r; print(r.select_variant('llvm_ad_rgb'))")
    env = {k: v for k, v in os.environ.items() if k != "DRJIT_LIBLLVM_PATH"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "scalar_rgb"
    warnings = [ln for ln in out.stderr.splitlines() if "warning" in ln]
    assert len(warnings) == 1 and "scalar_rgb" in warnings[0]
