"""Executors: the local process pool and Ray give the same results, and the same dataset bytes."""
from __future__ import annotations

import os
import sys

import pytest

from laserbench.algorithms.errors import BadInput
from laserbench.sim.data.executors import LocalExecutor, import_ray, make_executor

from _dataset_helpers import laserbench, reference_dataset, tree_digest, write_spec


def _square_and_pid(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def _fail_on_three(x: int) -> int:
    if x == 3:
        raise ValueError("task 3 failed")
    return x


def test_local_pool_runs_every_task_once_in_spawned_workers():
    got = list(LocalExecutor(2).map_unordered(_square_and_pid, list(range(6))))
    assert sorted(v for v, _ in got) == [x * x for x in range(6)]
    assert os.getpid() not in {pid for _, pid in got}


def test_one_worker_runs_in_this_process():
    got = list(LocalExecutor(1).map_unordered(_square_and_pid, [1, 2]))
    assert got == [(1, os.getpid()), (4, os.getpid())]


def test_a_failing_task_raises_its_error():
    with pytest.raises(ValueError, match="task 3 failed"):
        list(LocalExecutor(2).map_unordered(_fail_on_three, [1, 2, 3, 4]))


@pytest.mark.parametrize("workers", [0, -1, 1.5, True])
def test_bad_worker_count_is_bad_input(workers):
    with pytest.raises(BadInput, match="--workers"):
        LocalExecutor(workers)


def test_address_without_ray_is_bad_input():
    with pytest.raises(BadInput, match="--address only applies to --executor ray"):
        make_executor("local", 1, "auto")


def test_missing_ray_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` raise ImportError
    with pytest.raises(BadInput, match=r"pip install 'laserbench\[ray\]'"):
        import_ray()


@pytest.mark.render
def test_ray_local_instance_gives_the_local_pools_bytes(tmp_path_factory, tmp_path):
    pytest.importorskip("ray", reason="Ray not installed (pip install 'laserbench[ray]')")
    ref = reference_dataset(tmp_path_factory)
    spec = write_spec(tmp_path)
    out = tmp_path / "ray"
    res = laserbench("dataset", str(spec), "--out", str(out), "--executor", "ray",
                     "--workers", "2", "--quiet", timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    assert tree_digest(out) == tree_digest(ref)
