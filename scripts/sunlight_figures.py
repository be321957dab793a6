#!/usr/bin/env python3
"""Pictures for docs/sunlight.md: the same dots indoors, in sun, in sun through two filters.

    .venv/bin/python scripts/sunlight_figures.py [--out docs/img]

Writes ``sun_frames.png``: one column per case (1 m over the 20 deg concrete platform, auto
exposure; filters in front of the lens: 10 nm Gaussian at the laser line, and the 30 nm
flat-top at 657.5 nm designed for the dots' field angles); rows: the 8-bit frame, the paper's binary image at a threshold set as indoors
(230 DN) with the true dots circled, and the laser-on minus laser-off difference. Also
``sun_profile.png``: the DN along a row through one dot in each case.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


from dataclasses import replace  # noqa: E402

from laserbench.sim.evaluate.sweep import read_out, render_light  # noqa: E402
from laserbench.sim.optics.filter import BandPass  # noqa: E402
from laserbench.sim.scene.description import Scene  # noqa: E402

DESIGNED = BandPass(657.5, 30.0, 0.9, "flat_top", 2.0, "front")
CASES = [("indoor", None, "indoor (500 lux LED)"), ("sun", None, "sun (~100 klux), no filter"),
         ("sun", 10.0, "sun, 10 nm at 650 nm"),
         ("sun", DESIGNED, "sun, 30 nm flat-top at 657.5 nm")]


def main(argv=None) -> int:
    from laserbench.sim.plots.style import pyplot

    plt = pyplot()

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="docs/img")
    ap.add_argument("--threshold", type=float, default=230.0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cases = []
    for preset, bp, label in CASES:
        filt = bp if isinstance(bp, BandPass) else None
        g = dict(lighting=preset, texture="concrete", altitude_m=1.0, inclination_deg=20.0,
                 bandpass_fwhm_nm=None if filt is not None else bp)
        base = replace(Scene(), filter=filt) if filt is not None else None
        cases.append((label, read_out(render_light(g, 1, 0, base=base), None, None, 0, g)))

    fig, axes = plt.subplots(3, len(CASES), figsize=(4 * len(CASES), 7.2))
    for j, (label, c) in enumerate(cases):
        on, off = c.on[0], c.off[0]
        uv = c.uv_true[0][c.visible[0]]
        ax = axes[0, j]
        ax.imshow(on, cmap="gray", vmin=0, vmax=255)
        ax.set_title(f"{label}\nexposure {c.info['exposure_s'] * 1e3:.3g} ms", fontsize=9)
        ax = axes[1, j]
        ax.imshow(on > args.threshold, cmap="gray")
        ax.scatter(uv[:, 0], uv[:, 1], s=60, facecolors="none", edgecolors="r", lw=0.8)
        n_on = int(((on > args.threshold)).sum())
        ax.set_title(f"binary I > {args.threshold:.0f} DN ({n_on} px on); red: true dots",
                     fontsize=8)
        ax = axes[2, j]
        d = on.astype(int) - off.astype(int)
        ax.imshow(d, cmap="gray", vmin=-40, vmax=160)
        ax.set_title("laser on - laser off (DN, -40..160)", fontsize=8)
        for a in axes[:, j]:
            a.set_xticks([])
            a.set_yticks([])
    fig.tight_layout()
    fig.savefig(out / "sun_frames.png", dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 3.2))
    for label, c in cases:
        k = int(np.argmax(c.visible[0]))
        u, v = c.uv_true[0][k]
        u0, v0 = int(round(u)), int(round(v))
        xs = np.arange(u0 - 25, u0 + 26)
        ax.plot(xs - u, c.on[0][v0, xs], label=label)
    ax.axhline(args.threshold, color="k", ls="--", lw=0.8, label=f"threshold {args.threshold:.0f} DN")
    ax.set_xlabel("u - u_dot (px)")
    ax.set_ylabel("DN")
    ax.set_ylim(0, 260)
    ax.legend(fontsize=7)
    ax.set_title("A row through laser dot 0 (auto exposure holds the floor at ~100 DN)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "sun_profile.png", dpi=100)
    plt.close(fig)
    print(out / "sun_frames.png", out / "sun_profile.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
