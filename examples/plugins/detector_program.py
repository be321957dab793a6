#!/usr/bin/env python3
"""A user's laser-dot detector as an external program (docs/plugins.md): any language works;
this one is Python with OpenCV so that it runs wherever laserbench does.

    laserbench gate DATASET --detector-cmd 'python3 examples/plugins/detector_program.py'

Protocol: laserbench starts the program once per job and writes one JSON line per frame on its
stdin, ``{"frame", "image": path, "image_off": path|null, "camera": {...}, "R": [...], ...}``;
the program answers each with one line on stdout, ``{"frame", "dots": [{"u", "v"}, ...]}``,
and exits when stdin closes. Nothing else may go to stdout (log to stderr).

Algorithm: the paper's (Sec. III.B) global threshold, then the centroid of each connected
blob; ``--threshold DN`` (default 200).
"""
import argparse
import json
import sys

import cv2


def dots(path, threshold):
    image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise SystemExit(f"detector_program: cannot read {path}")
    _, mask = cv2.threshold(image, threshold, 255, cv2.THRESH_BINARY)
    n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    return [{"u": float(centroids[k, 0]), "v": float(centroids[k, 1])}
            for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= 2]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threshold", type=int, default=200)
    args = ap.parse_args()
    for line in sys.stdin:
        if not line.strip():
            continue
        req = json.loads(line)
        out = {"frame": req["frame"], "dots": dots(req["image"], args.threshold)}
        sys.stdout.write(json.dumps(out) + "\n")
        sys.stdout.flush()  # one answer per request, at once: laserbench waits for it


if __name__ == "__main__":
    main()
