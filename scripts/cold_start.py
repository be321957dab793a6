#!/usr/bin/env python3
"""The first run's wait: ``laserbench detect`` and ``laserbench gate`` in a fresh install with an
empty numba kernel cache, against the same command with every kernel it calls already compiled
(docs/reliability.md, 'The first run').

    .venv/bin/python scripts/cold_start.py                  # this checkout
    .venv/bin/python scripts/cold_start.py --src DIR        # another tree (e.g. git archive of
                                                            # an older commit), same inputs

Builds a wheel of the tree, installs it into a new virtual environment (its dependencies from
this environment's site-packages through a .pth file, as tests/test_install.py does), renders
two small datasets with it (2 sequences x 2 frames at 188 x 120 px with laser-off frames, and
2 x 3 frames at the paper's 752 x 480 px), and times each command twice: ``cold`` with
``NUMBA_CACHE_DIR`` pointing at an empty folder, ``warm`` with a cache that a run of the same
command under ``LASERBENCH_KERNELS=compiled`` filled (every kernel it calls compiled; a tree
without tiered kernels ignores the variable, so there it is the cache its own run fills).
``kernels saved`` counts the kernels the cold run compiled and wrote to the cache (numba's
``NUMBA_DEBUG_CACHE`` log). Prints a table and appends it to scripts/cold_start.csv with the
tree's label. Wall times on a shared machine vary by some 10-20 %; the cold/warm ratio is the
figure that matters.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import sysconfig
import tempfile
import time
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CSV = ROOT / "scripts" / "cold_start.csv"

SPEC = """\
seed = 5
frames_per_sequence = 2
name = "cold"
rig_file = "rig.json"

[scene]
spp = 4
lighting = "indoor"
texture = "plywood"
laser_off_frames = true

[grid]
inclination_deg = [10.0, 25.0]
"""
#: the paper's camera (752 x 480) and rig: the frames a user's gate reads
SPEC_FULL = """\
seed = 6
frames_per_sequence = 3
name = "cold_full"

[scene]
spp = 4
lighting = "indoor"
texture = "concrete"

[grid]
inclination_deg = [10.0, 30.0]
"""


def render_inputs(work: Path, lb: str, env: dict) -> None:
    """The two datasets into ``work``: ``ds`` (188 x 120, rig.json of the paper's lasers on a
    quarter-scale camera) and ``ds_full`` (the paper's camera and rig), with ``lb`` (the
    ``laserbench`` command)."""
    work.mkdir(parents=True, exist_ok=True)
    rig = (f'{{"camera": {{"width": 188, "height": 120, "fx": {651.13 / 4}, "fy": '
           f'{651.13 / 4}, "cx": 93.5, "cy": 59.5}}, "lasers": ')
    lasers = json.loads((ROOT / "scenes" / "rig_default.json").read_text())["lasers"]
    (work / "rig.json").write_text(rig + json.dumps(lasers) + "}")
    (work / "spec.toml").write_text(SPEC)
    (work / "spec_full.toml").write_text(SPEC_FULL)
    for spec, out in (("spec.toml", "ds"), ("spec_full.toml", "ds_full")):
        subprocess.run([lb, "dataset", spec, "--out", out, "--quiet"], cwd=work, env=env,
                       check=True, capture_output=True)


def _install(src: Path, base: Path) -> tuple[dict, str]:
    wheels = base / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels),
                    str(src)], check=True, capture_output=True)
    (wheel,) = wheels.glob("laserbench-*.whl")
    env_dir = base / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
                    "--no-index", "-q", str(wheel)], check=True, capture_output=True)
    site = subprocess.check_output([str(py), "-c", "import sysconfig; "
                                    "print(sysconfig.get_paths()['purelib'])"], text=True).strip()
    deps = sorted({sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]})
    (Path(site) / "_deps.pth").write_text("".join(p + "\n" for p in deps))
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "NUMBA_CACHE_DIR")}
    env["PATH"] = f"{env_dir / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    from laserbench.sim.render.llvm import find_libllvm

    if find_libllvm():
        env["DRJIT_LIBLLVM_PATH"] = find_libllvm()
    return env, str(env_dir / "bin" / "laserbench")


def _timed(cmd, cwd, env, cache: Path, mode: str = "tiered") -> tuple[float, int]:
    env = dict(env, NUMBA_CACHE_DIR=str(cache), NUMBA_DEBUG_CACHE="1", LASERBENCH_KERNELS=mode)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode not in (0, 1):  # gate exits 1 when a sequence fails: still a full run
        raise SystemExit(f"{cmd}: exit {r.returncode}: {r.stderr[-2000:]}")
    return wall, (r.stdout + r.stderr).count("data saved to")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--src", type=Path, default=ROOT, help="source tree (default: this one)")
    ap.add_argument("--label", default=None, help="label of the CSV rows (default: the tree)")
    args = ap.parse_args()
    label = args.label or str(args.src)
    with tempfile.TemporaryDirectory(prefix="lb_cold_") as tmp:
        base = Path(tmp)
        env, lb = _install(args.src.resolve(), base)
        work = base / "work"
        render_inputs(work, lb, dict(env, NUMBA_CACHE_DIR=str(base / "prep_cache")))
        seq = sorted(p for p in (work / "ds").iterdir() if (p / "labels.jsonl").exists())[0]
        jobs = {"detect": lambda tag: [lb, "detect", str(seq), "--out", f"dots_{tag}.jsonl",
                                       "--quiet"],
                "gate": lambda tag: [lb, "gate", "ds", "--json", "--quiet"],
                "gate-752": lambda tag: [lb, "gate", "ds_full", "--json", "--quiet"]}
        rows = []
        for name, cmd in jobs.items():
            cold, saved = _timed(cmd("cold"), work, env, base / f"cold_{name}")
            _timed(cmd("fill"), work, env, base / f"warm_{name}", mode="compiled")
            warm, _ = _timed(cmd("warm"), work, env, base / f"warm_{name}")
            rows.append({"tree": label, "job": name, "cold_s": round(cold, 1),
                         "warm_s": round(warm, 1), "ratio": round(cold / warm, 1),
                         "kernels_saved": saved})
    print(f"{'job':<9} {'cold s':>7} {'warm s':>7} {'cold/warm':>9} {'kernels saved':>13}")
    for r in rows:
        print(f"{r['job']:<9} {r['cold_s']:7.1f} {r['warm_s']:7.1f} {r['ratio']:9.1f} "
              f"{r['kernels_saved']:13d}")
    new = not CSV.exists()
    with open(CSV, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        if new:
            w.writeheader()
        w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
