#!/usr/bin/env python3
"""Summarise a ``laserbench sweep`` table: working windows and pass counts (docs/sunlight.md).

    .venv/bin/python scripts/sweep_summary.py windows docs/img/sweep_sun.csv
    .venv/bin/python scripts/sweep_summary.py subsets docs/img/sweep_scenes.csv

``windows``: per method, filter and illuminance, the thresholds at which every frame met the
paper's accuracy. ``subsets``: at the paper's threshold (200 DN) for threshold/weighted and the
automatic one for adaptive/difference, how many cases of each lighting, texture, altitude and
inclination met it (mean recall in brackets).
"""
from __future__ import annotations

import argparse
import collections
import csv
import sys

METHODS = ("threshold", "weighted", "adaptive", "difference")
AT = {"threshold": "200", "weighted": "200", "adaptive": "auto", "difference": "auto"}


def windows(rows) -> None:
    win = collections.defaultdict(list)
    luxes = sorted({float(r["lux"]) for r in rows})
    for r in rows:
        if r["meets_paper"] == "True":
            win[(r["method"], r["bandpass_fwhm_nm"], float(r["lux"]))].append(r["threshold"])
    print("| method | filter | " + " | ".join(f"{x / 1000:g} klux" for x in luxes) + " |")
    print("|---|---|" + "---|" * len(luxes))
    for m in METHODS:
        for f in sorted({r["bandpass_fwhm_nm"] for r in rows}):
            cells = [", ".join(win.get((m, f, x), [])) or "-" for x in luxes]
            print(f"| {m} | {f} | " + " | ".join(cells) + " |")


def subsets(rows) -> None:
    print("| subset | " + " | ".join(f"{m} @{AT[m]}" for m in METHODS) + " |")
    print("|---|" + "---|" * len(METHODS))
    for key in ("lighting", "texture", "altitude_m", "inclination_deg"):
        groups = collections.defaultdict(lambda: collections.defaultdict(list))
        for r in rows:
            if r["threshold"] == AT[r["method"]]:
                groups[r[key]][r["method"]].append(r)
        for val, by in groups.items():
            cells = []
            for m in METHODS:
                g = by[m]
                ok = sum(r["meets_paper"] == "True" for r in g)
                rec = sum(float(r["recall"]) for r in g) / max(len(g), 1)
                cells.append(f"{ok}/{len(g)} ({rec:.2f})")
            print(f"| {key} = {val} | " + " | ".join(cells) + " |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", choices=["windows", "subsets"])
    ap.add_argument("csv")
    args = ap.parse_args(argv)
    with open(args.csv, newline="") as fh:
        rows = list(csv.DictReader(fh))
    (windows if args.what == "windows" else subsets)(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
