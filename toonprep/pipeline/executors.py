"""Where the assets of a batch run: in this process, in a local process pool, or on a dask.distributed cluster.

Every executor has ``description``, ``map(fn, tasks)`` yielding one result dict per task *as tasks complete*
(so a progress bar moves with the work), ``retried()`` (plan index -> how many times a worker died while it held
that task, known once ``map`` is exhausted) and ``close()``. ``fn`` is :func:`toonprep.pipeline.tasks.run_task`,
which turns every failure of an asset into its result's ``error``; an executor only has to survive its workers.

A worker that dies mid-asset (killed, out of memory) leaves at most a temporary file, never a partial output
(outputs are written to a temporary file and renamed); its task runs again on another worker, up to
:data:`MAX_ATTEMPTS` times in all, then fails alone with a one-line error.

Ctrl-C: local pool workers ignore SIGINT, so the assets in flight finish (complete outputs) and nothing new
starts; on a dask cluster the client's futures are cancelled.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import uuid
from collections import Counter
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ..errors import ToonprepError
from .tasks import AssetTask

#: Runs of one task (first try included) before the asset fails because its workers keep dying.
MAX_ATTEMPTS = 3


def _failure(task: AssetTask, message: str) -> dict[str, Any]:
    return {"index": task.index, "input": str(task.source), "output": str(task.target), "error": message}


class InlineExecutor:
    """Everything in this process, in plan order (``--jobs 1``)."""

    description = "this process"

    def map(self, fn: Callable[[AssetTask], dict[str, Any]], tasks: list[AssetTask]) -> Iterator[dict[str, Any]]:
        for task in tasks:
            yield fn(task)

    def retried(self) -> dict[int, int]:
        return {}

    def close(self) -> None:
        pass


_state: Any = None  # in pool workers: the shared per-task state array (0 waiting, 1 running, 2 done)


def _init_worker(state: Any) -> None:
    global _state
    _state = state
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: in-flight assets finish


def _tracked(fn: Callable[[AssetTask], dict[str, Any]], slot: int, task: AssetTask) -> dict[str, Any]:
    _state[slot] = 1
    result = fn(task)
    _state[slot] = 2
    return result


class PoolExecutor:
    """``jobs`` local worker processes; a pool broken by a dying worker is replaced and the unfinished tasks
    resubmitted (only those that were running when it died count an attempt)."""

    def __init__(self, jobs: int):
        self.jobs = jobs
        self.description = f"{jobs} local processes"
        self._retried: Counter[int] = Counter()

    def map(self, fn: Callable[[AssetTask], dict[str, Any]], tasks: list[AssetTask]) -> Iterator[dict[str, Any]]:
        state = multiprocessing.get_context().Array("b", len(tasks), lock=False)
        pending = dict(enumerate(tasks))
        attempts: Counter[int] = Counter()
        while pending:
            pool = ProcessPoolExecutor(max_workers=self.jobs, initializer=_init_worker, initargs=(state,))
            broken = False
            try:
                futures = {pool.submit(_tracked, fn, slot, task): slot for slot, task in pending.items()}
                for future in as_completed(futures):
                    slot = futures[future]
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    del pending[slot]
                    yield result
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
            if broken:
                for slot in list(pending):
                    if state[slot] == 1:  # it was running when a worker died
                        state[slot] = 0
                        attempts[slot] += 1
                        self._retried[pending[slot].index] += 1
                        if attempts[slot] >= MAX_ATTEMPTS:
                            task = pending.pop(slot)
                            yield _failure(task, f"worker process died {attempts[slot]} times while processing it")

    def retried(self) -> dict[int, int]:
        return dict(self._retried)

    def close(self) -> None:
        pass


class DaskExecutor:
    """One task per asset on a dask.distributed cluster: ``tcp://HOST:PORT`` (an existing scheduler) or
    ``local:N`` (a LocalCluster of N single-threaded worker processes on this machine, closed afterwards).

    The scheduler reschedules a task whose worker died (``distributed.scheduler.allowed-failures``, set here to
    ``MAX_ATTEMPTS - 1``); past that the asset fails with a one-line error. ``retried`` reads each task's
    ``suspicious`` count (worker deaths while it ran) from the scheduler.
    """

    def __init__(self, scheduler: str):
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:
            raise ToonprepError("--scheduler needs dask.distributed: pip install 'toonprep[dask]'") from None
        self.cluster = None
        self._keys: dict[str, int] = {}
        self._retried: dict[int, int] = {}
        self._config = dask.config.set({"distributed.scheduler.allowed-failures": MAX_ATTEMPTS - 1})
        self._config.__enter__()
        try:
            if scheduler.startswith("local:"):
                count = scheduler.removeprefix("local:")
                if not count.isdigit() or int(count) < 1:
                    raise ToonprepError(f"--scheduler local:N needs a worker count N >= 1, got {scheduler!r}")
                import logging

                self.cluster = LocalCluster(n_workers=int(count), threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=logging.ERROR)
                self.client = Client(self.cluster)
            elif scheduler.startswith(("tcp://", "tls://", "ws://", "wss://", "inproc://", "ucx://")):
                try:
                    self.client = Client(scheduler, timeout="15s")
                except (OSError, TimeoutError) as err:
                    raise ToonprepError(f"cannot reach the dask scheduler at {scheduler}: {err}") from None
            else:
                raise ToonprepError(f"--scheduler takes tcp://HOST:PORT or local:N, got {scheduler!r}")
        except BaseException:
            self.close()
            raise
        workers = len(self.client.nthreads())
        self.description = f"dask scheduler {self.client.scheduler.address} ({workers} workers)"

    def map(self, fn: Callable[[AssetTask], dict[str, Any]], tasks: list[AssetTask]) -> Iterator[dict[str, Any]]:
        from distributed import as_completed as dask_completed

        run = uuid.uuid4().hex[:12]
        futures = {}
        for task in tasks:
            key = f"toonprep-{run}-{task.index}"
            self._keys[key] = task.index
            futures[self.client.submit(fn, task, key=key, pure=False)] = task
        try:
            for future in dask_completed(list(futures)):
                task = futures[future]
                try:
                    result = future.result()
                except Exception as err:  # KilledWorker (workers kept dying), a lost scheduler, ...
                    name = type(err).__name__
                    message = ("workers died while processing it (retried; gave up)" if name == "KilledWorker"
                               else f"{name}: {err}")
                    result = _failure(task, message)
                yield result
            self._retried = self._read_retries()
        finally:
            for future in futures:
                future.release()

    def _read_retries(self) -> dict[int, int]:
        def suspicious(dask_scheduler: Any, keys: list[str]) -> dict[str, int]:
            tasks = dask_scheduler.tasks
            return {k: tasks[k].suspicious for k in keys if k in tasks and tasks[k].suspicious}

        counts = self.client.run_on_scheduler(suspicious, keys=list(self._keys))
        return {self._keys[k]: n for k, n in counts.items()}

    def retried(self) -> dict[int, int]:
        return dict(self._retried)

    def close(self) -> None:
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
        if self.cluster is not None:
            self.cluster.close()
        self._config.__exit__(None, None, None)


def make_executor(jobs: int = 1, scheduler: str | None = None, tasks: int | None = None) -> Any:
    """The executor for ``--jobs`` / ``--scheduler`` (``--jobs`` is capped at the CPU count and the task count)."""
    if scheduler:
        return DaskExecutor(scheduler)
    jobs = max(1, min(jobs, tasks if tasks else jobs, os.cpu_count() or 1))
    return InlineExecutor() if jobs == 1 else PoolExecutor(jobs)
