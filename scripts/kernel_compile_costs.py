#!/usr/bin/env python3
"""What compiling each kernel of a gate costs against its bytecode: the line behind
``laserbench.algorithms.core.jit.COMPILE_S``, the Python budget of the tiered kernels.

    .venv/bin/python scripts/kernel_compile_costs.py

Renders the small dataset of scripts/cold_start.py (188 x 120 px), runs ``laserbench gate`` on
it in a child process with an empty ``NUMBA_CACHE_DIR`` and ``LASERBENCH_KERNELS=compiled``,
and records the seconds of every kernel numba compiles when Python calls it (its helpers
included; numba's ``numba:compile`` events). Prints each kernel's bytecode bytes (it and the
tiered kernels it calls, :func:`laserbench.algorithms.core.jit.bytecode_bytes`), the measured
seconds and the least-squares line's value, then the line and the correlation (and the line
the library uses, ``COMPILE_S``, set from such a run), and writes
scripts/kernel_compile_costs.csv. A kernel's helpers that an earlier kernel already compiled
are not compiled again, so a measured time can be below the estimate.
"""
from __future__ import annotations

import csv
import importlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from cold_start import render_inputs

ROOT = Path(__file__).resolve().parent.parent
CSV = ROOT / "scripts" / "kernel_compile_costs.csv"

CHILD = """
import json, sys, time
from numba.core import event
depth, rec = [0], []
class Timer(event.Listener):
    def on_start(self, ev):
        if depth[0] == 0:
            f = ev.data["dispatcher"].py_func
            rec.append([f.__module__, f.__qualname__, time.perf_counter()])
        depth[0] += 1
    def on_end(self, ev):
        depth[0] -= 1
        if depth[0] == 0:
            rec[-1][2] = time.perf_counter() - rec[-1][2]
event.register("numba:compile", Timer())
from laserbench.sim.cli.main import main
code = main(["gate", sys.argv[1], "--json", "--quiet"])
json.dump(rec, open(sys.argv[2], "w"))
"""


def main() -> int:
    from laserbench.algorithms.core import jit

    lb = str(Path(sys.executable).with_name("laserbench"))
    with tempfile.TemporaryDirectory(prefix="lb_compile_") as tmp:
        base = Path(tmp)
        env = dict(os.environ, NUMBA_CACHE_DIR=str(base / "prep"))
        render_inputs(base / "work", lb, env)
        env = dict(os.environ, NUMBA_CACHE_DIR=str(base / "empty"),
                   LASERBENCH_KERNELS="compiled")
        subprocess.run([sys.executable, "-c", CHILD, str(base / "work" / "ds"),
                        str(base / "times.json")], env=env, check=True, capture_output=True)
        rec = json.loads((base / "times.json").read_text())
    rows = []
    for module, name, seconds in rec:
        kernel = getattr(importlib.import_module(module), name)
        rows.append({"kernel": f"{module.rsplit('.', 1)[-1]}.{name}",
                     "bytes": jit.bytecode_bytes(kernel), "compile_s": round(seconds, 3)})
    x = np.array([r["bytes"] for r in rows], float)
    y = np.array([r["compile_s"] for r in rows])
    (s0, per_byte), *_ = np.linalg.lstsq(np.column_stack([np.ones_like(x), x]), y, rcond=None)
    for r in rows:
        r["line_s"] = round(s0 + per_byte * r["bytes"], 3)
    print(f"{'kernel':<34} {'bytes':>6} {'compile s':>9} {'line s':>7}")
    for r in rows:
        print(f"{r['kernel']:<34} {r['bytes']:6d} {r['compile_s']:9.2f} {r['line_s']:7.2f}")
    print(f"least squares: {s0:.2f} s + {per_byte * 1e3:.3f} ms/byte over {len(rows)} kernels "
          f"(correlation {np.corrcoef(x, y)[0, 1]:.2f}); "
          f"core.jit.COMPILE_S = {jit.COMPILE_S}")
    with open(CSV, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
