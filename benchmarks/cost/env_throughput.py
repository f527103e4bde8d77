"""Throughput of OmniRobotGoToBall-v0 against the bare pybullet work it must do.

Measured side by side in one run, each as the median of several repeats:

1. ``env``: ``env.step()`` of the env as ``gym.make`` returns it (TimeLimit and checker
   wrappers included), and of the unwrapped env;
2. ``bare``: the same scene (same ``Physics`` build), the same substeps per control step, with
   the robot base velocity set every substep, and the two pose reads per control step that any
   observation needs; nothing else.

Also one 320x240 ``rgb_array`` frame with the tiny renderer, and one ``reset()`` (which rebuilds the scene).
``--results docs/results`` also writes the numbers to ``docs/results/data/env-throughput.json`` and the docs'
table ``docs/results/env-throughput.md``. Reproduce with::

    python benchmarks/cost/env_throughput.py [--repeats 15] [--results docs/results]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import publish  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs  # noqa: F401  (registers the ids)
from sb3_pwcq_envs.physics import Physics


def time_env(env: gym.Env, steps: int) -> float:
    """Control steps per second of ``env`` driving toward +x with a little rotation, with a new episode every
    200 steps as the time limit makes them (also for the unwrapped env, which has no time limit: a reset
    rebuilds the scene, ~2 ms, so an env never reset would look ~10 % faster than the bare loop)."""
    action = np.array([3, 0, 5], dtype=np.int64)
    env.reset(seed=0, options={"ball_position": (-300.0, 0.0)})  # behind: no termination
    start = time.perf_counter()
    since_reset = 0
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        since_reset += 1
        if terminated or truncated or since_reset == 200:
            env.reset(options={"ball_position": (-300.0, 0.0)})
            since_reset = 0
    return steps / (time.perf_counter() - start)


def time_bare(substeps: int, steps: int) -> float:
    """Control steps per second of the bare physics work of the same scene."""
    physics = Physics(round(substeps / 0.04))
    physics.build((-3.0, 0.0))
    client = physics.client
    step, set_velocity, get_pose = client.stepSimulation, client.resetBaseVelocity, client.getBasePositionAndOrientation
    robot, ball = physics.robot, physics.ball
    start = time.perf_counter()
    for i in range(steps):
        if i % 200 == 0:  # the env starts a new episode at least every 200 steps
            physics.build((-3.0, 0.0))
            robot, ball = physics.robot, physics.ball
        for _ in range(substeps):
            set_velocity(robot, (0.5, 0.0, 0.0), (0.0, 0.0, 0.3))
            step()
        get_pose(robot)
        get_pose(ball)
    rate = steps / (time.perf_counter() - start)
    physics.close()
    return rate


def time_frame(repeats: int) -> float:
    """Median seconds of one 320x240 rgb_array frame."""
    env = gym.make("OmniRobotGoToBall-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.render()  # first frame warms the renderer's caches
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        env.render()
        times.append(time.perf_counter() - start)
    env.close()
    return statistics.median(times)


def time_reset(repeats: int) -> float:
    """Median seconds of one ``reset()`` of the env as ``gym.make`` returns it."""
    env = gym.make("OmniRobotGoToBall-v0")
    env.reset(seed=0)
    times = []
    for i in range(repeats):
        start = time.perf_counter()
        env.reset(seed=i + 1)
        times.append(time.perf_counter() - start)
    env.close()
    return statistics.median(times)


def env_table(data: Path) -> str:
    """The env's throughput (``env-throughput.md``) from ``env-throughput.json``."""
    result = json.loads((data / "env-throughput.json").read_text())
    bare = statistics.median(result["rates"]["bare pybullet work"])
    lines = [
        f"{result['substeps']} substeps of {result['substep_ms']:.0f} ms per 40 ms control step; median of "
        f"{result['repeats']} interleaved repeats of {result['steps']:,} control steps, a new episode every 200; "
        f"{result['date']}, {result['processor']}, Python {result['python']}.",
        "",
        "| what | control steps/s | ratio to bare |",
        "|---|---:|---:|",
    ]
    for name, values in result["rates"].items():
        median = statistics.median(values)
        lines.append(f"| {name} | {median:,.0f} | {median / bare:.2f} |")
    lines += [
        "",
        f"One 320 x 240 `rgb_array` frame (ER_TINY_RENDERER): {result['frame_seconds'] * 1000:.1f} ms (median of "
        f"{result['frames']}); one `reset()` (`resetSimulation` and rebuild): {result['reset_seconds'] * 1000:.1f} ms "
        f"(median of {result['resets']}).",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="control steps per repeat")
    parser.add_argument("--repeats", type=int, default=5, help="repeats; the median is reported")
    parser.add_argument("--frames", type=int, default=20, help="frames to time")
    parser.add_argument("--resets", type=int, default=100, help="resets to time")
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()

    wrapped = gym.make("OmniRobotGoToBall-v0")
    raw = gym.make("OmniRobotGoToBall-v0").unwrapped
    substeps = raw.n_substeps
    rates: dict[str, list[float]] = {"bare pybullet work": [], "env (`gym.make`, with its wrappers)": []}
    rates["env (unwrapped)"] = []
    for _ in range(args.repeats):  # interleaved, so machine load affects all alike
        rates["bare pybullet work"].append(time_bare(substeps, args.steps))
        rates["env (`gym.make`, with its wrappers)"].append(time_env(wrapped, args.steps))
        rates["env (unwrapped)"].append(time_env(raw, args.steps))
    result: dict[str, Any] = {
        "date": time.strftime("%Y-%m-%d"),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "substeps": substeps,
        "substep_ms": raw.substep_dt * 1000,
        "steps": args.steps,
        "repeats": args.repeats,
        "rates": rates,
        "frames": args.frames,
        "frame_seconds": time_frame(args.frames),
        "resets": args.resets,
        "reset_seconds": time_reset(args.resets),
    }
    wrapped.close()
    raw.close()
    generator = "benchmarks/cost/env_throughput.py:env_table"
    print(publish(result, "env-throughput.json", "env-throughput.md", generator, args.results))


if __name__ == "__main__":
    main()
