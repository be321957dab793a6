"""``laserbench land``: output contract, files, exit codes."""
import csv
import json

import numpy as np
import pytest

from laserbench.sim.cli.main import main

HEADER = (["t", "x1", "x2", "x3", "v1", "v2", "v3"]
          + [f"R{i}{j}" for i in range(1, 4) for j in range(1, 4)]
          + ["W1", "W2", "W3", "f", "M1", "M2", "M3", "mode"])


def test_land_prints_design_and_touchdown_and_writes_the_trajectory(tmp_path, capsys):
    assert main(["land", "--inclination-deg", "20", "--azimuth-deg", "30", "--out",
                 str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("x_S", "v_S", "f", "t_S", "t_L"):
        assert key in out["design"]
    td = out["touchdown"]
    assert td["position_error_m"] < 0.02 and td["attitude_error_psi"] < 0.03
    assert td["slid"] is False
    with open(tmp_path / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == HEADER
    modes = [r[-1] for r in rows[1:]]
    # Modes appear in order position -> attitude -> contact.
    first = {m: modes.index(m) for m in ("position", "attitude", "contact")}
    assert first["position"] == 0 < first["attitude"] < first["contact"]
    assert set(modes) == {"position", "attitude", "contact"}
    num = np.array([[float(v) for v in r[:-1]] for r in rows[1:]])
    t = num[:, 0]
    assert t[first["attitude"]] == pytest.approx(out["design"]["t_S"], rel=1e-8)
    R = num[:, 7:16].reshape(-1, 3, 3)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-7)  # 9 significant digits in the file
    # The first contact row is the touchdown instant (9 significant digits in the file).
    k = first["contact"]
    assert t[k] == pytest.approx(td["t"], rel=1e-8)
    p3 = np.array(
        [np.sin(np.radians(20)) * np.cos(np.radians(30)),
         np.sin(np.radians(20)) * np.sin(np.radians(30)), np.cos(np.radians(20))])
    assert np.array(td["velocity"]) @ p3 == pytest.approx(td["normal_velocity"], rel=1e-12)
    for name in ("landing_snapshots.png", "landing_timeseries.png", "landing.json"):
        assert (tmp_path / name).stat().st_size > 0


@pytest.mark.parametrize("args, field", [
    (["--inclination-deg", "70"], "--inclination-deg"),
    (["--inclination-deg", "-1"], "--inclination-deg"),
    (["--inclination-deg", "10", "--mu", "0"], "--mu"),
    (["--inclination-deg", "10", "--mu", "-0.5"], "--mu"),
    (["--inclination-deg", "nan"], "--inclination-deg"),
    (["--inclination-deg", "10", "--t-s", "2.5"], "t_S"),
])
def test_bad_arguments_exit_2_with_one_line(args, field, tmp_path, capsys):
    assert main(["land", *args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and field in err
    assert not (tmp_path / "o").exists()   # nothing written


def test_table_writes_rows_that_a_lookup_can_fly(tmp_path, capsys):
    table = tmp_path / "table.json"
    assert main(["land", "--table", "--table-step-deg", "35", "--out", str(table), "--quiet"]) == 0
    obj = json.loads(table.read_text())
    assert [r[0] for r in obj["rows"]] == [0.0, 35.0]
    capsys.readouterr()
    assert main(["land", "--inclination-deg", "35", "--from-table", str(table), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["design"]["from_table"] is True
    assert out["touchdown"]["position_error_m"] < 0.02


def test_malformed_table_exits_2(tmp_path, capsys):
    bad = tmp_path / "t.json"
    bad.write_text(json.dumps({"columns": ["x"], "rows": [[1]], "hover_height_m": 0.7,
                               "vehicle": {}, "params": {}}))
    assert main(["land", "--inclination-deg", "10", "--from-table", str(bad)]) == 2
    assert "t.json" in capsys.readouterr().err
