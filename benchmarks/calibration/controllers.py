"""Calibration table of the reference controllers on the any-bearing start.

Runs each hand-coded controller for N seeded trials (robot at the centre, ball at 250 cm at a
random bearing) on ``OmniRobotGoToBall-v0`` and prints a markdown table: mean steps, their
spread, success rate, and how often the ball was knocked away (its true distance went beyond
50 cm after having been within 50 cm). Each controller drives its own env instance, its trials
one after the other. Reproduce with::

    python benchmarks/calibration/controllers.py --trials 100

On ``--env OmniRobotGoToBallNonStationary-v0`` the trials are the env's consecutive episodes on one
robot: the battery drains with wheel travel and is never recharged, and the wheel fault comes after
the env's ``wheel_fault_after_episodes`` (100). A second table then splits each controller's trials
there: mean steps before and after the fault, and the battery at the end of each part::

    python benchmarks/calibration/controllers.py --env OmniRobotGoToBallNonStationary-v0 --trials 150

With ``--results docs/results`` the per-trial results go to ``docs/results/data/controllers-<env>.csv``
(one row per controller and trial) and the table to ``docs/results/controllers-stationary.md`` (the
first table and the ratio, :func:`stationary_table`) or ``docs/results/controllers-nonstationary.md``
(the split at the fault, :func:`nonstationary_table`); ``python benchmarks/tables.py`` remakes them::

    python benchmarks/calibration/controllers.py --results docs/results
    python benchmarks/calibration/controllers.py --env OmniRobotGoToBallNonStationary-v0 --trials 150 \\
        --results docs/results
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import write_table  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs
from sb3_pwcq_envs.constants import SUCCESS_DISTANCE_CM

CONTROLLERS = {
    "SuboptimalController": sb3_pwcq_envs.SuboptimalController,
    "ExpertController": sb3_pwcq_envs.ExpertController,
    "RushController (full speed)": sb3_pwcq_envs.RushController,
}
STATIONARY, NON_STATIONARY = "OmniRobotGoToBall-v0", "OmniRobotGoToBallNonStationary-v0"
TABLES = {  # env id: (its table in the results folder, the function that makes it)
    STATIONARY: ("controllers-stationary.md", "stationary_table"),
    NON_STATIONARY: ("controllers-nonstationary.md", "nonstationary_table"),
}
COLUMNS = ["controller", "episode", "seed", "steps", "success", "knocked", "battery", "wheel_fault"]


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


def calibration_table(rows: list[dict]) -> str:
    """Per controller over all its trials: steps, success, knocked away, faster than the expert (same seed)."""
    expert = {r["seed"]: r["steps"] for r in rows if r["controller"] == "ExpertController"}
    lines = [
        "| controller | mean steps | std | min | max | success | ball knocked beyond 50 cm | faster than expert |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in dict.fromkeys(r["controller"] for r in rows):
        mine = [r for r in rows if r["controller"] == name]
        steps = np.array([r["steps"] for r in mine])
        success = np.mean([r["success"] for r in mine])
        knocked = np.mean([r["knocked"] for r in mine])
        faster = np.mean([r["steps"] < expert[r["seed"]] for r in mine])
        lines.append(
            f"| {name} | {steps.mean():.1f} | {steps.std():.1f} | {steps.min()} | {steps.max()} | "
            f"{success:.0%} | {knocked:.0%} | {faster:.0%} |"
        )
    return "\n".join(lines) + "\n"


def fault_table(rows: list[dict]) -> str:
    """Per controller: mean steps before and after the wheel fault, the battery at the end of each part."""
    n = sum(not r["wheel_fault"] for r in rows if r["controller"] == rows[0]["controller"])
    last = max(r["episode"] for r in rows)
    lines = [
        f"| controller | mean steps 1–{n} | battery after {n} | mean steps {n + 1}–{last} "
        f"| success {n + 1}–{last} | battery after {last} |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name in dict.fromkeys(r["controller"] for r in rows):
        before = [r for r in rows if r["controller"] == name and not r["wheel_fault"]]
        after = [r for r in rows if r["controller"] == name and r["wheel_fault"]]
        lines.append(
            f"| {name} | {np.mean([r['steps'] for r in before]):.1f} | {before[-1]['battery']:.3f} "
            f"| {np.mean([r['steps'] for r in after]):.1f} | {np.mean([r['success'] for r in after]):.0%} "
            f"| {after[-1]['battery']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def ratio_line(rows: list[dict]) -> str:
    def mean_steps(name: str) -> float:
        return float(np.mean([r["steps"] for r in rows if r["controller"] == name]))

    ratio = mean_steps("SuboptimalController") / mean_steps("ExpertController")
    return f"Sub-optimal / expert mean steps: {ratio:.2f} (paper: 152 / 48 = 3.2)."


def data_file(env_id: str) -> str:
    return f"controllers-{env_id}.csv"


def write_rows(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as file:
        writer = csv.DictWriter(file, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows({**r, **{key: int(r[key]) for key in ("success", "knocked", "wheel_fault")}} for r in rows)


def read_rows(path: Path) -> list[dict]:
    with path.open(newline="", encoding="utf-8") as file:
        return [
            {
                "controller": r["controller"],
                **{key: int(r[key]) for key in ("episode", "seed", "steps")},
                **{key: r[key] == "1" for key in ("success", "knocked", "wheel_fault")},
                "battery": float(r["battery"]),
            }
            for r in csv.DictReader(file)
        ]


def seeds_caption(rows: list[dict]) -> str:
    seeds = [r["seed"] for r in rows if r["controller"] == rows[0]["controller"]]
    return f"{len(seeds)} trials per controller, seeds {min(seeds)}..{max(seeds)}"


def stationary_table(data: Path) -> str:
    """The generated table of ``data/controllers-OmniRobotGoToBall-v0.csv``: caption, table, ratio."""
    rows = read_rows(data / data_file(STATIONARY))
    caption = f"{seeds_caption(rows)}, ball at 250 cm, random bearing, {STATIONARY}."
    return f"{caption}\n\n{calibration_table(rows)}\n{ratio_line(rows)}\n"


def nonstationary_table(data: Path) -> str:
    """The generated table of ``data/controllers-OmniRobotGoToBallNonStationary-v0.csv``: the fault split."""
    rows = read_rows(data / data_file(NON_STATIONARY))
    fault = min(r["episode"] for r in rows if r["wheel_fault"])
    caption = (
        f"{seeds_caption(rows)} as consecutive episodes of one robot, never recharged, on {NON_STATIONARY}; "
        f"the wheel fault from episode {fault}."
    )
    return f"{caption}\n\n{fault_table(rows)}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=100, help="seeded trials per controller")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first trial")
    parser.add_argument("--env", default=STATIONARY, help="env id (each controller on its own instance)")
    parser.add_argument(
        "--results", type=Path, metavar="DIR", help="write DIR/data/controllers-<env>.csv and the env's table in DIR"
    )
    args = parser.parse_args()
    if args.results and args.env not in TABLES:
        parser.error(f"--results: only for {' and '.join(TABLES)}, which have a table")

    rows = []
    start = time.perf_counter()
    for name, cls in CONTROLLERS.items():
        env = gym.make(args.env)
        controller = cls(env)
        fault_after = env.unwrapped.wheel_fault_after_episodes
        for i in range(args.trials):
            steps, success, knocked, battery = run_trial(env, controller, args.seed + i)
            wheel_fault = fault_after is not None and i >= fault_after  # this trial is the env's episode i + 1
            rows.append(
                {
                    "controller": name,
                    "episode": i + 1,
                    "seed": args.seed + i,
                    "steps": steps,
                    "success": success,
                    "knocked": knocked,
                    "battery": battery,
                    "wheel_fault": wheel_fault,
                }
            )
        env.close()

    print(
        f"{args.trials} trials per controller, seeds {args.seed}..{args.seed + args.trials - 1}, "
        f"ball at 250 cm, random bearing, {args.env} ({time.perf_counter() - start:.0f} s)\n"
    )
    print(calibration_table(rows))
    print(ratio_line(rows))
    if fault_after is not None and 0 < fault_after < args.trials:
        n, last = fault_after, args.trials
        print(f"\nbefore and after the wheel fault (episodes 1–{n} and {n + 1}–{last}, one robot, never recharged):\n")
        print(fault_table(rows))
    if args.results:
        write_rows(args.results / "data" / data_file(args.env), rows)
        name, function = TABLES[args.env]
        print(f"wrote {write_table(name, f'benchmarks/calibration/controllers.py:{function}', args.results)}")


if __name__ == "__main__":
    main()
