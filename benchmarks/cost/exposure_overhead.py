"""What ``info["exposure"]`` costs: the env's step rate with ``report_exposure=True`` against ``False``.

The bar (issue 34): with exposure on, the env keeps at least 0.95 of its step rate. Measured side by side in
one run, the two envs alternating, each the median of ``--repeats`` timings, on ``OmniRobotKickoff-v0`` under
three drivers:

- ``expert``: the expert controller, every episode from the kick-off start to the ball (its last steps are
  near the ball, where contacts are queried);
- ``random``: uniformly random actions, as an exploring learner's early episodes;
- ``boards``: full speed to the left, into the side boards and along them (the worst case: after the first
  100 steps every step is near the boards and queries contacts every substep).

    python benchmarks/cost/exposure_overhead.py [--repeats 9] [--steps 4000] [--results docs/results]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import publish  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs
from sb3_pwcq_envs import ExpertController

ENV_ID = "OmniRobotKickoff-v0"
BAR = 0.95


def drivers(env: gym.Env) -> dict[str, Callable[[np.ndarray], Any]]:
    expert = ExpertController(env)
    return {
        "expert": lambda obs: expert.predict(obs, deterministic=True)[0],
        "random": lambda obs: env.action_space.sample(),  # seeded by the caller
        "boards": lambda obs: np.array([5, 6, 4]),  # full speed, 90 deg (left), no rotation
    }


def steps_per_second(report_exposure: bool, driver: str, steps: int, seed: int) -> float:
    """Control steps per second of ``gym.make(ENV_ID)`` (its wrappers included) under ``driver``; a new episode
    at every end, as the time limit makes them."""
    env = gym.make(ENV_ID, report_exposure=report_exposure)
    env.action_space.seed(seed)
    act = drivers(env)[driver]
    obs, _ = env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(act(obs))
        if terminated or truncated:
            obs, _ = env.reset()
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def measure(repeats: int, steps: int) -> dict[str, Any]:
    rows = {}
    for driver in ("expert", "random", "boards"):
        on, off = [], []
        for repeat in range(repeats):  # alternating, so that a slow spell of the machine hits both
            off.append(steps_per_second(False, driver, steps, repeat))
            on.append(steps_per_second(True, driver, steps, repeat))
        rows[driver] = {
            "off_steps_per_s": statistics.median(off),
            "on_steps_per_s": statistics.median(on),
            "ratio": statistics.median(a / b for a, b in zip(on, off, strict=True)),
        }
    return {
        "env_id": ENV_ID,
        "repeats": repeats,
        "steps": steps,
        "bar": BAR,
        "machine": f"{platform.processor() or platform.machine()}, Python {platform.python_version()}",
        "drivers": rows,
    }


def exposure_overhead_table(data: Path) -> str:
    result = json.loads((data / "exposure-overhead.json").read_text(encoding="utf-8"))
    lines = [
        f"Step rate of `{result['env_id']}` with `report_exposure=True` against `False`, the median of "
        f"{result['repeats']} alternating timings of {result['steps']} steps ({result['machine']}; "
        "`python benchmarks/cost/exposure_overhead.py`). Bar: a ratio of at least "
        f"{result['bar']:.2f}.",
        "",
        "| driver | steps/s, exposure off | steps/s, exposure on | ratio (on / off) | bar |",
        "|---|---:|---:|---:|---|",
    ]
    for driver, row in result["drivers"].items():
        verdict = "met" if row["ratio"] >= result["bar"] else "missed"
        lines.append(
            f"| {driver} | {row['off_steps_per_s']:.0f} | {row['on_steps_per_s']:.0f} | {row['ratio']:.3f} | "
            f"{verdict} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    assert sb3_pwcq_envs  # registers the ids
    result = measure(args.repeats, args.steps)
    generator = "benchmarks/cost/exposure_overhead.py:exposure_overhead_table"
    print(publish(result, "exposure-overhead.json", "exposure-overhead.md", generator, args.results))


if __name__ == "__main__":
    main()
