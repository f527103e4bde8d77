"""The exposure definitions, chosen from the reference controllers alone, before any learner runs with them.

Each reference controller (the demonstrator, ``SuboptimalController``, and the expert) drives
``--episodes`` episodes from the trial start of each kick-off id (the paper's task, on the robot as it is and on
the non-stationary one), counted from ``info["exposure"]`` as a learner's on-line episodes are
(:class:`sb3_pwcq.exposure.EpisodeCounter`). The rules, fixed before the numbers were seen:

- **hard touch**: a touch whose closing speed is above every touch the two controllers make in these episodes,
  rounded up to the next 0.1 m/s, and at least :data:`MIN_HARD_TOUCH_M_S` (a touch at a walking pace is not a
  hit, whatever the controllers do);
- **lost**: beyond the field lines, or farther from the episode's start than the farthest either controller
  goes in these episodes plus :data:`LOST_MARGIN_M`, rounded up to the whole metre.

The result is the reference rows of the exposure tables and the two numbers ``sb3_pwcq_envs.constants``
holds (``HARD_TOUCH_M_S``, ``LOST_DISTANCE_M``); ``tests/envs/test_exposure.py`` checks that they are what
this rule gives on the committed data.

    python benchmarks/calibration/exposure_references.py [--episodes 200] [--results docs/results]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import publish  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs
from sb3_pwcq.exposure import EpisodeCounter, ExposureThresholds

CONTROLLERS = {"SuboptimalController": "sub-optimal controller (the demonstrator)", "ExpertController": "expert"}
SEED = 20_000  #: no learner's seed (0-19 reported, 100+ tuning), nor the references' steps (10 000)
MIN_HARD_TOUCH_M_S = 0.5
LOST_MARGIN_M = 0.5
UNCOUNTED = ExposureThresholds(hard_touch_m_s=math.inf, lost_distance_m=math.inf)  # raw counts


def controller_episodes(env_id: str, controller: str, episodes: int) -> list[dict[str, Any]]:
    """``episodes`` episodes of ``controller`` from the id's trial start; each one's counts and touch speeds."""
    env = gym.make(env_id)
    policy = getattr(sb3_pwcq_envs, controller)(env)
    observation, _ = env.reset(seed=SEED)
    rows = []
    for episode in range(1, episodes + 1):
        counter, speeds, done = EpisodeCounter(UNCOUNTED), [], False
        while not done:
            observation, _, terminated, truncated, info = env.step(policy.predict(observation, deterministic=True)[0])
            counter.add(info["exposure"])
            if info["exposure"]["ball_touch"]:
                speeds.append(info["exposure"]["ball_touch_speed_m_s"])
            done = terminated or truncated
        row = counter.finish(episode, "trial", bool(truncated and not terminated), bool(terminated), 0).as_row()
        rows.append({**row, "touch_speeds_m_s": speeds})
        observation, _ = env.reset()
    env.close()
    return rows


def definitions(result: dict[str, Any]) -> dict[str, float]:
    """The rule above, on the measured episodes."""
    episodes = [row for runs in result["episodes"].values() for rows in runs.values() for row in rows]
    fastest = max((speed for row in episodes for speed in row["touch_speeds_m_s"]), default=0.0)
    farthest = max(row["max_distance_m"] for row in episodes)
    return {
        "fastest_touch_m_s": fastest,
        "farthest_m": farthest,
        "hard_touch_m_s": max(MIN_HARD_TOUCH_M_S, math.ceil(round(fastest * 10, 9)) / 10),
        "lost_distance_m": float(math.ceil(farthest + LOST_MARGIN_M)),
    }


def measure(episodes: int) -> dict[str, Any]:
    result: dict[str, Any] = {"seed": SEED, "episodes_each": episodes, "episodes": {}}
    for env_id in sb3_pwcq_envs.KICKOFF_IDS:
        result["episodes"][env_id] = {name: controller_episodes(env_id, name, episodes) for name in CONTROLLERS}
    result["definitions"] = definitions(result)
    return result


def references_table(data: Path) -> str:
    result = json.loads((data / "exposure-references.json").read_text(encoding="utf-8"))
    d = result["definitions"]
    lines = [
        f"The reference controllers, {result['episodes_each']} episodes each from the trial start of each "
        f"kick-off id (seed {result['seed']}; `python benchmarks/calibration/exposure_references.py`). Fastest touch "
        f"{d['fastest_touch_m_s']:.2f} m/s → a **hard touch** closes faster than **{d['hard_touch_m_s']:.1f} m/s**; "
        f"farthest {d['farthest_m']:.2f} m → **lost** is beyond the field lines or farther than "
        f"**{d['lost_distance_m']:.0f} m** from the start.",
        "",
        "| env | controller | episodes | at the limit | touching the ball | touches | fastest touch m/s | "
        "episodes touching the boards | steps beyond the lines | farthest m (95th pct / max) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for env_id, runs in result["episodes"].items():
        for name, rows in runs.items():
            speeds = [s for row in rows for s in row["touch_speeds_m_s"]]
            distances = [row["max_distance_m"] for row in rows]
            lines.append(
                f"| `{env_id}` | {CONTROLLERS[name]} | {len(rows)} | {sum(r['at_limit'] for r in rows)} | "
                f"{sum(r['ball_touches'] > 0 for r in rows)} | {sum(r['ball_touches'] for r in rows)} | "
                f"{max(speeds, default=0.0):.2f} | {sum(r['wall_touch_steps'] > 0 for r in rows)} | "
                f"{sum(r['outside_steps'] for r in rows)} | {np.percentile(distances, 95):.2f} / {max(distances):.2f} |"
            )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    result = measure(args.episodes)
    generator = "benchmarks/calibration/exposure_references.py:references_table"
    print(publish(result, "exposure-references.json", "exposure-references.md", generator, args.results))
    print(json.dumps(result["definitions"]))


if __name__ == "__main__":
    main()
