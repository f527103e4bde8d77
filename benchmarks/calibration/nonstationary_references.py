"""The reference controllers on the learner's own drained, faulted robot, trial by trial.

On ``OmniRobotGoToBallNonStationary-v0`` the battery fades with wheel travel and a wheel loses grip after
100 episodes, so the fixed controllers measured on a fresh robot (full battery, no fault) are not the bar
for the learner's late trials. For each seed this script runs the two-phase protocol (the robot preset, or
``--set`` overrides), snapshots the robot (its summed wheel travel, hence its battery, and its wheel grips)
at the start of each of the last ``--last`` exploitation trials, and then lets every reference controller
drive one trial on a fresh env put in exactly that state, from the same start as the learner's trial.
So learner and controllers are compared on the same robot at the same point of the run.

The last line gives the gap closed per seed averaged over seeds, with its 95 % stratified bootstrap CI over
seeds (rliable, ``sb3_pwcq.stats``).

    python benchmarks/calibration/nonstationary_references.py [--algo pwcqlb] [--seeds 0 ... 19] [--set KEY=JSON ...] \\
        [--json docs/results/data/nonstationary-references.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from rliable import metrics

from sb3_pwcq import stats
from sb3_pwcq.experiment import TwoPhaseConfig, make_controller, record_demonstrations, run_two_phase
from sb3_pwcq.presets import load_preset
from sb3_pwcq.protocol import ExploitationTrials, run_episode
from sb3_pwcq.scaleout import process_pool

ENV = "OmniRobotGoToBallNonStationary-v0"
TIME_LIMIT = 200


class SnapshottingTrials(ExploitationTrials):
    """The protocol, remembering the robot's battery and grips as each trial starts."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.robots: list[dict[str, Any]] = []

    def _run_trial(self, observation: np.ndarray) -> None:
        robot = self.training_env.envs[0].unwrapped.robot
        self.robots.append({"work": robot.work, "battery": robot.battery, "grips": robot.grips})
        super()._run_trial(observation)


def controller_trial(name: str, robot_state: dict[str, Any], seed: int) -> int:
    """One trial of a reference controller on a fresh env whose robot is put in ``robot_state``."""
    env = gym.make(ENV, wheel_fault_after_episodes=None)  # the grips come from the snapshot instead
    env.reset(seed=seed)
    robot = env.unwrapped.robot
    robot.work, robot.battery = robot_state["work"], robot_state["battery"]
    for wheel, grip in enumerate(robot_state["grips"]):
        robot.set_grip(wheel, grip)
    steps, _, _ = run_episode(make_controller(name, env), env, seed=None)
    env.close()
    return steps


def one_seed(algo: str, seed: int, overrides: dict, last: int) -> dict[str, Any]:
    config = TwoPhaseConfig(algo=algo, env_id=ENV, seed=seed, hyperparameters=overrides)
    protocols: list[SnapshottingTrials] = []

    def protocol_class(*args: Any, **kwargs: Any) -> SnapshottingTrials:
        protocols.append(SnapshottingTrials(*args, **kwargs))
        return protocols[-1]

    result = run_two_phase(config, record_demonstrations(config), references={}, protocol_class=protocol_class)
    robots = protocols[0].robots[-last:]
    learned = [t.steps for t in result.trials[-last:]]
    controllers = {
        label: [controller_trial(name, state, 50_000 + seed * 100 + i) for i, state in enumerate(robots)]
        for label, name in load_preset(ENV).reference_controllers.items()
    }
    return {"seed": seed, "learned": learned, "battery": [r["battery"] for r in robots], **controllers}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="pwcqlb")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(20)), help="default: the reported 0-19")
    parser.add_argument("--last", type=int, default=10, help="the last exploitation trials compared")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=JSON")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", type=Path, help="also write every seed's trials to this file (the docs' data)")
    args = parser.parse_args()
    overrides = {k: json.loads(v) for k, _, v in (o.partition("=") for o in args.overrides)}

    with process_pool(args.workers) as pool:
        n = len(args.seeds)
        rows = list(pool.map(one_seed, [args.algo] * n, args.seeds, [overrides] * n, [args.last] * n))

    saved = {"algo": args.algo, "env": ENV, "last": args.last, "seeds": rows}
    if args.json:
        args.json.write_text(json.dumps(saved))
    print(seeds_table(saved))


def seeds_table(saved: dict[str, Any]) -> str:
    """Per seed and over all: the battery, the learner's and the controllers' last trials on that robot, and
    the gap closed; then the timeouts among them and the per-seed gap's mean with its CI."""
    rows, last = saved["seeds"], saved["last"]
    lines = [
        f"**{saved['algo']} on {saved['env']}**, the last {last} exploitation trials, seeds "
        f"{[row['seed'] for row in rows]}",
        "",
        "| seed | battery | learned | sub-optimal on that robot | expert on that robot | gap closed |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for row in [*rows, None]:
        pick = rows if row is None else [row]
        learned, sub, expert = (
            statistics.mean(s for r in pick for s in r[key]) for key in ("learned", "sub_optimal", "expert")
        )
        battery = statistics.mean(b for r in pick for b in r["battery"])
        label = "all" if row is None else str(row["seed"])
        gap = (sub - learned) / (sub - expert)
        lines.append(f"| {label} | {battery:.3f} | {learned:.1f} | {sub:.1f} | {expert:.1f} | {gap:.2f} |")
    timeouts = sum(s >= TIME_LIMIT for r in rows for s in r["learned"])
    gaps = seed_gaps_interval(saved)
    lines += [
        "",
        f"Learned trials at {TIME_LIMIT} steps among these: {timeouts} of {last * len(rows)}. "
        f"Gap closed per seed, mean over seeds [95 % CI]: {gaps.format(2)}.",
    ]
    return "\n".join(lines) + "\n"


def seed_gaps_interval(saved: dict[str, Any]) -> stats.Interval:
    return stats.interval(np.array([seed_gap(row) for row in saved["seeds"]]), metrics.aggregate_mean)


def own_robot_table(data: Path) -> str:
    """The docs' table (``benchmarks/tables.py``), from the committed ``--json`` of the command above."""
    return seeds_table(json.loads((data / "nonstationary-references.json").read_text()))


def seed_gap(row: dict[str, Any]) -> float:
    """One seed's gap closed: its last trials against the controllers on the same robots."""
    learned, sub, expert = (statistics.mean(row[key]) for key in ("learned", "sub_optimal", "expert"))
    return (sub - learned) / (sub - expert)


if __name__ == "__main__":
    main()
