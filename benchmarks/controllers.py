"""Calibration table of the reference controllers on the paper's start.

Runs each hand-coded controller for N seeded trials (robot at the centre, ball at 250 cm at a
random bearing) on ``OmniRobotGoToBall-v0`` and prints a markdown table: mean steps, their
spread, success rate, and how often the ball was knocked away (its true distance went beyond
50 cm after having been within 50 cm). Each controller drives its own env instance, its trials
one after the other. Reproduce with::

    python benchmarks/controllers.py --trials 100

On ``--env OmniRobotGoToBallNonStationary-v0`` the trials are the env's consecutive episodes on one
robot: the battery drains with wheel travel and is never recharged, and the wheel fault comes after
the env's ``wheel_fault_after_episodes`` (100). A second table then splits each controller's trials
there: mean steps before and after the fault, and the battery at the end of each part::

    python benchmarks/controllers.py --env OmniRobotGoToBallNonStationary-v0 --trials 150
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import sb3_pwcq_envs
from sb3_pwcq_envs.constants import SUCCESS_DISTANCE_CM

CONTROLLERS = {
    "SuboptimalController": sb3_pwcq_envs.SuboptimalController,
    "ExpertController": sb3_pwcq_envs.ExpertController,
    "RushController (full speed)": sb3_pwcq_envs.RushController,
}


def run_trial(env: gym.Env, controller, seed: int) -> tuple[int, bool, bool, float]:
    """One trial: ``(steps, success, knocked_away, battery at its end)``."""
    obs, info = env.reset(seed=seed)
    was_near = knocked = False
    for steps in range(1, 10_000):
        action, _ = controller.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        near = info["distance_cm"] < SUCCESS_DISTANCE_CM
        knocked |= was_near and not near
        was_near |= near
        if terminated or truncated:
            return steps, terminated, knocked, info["battery"]
    raise RuntimeError("episode did not end")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=100, help="seeded trials per controller")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first trial")
    parser.add_argument("--env", default="OmniRobotGoToBall-v0", help="env id (each controller on its own instance)")
    args = parser.parse_args()

    results = {}
    start = time.perf_counter()
    for name, cls in CONTROLLERS.items():
        env = gym.make(args.env)
        controller = cls(env)
        results[name] = [run_trial(env, controller, args.seed + i) for i in range(args.trials)]
        fault_after = env.unwrapped.wheel_fault_after_episodes
        env.close()

    expert_steps = np.array([r[0] for r in results["ExpertController"]])
    print(
        f"{args.trials} trials per controller, seeds {args.seed}..{args.seed + args.trials - 1}, "
        f"ball at 250 cm, random bearing, {args.env} ({time.perf_counter() - start:.0f} s)\n"
    )
    print("| controller | mean steps | std | min | max | success | ball knocked beyond 50 cm | faster than expert |")
    print("|---|---|---|---|---|---|---|---|")
    for name, rows in results.items():
        steps = np.array([r[0] for r in rows])
        success = np.mean([r[1] for r in rows])
        knocked = np.mean([r[2] for r in rows])
        faster = np.mean(steps < expert_steps)
        print(
            f"| {name} | {steps.mean():.1f} | {steps.std():.1f} | {steps.min()} | {steps.max()} | "
            f"{success:.0%} | {knocked:.0%} | {faster:.0%} |"
        )
    ratio = np.mean([r[0] for r in results["SuboptimalController"]]) / expert_steps.mean()
    print(f"\nsub-optimal / expert mean steps: {ratio:.2f} (paper: 152 / 48 = 3.2)")
    if fault_after is not None and 0 < fault_after < args.trials:
        n, last = fault_after, args.trials
        print(f"\nbefore and after the wheel fault (episodes 1–{n} and {n + 1}–{last}, one robot, never recharged):\n")
        print(
            f"| controller | mean steps 1–{n} | battery after {n} | mean steps {n + 1}–{last} "
            f"| success {n + 1}–{last} | battery after {last} |"
        )
        print("|---|---:|---:|---:|---:|---:|")
        for name, rows in results.items():
            before, after = rows[:n], rows[n:]
            print(
                f"| {name} | {np.mean([r[0] for r in before]):.1f} | {before[-1][3]:.3f} "
                f"| {np.mean([r[0] for r in after]):.1f} | {np.mean([r[1] for r in after]):.0%} | {after[-1][3]:.3f} |"
            )


if __name__ == "__main__":
    main()
