"""The example plane-fit estimator behind the external-program protocol (docs/plugins.md):
one ``{"rig", "frames"}`` line in, one ``{"h", "p3", ...}`` or ``{"no_answer": reason}`` out.
``python tests/plugins/estimator_program.py refuse`` answers no_answer to everything."""
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples" / "plugins"))
import plane_fit_estimator  # noqa: E402


def main(mode="fit"):
    for line in sys.stdin:
        req = json.loads(line)
        est = None if mode == "refuse" else plane_fit_estimator.estimate(req["rig"], req["frames"])
        ans = {"no_answer": "too few dots on any beam" if mode == "fit" else "refusing"} \
            if est is None else est
        sys.stdout.write(json.dumps(ans) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main(*sys.argv[1:2])
