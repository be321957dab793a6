"""Progress reporting (sim/progress.py): lines in logs, nothing when quiet, items unchanged."""
import io

from laserbench.sim.progress import progress


def test_a_log_gets_one_line_per_update_and_the_items_pass_through():
    log = io.StringIO()
    got = list(progress(range(5), desc="render", stream=log))
    assert got == [0, 1, 2, 3, 4]
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue()
    assert [ln.split("|")[-1].split()[0] for ln in lines] == [f"{k}/5" for k in range(6)]
    assert all(ln.startswith("render:") for ln in lines)


def test_quiet_writes_nothing():
    log = io.StringIO()
    assert list(progress(iter("abc"), total=3, desc="x", quiet=True, stream=log)) == list("abc")
    assert log.getvalue() == ""


def test_an_unsized_iterable_is_counted():
    log = io.StringIO()
    assert list(progress((k for k in range(3)), desc="sweep", stream=log)) == [0, 1, 2]
    assert log.getvalue().splitlines()[-1].startswith("sweep: 3")
