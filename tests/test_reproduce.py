"""The Figure 2 grid: both backends give the same per-run CSVs; the files are written."""

from __future__ import annotations

import os

import pytest

from sb3_pwcq.reproduce import fault_learning_episode, main
from sb3_pwcq.scaleout import Grid, run_grid

TINY = [
    "--algos",
    "q",
    "pwcqlb",
    "--seeds",
    "0",
    "1",
    "--envs",
    "OmniRobotGoToBall-v0",
    "--demo-episodes",
    "2",
    "--episodes",
    "4",
    "--exploit-every",
    "2",
    "--reference-episodes",
    "2",
    "--workers",
    "2",
    "--no-progress",
]


def square(job: dict) -> int:
    return job["x"] ** 2


def test_run_grid_keeps_job_order_on_every_backend() -> None:
    jobs = [{"x": x} for x in range(7)]
    assert run_grid(square, jobs, backend="serial", show_progress=False) == [x * x for x in range(7)]
    assert run_grid(square, jobs, backend="local", workers=2, show_progress=False) == [x * x for x in range(7)]
    with pytest.raises(ValueError, match="backend"):
        run_grid(square, jobs, backend="slurm")


def worker_pid(job: dict) -> int:
    return os.getpid()


def test_a_grid_keeps_its_workers_for_every_stage() -> None:
    with Grid("local", workers=1, show_progress=False) as grid:
        first = grid.map(worker_pid, [{}], "first")
        second = grid.map(worker_pid, [{}, {}], "second")
    assert len(set(first + second)) == 1 and first[0] != os.getpid()


def test_a_grid_must_be_entered_and_a_failed_start_leaves_no_live_display() -> None:
    with pytest.raises(RuntimeError, match="context manager"):
        Grid("serial", show_progress=False).map(square, [{"x": 1}])
    grid = Grid("local", workers=0)
    with pytest.raises(ValueError), grid:
        pass
    assert not grid._progress.live.is_started


def test_local_and_ray_backends_give_identical_runs(tmp_path) -> None:
    pytest.importorskip("ray")
    main([*TINY, "--backend", "local", "--out", str(tmp_path / "local")])
    main([*TINY, "--backend", "ray", "--out", str(tmp_path / "ray")])
    local_runs = sorted((tmp_path / "local" / "runs").glob("*.csv"))
    assert [p.name for p in local_runs] == sorted(p.name for p in (tmp_path / "ray" / "runs").glob("*.csv"))
    assert len(local_runs) == 2 * 2 + 2 * 2  # 2 algorithms x 2 seeds, plus the 2 ablations x 2 seeds
    for path in local_runs:
        assert path.read_bytes() == (tmp_path / "ray" / "runs" / path.name).read_bytes(), path.name
    for name in ("figure2.png", "table.md", "aggregate.csv"):
        assert (tmp_path / "local" / name).stat().st_size > 0
    table = (tmp_path / "local" / "table.md").read_text()
    assert "PWC-Q_LB" in table and "Ablations" in table and "pwcqlb-no-demos" in table


def test_fault_episode_counts_resets_and_trials() -> None:
    assert fault_learning_episode(2, 5) == 2  # learning episode 1 runs in the env's 2nd episode
    # from the 101st env episode: 2 + (L − 1) + ⌊(L − 1) / 5⌋ ≥ 101 first holds at L = 84
    assert fault_learning_episode(100, 5) == 84
