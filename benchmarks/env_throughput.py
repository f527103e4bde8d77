"""Throughput of OmniRobotGoToBall-v0 against the bare pybullet work it must do.

Measured side by side in one run, each as the median of several repeats:

1. ``env``: ``env.step()`` of the env as ``gym.make`` returns it (TimeLimit and checker
   wrappers included), and of the unwrapped env;
2. ``bare``: the same scene (same ``Physics`` build), the same substeps per control step, with
   the robot base velocity set every substep, and the two pose reads per control step that any
   observation needs; nothing else.

Also one 320x240 ``rgb_array`` frame with the tiny renderer, and one ``reset()`` (which rebuilds the scene).
Reproduce with::

    python benchmarks/env_throughput.py
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="control steps per repeat")
    parser.add_argument("--repeats", type=int, default=5, help="repeats; the median is reported")
    parser.add_argument("--frames", type=int, default=20, help="frames to time")
    parser.add_argument("--resets", type=int, default=100, help="resets to time")
    args = parser.parse_args()

    wrapped = gym.make("OmniRobotGoToBall-v0")
    raw = gym.make("OmniRobotGoToBall-v0").unwrapped
    substeps = raw.n_substeps
    rates: dict[str, list[float]] = {"bare": [], "env (gym.make)": [], "env (unwrapped)": []}
    for _ in range(args.repeats):  # interleaved, so machine load affects all alike
        rates["bare"].append(time_bare(substeps, args.steps))
        rates["env (gym.make)"].append(time_env(wrapped, args.steps))
        rates["env (unwrapped)"].append(time_env(raw, args.steps))
    wrapped.close()
    raw.close()
    bare = statistics.median(rates["bare"])

    print(
        f"{substeps} substeps of {raw.substep_dt * 1000:.0f} ms per 40 ms control step; "
        f"median of {args.repeats} repeats of {args.steps} steps\n"
    )
    print("| what | control steps/s | ratio to bare |")
    print("|---|---|---|")
    for name, values in rates.items():
        median = statistics.median(values)
        print(f"| {name} | {median:,.0f} | {median / bare:.2f} |")
    frame = time_frame(args.frames)
    print(f"\nrgb_array frame 320x240 (ER_TINY_RENDERER): {frame * 1000:.1f} ms (median of {args.frames})")
    reset = time_reset(args.resets)
    print(f"reset() (resetSimulation and rebuild): {reset * 1000:.1f} ms (median of {args.resets})")


if __name__ == "__main__":
    main()
