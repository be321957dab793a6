"""``laserbench dataset SPEC.toml --out DIR``: render a synthetic dataset (see sim/data/dataset.py)."""
from __future__ import annotations

from laserbench.sim.cli._common import MAX_WORKERS, integer

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "dataset", help="render a dataset of sequences from a TOML spec",
        description="Render one folder per sequence of SPEC (grid or random ranges over scene "
                    "parameters) into DIR, with index.jsonl, index.csv and manifest.json. "
                    "Deterministic (the bytes do not depend on --workers or the executor) and "
                    "crash-safe (--resume finishes a killed run).")
    p.add_argument("spec", metavar="SPEC.toml", help="dataset spec (docs/datasets.md)")
    p.add_argument("--out", required=True, metavar="DIR", help="dataset folder")
    p.add_argument("--workers", type=integer(1, MAX_WORKERS), default=1, metavar="N",
                   help="worker processes (local) or CPUs of a local Ray instance (default 1)")
    p.add_argument("--resume", action="store_true",
                   help="finish a dataset an interrupted run began in DIR")
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="local process pool (default) or Ray (pip install 'laserbench[ray]')")
    p.add_argument("--address", default=None, metavar="A",
                   help="Ray cluster address (e.g. auto or ray://host:10001); default: start a "
                        "local instance")
    p.add_argument("--json", action="store_true", help="print the build report as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from dataclasses import asdict

    from laserbench.sim.cli._common import print_json
    from laserbench.sim.progress import progress
    from laserbench.sim.data.dataset import build_dataset, load_spec
    from laserbench.sim.data.executors import make_executor

    spec = load_spec(args.spec)
    executor = make_executor(args.executor, args.workers, args.address)

    def bar(items, total):
        return progress(items, total=total, desc="dataset", quiet=args.quiet)

    report = build_dataset(spec, args.out, executor=executor, resume=args.resume, progress=bar)
    fps = report.frames_per_second if report.frames_rendered else None
    if args.json:
        print_json({**asdict(report), "frames_per_second": fps})
    else:
        rate = f" ({fps:.2f} frames/s)" if fps is not None else ""
        print(f"{report.root}: {report.sequences} sequences ({report.rendered} rendered, "
              f"{report.skipped} already complete), {report.frames_rendered} frames in "
              f"{report.seconds:.1f} s{rate}")
    return 0
