"""The kept control period: ``ControlPeriod(env, 0.040)`` on the simulated robot, on this machine's wall clock.

Two runs of ``OmniRobotKickoff-v0``, each 500 steps of seeded random actions, a new episode whenever one ends:

1. the env as it is (its step takes well under a millisecond): the mean period, the jitter (the standard
   deviation, and the largest deviation from 40 ms), the overruns;
2. every 10th step made slower on purpose (a wrapper inside ``ControlPeriod`` sleeps 60 ms in it): each of
   those steps misses the next deadline, so 500 steps must count 50 overruns.

The project's bar (issue 27): over 500 steps the mean period of run 1 within 2 % of 40 ms, and every overrun
of run 2 counted. Two 20 s runs, about 45 s in all. ``--results docs/results`` writes the data to
``docs/results/data/control-period.json`` and the docs' table ``docs/results/control-period.md``::

    python benchmarks/cost/control_period.py [--steps 500] [--results docs/results]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import publish  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs  # noqa: F401  (registers the ids)
from sb3_pwcq.wrappers import ControlPeriod

ENV_ID = "OmniRobotKickoff-v0"
PERIOD_S = 0.040
BAR = 0.02  # the mean period within 2 % of PERIOD_S
RUN_AS_IS, RUN_SLOW = "the env as it is", "every 10th step 60 ms slower"


class SlowEveryNth(gym.Wrapper):
    """Sleep ``seconds`` inside every ``every``-th step (counted across episodes): a step that overruns."""

    def __init__(self, env: gym.Env, every: int, seconds: float) -> None:
        super().__init__(env)
        self.every, self.seconds, self.count = every, seconds, 0

    def step(self, action: Any) -> Any:
        self.count += 1
        if self.count % self.every == 0:
            time.sleep(self.seconds)
        return self.env.step(action)


def run(env: ControlPeriod, steps: int, seed: int) -> dict[str, Any]:
    """``steps`` seeded random actions on the paced ``env``, a new episode when one ends; what it measured."""
    env.action_space.seed(seed)
    env.reset(seed=seed)
    episodes, durations = 1, []
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        durations.append(info["step_duration_s"])
        if terminated or truncated:
            env.reset()
            episodes += 1
    wall = time.perf_counter() - start
    quantiles = statistics.quantiles(durations, n=100)
    return {
        "steps": steps,
        "episodes": episodes,
        "wall_s": wall,
        "overruns": env.overruns,
        **env.durations.as_dict(),
        "median_s": statistics.median(durations),
        "p99_s": quantiles[98],
    }


def control_period_table(data: Path) -> str:
    """The kept period (``control-period.md``) from ``control-period.json``."""
    result = json.loads((data / "control-period.json").read_text())
    period = result["period_s"]
    lines = [
        f"`ControlPeriod({result['env_id']}, {period})`, {result['steps']} steps of seeded random actions per run "
        f"(a new episode whenever one ends; the resets are not periods), `spin_s` {result['spin_s'] * 1000:g} ms; "
        f"{result['date']}, {result['processor']}, Python {result['python']}, {result['cpus']} CPUs, the 1-minute "
        f"load average {result['load_average']:.2f} at the start (other work delays a wake-up).",
        "",
        f"| run | mean period (ms) | off {period * 1000:g} ms | jitter: std (ms) | median · p99 (ms) "
        "| largest deviation (ms) | overruns (expected) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, measured in result["runs"].items():
        ms = {key: measured[key] * 1000 for key in ("mean_s", "std_s", "median_s", "p99_s", "max_deviation_s")}
        lines.append(
            f"| {name} | {ms['mean_s']:.3f} | {(measured['mean_s'] / period - 1) * 100:+.2f} % | {ms['std_s']:.3f} "
            f"| {ms['median_s']:.3f} · {ms['p99_s']:.3f} | {ms['max_deviation_s']:.3f} "
            f"| {measured['overruns']} ({measured['expected_overruns']}) |"
        )
    as_is, slow = result["runs"][RUN_AS_IS], result["runs"][RUN_SLOW]
    kept = abs(as_is["mean_s"] / period - 1) <= BAR
    counted = slow["overruns"] == slow["expected_overruns"]
    lines += [
        "",
        f"The bar: the mean period of the env as it is within {BAR * 100:g} % of {period * 1000:g} ms — "
        f"{'met' if kept else 'missed'}; every deliberate overrun counted — {'met' if counted else 'missed'}. "
        "In the slowed run the step after each slow one starts late (the schedule restarts there rather than "
        "catching up), so its mean is above the period by design.",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="steps per run")
    parser.add_argument("--seed", type=int, default=0, help="seed of the env and of the random actions")
    parser.add_argument("--spin", type=float, default=0.001, help="ControlPeriod's spin_s, seconds")
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    load = os.getloadavg()[0]  # other work on the machine is what delays a wake-up: it is reported beside the numbers

    as_is = ControlPeriod(gym.make(ENV_ID), PERIOD_S, spin_s=args.spin)
    runs = {RUN_AS_IS: {**run(as_is, args.steps, args.seed), "expected_overruns": 0}}
    as_is.close()

    slow = ControlPeriod(SlowEveryNth(gym.make(ENV_ID), every=10, seconds=0.060), PERIOD_S, spin_s=args.spin)
    runs[RUN_SLOW] = {**run(slow, args.steps, args.seed), "expected_overruns": args.steps // 10}
    slow.close()

    result = {
        "date": time.strftime("%Y-%m-%d"),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "load_average": load,
        "env_id": ENV_ID,
        "period_s": PERIOD_S,
        "spin_s": args.spin,
        "steps": args.steps,
        "seed": args.seed,
        "runs": runs,
    }
    generator = "benchmarks/cost/control_period.py:control_period_table"
    print(publish(result, "control-period.json", "control-period.md", generator, args.results))


if __name__ == "__main__":
    main()
