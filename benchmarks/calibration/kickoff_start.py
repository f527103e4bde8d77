"""The kick-off ids' free parameters, chosen by stated rules from the reference controllers alone.

The paper's learning trials start "from the center kickoff position ... [the ball] positioned at 250 cm",
after a resetting procedure of "low accuracy" which, with the noise, gives fixed policies "a standard
deviation of about ±10 steps"; its only measurements of that start are the sub-optimal controller's ≈152
steps and the best hand-coded policy's ≈48. It gives neither the ball's bearing nor the reset's error, and
it tells the wheel fault only in words. This script measures the controllers (never a learner) and applies
three rules, fixed before any learner ran on the kick-off ids:

1. **The reset's inaccuracy** is a Gaussian error of the robot's start pose: ``10·k`` cm per axis and
   ``10·k`` degrees of heading (one scale ``k``, the 1 cm : 1° shape of the issue's probe). At each bearing,
   ``k`` is the one on the grid whose sub-optimal controller's standard deviation is nearest the paper's
   10 steps.
2. **The bearing** is the one on the 15° grid from 0° to 180° (ball to the robot's left, the env's positive
   angles) whose expert controller, with that bearing's ``k``, takes nearest the paper's 48 steps. The
   sub-optimal controller cannot choose it: it takes 140–148 steps from every bearing.
3. **The wheel fault** of ``OmniRobotKickoffNonStationary-v0`` (the paper: the wheel "began to partially lose
   its grip ..., thus causing the robot to turn slightly right"): the lowest grip on the grid at which the
   demonstrator still reaches the ball in every trial after the fault, driving the non-stationary kick-off
   robot (battery draining, fault from episode 101) for 150 consecutive episodes; beside it, how far the
   robot turns and drifts in 1 s straight ahead at full speed, noise off.

    python benchmarks/calibration/kickoff_start.py calibrate --results docs/results   # rules 1 and 2 (~4 min, 2 cores)
    python benchmarks/calibration/kickoff_start.py fault --results docs/results       # rule 3 (~3 min)

Afterwards (a report, not a choice): how much the bearing matters, PWC-Q_LB with the preset on the kick-off
start at other bearings (the same reset error), beside the controllers' steps there from the calibration:

    python benchmarks/calibration/kickoff_start.py bearings --seeds 0 ... 19 --results docs/results   # ~9 min

Each writes its data to ``docs/results/data/`` and its table (``kickoff-calibration.md``, ``kickoff-fault.md``,
``kickoff-bearings.md``); ``tests/envs/test_robot_env.py`` checks that ``sb3_pwcq_envs.constants`` holds what the
rules choose from the committed data. The controllers' seeds start at 20,000: no learner's seed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from calibration.controllers import run_trial
from tables import write_table  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs
from sb3_pwcq import stats
from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations, run_two_phase
from sb3_pwcq.reproduce import run_scores
from sb3_pwcq.scaleout import process_pool
from sb3_pwcq_envs import KICKOFF_IDS
from sb3_pwcq_envs import constants as C

PAPER_SUBOPTIMAL, PAPER_EXPERT, PAPER_SPREAD = 152.0, 48.0, 10.0  # steps: the paper's section 4
BEARINGS = list(range(0, 181, 15))  # deg
SCALES = [0.5, 1.0, 1.5, 2.0, 2.5]  # k: the reset's error is 10k cm per axis and 10k deg
GRIPS = [0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95]
SENSITIVITY_BEARINGS = [0, 45, 90, 135, 180]  # deg: the learner's sensitivity table (the chosen one is in Figure 2)
SEED = 20_000
CONTROLLERS = {"sub_optimal": "SuboptimalController", "expert": "ExpertController"}
CALIBRATION, FAULT, BEARINGS_DATA = "kickoff-calibration.json", "kickoff-fault.json", "kickoff-bearings.json"


def start_kwargs(bearing: float, scale: float) -> dict[str, float]:
    """The env's keyword arguments of a kick-off start: the ball's bearing and the reset's error of scale k."""
    return {
        "ball_bearing_deg": float(bearing),
        "start_position_noise_cm": 10.0 * scale,
        "start_heading_noise_deg": 10.0 * scale,
    }


# ----------------------------------------------------------------------------- measurements (in workers)
def controller_steps(job: tuple[float, float, str, int]) -> list[int]:
    """One controller's steps over ``episodes`` consecutive trials of one kick-off start."""
    bearing, scale, controller, episodes = job
    env = gym.make("OmniRobotGoToBall-v0", **start_kwargs(bearing, scale))
    policy = getattr(sb3_pwcq_envs, CONTROLLERS[controller])(env)
    steps = [run_trial(env, policy, SEED if episode == 0 else None)[0] for episode in range(episodes)]
    env.close()
    return steps


def fault_outcome(job: tuple[float, int]) -> dict[str, float]:
    """At one grip: the drift of 1 s straight ahead at full speed (noise off), and the demonstrator's
    trials after the fault on the non-stationary kick-off robot (150 consecutive episodes)."""
    grip, episodes = job
    quiet = sb3_pwcq_envs.OmniRobotGoToBallEnv(actuator_noise=0.0, distance_noise_fraction=0.0, angle_noise_deg=0.0)
    quiet.inject_wheel_fault(grip=grip)
    quiet.reset(seed=0, options={"ball_position": (-600.0, 500.0)})  # out of the way
    for _ in range(round(1.0 / C.CONTROL_DT)):
        quiet.step(np.array([5, 0, 4]))  # 100 % speed, straight ahead, no rotation
    x, y, yaw = quiet.physics.robot_pose()
    quiet.close()
    env = gym.make("OmniRobotKickoffNonStationary-v0", fault_grip=grip)
    policy = sb3_pwcq_envs.SuboptimalController(env)
    trials = [run_trial(env, policy, SEED if episode == 0 else None) for episode in range(episodes)]
    env.close()
    after = trials[env.unwrapped.wheel_fault_after_episodes :]
    return {
        "grip": grip,
        "turn_deg": -math.degrees(yaw),
        "right_m": -y,
        "ahead_m": x,
        "after_fault_steps": [steps for steps, *_ in after],
        "after_fault_successes": sum(success for _, success, *_ in after),
    }


def learner_run(job: tuple[float, int, str]) -> dict[str, Any]:
    """PWC-Q_LB with the preset, the unchanged protocol, on the kick-off start with the ball at ``bearing``."""
    bearing, seed, demos = job
    config = TwoPhaseConfig(env_id=KICKOFF_IDS[0], seed=seed, env_kwargs={"ball_bearing_deg": float(bearing)})
    result = run_two_phase(config, Demonstrations.load(demos), {})
    return {"name": "pwcqlb", "env": f"{bearing:g}", "seed": seed, "trials": [t.as_row() for t in result.trials]}


def record(job: tuple[int, str]) -> str:
    """One seed's demonstrations (their start does not depend on the bearing: the ball anywhere within 400 cm)."""
    seed, path = job
    record_demonstrations(TwoPhaseConfig(env_id=KICKOFF_IDS[0], seed=seed)).save(path)
    return path


# ----------------------------------------------------------------------------- the rules (on the data)
def calibration_cells(data: dict) -> dict[tuple[float, float, str], list[int]]:
    return {(cell["bearing"], cell["scale"], cell["controller"]): cell["steps"] for cell in data["cells"]}


def chosen_scale(cells: dict, bearing: float) -> float:
    """Rule 1: at ``bearing``, the scale whose sub-optimal controller's std is nearest the paper's 10 steps."""
    scales = sorted({scale for b, scale, _ in cells if b == bearing})
    return min(scales, key=lambda k: abs(float(np.std(cells[(bearing, k, "sub_optimal")])) - PAPER_SPREAD))


def chosen_start(data: dict) -> tuple[float, float]:
    """Rules 1 and 2: ``(bearing, scale)``: the bearing whose expert, at that bearing's scale, is nearest 48
    steps (the smaller bearing on a tie)."""
    cells = calibration_cells(data)
    bearings = sorted({b for b, _, _ in cells})
    scale = {b: chosen_scale(cells, b) for b in bearings}
    best = min(bearings, key=lambda b: (abs(float(np.mean(cells[(b, scale[b], "expert")])) - PAPER_EXPERT), b))
    return best, scale[best]


def chosen_grip(data: dict) -> float:
    """Rule 3: the lowest grip at which the demonstrator reached the ball in every trial after the fault."""
    safe = [
        g["grip"]
        for g in data["grips"]
        if g["after_fault_steps"] and g["after_fault_successes"] == len(g["after_fault_steps"])
    ]
    if not safe:
        raise ValueError("no grip on the grid lets the demonstrator reach the ball in every trial")
    return min(safe)


# ----------------------------------------------------------------------------- tables
def calibration_table(data: Path) -> str:
    saved = json.loads((data / CALIBRATION).read_text(encoding="utf-8"))
    cells = calibration_cells(saved)
    bearing, scale = chosen_start(saved)
    lines = [
        f"{saved['episodes']} consecutive trials per controller and cell (seed {SEED}); mean ± std steps. "
        f"Rule 1's k per bearing (sub-optimal std nearest {PAPER_SPREAD:.0f}), rule 2's bearing (expert nearest "
        f"{PAPER_EXPERT:.0f}). Paper: sub-optimal ≈ {PAPER_SUBOPTIMAL:.0f}, best hand-coded ≈ {PAPER_EXPERT:.0f}, "
        f"spread ≈ ±{PAPER_SPREAD:.0f}.",
        "",
        "| bearing | k (reset error 10k cm, 10k°) | sub-optimal | expert | sub-optimal's std at k = "
        + " / ".join(f"{k:g}" for k in sorted({k for _, k, _ in cells}))
        + " |",
        "|---:|---:|---:|---:|---|",
    ]
    for b in sorted({b for b, _, _ in cells}):
        k = chosen_scale(cells, b)
        sub, expert = cells[(b, k, "sub_optimal")], cells[(b, k, "expert")]
        stds = " / ".join(
            f"{np.std(cells[(b, s, 'sub_optimal')]):.1f}" for s in sorted({s for x, s, _ in cells if x == b})
        )
        mark = " **(chosen)**" if b == bearing else ""
        lines.append(
            f"| {b:.0f}°{mark} | {k:g} | {np.mean(sub):.1f} ± {np.std(sub):.1f} | "
            f"{np.mean(expert):.1f} ± {np.std(expert):.1f} | {stds} |"
        )
    lines += ["", f"Chosen: ball at {bearing:.0f}°, reset error {10 * scale:g} cm per axis and {10 * scale:g}°."]
    return "\n".join(lines) + "\n"


def fault_table(data: Path) -> str:
    saved = json.loads((data / FAULT).read_text(encoding="utf-8"))
    grip = chosen_grip(saved)
    lines = [
        "Per grip of the front-right wheel: 1 s straight ahead at full speed, noise off (how far it turns and "
        "drifts right); the demonstrator (`SuboptimalController`) on `OmniRobotKickoffNonStationary-v0` with that "
        f"grip, 150 consecutive episodes from seed {SEED}, its trials after the fault. Rule 3: the lowest grip with "
        "every one of them a success.",
        "",
        "| grip | turns right in 1 s | drifts right | ahead | demonstrator after the fault: steps (std) | at 200 |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for g in saved["grips"]:
        steps = g["after_fault_steps"]
        failures = len(steps) - g["after_fault_successes"]
        mark = " **(chosen)**" if g["grip"] == grip else ""
        lines.append(
            f"| {g['grip']:g}{mark} | {g['turn_deg']:.1f}° | {g['right_m']:.2f} m | {g['ahead_m']:.2f} m | "
            f"{np.mean(steps):.1f} ({np.std(steps):.1f}) | {failures} / {len(steps)} |"
        )
    return "\n".join(lines) + "\n"


def bearings_table(data: Path) -> str:
    saved = json.loads((data / BEARINGS_DATA).read_text(encoding="utf-8"))
    cells = calibration_cells(json.loads((data / CALIBRATION).read_text(encoding="utf-8")))
    scale = saved["scale"]
    seeds = sorted({run["seed"] for run in saved["runs"]})
    lines = [
        f"PWC-Q_LB with the preset on the kick-off start with the ball at each bearing (reset error "
        f"{10 * scale:g} cm, {10 * scale:g}°), seeds {seeds[0]}–{seeds[-1]}, the unchanged protocol; the controllers "
        f"there from the calibration at the same k = {scale:g}. 95 % stratified bootstrap CIs over runs.",
        "",
        "| bearing | sub-optimal | expert | PWC-Q_LB last-10 IQM [CI] | gap closed [CI] | late trials at 200 |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for bearing in saved["bearings"]:
        references = {c: float(np.mean(cells[(float(bearing), scale, c)])) for c in CONTROLLERS}
        mine = [run for run in saved["runs"] if run["env"] == f"{bearing:g}"]
        summary = stats.summarize(run_scores(mine), references)
        lines.append(
            f"| {bearing:g}° | {references['sub_optimal']:.1f} | {references['expert']:.1f} | "
            f"{summary.iqm.format(1)} | {summary.gap.format(2)} | {summary.late_timeouts} / {summary.late_trials} |"
        )
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- main
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("stage", choices=["calibrate", "fault", "bearings"])
    parser.add_argument("--seeds", nargs="+", type=int, default=list(range(20)), help="bearings: learner seeds")
    parser.add_argument("--episodes", type=int, help="trials per controller and cell (default 60; fault: 150)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--results", type=Path, metavar="DIR", help="write DIR/data/<stage>.json and its table")
    args = parser.parse_args()
    results = args.results or Path("results")
    (results / "data").mkdir(parents=True, exist_ok=True)
    with process_pool(args.workers) as pool:
        if args.stage == "calibrate":
            episodes = args.episodes or 60
            jobs = [(b, k, c, episodes) for b in BEARINGS for k in SCALES for c in CONTROLLERS]
            steps = list(pool.map(controller_steps, jobs))
            cells = [
                {"bearing": b, "scale": k, "controller": c, "steps": s}
                for (b, k, c, _), s in zip(jobs, steps, strict=True)
            ]
            saved, name, table = {"episodes": episodes, "cells": cells}, CALIBRATION, "calibration_table"
        elif args.stage == "fault":
            if args.episodes is not None and args.episodes <= 100:
                parser.error("fault: --episodes must exceed the id's 100 episodes before the fault")
            grips = list(pool.map(fault_outcome, [(grip, args.episodes or 150) for grip in GRIPS]))
            saved, name, table = {"grips": grips}, FAULT, "fault_table"
        else:
            folder = Path(tempfile.mkdtemp(prefix="kickoff-demos-"))
            demos = dict(
                zip(args.seeds, pool.map(record, [(s, str(folder / f"s{s}.npz")) for s in args.seeds]), strict=True)
            )
            runs = list(pool.map(learner_run, [(b, s, demos[s]) for b in SENSITIVITY_BEARINGS for s in args.seeds]))
            scale = C.KICKOFF_START_ERROR_CM / 10.0
            saved, name, table = (
                {"bearings": SENSITIVITY_BEARINGS, "scale": scale, "runs": runs},
                BEARINGS_DATA,
                "bearings_table",
            )
    (results / "data" / name).write_text(json.dumps(saved) + "\n", encoding="utf-8")
    path = write_table(name.replace(".json", ".md"), f"benchmarks/calibration/kickoff_start.py:{table}", results)
    print(path.read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
