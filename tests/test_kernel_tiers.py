"""The two-tier kernels (laserbench.algorithms.core.jit): which tier a call takes, that a Python
run that fails is undone, and that the two tiers agree bit for bit on what the gate, the
detectors and the estimator give them (every call run both ways, ``LASERBENCH_KERNELS=check``)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _small_data import tiny_dataset  # noqa: F401  (fixture)
from conftest import LONG

from laserbench.algorithms.core import jit
from laserbench.algorithms.core.jit import LARGE_ELEMENTS, TierMismatch, njit, tier_stats

ROOT = Path(__file__).resolve().parent.parent


@njit(cache=False)
def _inner(a, i):
    return a[i] * 2.0


@njit(cache=False)
def _outer(a, out):
    s = 0.0
    for i in range(a.shape[0]):
        out[i] = _inner(a, i)
        s += out[i]
    return s, s > 0.0, a.shape[0]


@njit(cache=False, error_model="numpy")
def _accumulate_then_divide(out, x):
    out[0] += 1.0
    return 1.0 / x  # Python: ZeroDivisionError at x = 0.0; numba ("numpy" errors): inf


FROZEN = 1.0


@njit(cache=False)
def _reads_a_global(a):
    return a[0] + FROZEN  # compiled code freezes the global's value


def _fresh(*kernels):
    """The kernels as a new process meets them: no tier chosen, nothing compiled."""
    for k in kernels:
        k.__class__ = jit.TieredDispatcher  # a compiled one is numba's CPUDispatcher again
        k._tier_mode, k._python_s, k._python_calls, k._budget_s = None, 0.0, 0, None
        k.overloads.clear()
        k._clear()


@pytest.fixture(autouse=True)
def _tiered(monkeypatch):
    monkeypatch.setenv("LASERBENCH_KERNELS", "tiered")
    _fresh(_inner, _outer, _accumulate_then_divide, _reads_a_global)


def test_a_small_call_runs_as_python_and_compiles_nothing():
    a, out = np.arange(5.0), np.empty(5)
    s, positive, n = _outer(a, out)
    assert (s, positive, n) == (20.0, True, 5) and np.array_equal(out, 2 * a)
    # returned as numba returns them: Python scalars, not numpy ones
    assert type(s) is float and type(positive) is bool and type(n) is int
    stats = tier_stats({"outer": _outer, "inner": _inner})
    assert stats["outer"]["tier"] == "tiered" and stats["outer"]["python_calls"] == 1
    # its helper ran as Python inside it (timed as part of its caller, not on its own)
    assert stats["outer"]["compiled"] == 0 and stats["inner"]["compiled"] == 0
    assert stats["inner"]["python_calls"] == 0


def test_a_large_argument_is_compiled_at_the_first_call(monkeypatch):
    assert LARGE_ELEMENTS == 1 << 22
    monkeypatch.setattr(jit, "LARGE_ELEMENTS", 1000)
    a = np.ones(1000)
    out = np.empty_like(a)
    assert _outer(a, out)[0] == 2000.0
    assert tier_stats({"k": _outer})["k"] == {"tier": "compiled", "python_calls": 0,
                                                "python_s": 0.0, "compiled": 1,
                                                "budget_s": None}


def test_a_kernel_is_compiled_once_its_python_budget_is_spent(monkeypatch):
    monkeypatch.setattr(jit, "COMPILE_S", (0.0, 0.0))  # a budget of 0 s
    a, out = np.arange(3.0), np.empty(3)
    first = _outer(a, out)
    assert len(_outer.overloads) == 0 and _outer._tier_mode == "compiled"
    second = _outer(a, out)  # the next call compiles
    assert len(_outer.overloads) == 1 and first == second


def test_the_budget_is_the_estimated_compile_time_of_the_kernel_and_its_helpers():
    from laserbench.algorithms.perception.kernels import gauss_newton as gn

    own = len(gn.lm_solve.py_func.__code__.co_code)
    rows = jit.bytecode_bytes(gn._rows)
    total = jit.bytecode_bytes(gn.lm_solve)
    assert total >= own + rows  # its helpers are in it, each once
    assert jit.bytecode_bytes(_outer) == (len(_outer.py_func.__code__.co_code)
                                          + len(_inner.py_func.__code__.co_code))
    s0, per_byte = jit.COMPILE_S
    assert jit.compile_estimate_s(gn.lm_solve) == pytest.approx(s0 + per_byte * total)
    _outer(np.arange(3.0), np.empty(3))
    assert _outer._budget_s == pytest.approx(jit.compile_estimate_s(_outer))


def test_a_python_run_that_raises_is_undone_and_made_compiled():
    out = np.zeros(1)
    assert _accumulate_then_divide(out, 0.0) == np.inf
    # the Python run's += was undone before the compiled call: applied once
    assert out[0] == 1.0 and _accumulate_then_divide._tier_mode == "compiled"


def test_the_compiled_mode_compiles_at_the_first_call(monkeypatch):
    monkeypatch.setenv("LASERBENCH_KERNELS", "compiled")
    _outer(np.arange(3.0), np.empty(3))
    assert len(_outer.overloads) == 1 and _outer._python_calls == 0


def test_an_unknown_mode_is_refused(monkeypatch):
    monkeypatch.setenv("LASERBENCH_KERNELS", "fast")
    with pytest.raises(ValueError, match="LASERBENCH_KERNELS='fast': expected one of tiered"):
        _outer(np.arange(3.0), np.empty(3))


def test_check_mode_finds_tiers_that_differ(monkeypatch):
    monkeypatch.setenv("LASERBENCH_KERNELS", "check")
    a = np.array([1.0])
    assert _reads_a_global(a) == 2.0  # both tiers read 1.0
    monkeypatch.setitem(globals(), "FROZEN", 5.0)  # Python sees 5.0, compiled code 1.0
    with pytest.raises(TierMismatch, match=r"_reads_a_global: .* result at \[\]: 6.0 .*"
                                            r"vs 2.0 \(compiled\)"):
        _reads_a_global(a)


CACHED = """
import numpy as np
from laserbench.algorithms.core.jit import tier_stats
from laserbench.algorithms.perception.kernels.select import median
m = median(np.array([3.0, 1.0, 2.0]))
print(m, tier_stats({"median": median})["median"]["tier"])
"""


def test_a_kernel_in_the_disk_cache_is_loaded_not_run_as_python(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    run = [sys.executable, "-c", CACHED]
    first = subprocess.run(run, env=dict(env, LASERBENCH_KERNELS="tiered"), capture_output=True,
                           text=True, timeout=300, check=True).stdout.split()
    assert first == ["2.0", "tiered"]  # a fresh cache: run as Python, nothing written
    assert not list((tmp_path / "cache").rglob("*.nbc"))
    subprocess.run(run, env=dict(env, LASERBENCH_KERNELS="compiled"), capture_output=True,
                   text=True, timeout=300, check=True)
    third = subprocess.run(run, env=dict(env, LASERBENCH_KERNELS="tiered"), capture_output=True,
                           text=True, timeout=300, check=True).stdout.split()
    assert third == ["2.0", "compiled"]


# The suites that call the perception kernels most, with their calls run in both tiers: the
# detectors' exact dots (all four methods, golden), the estimator's golden answers and its
# no-answer cases, association, lens distortion and fisheye rigs. The default suite checks the
# calls on fewer than 2^16 elements (whole frames of up to 256 x 256 px; about 100 s), the long
# one every call the tiered mode may run as Python (whole 752 x 480 frames too) and also the
# calibration, plane filter, n-laser rig, gate, detector and budget suites.
CHECKED = ["tests/test_detection_fast.py", "tests/test_estimation_fast.py",
           "tests/test_estimation_kernels.py", "tests/test_association.py",
           "tests/test_distortion.py", "tests/test_fisheye.py", "tests/test_estimation.py"]
CHECKED_LONG = ["tests/test_estimation_robust.py", "tests/test_calibration.py",
                "tests/test_plane_filter.py", "tests/test_plane_trackers.py",
                "tests/test_hardware_rigs.py", "tests/test_gate.py", "tests/test_cli_estimate.py",
                "tests/test_cli_detect.py", "tests/test_detection.py", "tests/test_sunlight.py",
                "tests/test_hover_experiment.py", "tests/test_budget.py"]


def test_both_tiers_agree_bit_for_bit_on_the_perception_suites(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    env["LASERBENCH_KERNELS"] = "check"
    env["LASERBENCH_LONG"] = "0"  # the suites at their default size; LONG widens the check
    if not LONG:
        env["LASERBENCH_CHECK_UP_TO"] = str(1 << 16)
    files = CHECKED + (CHECKED_LONG if LONG else [])
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                        "-n", "0", *files], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=7200)
    assert r.returncode == 0, r.stdout[-3000:]
    assert "TierMismatch" not in r.stdout


def test_both_tiers_agree_on_a_gate_of_real_renders(tiny_dataset):
    env = dict(os.environ, LASERBENCH_KERNELS="check")
    r = subprocess.run([sys.executable, "-m", "laserbench", "gate", str(tiny_dataset), "--json",
                        "--quiet"], env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode in (0, 1), r.stderr[-3000:]
    assert json.loads(r.stdout)["sequences"]
