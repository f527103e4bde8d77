"""learn() steps/s of the five algorithms against two bare numpy Q-learning loops and SB3's DQN.

All on FrozenLake-v1 8x8 (slippery, n_envs=1), measured side by side and repeated; the table reports
medians and ratios, because single timings on a shared 2-core machine are noisy.

- bare env loop: a hand-written numpy Q-learning loop stepping the gymnasium env directly;
- bare SB3-stack loop: the same loop stepping SB3's ``DummyVecEnv([Monitor(env)])`` (the bar's reference);
- bare ArrayCopy-stack loop: the same loop stepping ``ArrayCopyDummyVecEnv([Monitor(env)])``, the VecEnv our
  algorithms wrap a plain env in (``sb3_pwcq.vec_env``), so the learner's own overhead shows against it;
- ``QLearning on SB3's DummyVecEnv``: QLearning given ``DummyVecEnv([Monitor(env)])`` itself, what every
  algorithm ran on before ``ArrayCopyDummyVecEnv``.

Bars (issue #2): every algorithm ≥ 0.75× the bare SB3-stack loop and ≥ 20× DQN.

``--profile ALGO`` instead runs cProfile over one ``learn()`` of ``--steps`` steps of that algorithm and prints
the functions that take the most time (own time, then cumulative): where the per-step time goes.

    python benchmarks/throughput.py [--steps 100000] [--repeats 5] [--dqn-steps 5000]
    python benchmarks/throughput.py --profile PWCQLB [--steps 50000] [--top 15]
"""

from __future__ import annotations

import argparse
import cProfile
import platform
import pstats
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from stable_baselines3 import DQN
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_pwcq import PWCQ, PWCQLB, QLB, QHat, QLearning
from sb3_pwcq.vec_env import ArrayCopyDummyVecEnv

ENV_ID, ENV_KWARGS = "FrozenLake-v1", {"map_name": "8x8"}
GAMMA, ALPHA, EPSILON = 0.99, 0.1, 0.1


def make_env() -> gym.Env:
    return gym.make(ENV_ID, **ENV_KWARGS)


def bare_env_loop(steps: int) -> float:
    """Plain Q-learning stepping the env itself; returns steps/s."""
    env, rng = make_env(), np.random.default_rng(0)
    table = np.zeros((env.observation_space.n, env.action_space.n))
    state, _ = env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        action = int(rng.integers(4)) if rng.random() < EPSILON else int(table[state].argmax())
        next_state, reward, terminated, truncated, _ = env.step(action)
        target = reward if terminated else reward + GAMMA * table[next_state].max()
        table[state, action] += ALPHA * (target - table[state, action])
        state = env.reset()[0] if terminated or truncated else next_state
    return steps / (time.perf_counter() - start)


def bare_stack_loop(steps: int, vec_env_class: type[DummyVecEnv] = DummyVecEnv) -> float:
    """The same loop through ``vec_env_class([Monitor(env)])``; returns steps/s."""
    venv, rng = vec_env_class([lambda: Monitor(make_env())]), np.random.default_rng(0)
    table = np.zeros((venv.observation_space.n, venv.action_space.n))
    venv.seed(0)
    state = int(venv.reset()[0])
    action_buffer = np.zeros(1, dtype=np.int64)
    start = time.perf_counter()
    for _ in range(steps):
        action = int(rng.integers(4)) if rng.random() < EPSILON else int(table[state].argmax())
        action_buffer[0] = action
        obs, rewards, dones, infos = venv.step(action_buffer)
        reward, done = float(rewards[0]), bool(dones[0])
        terminated = done and not infos[0].get("TimeLimit.truncated", False)
        next_state = int(infos[0]["terminal_observation"]) if done else int(obs[0])
        target = reward if terminated else reward + GAMMA * table[next_state].max()
        table[state, action] += ALPHA * (target - table[state, action])
        state = int(obs[0])
    return steps / (time.perf_counter() - start)


def algorithm_learn(algo_class: type, steps: int, sb3_vec_env: bool = False) -> float:
    """learn() of one of our algorithms (constructed outside the timing; ``sb3_vec_env``: on SB3's own
    ``DummyVecEnv([Monitor(env)])`` instead of the plain env it wraps itself); returns steps/s."""
    kwargs = {"q_init": 1.0} if algo_class is QHat else {}
    env = DummyVecEnv([lambda: Monitor(make_env())]) if sb3_vec_env else make_env()
    model = algo_class(env, learning_rate=ALPHA, seed=0, **kwargs)
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - start)


def dqn_learn(steps: int) -> float:
    """SB3's DQN with its default hyperparameters (CPU); returns steps/s."""
    model = DQN("MlpPolicy", make_env(), seed=0, device="cpu", learning_starts=100)
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - start)


ALGORITHMS = {cls.__name__: cls for cls in (QLearning, QHat, QLB, PWCQ, PWCQLB)}


def profile(algo_name: str, steps: int, top: int) -> None:
    """cProfile over one learn() of ``steps`` steps; prints the ``top`` functions by own and cumulative time."""
    algo_class = ALGORITHMS[algo_name]
    kwargs = {"q_init": 1.0} if algo_class is QHat else {}
    model = algo_class(make_env(), learning_rate=ALPHA, seed=0, **kwargs)
    profiler = cProfile.Profile()
    profiler.enable()
    model.learn(total_timesteps=steps)
    profiler.disable()
    stats = pstats.Stats(profiler)
    total = stats.total_tt  # type: ignore[attr-defined]
    print(f"# cProfile of {algo_name}.learn({steps:,}) on {ENV_ID} 8x8: {total:.2f} s under the profiler\n")
    for key in ("tottime", "cumulative"):
        print(f"## top {top} by {key}\n")
        stats.sort_stats(key).print_stats(top)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=100_000, help="env steps per tabular measurement")
    parser.add_argument("--dqn-steps", type=int, default=5_000, help="env steps per DQN measurement")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repetitions (median reported)")
    parser.add_argument("--profile", choices=sorted(ALGORITHMS), default=None, help="profile this algorithm instead")
    parser.add_argument("--top", type=int, default=15, help="with --profile: functions listed")
    args = parser.parse_args()
    if args.profile:
        profile(args.profile, args.steps, args.top)
        return

    contenders: dict[str, Callable[[], float]] = {
        "bare env loop": lambda: bare_env_loop(args.steps),
        "bare SB3-stack loop": lambda: bare_stack_loop(args.steps),
        "bare ArrayCopy-stack loop": lambda: bare_stack_loop(args.steps, ArrayCopyDummyVecEnv),
        **{cls.__name__: (lambda cls=cls: algorithm_learn(cls, args.steps)) for cls in (QLearning, QHat, QLB)},
        **{cls.__name__: (lambda cls=cls: algorithm_learn(cls, args.steps)) for cls in (PWCQ, PWCQLB)},
        "QLearning on SB3's DummyVecEnv": lambda: algorithm_learn(QLearning, args.steps, sb3_vec_env=True),
        "DQN": lambda: dqn_learn(args.dqn_steps),
    }
    samples: dict[str, list[float]] = {name: [] for name in contenders}
    for _ in range(args.repeats):  # interleaved, so drifts in machine load hit everyone alike
        for name, run in contenders.items():
            samples[name].append(run())
    median = {name: statistics.median(values) for name, values in samples.items()}

    print(
        f"# learn() throughput on {ENV_ID} 8x8, n_envs=1 — {time.strftime('%Y-%m-%d')}, "
        f"{platform.processor() or platform.machine()}, {platform.python_version()}, "
        f"median of {args.repeats}\n"
    )
    print("| method | steps/s | × bare env loop | × bare SB3-stack loop | × DQN |")
    print("|---|---:|---:|---:|---:|")
    for name, value in median.items():
        print(
            f"| {name} | {value:,.0f} | {value / median['bare env loop']:.2f} "
            f"| {value / median['bare SB3-stack loop']:.2f} | {value / median['DQN']:.1f} |"
        )
    algos = ["QLearning", "QHat", "QLB", "PWCQ", "PWCQLB"]
    worst_stack = min(median[a] / median["bare SB3-stack loop"] for a in algos)
    worst_dqn = min(median[a] / median["DQN"] for a in algos)
    print(f"\nbar ≥ 0.75× bare SB3-stack loop: worst {worst_stack:.2f} → {'PASS' if worst_stack >= 0.75 else 'MISS'}")
    print(f"bar ≥ 20× DQN: worst {worst_dqn:.1f} → {'PASS' if worst_dqn >= 20 else 'MISS'}")


if __name__ == "__main__":
    main()
