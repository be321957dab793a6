"""Where dataset tasks run: a local process pool, or a Ray cluster.

Both take a picklable top-level function and a list of tasks and yield results as the tasks
finish (any order; a dataset's bytes never depend on it, see :mod:`laserbench.sim.data.dataset`).

- :class:`LocalExecutor`: ``workers == 1`` runs in this process; more workers run in a
  :class:`concurrent.futures.ProcessPoolExecutor` started with ``spawn``, because Mitsuba's and
  drjit's thread pools and JIT state do not survive ``fork``. Each worker gets an equal share of
  the cores for drjit's thread pool (:func:`laserbench.sim.render.llvm.limit_threads`), so two workers on two cores do not
  fight over four threads. Workers die with the process that started them (SIGKILL included:
  :func:`laserbench.sim.data.safety.die_with_parent`), so a killed run leaves no orphan renders.
- :class:`RayExecutor`: Ray (optional extra ``pip install laserbench[ray]``), imported only when
  used; ``address=None`` starts a local instance, ``address="auto"`` or ``"ray://host:10001"``
  joins a cluster. On a cluster every node needs laserbench installed and the output folder on a
  file system all nodes share (the rename that commits a sequence must be atomic there).
"""
from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Callable, Iterator, Sequence

from laserbench.algorithms.errors import BadInput
from laserbench.sim.render.llvm import limit_threads

__all__ = ["EXECUTORS", "RAY_MISSING", "LocalExecutor", "import_ray",
           "RayExecutor", "make_executor"]

#: Executor names of ``laserbench dataset --executor``.
EXECUTORS = ("local", "ray")

RAY_MISSING = ("the ray executor needs Ray, which is not installed: "
               "pip install 'laserbench[ray]'")


def _worker_init(parent_pid: int, threads: int) -> None:
    """Pool worker initializer: die with the parent (no orphan renders), then limit threads."""
    from laserbench.sim.data.safety import die_with_parent

    die_with_parent(parent_pid)
    limit_threads(threads)


class LocalExecutor:
    """Run tasks on this machine with ``workers`` processes (module docstring).

    Parameters
    ----------
    workers : number of processes (>= 1); 1 runs in the calling process.
    """

    def __init__(self, workers: int = 1):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise BadInput(f"expected a positive number of workers, got {workers!r}",
                           field="--workers")
        self.workers = workers

    def map_unordered(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[Any]:
        """Yield ``fn(task)`` for every task as each finishes; the first error is raised."""
        if self.workers == 1 or len(tasks) <= 1:
            for t in tasks:
                yield fn(t)
            return
        workers = min(self.workers, len(tasks))
        threads = max(1, (os.cpu_count() or 1) // workers)
        pool = ProcessPoolExecutor(max_workers=workers,
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_worker_init, initargs=(os.getpid(), threads))
        try:
            pending = {pool.submit(fn, t) for t in tasks}
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    yield fut.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def import_ray():
    """Import Ray or raise BadInput naming the extra to install."""
    try:
        import ray
    except ImportError:
        raise BadInput(RAY_MISSING, field="--executor") from None
    return ray


class RayExecutor:
    """Run tasks as Ray tasks (module docstring).

    Parameters
    ----------
    address : Ray address to join, or None to start a local instance.
    num_cpus : CPUs of a local instance (None: all); ignored when joining a cluster.
    cpus_per_task : CPUs Ray reserves for each task.
    """

    def __init__(self, address: str | None = None, num_cpus: int | None = None,
                 cpus_per_task: float = 1.0):
        self.ray = import_ray()
        self.address = address
        self.num_cpus = num_cpus
        self.cpus_per_task = cpus_per_task

    def _ensure_init(self) -> bool:
        """Start or join Ray unless it already runs; True when this call started it."""
        if self.ray.is_initialized():
            return False
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if self.address is not None:
            kwargs["address"] = self.address
        elif self.num_cpus is not None:
            kwargs["num_cpus"] = self.num_cpus
        try:
            self.ray.init(**kwargs)
        except ConnectionError as exc:
            raise BadInput(f"cannot reach the Ray cluster at {self.address!r} ({exc})",
                           field="--address") from None
        return True

    def map_unordered(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[Any]:
        """Yield ``fn(task)`` for every task as each finishes; the first error is raised."""
        if not tasks:
            return
        started = self._ensure_init()
        try:
            threads = max(1, int(self.cpus_per_task))
            remote = self.ray.remote(num_cpus=self.cpus_per_task, max_retries=0)(
                _call_limited)
            pending = [remote.remote(fn, threads, t) for t in tasks]
            while pending:
                done, pending = self.ray.wait(pending, num_returns=1)
                for ref in done:
                    yield self.ray.get(ref)
        finally:
            if started:
                self.ray.shutdown()


def _call_limited(fn: Callable[[Any], Any], threads: int, task: Any) -> Any:
    """Ray task body: ``fn(task)`` with drjit limited to the task's CPUs."""
    limit_threads(threads)
    return fn(task)


def make_executor(name: str, workers: int = 1, address: str | None = None):
    """The executor ``name`` (:data:`EXECUTORS`) for ``laserbench dataset``.

    ``workers`` is the local pool's size, or the CPUs of a local Ray instance.
    """
    if name == "local":
        if address is not None:
            raise BadInput("--address only applies to --executor ray", field="--address")
        return LocalExecutor(workers)
    if name == "ray":
        return RayExecutor(address=address, num_cpus=None if address else workers)
    raise BadInput(f"unknown executor {name!r}, expected one of {', '.join(EXECUTORS)}",
                   field="--executor")
