#!/usr/bin/env python3
"""The paper's hover experiment (Sec. V.B, Fig. 5): table and Fig. 5-like picture.

    .venv/bin/python scripts/fig_hover.py                 # 32 frames per hover, 200 trials
    .venv/bin/python scripts/fig_hover.py --frames 8 --trials 50 --img /tmp/hover

Renders (or resumes) the hover dataset into --out (one sequence per inclination, through
`sim.dataset`), runs the paper's detector and estimator with (a) perfect calibration and
attitude and (b) motion-capture-sized errors (sim/hover_experiment.py ErrorModel), prints the
Markdown table and writes IMG/hover_table.md, IMG/hover_fig5.png and IMG/hover_trials.csv.
"""
from __future__ import annotations

import argparse
import csv
import io
import sys
from dataclasses import asdict, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    from algorithms.io import atomic_write_text
    from sim.commands._common import progress
    from sim.dataset import build_dataset, spec_from_dict
    from sim.executors import LocalExecutor
    from sim.hover_experiment import (HoverConfig, figure, load_hover, run_experiment,
                                      summarize, table)

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "build" / "hover_paper"),
                    help="hover dataset folder (resumed when present)")
    ap.add_argument("--img", default=str(ROOT / "docs" / "img"), help="where the outputs go")
    ap.add_argument("--frames", type=int, default=HoverConfig.frames)
    ap.add_argument("--trials", type=int, default=HoverConfig.trials)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)

    cfg = replace(HoverConfig(), frames=args.frames, trials=args.trials)
    spec = spec_from_dict(cfg.spec_dict(), file="<HoverConfig>")
    bar = (lambda it, n: progress(it, total=n, desc="render", quiet=args.quiet))
    build_dataset(spec, args.out, executor=LocalExecutor(args.workers), resume=True,
                  progress=bar)
    hovers = [load_hover(Path(args.out) / s.name, s.param_dict["inclination_deg"], cfg.method)
              for s in spec.sequences]
    results = run_experiment(hovers, cfg)
    s = summarize(results)
    md = table(results)
    err = cfg.errors
    note = (f"\n\n{cfg.frames} frames per hover at h = {cfg.altitude_m} m, {cfg.lighting}, "
            f"{cfg.texture}, spp {cfg.spp}, detector `{cfg.method}`; case (b): {cfg.trials} "
            f"trials of r sigma {err.r_sigma_m * 1e3:g} mm, delta/eps sigma "
            f"{err.angle_sigma_deg:g} deg, misalignment sigma {err.misalignment_sigma_deg:g} deg,"
            f" attitude noise sigma {err.attitude_noise_deg:g} deg per axis.\n"
            f"Worst case over the three inclinations per trial (median / 95 % / max): "
            f"|e_h| {s.worst_e_h_m_q[0] * 100:.2f} / {s.worst_e_h_m_q[1] * 100:.2f} / "
            f"{s.worst_e_h_m_q[2] * 100:.2f} cm, {s.worst_e_h_pct_q[0]:.2f} / "
            f"{s.worst_e_h_pct_q[1]:.2f} / {s.worst_e_h_pct_q[2]:.2f} %; e_p "
            f"{s.worst_e_p_deg_q[0]:.2f} / {s.worst_e_p_deg_q[1]:.2f} / "
            f"{s.worst_e_p_deg_q[2]:.2f} deg. Trials within the paper's worst case "
            f"(2.1 %, 2.2 deg): {100 * s.within_paper:.0f} %; no answer: "
            f"{100 * s.no_answer:.1f} %.\n")
    print(md + note)
    img = Path(args.img)
    img.mkdir(parents=True, exist_ok=True)
    atomic_write_text(img / "hover_table.md", md + note)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["inclination_deg", "case", "trial", "h_v_m", "h_est_m", "e_h_m", "e_h_pct",
                "e_p_deg"])
    for r in results:
        rows = [("a", 0, r.perfect)] + [("b", k, t) for k, t in enumerate(r.trials)]
        for case, k, e in rows:
            w.writerow([r.data.inclination_deg, case, k, f"{r.data.h_v:.6f}", f"{e.h_est:.6f}",
                        f"{e.e_h_m:.6f}", f"{e.e_h_pct:.4f}", f"{e.e_p_deg:.4f}"])
    atomic_write_text(img / "hover_trials.csv", buf.getvalue())
    figure(results, img / "hover_fig5.png")
    print(f"wrote {img / 'hover_table.md'}, {img / 'hover_fig5.png'}, {img / 'hover_trials.csv'}",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
