"""``laserbench detect DIR``: find laser dots in a render or dataset output, write measurements.

The attitude R of each frame comes from the recorded pose (as an IMU would give it); the detector
never reads the true dot positions. Dots are written with ``laser: null``: the estimator
associates them with lasers.
"""
from __future__ import annotations

from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("detect", help="detect laser dots in rendered frames -> dots.jsonl",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("dir", help="render output folder (with labels.jsonl) or a dataset root "
                                "(one such folder per sequence)")
    p.add_argument("--method", default="threshold",
                   choices=["threshold", "weighted", "adaptive", "difference"],
                   help="detector (default: threshold, the paper's)")
    p.add_argument("--threshold", type=float, default=None,
                   help="DN; absolute for threshold/weighted, above background/off frame for "
                        "adaptive/difference (default: the method's; automatic k-sigma for the last two)")
    p.add_argument("--k-sigma", type=float, default=None, help="automatic threshold in noise sigmas")
    p.add_argument("--min-area", type=int, default=None, help="smallest blob, px")
    p.add_argument("--max-area", type=int, default=None, help="largest blob, px")
    p.add_argument("--max-elongation", type=float, default=None, help="blob elongation gate")
    p.add_argument("--path", choices=["contours", "components"], default=None,
                   help="threshold method: cv2.findContours (the paper) or connected components")
    p.add_argument("--bandpass", action="store_true",
                   help="defaults for frames taken through a laser-line band-pass filter")
    p.add_argument("--out", default=None,
                   help="measurements JSONL (default: DIR/dots.jsonl); for a dataset root a "
                        "folder receiving SEQUENCE.jsonl (default: each sequence's dots.jsonl)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from laserbench.algorithms.detection import default_params
    from laserbench.algorithms.errors import BadInput
    from laserbench.algorithms.io import write_measurements
    from laserbench.sim.cli._common import print_json, progress
    from laserbench.sim.evaluate.replay import detect_folder, find_sequences, measurement, read_frame_records

    over = {}
    if args.threshold is not None:
        over["threshold"] = args.threshold
    for key in ("k_sigma", "min_area", "max_area", "max_elongation", "path"):
        v = getattr(args, key)
        if v is not None:
            over[key] = v
    params = default_params(args.method, bandpass=args.bandpass, **over)
    seqs = find_sequences(args.dir)
    dataset = len(seqs) > 1 or seqs[0] != Path(args.dir)
    # every labels file is validated before any image is read
    n = sum(len(read_frame_records(s)) for s in seqs)
    if dataset:
        out_dir = Path(args.out) if args.out else None
        if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
            raise BadInput("a dataset needs an output directory (one dots file per sequence)",
                           file=str(out_dir), field="--out")
        outs = [(out_dir / f"{s.name}.jsonl") if out_dir else s / "dots.jsonl" for s in seqs]
    else:
        out = Path(args.out) if args.out else seqs[0] / "dots.jsonl"
        if out.is_dir():
            raise BadInput("is a directory, expected a file name", file=str(out), field="--out")
        outs = [out]

    def frames_of_all():
        for s in seqs:
            for rec, det in detect_folder(s, args.method, params):
                yield s, rec, det

    per_seq = {s: [] for s in seqs}
    counts, sat = [], 0
    for s, rec, det in progress(frames_of_all(), total=n, desc="detect", quiet=args.quiet):
        per_seq[s].append(measurement(rec, det))
        counts.append(det.n)
        sat += int(det.saturated.sum())
    for s, o in zip(seqs, outs):  # written only once every frame was read: atomic, all or none
        write_measurements(o, per_seq[s])
    frames = [f for s in seqs for f in per_seq[s]]
    out = outs[0] if not dataset else (Path(args.out) if args.out else Path(args.dir))
    summary = {"frames": len(frames), "dots": int(sum(counts)),
               "dots_per_frame_min": int(min(counts)), "dots_per_frame_max": int(max(counts)),
               "saturated_dots": sat, "method": args.method, "sequences": len(seqs),
               "out": str(out)}
    if args.json:
        print_json(summary)
    else:
        print(f"{summary['frames']} frames, {summary['dots']} dots "
              f"({summary['dots_per_frame_min']}..{summary['dots_per_frame_max']} per frame, "
              f"{sat} saturated), method {args.method} -> {out}")
    return 0
