"""What a robot's computer must keep up with: each learner's compute per env step, as the control period sees
it. Every learner of ``sb3-pwcq train`` learns on the simulated robot inside ``ControlPeriod(env, 0.040)``, on
one core (the process pinned to it, one torch thread), and the overruns — steps whose deadline was missed
because the learner's work between two steps, or the step itself, took longer than the period — are counted.

Each learner is built as ``sb3-pwcq train`` builds it (:func:`sb3_pwcq.experiment.build_learner`'s pieces: its
tuned hyperparameters on the id they were tuned on, SB3's defaults elsewhere, the recording in the ``*_demos``
learners' second buffer), then learns ``--warmup`` steps (unpaced: learning starts, the buffers fill a little)
and ``--steps`` steps under the period, whose overruns are reported per 1,000 steps. ``learning_starts`` is set
to 0 so that every paced step pays the gradient steps it will pay for the rest of a run; nothing else
changes. PPO's work comes in bursts, one update per rollout: its overruns are those bursts.

    python benchmarks/cost/learner_overruns.py [--steps 2000] [--results docs/results]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import publish  # benchmarks/tables.py: the docs' generated tables

from sb3_pwcq import builder, fair_fight, learners
from sb3_pwcq.experiment import TwoPhaseConfig
from sb3_pwcq.scaleout import software_stack
from sb3_pwcq.wrappers import ControlPeriod

PERIOD_S = 0.040
LEARNERS = ("pwcqlb", "dqn", "pwc_dqn", "ppo", "sac", "td3", "sac_demos", "td3_demos")


def paced_learner(name: str, seed: int) -> tuple[Any, ControlPeriod]:
    """The learner as ``train`` builds it on the robot, its env inside ``ControlPeriod`` (outermost: the
    period sees the learner's work between two steps)."""
    if learners.LEARNERS[name].tabular:
        paced = ControlPeriod(gym.make(learners.KICKOFF), PERIOD_S)
        return learners.learner_class(name)(paced, seed=seed, demonstrations=fair_fight.recording(seed)), paced
    method = learners.LEARNERS[name]
    env_id = learners.CONTINUOUS if method.actions == "box" else learners.KICKOFF
    hyperparameters, _ = builder.deep_hyperparameters(TwoPhaseConfig(algo=name, env_id=env_id, seed=seed))
    if method.off_policy:
        hyperparameters["learning_starts"] = 0
    paced = ControlPeriod(builder.make_env(method, env_id), PERIOD_S)
    demos = builder.demonstrations_for(paced, fair_fight.recording(seed)) if method.demonstrations else None
    kwargs = builder.model_kwargs(method, hyperparameters, 100_000)
    return builder.build_model(method, paced, seed, kwargs, demos), paced


def measure(name: str, warmup: int, steps: int, seed: int) -> dict[str, Any]:
    model, paced = paced_learner(name, seed)
    model.learn(warmup)
    before, taken, start = paced.overruns, model.num_timesteps, time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)  # PPO collects whole rollouts: it may take a few more
    wall = time.perf_counter() - start
    overruns, paced_steps = paced.overruns - before, model.num_timesteps - taken
    model.get_env().close()
    return {"steps": paced_steps, "overruns": overruns, "per_1000": 1000 * overruns / paced_steps, "wall_s": wall}


def overruns_table(data: Path) -> str:
    """``learner-overruns.md`` from ``learner-overruns.json``."""
    import json

    result = json.loads((data / "learner-overruns.json").read_text())
    lines = [
        f"Each learner on `ControlPeriod(env, {result['period_s']})` of the simulated robot, one core, "
        f"{result['steps']:,} paced steps (PPO: to the end of its rollout) after {result['warmup']} unpaced ones, "
        "`learning_starts` 0; "
        f"{result['date']}, {result['processor']}, load average {result['load_average']:.2f} at the start; "
        f"{result['stack']}.",
        "",
        "| learner | overruns per 1,000 steps | overruns | wall time of the paced steps (s) |",
        "|---|---:|---:|---:|",
    ]
    for name, measured in result["learners"].items():
        lines.append(
            f"| {name} | {measured['per_1000']:.1f} | {measured['overruns']} / {measured['steps']:,} "
            f"| {measured['wall_s']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--learners", nargs="+", choices=LEARNERS, default=list(LEARNERS))
    parser.add_argument("--steps", type=int, default=2000, help="paced steps per learner")
    parser.add_argument("--warmup", type=int, default=200, help="unpaced steps first")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--core", type=int, default=0, help="the core the process is pinned to")
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    os.sched_setaffinity(0, {args.core})
    torch.set_num_threads(1)
    load = os.getloadavg()[0]
    measured = {}
    for name in args.learners:
        measured[name] = measure(name, args.warmup, args.steps, args.seed)
        print(f"{name}: {measured[name]}", flush=True)
    result = {
        "date": time.strftime("%Y-%m-%d"),
        "processor": platform.processor() or platform.machine(),
        "load_average": load,
        "period_s": PERIOD_S,
        "steps": args.steps,
        "warmup": args.warmup,
        "seed": args.seed,
        "stack": software_stack(),
        "learners": measured,
    }
    generator = "benchmarks/cost/learner_overruns.py:overruns_table"
    print(publish(result, "learner-overruns.json", "learner-overruns.md", generator, args.results))


if __name__ == "__main__":
    main()
