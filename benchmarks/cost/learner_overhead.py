"""The learner's own cost per robot step, without the physics: each algorithm's learn() on a replayed robot.

On the robot, pybullet takes ~90 % of a step and its time swings from one minute to the next, so what the
library adds on top of it is a small difference of two noisy numbers (``throughput.py --env
OmniRobotGoToBall-v0``). This benchmark takes the physics out. It records the robot's own returns —
observations, rewards, dones and infos — during one ``learn()`` of the algorithm, then replays them through a
stand-in env with the robot's spaces and ``pwcq_defaults`` but no simulation, behind the same 200-step
``TimeLimit``. The same algorithm, with the preset's hyperparameters and the same seed, learns on the replay
(its actions do not change what the replay returns, so it sees the episodes it saw on the robot), against a
bare loop stepping the same replay with random actions. The difference is what the learner, its VecEnv and
``Monitor`` cost per step, in µs; medians of ``--repeats`` interleaved repeats.

``--attribute-hook`` measures the finding behind ``sb3_pwcq.policies.RowCache``: one method reading two
attributes, on a plain object and on a ``torch.nn.Module`` (whose ``__getattr__`` hook costs every attribute
look-up on it Python 3.11's specialised fast path).

    python benchmarks/cost/learner_overhead.py [--steps 20000] [--repeats 3] [--algos QHat PWCQLB]
    python benchmarks/cost/learner_overhead.py --attribute-hook
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import timeit
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from cost.throughput import ALGORITHMS, ROBOT, random_steps  # the algorithms, the robot, its loop

import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
from sb3_pwcq.presets import load_preset
from sb3_pwcq.tabular import TabularAlgorithm

Step = tuple[np.ndarray, float, bool, bool, dict[str, Any]]
Episode = tuple[tuple[np.ndarray, dict[str, Any]], list[Step]]


class Recorder(gym.Wrapper):
    """Keeps every reset and step the robot returns, episode by episode."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.episodes: list[Episode] = []

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        returned = self.env.reset(**kwargs)
        self.episodes.append((returned, []))
        return returned

    def step(self, action: Any) -> Step:
        returned = self.env.step(action)
        self.episodes[-1][1].append(returned)
        return returned


class Replay(gym.Env):
    """The recorded episodes again, in order, whatever the actions: the robot's spaces, no physics."""

    def __init__(self, episodes: list[Episode], robot: gym.Env) -> None:
        self.episodes, self.episode = episodes, -1
        self.observation_space, self.action_space = robot.observation_space, robot.action_space
        self.pwcq_defaults = robot.unwrapped.pwcq_defaults

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.episode, self.t = (self.episode + 1) % len(self.episodes), 0
        obs, info = self.episodes[self.episode][0]
        return obs.copy(), dict(info)

    def step(self, action: Any) -> Step:
        steps = self.episodes[self.episode][1]
        obs, reward, terminated, _, info = steps[min(self.t, len(steps) - 1)]  # the time limit truncates
        self.t += 1
        return obs.copy(), reward, terminated, False, dict(info)


def hyperparameters(algo_class: type[TabularAlgorithm]) -> dict[str, Any]:
    """The robot preset's hyperparameters for ``algo_class`` (the replay has no id for the preset to find)."""
    return load_preset(ROBOT).hyperparameters_for(algo_class.preset_name)


def record(algo_class: type[TabularAlgorithm], steps: int) -> tuple[list[Episode], gym.Env]:
    """The robot's returns during one learn(steps) of the algorithm (seed 0)."""
    robot = gym.make(ROBOT)
    recorder = Recorder(robot.unwrapped)
    algo_class(gym.wrappers.TimeLimit(recorder, 200), seed=0, **hyperparameters(algo_class)).learn(steps)
    return [episode for episode in recorder.episodes if episode[1]], robot


def learn_us(algo_class: type[TabularAlgorithm], episodes: list[Episode], robot: gym.Env, steps: int) -> float:
    model = algo_class(gym.wrappers.TimeLimit(Replay(episodes, robot), 200), seed=0, **hyperparameters(algo_class))
    start = time.perf_counter()
    model.learn(steps)
    return (time.perf_counter() - start) / steps * 1e6


def bare_us(episodes: list[Episode], robot: gym.Env, steps: int) -> float:
    env = gym.wrappers.TimeLimit(Replay(episodes, robot), 200)
    env.reset(seed=0)
    env.action_space.seed(0)
    start = time.perf_counter()
    random_steps(env, steps)
    return (time.perf_counter() - start) / steps * 1e6


def overhead(names: list[str], steps: int, repeats: int) -> None:
    print("| algorithm | learn() µs/step | bare loop µs/step | learner, VecEnv and Monitor µs/step |")
    print("|---|---:|---:|---:|")
    for name in names:
        algo_class = ALGORITHMS[name]
        episodes, robot = record(algo_class, steps)
        learned, bare = [], []
        for _ in range(repeats):
            learned.append(learn_us(algo_class, episodes, robot, steps))
            bare.append(bare_us(episodes, robot, steps))
        learn, loop = statistics.median(learned), statistics.median(bare)
        print(f"| {name} | {learn:.1f} | {loop:.1f} | {learn - loop:.1f} |", flush=True)


class Plain:
    def __init__(self) -> None:
        self.a, self.b = [1] * 10, [2] * 10

    def read(self, i: int) -> int:
        return self.a[i] + self.b[i]


class Module(torch.nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.a, self.b = [1] * 10, [2] * 10

    def read(self, i: int) -> int:
        return self.a[i] + self.b[i]


def attribute_hook() -> None:
    for obj in (Plain(), Module()):
        seconds = min(timeit.repeat(lambda obj=obj: obj.read(3), number=200_000, repeat=7)) / 200_000
        print(f"{type(obj).__name__}: one call reading two attributes {seconds * 1e9:.0f} ns")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--algos", nargs="+", choices=list(ALGORITHMS), default=list(ALGORITHMS))
    parser.add_argument("--attribute-hook", action="store_true", help="the nn.Module attribute micro-benchmark")
    args = parser.parse_args()
    if args.attribute_hook:
        attribute_hook()
    else:
        overhead(args.algos, args.steps, args.repeats)


if __name__ == "__main__":
    main()
