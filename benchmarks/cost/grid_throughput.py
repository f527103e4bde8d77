"""The Figure 2 grid's env steps/s per worker against the env's own steps/s, measured by the same workers.

The grid runs through ``sb3_pwcq.reproduce``'s own stages (``prepare``: the reference controllers and the
recordings; ``build_jobs``; ``run_all``: every run, longest first) on one local process pool. The env's own
speed — ``gym.make(env)`` stepped with one constant action, a new episode every 200 steps, as
``benchmarks/cost/env_throughput.py`` measures it — is measured in the same pool, by every worker, in three
rounds: before the grid, between its two stages and after it. On this shared machine the bare env's speed
swings by a quarter within minutes, so only a speed measured by the same workers in the same invocation
means anything.

    ratio = (env steps of the runs / grid wall seconds / workers) / (the calibration jobs' mean steps/s)

The env steps and the wall are counted as ``sb3-pwcq reproduce`` counts them in its summary: every run's
demonstrations, learning and exploitation steps, and the wall of the grid's two stages (the workers are up
by then: the first calibration round started them, so their start-up, a few seconds of importing torch and
SB3 once per grid, is not in it). Bar (issue #20): ≥ 0.85. The per-run CSVs are the grid's own (``--out``); the
bit-identity test (``tests/test_bit_identity.py``) pins them.

    python benchmarks/cost/grid_throughput.py [--workers 2] [--seeds 0 1] [--episodes 100] [--results docs/results]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import gymnasium as gym

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from cost.env_throughput import time_env
from cost.throughput import machine
from tables import publish  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
from sb3_pwcq import reproduce
from sb3_pwcq.scaleout import Grid

BAR = 0.85


def calibrate(job: dict[str, Any]) -> float:
    """One worker's measurement of the env's own control steps/s (a module-level function: it is sent to the
    pool's workers)."""
    env = gym.make(job["env"])
    rate = time_env(env, job["steps"])
    env.close()
    return rate


def calibration_round(grid: Grid, env_id: str, workers: int, steps: int, label: str) -> list[float]:
    """One measurement per worker (as many equal jobs as workers: each worker takes one)."""
    return grid.map(calibrate, [{"env": env_id, "steps": steps}] * workers, f"bare env, {label}")


def run_grid(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """The grid, with the calibration rounds around and between its stages; returns the raw numbers."""
    selection = ["--algos", *args.algos, "--envs", args.env, "--seeds", *map(str, args.seeds), "--no-ablations"]
    options = ["--episodes", str(args.episodes), "--workers", str(args.workers), "--out", str(out), "--no-progress"]
    grid_args = reproduce.build_parser().parse_args([*selection, *options])
    (out / "runs").mkdir(parents=True, exist_ok=True)
    (out / "demos").mkdir(exist_ok=True)
    demo_paths = {(args.env, seed): str(out / "demos" / f"{args.env}-s{seed}.npz") for seed in args.seeds}
    calibration: dict[str, list[float]] = {}
    stage_seconds: dict[str, float] = {}
    with Grid("local", workers=args.workers, show_progress=False) as grid:
        calibration["before"] = calibration_round(grid, args.env, args.workers, args.calibration_steps, "before")
        start = time.perf_counter()
        references = reproduce.prepare(grid, grid_args, demo_paths)
        stage_seconds["prepare"] = time.perf_counter() - start
        calibration["between"] = calibration_round(grid, args.env, args.workers, args.calibration_steps, "between")
        start_runs = time.perf_counter()
        jobs = reproduce.build_jobs(grid_args, demo_paths, references)
        runs, failures, _ = reproduce.run_all(grid, jobs, out)
        stage_seconds["runs"] = time.perf_counter() - start_runs
        calibration["after"] = calibration_round(grid, args.env, args.workers, args.calibration_steps, "after")
    if failures:
        raise RuntimeError(f"{len(failures)} runs failed: {[failure.job for failure in failures]}")
    return {
        **machine(),
        "env": args.env,
        "algos": args.algos,
        "seeds": args.seeds,
        "episodes": args.episodes,
        "workers": args.workers,
        "runs": len(runs),
        "env_steps": sum(run["total_env_steps"] for run in runs),
        "run_seconds": [run["wall_seconds"] for run in runs],
        "stage_seconds": stage_seconds,
        "calibration": calibration,
    }


def summary(result: dict[str, Any]) -> dict[str, float]:
    """Wall, env steps/s per worker, the workers' bare env steps/s and their ratio."""
    wall = sum(result["stage_seconds"].values())
    per_worker = result["env_steps"] / wall / result["workers"]
    bare = statistics.mean(rate for rates in result["calibration"].values() for rate in rates)
    return {"wall": wall, "per_worker": per_worker, "bare": bare, "ratio": per_worker / bare}


def grid_table(data: Path) -> str:
    """The grid's ratio (``grid-throughput.md``) from ``grid-throughput.json``."""
    result = json.loads((data / "grid-throughput.json").read_text())
    numbers = summary(result)
    verdict = "met" if numbers["ratio"] >= BAR else "missed"
    rounds = ", ".join(f"{label} {statistics.mean(rates):,.0f}" for label, rates in result["calibration"].items())
    seeds = ", ".join(map(str, result["seeds"]))
    lines = [
        f"{result['env']}: {', '.join(result['algos'])} × seeds {seeds}; {result['episodes']} learning episodes per "
        f"run, no ablations; {result['workers']} workers (local backend); {result['date']}, {result['processor']}, "
        f"Python {result['python']}. The bare env's steps/s measured by the same workers in the same invocation "
        f"(mean per round: {rounds}).",
        "",
        "| runs | env steps | wall (s) | env steps/s per worker | bare env steps/s (same workers) | ratio | bar |",
        "|---:|---:|---:|---:|---:|---:|---|",
        f"| {result['runs']} | {result['env_steps']:,} | {numbers['wall']:.0f} | {numbers['per_worker']:,.0f} "
        f"| {numbers['bare']:,.0f} | {numbers['ratio']:.2f} | ≥ {BAR}: {verdict} |",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=list(reproduce.ALGOS), choices=reproduce.ALGOS)
    parser.add_argument("--env", default=reproduce.ENVS[0])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    parser.add_argument("--episodes", type=int, default=100, help="learning episodes per run")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--calibration-steps", type=int, default=4000, help="env steps per calibration job")
    parser.add_argument("--out", type=Path, help="the grid's output folder (default: a temporary one)")
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        result = run_grid(args, args.out or Path(folder))
    generator = "benchmarks/cost/grid_throughput.py:grid_table"
    print(publish(result, "grid-throughput.json", "grid-throughput.md", generator, args.results))


if __name__ == "__main__":
    main()
