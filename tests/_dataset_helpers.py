"""Shared pieces of the dataset, executor and gate tests: a small real-render spec, one
reference build per test session, and a byte-level digest of a folder tree."""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: Three sequences of two frames at the paper's camera and the lowest quality that still gives
#: round dots (few frames and low spp keep the test suite fast; the resolution stays 752 x 480).
SMALL_SPEC = """\
seed = 11
frames_per_sequence = 2
name = "test_small"

[scene]
spp = 4
lighting = "indoor"
texture = "plywood"

[grid]
inclination_deg = [10.0, 25.0]
altitude = [0.8]

[random]
count = 1
inclination_deg = [5.0, 15.0]
altitude = [0.7, 0.9]
"""


def write_spec(folder: Path, text: str = SMALL_SPEC, name: str = "spec.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


def tree_digest(root: Path) -> dict[str, str]:
    """{relative path: SHA-256} of every file under ``root`` (hidden temporaries included)."""
    out = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            p = Path(dirpath) / f
            out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def laserbench(*args: str, check: bool = False, **kw) -> subprocess.CompletedProcess:
    """Run the ``laserbench`` command of this checkout in a subprocess."""
    cmd = [sys.executable, "-m", "laserbench.sim.cli.main", *args]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=check, **kw)


def reference_dataset(tmp_path_factory) -> Path:
    """The small spec built once per session with one local worker (later tests reuse it)."""
    base = tmp_path_factory.getbasetemp() / "dataset_reference"
    out = base / "out"
    if not (out / "index.jsonl").exists():
        spec = write_spec(base)
        res = laserbench("dataset", str(spec), "--out", str(out), "--workers", "1", "--quiet")
        assert res.returncode == 0, res.stderr
    return out


def ci_small_dataset(tmp_path_factory) -> Path:
    """scenes/datasets/ci_small.toml (the project's CI gate data) built once per session."""
    out = tmp_path_factory.getbasetemp() / "ci_small_reference" / "out"
    if not (out / "index.jsonl").exists():
        res = laserbench("dataset", str(ROOT / "scenes" / "datasets" / "ci_small.toml"),
                         "--out", str(out), "--workers", "1", "--quiet")
        assert res.returncode == 0, res.stderr
    return out
