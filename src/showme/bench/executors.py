"""Where cells run: ``inline`` (this process), ``local`` (a process pool) or ``ray`` (a Ray cluster).

Every executor has the same small interface: :meth:`submit` a payload (plain data, small: the
workers read the sequences from the shared data folder themselves), :meth:`wait` for some handles
to finish, :meth:`result` of a finished handle, :meth:`close`. Each cell is one task.
"""

from __future__ import annotations

import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait

from showme.errors import ShowmeError

EXECUTORS = ("local", "ray", "inline")


def default_workers() -> int:
    """Half the cores (at least one): each cell's torch work uses two threads."""
    return max(1, (os.cpu_count() or 2) // 2)


def threads_per_worker(workers: int) -> int:
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def _init_worker(threads: int) -> None:
    # before torch / numpy are imported in the worker: keep workers x threads within the cores
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)


class _Done:
    """The handle of a cell that already ran (hashable, unlike its outcome)."""

    def __init__(self, outcome: dict):
        self.outcome = outcome


class InlineExecutor:
    """Runs each cell at once in this process (debugging, and a reference for the others)."""

    name = "inline"

    def __init__(self, fn, workers: int = 1, **_):
        self.fn = fn
        self.workers = 1

    def submit(self, payload: dict):
        return _Done(self.fn(payload))

    def wait(self, handles: list, timeout: float | None = None) -> list:
        return list(handles)

    def result(self, handle) -> dict:
        return handle.outcome

    def close(self) -> None:
        pass


class LocalExecutor:
    """A pool of ``workers`` processes (spawned, so no state leaks between the runner and the cells)."""

    name = "local"

    def __init__(self, fn, workers: int | None = None, **_):
        import multiprocessing as mp

        self.fn = fn
        self.workers = workers or default_workers()
        self.pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context("spawn"),
                                        initializer=_init_worker, initargs=(threads_per_worker(self.workers),))

    def submit(self, payload: dict):
        return self.pool.submit(self.fn, payload)

    def wait(self, handles: list, timeout: float | None = None) -> list:
        done, _ = futures_wait(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        return list(done)

    def result(self, handle) -> dict:
        return handle.result()

    def close(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)


class RayExecutor:
    """Tasks on a Ray cluster: the one at ``address``, or a local one with ``workers`` CPUs started here.

    Each cell is a task asking for one CPU; its payload is a small dict (paths and settings), the data
    are read by the worker from the shared data folder.
    """

    name = "ray"

    def __init__(self, fn, workers: int | None = None, address: str | None = None, **_):
        try:
            import ray
        except ImportError:
            raise ShowmeError("the ray executor needs Ray, which is not installed", None,
                              "pip install 'showme[ray]' (or use --executor local)") from None
        self.ray = ray
        self.workers = workers or default_workers()
        self._started_here = False
        if not ray.is_initialized():
            env = {"env_vars": {v: str(threads_per_worker(self.workers))
                                for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}}
            if address:
                ray.init(address=address, runtime_env=env, log_to_driver=False)
            else:
                ray.init(num_cpus=self.workers, runtime_env=env, include_dashboard=False, log_to_driver=False)
            self._started_here = True
        self.remote = ray.remote(num_cpus=1, max_retries=0)(fn)

    def submit(self, payload: dict):
        return self.remote.remote(payload)

    def wait(self, handles: list, timeout: float | None = None) -> list:
        done, _ = self.ray.wait(list(handles), num_returns=1, timeout=timeout)
        return done

    def result(self, handle) -> dict:
        return self.ray.get(handle)

    def close(self) -> None:
        if self._started_here:
            self.ray.shutdown()


def make_executor(name: str, fn, workers: int | None = None, address: str | None = None):
    """The executor called ``name`` running ``fn(payload) -> outcome``."""
    classes = {"local": LocalExecutor, "ray": RayExecutor, "inline": InlineExecutor}
    if name not in classes:
        raise ShowmeError(f"unknown executor '{name}'", None, f"use one of: {', '.join(EXECUTORS)}")
    if address and name != "ray":
        raise ShowmeError("--address is for the ray executor", None, "add --executor ray, or drop --address")
    return classes[name](fn, workers=workers, address=address)
