"""Run a grid of independent jobs: a local process pool (default, nothing to start) or Ray (clusters).

Each job is a plain dict and the function a module-level callable, so both backends run the same code on
the same inputs; results come back in job order, so the output does not depend on which backend (or
which worker) ran a job. Progress for the whole grid is shown with rich.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

BACKENDS = ("local", "ray", "serial")


def process_pool(workers: int | None = None) -> ProcessPoolExecutor:
    """A process pool whose workers are *spawned*, not forked: forking a process that already runs threads
    (tensorboard writers, torch, a Ray client) can deadlock the child."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


def _progress(disable: bool) -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), disable=disable
    )


def run_grid(
    function: Callable[[dict[str, Any]], Any],
    jobs: Sequence[dict[str, Any]],
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    description: str = "runs",
    show_progress: bool = True,
) -> list[Any]:
    """``[function(job) for job in jobs]``, in parallel.

    :param function: a module-level function (it is sent to other processes)
    :param jobs: one dict of arguments per run
    :param backend: ``"local"`` (process pool), ``"ray"`` (``pip install sb3-pwcq[ray]``) or ``"serial"``
    :param workers: parallel workers (local: processes; Ray without an address: CPUs of the local
        instance it starts); default: all cores
    :param address: an existing Ray cluster's address (``"auto"`` or ``"ray://host:10001"``)
    :param description: label of the progress bar
    :param show_progress: show a progress bar for the whole grid
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: choose one of {BACKENDS}.")
    results: list[Any] = [None] * len(jobs)
    with _progress(not show_progress) as progress:
        task = progress.add_task(description, total=len(jobs))
        if backend == "serial":
            for index, job in enumerate(jobs):
                results[index] = function(job)
                progress.advance(task)
        elif backend == "local":
            with process_pool(workers) as pool:
                futures = {pool.submit(function, job): index for index, job in enumerate(jobs)}
                for future in as_completed(futures):
                    results[futures[future]] = future.result()
                    progress.advance(task)
        else:
            results = _run_on_ray(function, jobs, workers, address, lambda: progress.advance(task))
    return results


def _run_on_ray(
    function: Callable[[dict[str, Any]], Any],
    jobs: Sequence[dict[str, Any]],
    workers: int | None,
    address: str | None,
    advance: Callable[[], None],
) -> list[Any]:
    try:
        import ray
    except ImportError as error:
        raise ImportError("The Ray backend needs Ray: pip install 'sb3-pwcq[ray]'.") from error
    started_here = not ray.is_initialized()
    if started_here:
        options: dict[str, Any] = {"address": address, "include_dashboard": False, "log_to_driver": False}
        if address is None:
            options["num_cpus"] = workers
        ray.init(**options)
    try:
        remote = ray.remote(function)
        pending = {remote.remote(job): index for index, job in enumerate(jobs)}
        results: list[Any] = [None] * len(jobs)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                results[pending.pop(ref)] = ray.get(ref)
                advance()
        return results
    finally:
        if started_here:
            ray.shutdown()
