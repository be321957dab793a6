"""The disk formats of sim/data/: labels.jsonl, sequence.json, index.jsonl/csv and the one
sequence finder (docs/formats.md)."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from laserbench.algorithms.errors import BadInput
from laserbench.algorithms.io import Camera, write_rig
from laserbench.algorithms.rigs import design_rig
from laserbench.sim.data.index import find_sequences, read_index, write_index
from laserbench.sim.data.labels import FIELDS, read_labels
from laserbench.sim.data.sequence import SequenceRecord, read_sequence, write_sequence

R_ID = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


@pytest.fixture(scope="module")
def small_render(tmp_path_factory) -> Path:
    """A real two-frame render (lasers on and off, every extra output) on a 94 x 60 camera."""
    from laserbench.sim.render.backend import render_sequence
    from laserbench.sim.scene.description import load_scene

    tmp = tmp_path_factory.mktemp("formats_render")
    cam = Camera(width=94, height=60, fx=651.13 / 8, fy=651.13 / 8, cx=46.5, cy=29.5)
    write_rig(tmp / "rig.json", design_rig(cam))
    (tmp / "small.toml").write_text('name = "small"\nrig = "rig.json"\n[render]\nspp = 1\n')
    out = tmp / "out"
    render_sequence(load_scene(tmp / "small.toml"), 2, 4, out, laser_off=True, depth=True,
                    mask=True, dot_stats=True)
    return out


def _flat_keys(rec: dict) -> set[str]:
    keys = set()
    for k, v in rec.items():
        keys.add(k)
        if isinstance(v, dict):
            keys |= {f"{k}.{j}" for j in v}
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            keys |= {f"{k}[].{j}" for d in v for j in d}
    return keys


@pytest.mark.render
def test_labels_reader_reads_back_every_key_the_renderer_writes(small_render):
    raw = [json.loads(x) for x in (small_render / "labels.jsonl").read_text().splitlines()]
    labels = read_labels(small_render, truth=True)
    assert [lab.to_dict() for lab in labels] == raw  # typed round trip, nothing lost
    assert all(not lab.extra for lab in labels)      # every key is known to the reader
    written = set().union(*(_flat_keys(r) for r in raw))
    assert written == set(FIELDS)                    # and every key is documented
    assert labels[0].off is not None and labels[0].image_off.endswith("_off.png")
    assert np.allclose(labels[0].R @ labels[0].R.T, np.eye(3))


def _write_labels(folder: Path, lines: list[dict]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "labels.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))


def test_vehicle_labels_need_no_truth_but_the_gate_does(tmp_path):
    _write_labels(tmp_path, [{"frame": 0, "R": R_ID, "image": "a.png", "lasers": []}])
    (lab,) = read_labels(tmp_path)
    assert lab.h is None and lab.dots is None and lab.extra == {"lasers": []}
    with pytest.raises(BadInput, match=r"labels.jsonl:1: field 'h': missing"):
        read_labels(tmp_path, truth=True)


@pytest.mark.parametrize("change, match", [
    ({"h": -1.0}, r"field 'h': expected a positive altitude"),
    ({"p3": [0, 0, 2]}, r"field 'p3': expected a unit normal"),
    ({"dots": [{"laser": 0, "u": None, "v": 3.0, "visible": True}]},
     r"field 'dots\[0\].u': missing"),
    ({"dots": [{"laser": 1.5}]}, r"field 'dots\[0\].laser': expected an integer"),
    ({"off": {"R": R_ID}}, r"field 'off.position': missing"),
    ({"image": ""}, r"field 'image': expected a file name"),
])
def test_bad_labels_name_file_line_and_field(tmp_path, change, match):
    good = {"frame": 0, "R": R_ID, "image": "a.png", "h": 1.0, "p3": [0, 0, 1], "dots": []}
    _write_labels(tmp_path, [good, {**good, **change}])
    with pytest.raises(BadInput, match=r"labels.jsonl:2: " + match):
        read_labels(tmp_path)


def test_sequence_record_and_index_round_trip(tmp_path):
    recs = [SequenceRecord("seq0000-aaaa", 0, 12, 2, {"altitude": 0.8, "lighting": "sun"}),
            SequenceRecord("seq0001-bbbb", 1, 13, 2, {"altitude": 0.9}, {"files": []})]
    for r in recs:
        write_sequence(tmp_path / r.name, r)
        assert read_sequence(tmp_path / r.name) == r
    write_index(tmp_path, recs)
    assert read_index(tmp_path) == recs
    assert (tmp_path / "index.csv").read_text().splitlines() == [
        "name,index,seed,frames,altitude,lighting", "seq0000-aaaa,0,12,2,0.8,sun",
        "seq0001-bbbb,1,13,2,0.9,"]


@pytest.mark.parametrize("bad, match", [
    ({"name": "x/y"}, r"field 'name': expected a plain folder name"),
    ({"seed": -1}, r"field 'seed': expected an integer >= 0"),
    ({"params": [1]}, r"field 'params': expected an object"),
])
def test_bad_index_line_is_bad_input(tmp_path, bad, match):
    good = {"name": "seq0000-x", "index": 0, "seed": 1, "frames": 1, "params": {}}
    (tmp_path / "index.jsonl").write_text(json.dumps({**good, **bad}) + "\n")
    with pytest.raises(BadInput, match=r"index.jsonl:1: " + match):
        find_sequences(tmp_path)


def test_one_sequence_finder_rules(tmp_path):
    frame = {"frame": 0, "R": R_ID, "image": "a.png"}
    # 4. a folder of render outputs: sub-folders with labels, hidden ones skipped, sorted
    for name in ("b", "a", ".tmp-c"):
        _write_labels(tmp_path / name, [frame])
    write_sequence(tmp_path / "a", SequenceRecord("a", 0, 1, 1, {"lighting": "sun"}))
    got = find_sequences(tmp_path)
    assert [(s.name, s.params) for s in got] == [("a", {"lighting": "sun"}), ("b", {})]
    # 1. a sequence folder itself
    assert [s.folder for s in find_sequences(tmp_path / "b")] == [tmp_path / "b"]
    # 2. a complete dataset: the index decides, in its order, and every listed sequence's files
    # verify against the list in its sequence.json
    from laserbench.sim.data.safety import file_list

    recs = [SequenceRecord("b", 0, 1, 1, {"x": 1}), SequenceRecord("a", 1, 2, 1)]
    for r in recs:
        files = file_list(tmp_path / r.name, exclude=("sequence.json",))
        write_sequence(tmp_path / r.name, replace(r, extra={"files": files}))
    write_index(tmp_path, recs)
    assert [(s.name, s.params) for s in find_sequences(tmp_path)] == [("b", {"x": 1}), ("a", {})]
    (tmp_path / "a" / "labels.jsonl").write_text("{}\n")  # changed after the build
    with pytest.raises(BadInput, match=r"index.jsonl:2: field 'name': sequence a is incomplete"):
        find_sequences(tmp_path)
    for r in recs:
        (tmp_path / r.name / "sequence.json").unlink()
    # 3. an unfinished dataset is refused, not half-read
    (tmp_path / "index.jsonl").unlink()
    (tmp_path / "manifest.json").write_text("{}")
    with pytest.raises(BadInput, match="incomplete"):
        find_sequences(tmp_path)
    # nothing there
    (tmp_path / "empty").mkdir()
    with pytest.raises(BadInput, match="no labels.jsonl here or in any sub-folder"):
        find_sequences(tmp_path / "empty")


def test_default_rig_has_one_source():
    """scenes/rig_default.json is the default rig; the design rule reproduces it to rounding."""
    from laserbench.algorithms.rigs import DEFAULT_RIG_FILE, default_rig
    from laserbench.sim.scene import SCENES_DIR
    from laserbench.sim.scene.description import Scene, load_scene

    rig = default_rig()
    assert DEFAULT_RIG_FILE.resolve() == (SCENES_DIR / "rig_default.json").resolve()
    assert Scene().rig.to_dict() == rig.to_dict()
    assert load_scene(SCENES_DIR / "default.toml").rig.to_dict() == rig.to_dict()
    design = design_rig(Camera())
    assert design.camera == rig.camera and np.array_equal(design.r, rig.r)
    np.testing.assert_allclose(design.l, rig.l, rtol=0, atol=1e-15)


def _repository_text_files() -> list[Path]:
    root = Path(__file__).resolve().parent.parent
    try:
        import subprocess

        names = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                               cwd=root, capture_output=True, text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):  # not a git checkout
        names = [str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()
                 and not any(part.startswith(".") for part in p.relative_to(root).parts)]
    binary = (".png", ".exr", ".jpg", ".pdf", ".npz", ".ply")
    return [root / n for n in names if not n.endswith(binary) and (root / n).is_file()]


def test_nothing_in_the_repository_points_outside_it():
    """Code, docs, tests and scripts refer to the project's own reference (docs/conventions.md,
    docs/formats.md), never to a folder beside or above the checkout."""
    import re

    # parent-folder paths, the workplace's shared folder, absolute workplace paths (spelled in
    # pieces so that this line does not match itself)
    outside = re.compile("|".join([r"(?<![\w.])\.\./", r"\bshared" + "/", "/" + "work/"]))
    hits = []
    for path in _repository_text_files():
        for i, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if outside.search(line):
                hits.append(f"{path.name}:{i}: {line.strip()[:80]}")
    assert not hits, "\n".join(hits)


# --------------------------------------------------------------------------- docs/formats.md
ROOT = Path(__file__).resolve().parent.parent
FORMATS_MD = ROOT / "docs" / "formats.md"


def _generator():
    import runpy

    return runpy.run_path(str(ROOT / "scripts" / "gen_formats_doc.py"), run_name="gen_formats")


def test_formats_page_is_the_generated_one():
    """docs/formats.md is what scripts/gen_formats_doc.py makes from the code (regenerate it
    with `python scripts/gen_formats_doc.py` after changing a format)."""
    assert FORMATS_MD.read_text() == _generator()["render"]()


def _section(title: str) -> set[str]:
    """The `backticked` names of the docs/formats.md section whose heading contains ``title``."""
    import re

    parts = re.split(r"^## ", FORMATS_MD.read_text(), flags=re.M)
    hits = [p for p in parts if title in p.splitlines()[0]]
    assert hits, f"no section {title!r} in docs/formats.md"
    return set(re.findall(r"`([^`]+)`", "".join(hits)))


def _documented(keys, title: str) -> list[str]:
    names = _section(title)
    return sorted(k for k in keys if k not in names)


@pytest.mark.render
def test_every_key_a_render_writes_is_documented(small_render):
    lab = [json.loads(x) for x in (small_render / "labels.jsonl").read_text().splitlines()]
    assert not _documented(set().union(*(_flat_keys(r) for r in lab)), "labels.jsonl")
    cam = json.loads((small_render / "camera.json").read_text())
    assert not _documented(cam, "camera.json")
    rig = json.loads((small_render / "rig.json").read_text())
    assert not _documented({k for k in _flat_keys(rig) if not k.startswith("camera.")},
                           "rig.json")
    assert not _documented(rig["camera"], "camera.json")
    man = json.loads((small_render / "manifest.json").read_text())
    assert not _documented(man, "Render folder")
    # and the measurements a detector writes from it
    from laserbench.sim.cli.main import main

    dots = small_render.parent / "dots.jsonl"
    assert main(["detect", str(small_render), "--out", str(dots), "--quiet"]) == 0
    meas = [json.loads(x) for x in dots.read_text().splitlines()]
    assert not _documented(set().union(*(_flat_keys(r) for r in meas)), "Measurements")
    # the scene as rendered: every table and key of the scene TOML
    tables = {k: v for k, v in man["scene"].items() if isinstance(v, dict) and k != "rig"}
    scene_doc = _section("Scene TOML")
    assert not sorted(f"[{t}]" for t in tables if f"[{t}]" not in scene_doc)
    from laserbench.sim.scene.description import _FILTER_KEYS

    inverse = {v: k for k, v in _FILTER_KEYS.items()}
    missing = [f"{t}.{k}" for t, keys in tables.items() for k in keys
               if (inverse.get(k, k) if t == "filter" else k) not in scene_doc]
    assert not missing


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory) -> Path:
    """A real one-sequence, one-frame dataset on the 94 x 60 camera (spec with the new keys)."""
    from laserbench.sim.data.dataset import build_dataset, load_spec

    tmp = tmp_path_factory.mktemp("formats_dataset")
    cam = Camera(width=94, height=60, fx=651.13 / 8, fy=651.13 / 8, cx=46.5, cy=29.5)
    write_rig(tmp / "rig.json", design_rig(cam))
    (tmp / "small.toml").write_text('name = "small"\nrig = "rig.json"\n[render]\nspp = 1\n')
    (tmp / "spec.toml").write_text('seed = 1\nframes_per_sequence = 1\nscene_file = "small.toml"\n'
                                   '[grid]\naltitude_m = [0.8]\nlighting = ["indoor"]\n')
    build_dataset(load_spec(tmp / "spec.toml"), tmp / "ds")
    return tmp / "ds"


@pytest.mark.render
def test_every_key_a_dataset_and_a_gate_write_is_documented(small_dataset, tmp_path):
    import csv
    import xml.etree.ElementTree as ET

    from laserbench.sim.evaluate.gate import junit_xml, run_gate

    (seq,) = find_sequences(small_dataset)
    assert not _documented(json.loads((seq.folder / "sequence.json").read_text()), "sequence.json")
    header = next(csv.reader((small_dataset / "index.csv").open()))
    fixed = [h for h in header if h not in seq.params]
    assert not _documented(fixed, "sequence.json")
    assert not _documented(seq.params, "Dataset spec")  # parameter columns are spec keys
    assert not _documented(json.loads((small_dataset / "manifest.json").read_text()),
                           "Dataset `manifest.json`")
    report = run_gate(small_dataset)
    d = json.loads(json.dumps(report.to_dict()))
    assert not _documented(d, "Gate JSON")
    assert not _documented({f"criteria.{k}" for k in d["criteria"]}
                           | {f"sequences[].{k}" for s in d["sequences"] for k in s}, "Gate JSON")
    xml = ET.fromstring(junit_xml(report))
    tags = {el.tag for el in xml.iter()} - {"property", "properties"}
    junit_doc = FORMATS_MD.read_text().split("## Gate JUnit XML")[1].split("\n## ")[0]
    assert all(f"<{t}" in junit_doc for t in tags), tags


@pytest.mark.render
@pytest.mark.long
def test_every_column_a_sweep_writes_is_documented(tmp_path):
    import csv

    from _dataset_helpers import laserbench

    out = tmp_path / "sweep"
    res = laserbench("sweep", "--lux", "1000", "--bandpass", "none", "--method", "threshold",
                     "--threshold", "120", "--frames", "1", "--spp", "1", "--quiet",
                     "--out", str(out))
    assert res.returncode == 0, res.stderr
    header = next(csv.reader((out / "sweep.csv").open()))
    assert not _documented(header, "Sweep CSV")
    man = json.loads((out / "manifest.json").read_text())
    assert not _documented(set(man) | set(man["spec"]), "Sweep CSV")


def test_trajectory_columns_are_documented():
    """trajectory.csv's header, from the writer on a one-step log, against the page (whose
    ranges a1..a3 and R11..R33 stand for every column between)."""
    import re
    from types import SimpleNamespace

    from laserbench.sim.flight.simulation import trajectory_csv

    log = SimpleNamespace(t=np.zeros(1), x=np.zeros((1, 3)), v=np.zeros((1, 3)),
                          R=np.eye(3)[None], W=np.zeros((1, 3)), f=np.zeros(1),
                          M=np.zeros((1, 3)), mode=np.zeros(1, int))
    header = trajectory_csv(log).splitlines()[0].split(",")
    names = set()
    for n in _section("trajectory.csv"):
        m = re.fullmatch(r"([A-Za-z]+)(\d)(\d?)\.\.[A-Za-z]+(\d)(\d?)", n)
        if not m:
            names.add(n)
        elif m.group(3):  # R11..R33
            names |= {f"{m.group(1)}{i}{j}" for i in range(int(m.group(2)), int(m.group(4)) + 1)
                      for j in range(int(m.group(3)), int(m.group(5)) + 1)}
        else:
            names |= {f"{m.group(1)}{i}" for i in range(int(m.group(2)), int(m.group(4)) + 1)}
    assert [h for h in header if h not in names] == []
