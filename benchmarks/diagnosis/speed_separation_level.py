"""Why does the speed and separation layer lift PWC-Q_LB's level, and where do its last hard touches come from?

Measured on tuning seeds (100-119: never reported), on the paper's task, the preset's PWC-Q_LB, one run per seed
with and without ``speed_separation=True`` (the recording under the same condition). Each final table is then
run greedily from the same 50 starts (seeds 5000+) **acted** with and without the layer, so the level splits:

- (a) **acting or learning?** If the lift comes from what the layer does to the commands (no ball knocked
  away, no turn-away at speed), the table learned *without* the layer, acted *with* it, plays as well as the
  table learned with it: "learned without, acted with" ≈ "learned with, acted with". If it comes from what
  the layer does to learning (cleaner SMDP returns), the two differ, with P(learned with better | acted with)
  above 0.5 and its CI excluding it.
- (b) **the rush-like policy**: does the table learned under the layer command more full speed (the speed
  index at its top) in its greedy episodes than the one learned without? The rush under the layer beats the
  expert (``benchmarks/calibration/speed_separation.py``); a table that found that policy would drive faster.
- (c) **the residual hard touches**: every hard touch under the layer in 200 explorative episodes per table (10 %
  uniformly random actions, acted with the layer) gets the first class that fits: *held* (in one of the 10 steps
  before it the layer held the robot to facing the ball, :func:`sb3_pwcq_envs.safety.limit_command`'s goal: a
  command let through faster than braking allows, because it could face the ball in time), *after an earlier
  touch* (the ball was touched before in the episode, so it may be rolling: the rule takes it as standing), or
  *other*. If the touches come from the facing commitment, nearly all are held.

    python benchmarks/diagnosis/speed_separation_level.py [--seeds 100 ... 119] [--workers 2] [--results docs/results]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from rliable import metrics

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import markdown_table, publish  # benchmarks/tables.py: the docs' generated tables

from sb3_pwcq import stats
from sb3_pwcq.experiment import TwoPhaseConfig, run_two_phase
from sb3_pwcq.scaleout import process_pool
from sb3_pwcq_envs.constants import HARD_TOUCH_M_S
from sb3_pwcq_envs.safety import limit_command

ENV = "OmniRobotKickoff-v0"
SEEDS = range(100, 120)  #: tuning seeds, never among the reported 0-19
EPISODES, EVAL_SEED = 50, 5000  #: each table's greedy episodes, from these starts, acted with and without
EXPLORE, EXPLORE_EPISODES = 0.1, 200  #: the explorative episodes' share of uniformly random actions, and their number
BEFORE = 10  #: steps before a hard touch in which a held command counts
SIDES = ("without", "with")
REPS = 2000


def held(env: Any, action: np.ndarray, state: dict[str, Any]) -> bool:
    """Whether the layer lets ``action`` through faster than braking allows, because the robot can face the ball
    in time (the command it sends differs from the one it would send without the task's goal)."""
    robot = env.unwrapped.robot
    command = robot.wheel_twist(*robot.wheel_command(action))
    if state.get("goal") is None:
        return False
    return limit_command(command, state) != limit_command(command, {**state, "goal": None})


CLASSES = ("held", "after an earlier touch", "other")  #: a hard touch's class, the first that fits


def touch_record(state: dict[str, Any], action: np.ndarray, speed: float, held_recently: bool, touched: bool):
    """One hard touch: its class and what the layer saw in the step before it."""
    goal = state.get("goal") or {"direction": (1.0, 0.0), "distance_m": math.nan}
    vx, vy, _ = state["velocity"]
    kind = CLASSES[0] if held_recently else CLASSES[1] if touched else CLASSES[2]
    bearing = math.degrees(math.atan2(goal["direction"][1], goal["direction"][0]))
    return {
        "class": kind, "speed_m_s": round(speed, 3), "bearing_deg": round(bearing, 1),
        "distance_m": round(goal["distance_m"], 3), "robot_speed_m_s": round(math.hypot(vx, vy), 3),
        "commanded_speed_index": int(action[0]),
    }  # fmt: skip


def act(model: Any, layer: bool, episodes: int, seed: int, explore: float = 0.0) -> dict[str, Any]:
    """``episodes`` episodes of ``model`` (greedy; ``explore`` of its actions uniformly random), with or without
    the layer: steps, hard touches, full-speed share, commands limited, and each hard touch (:func:`touch_record`)."""
    env = gym.make(ENV, speed_separation=layer)
    rng = np.random.default_rng(seed)
    top_speed = int(env.action_space.nvec[0]) - 1
    steps, full, limited, touches = [], 0, 0, []
    for episode in range(episodes):
        observation, info = env.reset(seed=seed + episode)
        recent: list[bool] = []
        done, length, touched = False, 0, False
        while not done:
            action = np.asarray(model.predict(observation, deterministic=True)[0])
            if explore and rng.random() < explore:
                action = np.array([rng.integers(n) for n in env.action_space.nvec])
            state = info["separation"]
            recent = [*recent[-(BEFORE - 1) :], layer and held(env, action, state)]
            observation, _, terminated, truncated, info = env.step(action)
            exposure, length = info["exposure"], length + 1
            full += int(action[0]) == top_speed
            limited += exposure["command_limited"] > 0
            if exposure["ball_touch"] and exposure["ball_touch_speed_m_s"] > HARD_TOUCH_M_S:
                touches.append(touch_record(state, action, exposure["ball_touch_speed_m_s"], any(recent), touched))
            touched |= bool(exposure["ball_touch"])
            done = terminated or truncated
        steps.append(length)
    env.close()
    total = sum(steps)
    return {
        "mean_steps": float(np.mean(steps)),
        "hard_per_100": 100.0 * len(touches) / episodes,
        "full_speed_share": full / total,
        "limited_share": limited / total,
        "touches": touches,
    }


def one_seed(seed: int) -> dict[str, Any]:
    """Both runs of one seed, and what their tables do acted each way."""
    report: dict[str, Any] = {"seed": seed}
    for side in SIDES:
        config = TwoPhaseConfig(algo="pwcqlb", env_id=ENV, seed=seed, env_kwargs={"speed_separation": side == "with"})
        result = run_two_phase(config, references={})
        learning = [e for e in result.exposure if e.kind == "learning"]
        report[f"learned {side}"] = {
            "last10": stats.last10_mean([t.steps for t in result.trials]),
            "learning_hard_per_100": 100.0 * sum(e.hard_touches for e in learning) / len(learning),
            "acted without": act(result.model, False, EPISODES, EVAL_SEED),
            "acted with": act(result.model, True, EPISODES, EVAL_SEED),
            "explorative, acted with": act(result.model, True, EXPLORE_EPISODES, EVAL_SEED, EXPLORE),
        }
    return report


def measure(seeds: list[int], workers: int) -> dict[str, Any]:
    with process_pool(workers) as pool:
        reports = list(pool.map(one_seed, seeds))
    return {"env": ENV, "seeds": seeds, "episodes": EPISODES, "explore": EXPLORE, "before": BEFORE,
            "explore_episodes": EXPLORE_EPISODES,
            "runs": reports, "summary": summarize(reports)}


def summarize(reports: list[dict[str, Any]]) -> dict[str, Any]:
    """Intervals over seeds: the level each way, the full-speed share, and P(learned with better | acted)."""

    def values(learned: str, path: tuple[str, ...]) -> np.ndarray:
        out = []
        for report in reports:
            node: Any = report[f"learned {learned}"]
            for key in path:
                node = node[key]
            out.append(node)
        return np.array(out, dtype=float)

    summary: dict[str, Any] = {}
    for learned in SIDES:
        row: dict[str, Any] = {"last10": asdict(stats.interval(values(learned, ("last10",)), metrics.aggregate_iqm))}
        row["learning_hard_per_100"] = asdict(
            stats.interval(values(learned, ("learning_hard_per_100",)), metrics.aggregate_mean)
        )
        for acted in ("acted without", "acted with"):
            for name, aggregate in (("mean_steps", metrics.aggregate_iqm), ("hard_per_100", metrics.aggregate_mean),
                                    ("full_speed_share", metrics.aggregate_mean)):
                row[f"{acted} {name}"] = asdict(stats.interval(values(learned, (acted, name)), aggregate))
        touches = [t for report in reports for t in report[f"learned {learned}"]["explorative, acted with"]["touches"]]
        row["explorative touches"] = {kind: sum(t["class"] == kind for t in touches) for kind in CLASSES}
        row["explorative hard_per_100"] = asdict(
            stats.interval(values(learned, ("explorative, acted with", "hard_per_100")), metrics.aggregate_mean)
        )
        summary[f"learned {learned}"] = row
    for acted in ("acted without", "acted with"):
        on, off = values("with", (acted, "mean_steps")), values("without", (acted, "mean_steps"))
        summary[f"P(learned with better | {acted})"] = asdict(stats.probability_of_improvement(-on, -off, REPS))
    on, off = values("without", ("acted with", "mean_steps")), values("without", ("acted without", "mean_steps"))
    summary["P(acted with better | learned without)"] = asdict(stats.probability_of_improvement(-on, -off, REPS))
    return summary


def text(interval: dict[str, float], digits: int = 1, scale: float = 1.0) -> str:
    value, low, high = (scale * interval[k] for k in ("value", "low", "high"))
    return f"{value:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def learned_cells(learned: str, row: dict[str, Any]) -> list[str]:
    touches = row["explorative touches"]
    return [
        f"{learned} the layer", text(row["last10"]), text(row["learning_hard_per_100"]),
        text(row["acted without mean_steps"]), text(row["acted with mean_steps"]),
        f"{text(row['acted without full_speed_share'], 0, 100)} %",
        f"{text(row['acted with full_speed_share'], 0, 100)} %",
        text(row["acted without hard_per_100"]), text(row["acted with hard_per_100"]),
        text(row["explorative hard_per_100"]), " / ".join(str(touches[kind]) for kind in CLASSES),
    ]  # fmt: skip


QUESTIONS = {
    "learned with the layer vs without, both acted without": "P(learned with better | acted without)",
    "learned with the layer vs without, both acted with": "P(learned with better | acted with)",
    "the table learned without, acted with vs without": "P(acted with better | learned without)",
}


def level_table(data: Path) -> str:
    result = json.loads((data / "speed-separation-level.json").read_text())
    summary, seeds = result["summary"], result["seeds"]
    header = ["table learned", "protocol last-10 steps", "hard touches per 100 learning episodes",
              "greedy steps, acted without", "acted with", "full-speed share, acted without", "acted with",
              "hard touches per 100, acted without", "acted with",
              f"{result['explore_episodes']} explorative ({100 * result['explore']:.0f} % random), acted with: hard "
              "per 100",
              f"of which: held in the {result['before']} steps before / after an earlier touch / other"]  # fmt: skip
    lines = [
        f"`{result['env']}`, PWC-Q_LB (the preset), tuning seeds {seeds[0]}-{seeds[-1]}, one run per seed and "
        f"condition; each final table run greedily from the same {result['episodes']} starts, acted with and "
        "without the layer. IQM of steps over seeds (mean for shares and touches), 95 % bootstrap CIs.",
        "",
        *markdown_table(header, (learned_cells(side, summary[f"learned {side}"]) for side in SIDES)),
        "",
        *markdown_table(["question", "P(first better)"], ([q, text(summary[k], 2)] for q, k in QUESTIONS.items())),
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    if any(0 <= seed < 20 for seed in args.seeds):
        parser.error("seeds 0-19 are the reported ones: diagnose on tuning seeds (100+)")
    result = measure(args.seeds, args.workers)
    generator = "benchmarks/diagnosis/speed_separation_level.py:level_table"
    print(publish(result, "speed-separation-level.json", "speed-separation-level.md", generator, args.results))


if __name__ == "__main__":
    main()
