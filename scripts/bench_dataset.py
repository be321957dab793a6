#!/usr/bin/env python3
"""Dataset throughput: frames per second with 1 and 2 local workers (scaling), as a table.

    .venv/bin/python scripts/bench_dataset.py                  # 4 sequences x 8 frames
    .venv/bin/python scripts/bench_dataset.py --sequences 2 --frames 4 --csv build/b.csv

Each configuration renders the same spec (default renderer quality, 752 x 480, indoor) into a
fresh folder; the JIT kernel cache is warmed by one throw-away frame first so that the first
configuration does not pay for compilation. Wall time covers the whole build (worker start-up,
scene build, rendering, PNG encoding, index and manifest), i.e. what a user waits for. The
outputs of all configurations are compared byte for byte (they must be identical).
"""
from __future__ import annotations

import argparse
import csv
import io
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def digest(root: Path) -> dict[str, str]:
    import hashlib

    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def main(argv=None) -> int:
    from laserbench.algorithms.io import atomic_write_text
    from laserbench.sim.data.dataset import build_dataset, spec_from_dict
    from laserbench.sim.data.executors import LocalExecutor

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sequences", type=int, default=4)
    ap.add_argument("--frames", type=int, default=8, help="frames per sequence")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument("--csv", default=None, help="also write the table as CSV here")
    args = ap.parse_args(argv)

    incl = [5.0 + 25.0 * i / max(args.sequences - 1, 1) for i in range(args.sequences)]
    raw = {"seed": 1, "frames_per_sequence": args.frames, "name": "bench",
           "scene": {"altitude": 0.8, "lighting": "indoor", "texture": "plywood",
                     "spp": args.spp},
           "grid": {"inclination_deg": [round(x, 3) for x in incl]}}
    spec = spec_from_dict(raw, file="<bench>")
    warm = spec_from_dict({**raw, "frames_per_sequence": 1,
                           "grid": {"inclination_deg": [incl[0]]}}, file="<warm-up>")
    rows, digests = [], []
    with tempfile.TemporaryDirectory(prefix="laserbench-bench-") as tmp:
        build_dataset(warm, Path(tmp) / "warm", executor=LocalExecutor(1))
        for w in args.workers:
            out = Path(tmp) / f"w{w}"
            t0 = time.perf_counter()
            rep = build_dataset(spec, out, executor=LocalExecutor(w))
            wall = time.perf_counter() - t0
            rows.append((w, rep.frames_rendered, wall, rep.frames_rendered / wall))
            digests.append(digest(out))
            shutil.rmtree(out, ignore_errors=True) if w != args.workers[0] else None
    base = rows[0][3]
    same = all(d == digests[0] for d in digests)
    lines = [f"{len(spec.sequences)} sequences x {args.frames} frames, 752 x 480, spp {args.spp}"
             f", indoor; outputs byte-identical across worker counts: {same}",
             "| workers | frames | wall (s) | frames/s | speed-up |", "|---|---|---|---|---|"]
    for w, n, wall, fps in rows:
        lines.append(f"| {w} | {n} | {wall:.1f} | {fps:.2f} | {fps / base:.2f} |")
    print("\n".join(lines))
    if args.csv:
        buf = io.StringIO()
        cw = csv.writer(buf, lineterminator="\n")
        cw.writerow(["workers", "frames", "wall_s", "frames_per_s", "speedup"])
        for w, n, wall, fps in rows:
            cw.writerow([w, n, f"{wall:.3f}", f"{fps:.3f}", f"{fps / base:.3f}"])
        atomic_write_text(args.csv, buf.getvalue())
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
