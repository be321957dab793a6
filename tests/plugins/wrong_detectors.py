"""Detector plugins for the tests: the example detector made wrong in known ways, and broken
external programs (run as ``python tests/plugins/wrong_detectors.py MODE``)."""
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples" / "plugins"))
import blob_detector  # noqa: E402

#: outward shift of every dot from the principal point, px (an uncorrected radial distortion)
RADIAL_PX = 3.0


def radial_offset(image, *, image_off=None, camera=None, frame=None):
    """The example detector with every dot moved RADIAL_PX away from (cx, cy)."""
    out = []
    for d in blob_detector.detect(image):
        du, dv = d["u"] - camera["cx"], d["v"] - camera["cy"]
        r = (du * du + dv * dv) ** 0.5 or 1.0
        out.append({"u": d["u"] + RADIAL_PX * du / r, "v": d["v"] + RADIAL_PX * dv / r})
    return out


def uniform_offset(image, *, image_off=None, camera=None, frame=None):
    """The example detector with every dot moved 4 px right (a whole-image shift)."""
    return [{"u": d["u"] + 4.0, "v": d["v"]} for d in blob_detector.detect(image)]


def not_a_list(image, **kw):
    return 42


def nan_dot(image, **kw):
    return [(float("nan"), 3.0)]


def raises(image, **kw):
    raise RuntimeError("detector blew up")


def main(mode, pidfile=None):
    if pidfile:
        Path(pidfile).write_text(str(os.getpid()))
    for k, line in enumerate(sys.stdin):
        req = json.loads(line)
        if mode == "crash":
            sys.stderr.write("segmentation fault (simulated)\n")
            sys.exit(139)
        if mode == "hang":
            time.sleep(3600)
        if mode == "garbage":
            sys.stdout.write("this is not JSON\n")
        elif mode == "wrong_frame":
            sys.stdout.write(json.dumps({"frame": req["frame"] + 1, "dots": []}) + "\n")
        elif mode == "bad_dots":
            sys.stdout.write(json.dumps({"frame": req["frame"], "dots": [{"u": 1.0}]}) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main(*sys.argv[1:3])
