"""Libraries name their spec fields; the command line names the flag that set the field."""
import pytest

from laserbench.sim.cli.main import main


@pytest.mark.parametrize("argv, flag", [
    (["gate", "{tmp}", "--max-h-error-pct", "0"], "--max-h-error-pct"),  # gate.Criteria
    (["mission", "--lighting", "moon", "--out", "{tmp}/m"], "--lighting"),  # MissionSpec
    (["mission", "--mu", "0", "--out", "{tmp}/m"], "--mu"),
])
def test_a_spec_field_error_names_the_flag(argv, flag, tmp_path, capsys):
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert f"field '{flag}'" in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "m").exists()
