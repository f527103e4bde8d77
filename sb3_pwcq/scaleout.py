"""Run grids of independent jobs: a local process pool (default, nothing to start) or Ray (clusters).

Each job is a plain dict and the function a module-level callable, so both backends run the same code on
the same inputs; results come back in job order, so the output does not depend on which backend (or
which worker) ran a job. A :class:`Grid` keeps one pool (or one Ray session) for several stages of jobs —
starting workers costs seconds (each imports torch and SB3), Ray's start more — and shows one progress bar
per stage with rich.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from types import TracebackType
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

BACKENDS = ("local", "ray", "serial")

Job = dict[str, Any]


def process_pool(workers: int | None = None) -> ProcessPoolExecutor:
    """A process pool whose workers are *spawned*, not forked: forking a process that already runs threads
    (tensorboard writers, torch, a Ray client) can deadlock the child."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


class Grid:
    """Workers for several stages of jobs; use it as a context manager.

    :param backend: ``"local"`` (process pool), ``"ray"`` (``pip install sb3-pwcq[ray]``) or ``"serial"``
    :param workers: parallel workers (local: processes; Ray without an address: CPUs of the local
        instance it starts); default: all cores
    :param address: an existing Ray cluster's address (``"auto"`` or ``"ray://host:10001"``)
    :param show_progress: show a progress bar per stage

        with Grid("local", workers=2) as grid:
            demos = grid.map(record, demo_jobs, "demonstrations")
            runs = grid.map(train, run_jobs, "runs")
    """

    def __init__(
        self, backend: str = "local", workers: int | None = None, address: str | None = None, show_progress: bool = True
    ) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend={backend!r}: choose one of {BACKENDS}.")
        self.backend, self.workers, self.address = backend, workers, address
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            disable=not show_progress,
        )
        self._pool: ProcessPoolExecutor | None = None
        self._ray: Any = None  # the ray module, once a session is up
        self._ray_started_here = False
        self._entered = False

    def __enter__(self) -> Grid:
        if self.backend == "local":
            self._pool = process_pool(self.workers)
        elif self.backend == "ray":
            self._start_ray()
        self._progress.start()  # last: nothing above can leave a live display behind
        self._entered = True
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        pool, ray, started_here = self._pool, self._ray, self._ray_started_here
        self._pool, self._ray, self._ray_started_here, self._entered = None, None, False, False
        try:
            if pool is not None:
                pool.shutdown(cancel_futures=exc is not None)
        finally:
            try:
                if started_here:
                    ray.shutdown()
            finally:
                self._progress.stop()

    def map(
        self,
        function: Callable[[Job], Any],
        jobs: Sequence[Job],
        description: str = "runs",
        on_result: Callable[[int, Any], None] | None = None,
    ) -> list[Any]:
        """``[function(job) for job in jobs]``, in parallel, in job order.

        :param function: a module-level function (it is sent to other processes)
        :param jobs: one dict of arguments per run
        :param description: label of this stage's progress bar
        :param on_result: called in this process with ``(job index, result)`` as each job finishes (in
            completion order), e.g. to save results as they come
        """
        if not self._entered:
            raise RuntimeError("Use a Grid as a context manager: `with Grid(...) as grid: grid.map(...)`.")
        task = self._progress.add_task(description, total=len(jobs))
        results: list[Any] = [None] * len(jobs)

        def finished(index: int, result: Any) -> None:
            results[index] = result
            if on_result is not None:
                on_result(index, result)
            self._progress.advance(task)

        if self.backend == "local":
            futures = {self._pool.submit(function, job): index for index, job in enumerate(jobs)}
            for future in as_completed(futures):
                finished(futures[future], future.result())
        elif self.backend == "ray":
            self._map_on_ray(function, jobs, finished)
        else:
            for index, job in enumerate(jobs):
                finished(index, function(job))
        return results

    def _map_on_ray(self, function: Callable[[Job], Any], jobs: Sequence[Job], finished: Callable) -> None:
        remote = self._ray.remote(function)
        pending = {remote.remote(job): index for index, job in enumerate(jobs)}
        try:
            while pending:
                done, _ = self._ray.wait(list(pending), num_returns=1)
                for ref in done:
                    finished(pending.pop(ref), self._ray.get(ref))
        except BaseException:
            for ref in pending:  # on a cluster that outlives us, do not leave the rest running
                self._ray.cancel(ref)
            raise

    def _start_ray(self) -> None:
        try:
            import ray
        except ImportError as error:
            raise ImportError("The Ray backend needs Ray: pip install 'sb3-pwcq[ray]'.") from error
        if not ray.is_initialized():
            options: dict[str, Any] = {"address": self.address, "include_dashboard": False, "log_to_driver": False}
            if self.address is None:
                options["num_cpus"] = self.workers
            ray.init(**options)
            self._ray_started_here = True
        self._ray = ray


def run_grid(
    function: Callable[[Job], Any],
    jobs: Sequence[Job],
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    description: str = "runs",
    show_progress: bool = True,
) -> list[Any]:
    """One stage on its own :class:`Grid`: ``[function(job) for job in jobs]``, in parallel, in job order."""
    with Grid(backend, workers, address, show_progress) as grid:
        return grid.map(function, jobs, description)
