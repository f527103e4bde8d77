"""Run grids of independent jobs: a local process pool (default, nothing to start) or Ray (clusters).

Each job is a plain dict and the function a module-level callable, so both backends run the same code on
the same inputs; results come back in job order, so the output does not depend on which backend (or
which worker) ran a job. A :class:`Grid` keeps one pool (or one Ray session) for several stages of jobs —
starting workers costs seconds (each imports torch and SB3), Ray's start more — and shows one progress bar
per stage with rich.

Grids that lose nothing: a :class:`ResultStore` writes each job's result as soon as it finishes and skips,
on a rerun, the jobs that finished with the same config; a job that raises comes back as a
:class:`JobFailure` instead of stopping the grid (:func:`call_catching`), and :class:`JobsFailed` lists the
failures at the end. :func:`replacing` writes a file so that a half-written one never exists under its name.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import multiprocessing
import os
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from sb3_pwcq.extras import require_extra

BACKENDS = ("local", "ray", "serial")

Job = dict[str, Any]


def software_stack() -> str:
    """What a run's numbers depend on besides the code and its seed, in one line: the libraries, the BLAS
    libraries loaded and the CPU kernel each chose, torch's CPU kernels and the processor's architecture. Deep
    runs part across machines by these (docs/deep.md); a reader tells the machines apart by them."""
    import platform
    from importlib.metadata import version

    import threadpoolctl
    import torch

    names = ("torch", "stable-baselines3", "numpy", "gymnasium", "pybullet")
    libraries = ", ".join(f"{name} {version(name)}" for name in names)
    blas = ", ".join(
        " ".join(str(part) for part in (info["internal_api"], info["version"], info.get("architecture")) if part)
        for info in threadpoolctl.threadpool_info()
        if info["user_api"] == "blas"
    )
    kernels = torch.backends.cpu.get_cpu_capability()
    return f"{libraries}; BLAS {blas or 'none loaded'}; torch's CPU kernels {kernels}, {platform.machine()}"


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
        require_extra("ray", "The Ray backend")
        import ray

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


# ----------------------------------------------------------------------------- grids that lose nothing
@dataclasses.dataclass(frozen=True)
class JobFailure:
    """What a job raised, returned in place of its result by :func:`call_catching`.

    :param error: the exception's type and message, e.g. ``"ValueError: bad seed"``
    :param traceback: the traceback as the worker formatted it
    :param job: which job it was, for the reports (filled in by the process that ran the grid)
    """

    error: str
    traceback: str
    job: str = ""


class JobsFailed(RuntimeError):
    """Some jobs of a grid raised; the others ran to the end. :attr:`failures` lists the failed ones."""

    def __init__(self, failures: Sequence[JobFailure], total: int, what: str = "jobs", hint: str = "") -> None:
        self.failures = list(failures)
        lines = [f"{len(self.failures)} of {total} {what} failed:"]
        lines += [f"  {failure.job}: {failure.error}" for failure in self.failures]
        super().__init__("\n".join(lines + ([hint] if hint else [])))


def call_catching(call: Job) -> Any:
    """``call["function"](call["job"])``, or a :class:`JobFailure` if that raises.

    Why: ``Grid.map`` re-raises a job's exception as soon as it arrives (``future.result()``, ``ray.get``),
    and leaving the grid then cancels every job not started yet; returning the error lets the others run.
    """
    try:
        return call["function"](call["job"])
    except Exception as error:  # whatever one job raises is that job's result
        return JobFailure(f"{type(error).__name__}: {error}", traceback.format_exc())


@contextmanager
def replacing(path: Path, suffix: str = ".partial") -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; if the block succeeds, it replaces ``path``.

    ``os.replace`` is atomic on one filesystem, so ``path`` is either the old file or the whole new one,
    never a half-written one (an interrupted write leaves at most a stray ``*.partial`` file). The process
    id in the name keeps two processes writing the same file from sharing a temporary.

    :param suffix: the temporary's ending; writers that append their own extension need it kept, e.g.
        ``".partial.npz"`` for ``numpy.savez``
    """
    path = Path(path)
    temporary = path.with_name(f"{path.name}.{os.getpid()}{suffix}")
    try:
        yield temporary
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def write_text_atomically(path: Path, text: str) -> Path:
    """``path.write_text(text)`` through :func:`replacing`."""
    with replacing(path) as temporary:
        temporary.write_text(text)
    return Path(path)


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def as_json(value: Any) -> Any:
    """``value`` as it reads back from JSON (tuples become lists, keys strings), to compare with a record.
    Raises ``TypeError`` for what JSON cannot hold: a config that cannot be stored cannot be matched."""
    return json.loads(json.dumps(value, sort_keys=True))


class ResultStore:
    """Finished jobs on disk: each is saved as soon as it finishes, and a rerun skips it.

    One JSON record per job, ``folder/<key(job)>.json``: the job's config, its result (JSON) and the sha256
    of each file the job's result was written to. The record is written last and atomically, so it marks a
    finished job. A job counts as finished only if its record reads back, its config equals ``config(job)``
    exactly and its files are there unchanged; else it runs again and its files and record are overwritten —
    a grid whose parameters changed never silently reuses a result of other parameters.

    Subclasses whose results are not plain JSON override :meth:`write` (write the result's files; return
    the JSON part) and :meth:`read` (rebuild the result), and :meth:`describe` to name a job in reports.

    :param folder: where the records go (created)
    :param key: a job's name, unique in the grid and usable as a file name
    :param config: what must not change for a finished job to be reused (JSON data); default: the job

        store = ResultStore(out / "records", key=lambda job: f"trial-{job['trial']}")
        with Grid("local", workers=2) as grid:
            results = store.map(grid, train, jobs, "trials")  # a JobFailure where a job raised
    """

    def __init__(self, folder: Path, key: Callable[[Job], str], config: Callable[[Job], Any] | None = None) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.key = key
        self.config = config if config is not None else (lambda job: job)
        self.skipped = 0  #: how many jobs the last :meth:`map` found finished

    # hooks for results that are not plain JSON
    def write(self, job: Job, result: Any) -> tuple[Any, list[Path]]:
        """Write the result's files (through :func:`replacing`); return its JSON part and the files."""
        return result, []

    def read(self, job: Job, stored: Any) -> Any:
        """The result from the JSON part :meth:`write` returned (and the files it wrote)."""
        return stored

    def describe(self, job: Job) -> str:
        """How reports name the job."""
        return self.key(job)

    # the records
    def path(self, job: Job) -> Path:
        return self.folder / f"{self.key(job)}.json"

    def finished(self, job: Job) -> dict[str, Any] | None:
        """The job's record if it finished with the same config and its files are intact, else None."""
        try:
            record = json.loads(self.path(job).read_text())
            if record["config"] != as_json(self.config(job)):
                return None
            intact = all(sha256(self.folder / name) == digest for name, digest in record["files"].items())
        except (OSError, ValueError, KeyError, TypeError, AttributeError):  # no record, or not one of ours
            return None
        return record if intact else None

    def save(self, job: Job, result: Any) -> None:
        """Write the result (its files first, then the record that marks it finished)."""
        stored, files = self.write(job, result)
        record = {
            "config": as_json(self.config(job)),
            "result": stored,
            "files": {os.path.relpath(file, self.folder): sha256(file) for file in files},
        }
        write_text_atomically(self.path(job), json.dumps(record, indent=1, sort_keys=True) + "\n")

    def map(self, grid: Grid, function: Callable[[Job], Any], jobs: Sequence[Job], description: str = "jobs") -> list:
        """``grid.map(function, jobs)``, in job order, but a finished job is read instead of run, and each job
        is saved as it finishes. A job that raised has a :class:`JobFailure` in its place (its traceback is
        printed on stderr at once); the other jobs run on.
        """
        results: list[Any] = [None] * len(jobs)
        todo = []  # indices of the jobs to run
        for index, job in enumerate(jobs):
            record = self.finished(job)
            if record is None:
                todo.append(index)
            else:
                results[index] = self.read(job, record["result"])
        self.skipped = len(jobs) - len(todo)

        def arrived(position: int, result: Any) -> None:
            index = todo[position]
            if isinstance(result, JobFailure):
                result = dataclasses.replace(result, job=self.describe(jobs[index]))
                print(f"{description}: {result.job} failed\n{result.traceback}", file=sys.stderr, flush=True)
            else:
                self.save(jobs[index], result)
            results[index] = result

        if self.skipped:
            description = f"{description} ({self.skipped} of {len(jobs)} done before)"
        calls = [{"function": function, "job": jobs[index]} for index in todo]
        grid.map(call_catching, calls, description, on_result=arrived)
        return results
