"""learn() steps/s of the five algorithms against bare loops on the same env, measured side by side.

Single timings on a shared 2-core machine are noisy, so every contender runs several times, interleaved with
the others, and the tables report medians and ratios.

``--env FrozenLake-v1`` (the default; 8x8, slippery, n_envs=1), the learner against hand-written numpy
Q-learning loops:

- bare env loop: the loop stepping the gymnasium env directly;
- bare SB3-stack loop: the same loop stepping SB3's ``DummyVecEnv([Monitor(env)])``;
- bare ArrayCopy-stack loop: the same loop stepping ``ArrayCopyDummyVecEnv([Monitor(env)])``, the VecEnv our
  algorithms wrap a plain env in (``sb3_pwcq.vec_env``): the bar's reference, the same VecEnv, so the
  ratio is the learner's own overhead;
- ``QLearning on SB3's DummyVecEnv``: QLearning given ``DummyVecEnv([Monitor(env)])`` itself, and SB3's DQN.

Bars (issue #20): every algorithm ≥ 0.8× the bare ArrayCopy-stack loop; (issue #2) ≥ 20× DQN.

``--env OmniRobotGoToBall-v0``: each algorithm's ``learn(steps)`` on ``gym.make(env)`` (the preset's
hyperparameters) against a bare loop stepping ``gym.make(env)`` with random actions; each algorithm is
paired with its own bare measurement (taken just before or after it, alternately), and its ratio is the
median of the pairs' ratios. Bar (issue #20): every algorithm ≥ 0.92×. ``--physics-split`` instead times
what the env itself takes per step (its ``step`` and ``reset``) inside and outside, in both loops: the
learner's actions do not cost the physics what random ones do.

``--profile ALGO`` instead runs cProfile over one run and splits its time into physics (the env itself:
pybullet and the env's own Python), env wrappers (gymnasium's and SB3's ``Monitor``), VecEnv, learner,
protocol (the exploitation trials) and logging, then lists the functions that take the most time. On the
robot a run is the Figure 2 run without its recording (the grid records once per seed, beforehand): replaying
the demonstrations, then learning with an exploitation trial every 5 episodes; on FrozenLake one learn().

``--results docs/results`` also writes the raw numbers to ``docs/results/data/`` and the docs' table
(``throughput-frozenlake.md``, ``throughput-robot.md``, ``profile-robot.md``).

    python benchmarks/cost/throughput.py [--steps 100000] [--repeats 5] [--dqn-steps 5000]
    python benchmarks/cost/throughput.py --env OmniRobotGoToBall-v0 [--steps 20000] [--repeats 3]
    python benchmarks/cost/throughput.py --env OmniRobotGoToBall-v0 --physics-split [--steps 20000]
    python benchmarks/cost/throughput.py --env OmniRobotGoToBall-v0 --profile PWCQLB [--episodes 50] [--top 15]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import platform
import pstats
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import DQN
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import publish  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
from sb3_pwcq import PWCQ, PWCQLB, QLB, QHat, QLearning
from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations, run_two_phase
from sb3_pwcq.learners import TABULAR, learner_class
from sb3_pwcq.tabular import TabularAlgorithm
from sb3_pwcq.vec_env import ArrayCopyDummyVecEnv

FROZEN_LAKE, ROBOT = "FrozenLake-v1", "OmniRobotGoToBall-v0"
ENV_KWARGS: dict[str, dict[str, Any]] = {FROZEN_LAKE: {"map_name": "8x8"}, ROBOT: {}}
GAMMA, ALPHA, EPSILON = 0.99, 0.1, 0.1
ALGORITHMS: dict[str, type[TabularAlgorithm]] = {cls.__name__: cls for cls in (QLearning, QHat, QLB, PWCQ, PWCQLB)}
FROZEN_LAKE_BAR, ROBOT_BAR, DQN_BAR = 0.8, 0.92, 20.0
FROZEN_LAKE_REFERENCE = "bare ArrayCopy-stack loop"
GENERATOR = "benchmarks/cost/throughput.py"  #: this script, as the docs' tables name it
#: class name → the CLI's name, of the five only (other modules may register variants of the same classes)
CLI_NAMES = {learner_class(name).__name__: name for name in TABULAR}


def make_env(env_id: str) -> gym.Env:
    return gym.make(env_id, **ENV_KWARGS[env_id])


def machine() -> dict[str, str]:
    """When and where a measurement ran (the tables print it)."""
    return {
        "date": time.strftime("%Y-%m-%d"),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
    }


# ----------------------------------------------------------------------------- FrozenLake: the contenders
def bare_env_loop(steps: int) -> float:
    """Plain Q-learning stepping the env itself; returns steps/s."""
    env, rng = make_env(FROZEN_LAKE), np.random.default_rng(0)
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
    venv, rng = vec_env_class([lambda: Monitor(make_env(FROZEN_LAKE))]), np.random.default_rng(0)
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


def frozen_lake_model(algo_class: type[TabularAlgorithm], env: Any) -> TabularAlgorithm:
    kwargs = {"q_init": 1.0} if algo_class is QHat else {}
    return algo_class(env, learning_rate=ALPHA, seed=0, **kwargs)


def algorithm_learn(algo_class: type[TabularAlgorithm], env_id: str, steps: int, sb3_vec_env: bool = False) -> float:
    """learn() of one of our algorithms on ``gym.make(env_id)`` (constructed outside the timing;
    ``sb3_vec_env``: on SB3's own ``DummyVecEnv([Monitor(env)])`` instead); returns steps/s."""
    env = DummyVecEnv([lambda: Monitor(make_env(env_id))]) if sb3_vec_env else make_env(env_id)
    model = frozen_lake_model(algo_class, env) if env_id == FROZEN_LAKE else algo_class(env, seed=0)
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - start)


def dqn_learn(steps: int) -> float:
    """SB3's DQN with its default hyperparameters (CPU); returns steps/s."""
    model = DQN("MlpPolicy", make_env(FROZEN_LAKE), seed=0, device="cpu", learning_starts=100)
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - start)


def measure_frozen_lake(steps: int, dqn_steps: int, repeats: int) -> dict[str, Any]:
    """Every contender ``repeats`` times, interleaved; returns the raw samples (steps/s)."""
    contenders: dict[str, Callable[[], float]] = {
        "bare env loop": lambda: bare_env_loop(steps),
        "bare SB3-stack loop": lambda: bare_stack_loop(steps),
        FROZEN_LAKE_REFERENCE: lambda: bare_stack_loop(steps, ArrayCopyDummyVecEnv),
        **{name: (lambda cls=cls: algorithm_learn(cls, FROZEN_LAKE, steps)) for name, cls in ALGORITHMS.items()},
        "QLearning on SB3's DummyVecEnv": lambda: algorithm_learn(QLearning, FROZEN_LAKE, steps, sb3_vec_env=True),
        "DQN": lambda: dqn_learn(dqn_steps),
    }
    samples: dict[str, list[float]] = {name: [] for name in contenders}
    for _ in range(repeats):  # interleaved, so drifts in machine load hit everyone alike
        for name, run in contenders.items():
            samples[name].append(run())
    return {**machine(), "steps": steps, "dqn_steps": dqn_steps, "repeats": repeats, "samples": samples}


def frozen_lake_table(data: Path) -> str:
    """The FrozenLake table (``throughput-frozenlake.md``) from ``throughput-frozenlake.json``."""
    result = json.loads((data / "throughput-frozenlake.json").read_text())
    median = {name: statistics.median(values) for name, values in result["samples"].items()}
    lines = [
        f"FrozenLake-v1 8x8, n_envs = 1, {result['steps']:,} steps per tabular measurement ({result['dqn_steps']:,}"
        f" for DQN), median of {result['repeats']} interleaved repeats; {result['date']}, {result['processor']}, "
        f"Python {result['python']}.",
        "",
        "| method | steps/s | × bare env loop | × bare SB3-stack loop | × bare ArrayCopy-stack loop | × DQN |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, value in median.items():
        ratios = [value / median[reference] for reference in ("bare env loop", "bare SB3-stack loop")]
        lines.append(
            f"| {name} | {value:,.0f} | {ratios[0]:.2f} | {ratios[1]:.2f} "
            f"| {value / median[FROZEN_LAKE_REFERENCE]:.2f} | {value / median['DQN']:.1f} |"
        )
    worst = min(ALGORITHMS, key=lambda name: median[name])
    stack, dqn = median[worst] / median[FROZEN_LAKE_REFERENCE], median[worst] / median["DQN"]
    lines += [
        "",
        f"Bars: every algorithm ≥ {FROZEN_LAKE_BAR}× the bare loop on the same VecEnv (ArrayCopy stack): worst "
        f"{stack:.2f} ({worst}), **{'met' if stack >= FROZEN_LAKE_BAR else 'missed'}**; ≥ {DQN_BAR:.0f}× DQN: "
        f"worst {dqn:.1f}×, **{'met' if dqn >= DQN_BAR else 'missed'}**.",
    ]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- the robot
def random_steps(env: gym.Env, steps: int) -> None:
    """``env`` (reset, its action space seeded) stepped with random actions, a new episode when one ends."""
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()


def bare_robot_loop(steps: int) -> float:
    """``gym.make(ROBOT)`` stepped with random actions, a new episode when one ends; returns steps/s."""
    env = make_env(ROBOT)
    env.reset(seed=0)
    env.action_space.seed(0)
    start = time.perf_counter()
    random_steps(env, steps)
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def measure_robot(steps: int, repeats: int) -> dict[str, Any]:
    """Each algorithm paired with a bare loop, ``repeats`` times; returns the raw samples (steps/s)."""
    samples: dict[str, dict[str, list[float]]] = {name: {"bare": [], "learn": []} for name in ALGORITHMS}
    for repeat in range(repeats):
        for name, algo_class in ALGORITHMS.items():
            if repeat % 2 == 0:  # alternate the order, so a drift in load favours neither side
                bare, learned = bare_robot_loop(steps), algorithm_learn(algo_class, ROBOT, steps)
            else:
                learned, bare = algorithm_learn(algo_class, ROBOT, steps), bare_robot_loop(steps)
            samples[name]["bare"].append(bare)
            samples[name]["learn"].append(learned)
            print(f"  {name}: learn {learned:,.0f} steps/s, bare {bare:,.0f}: {learned / bare:.2f}", flush=True)
    return {**machine(), "env": ROBOT, "steps": steps, "repeats": repeats, "samples": samples}


def timing_env_calls(env: gym.Env) -> list[float]:
    """Make ``env.unwrapped``'s ``step`` and ``reset`` add their seconds to the returned one-item list (an
    instance attribute shadows the method, so every wrapper's call goes through it)."""
    unwrapped, seconds = env.unwrapped, [0.0]
    for name in ("step", "reset"):
        method = getattr(unwrapped, name)

        def timed(*args: Any, _method: Callable[..., Any] = method, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return _method(*args, **kwargs)
            finally:
                seconds[0] += time.perf_counter() - start

        setattr(unwrapped, name, timed)
    return seconds


def split_robot(steps: int) -> dict[str, dict[str, float]]:
    """A diagnosis, apart from the bar's timings (the timers cost both sides alike): µs per step inside the env
    (its Python and pybullet) and outside it, for the bare loop and each algorithm's learn()."""
    out = {}
    for name, algo_class in {"bare env loop": None, **ALGORITHMS}.items():
        env = make_env(ROBOT)
        inside = timing_env_calls(env)
        if algo_class is None:
            env.reset(seed=0)
            env.action_space.seed(0)
            start = time.perf_counter()
            random_steps(env, steps)
        else:
            model = algo_class(env, seed=0)
            inside[0] = 0.0  # the constructor's reset is not part of the loop
            start = time.perf_counter()
            model.learn(total_timesteps=steps)
        total = time.perf_counter() - start
        out[name] = {"env_us": inside[0] / steps * 1e6, "outside_us": (total - inside[0]) / steps * 1e6}
        print(
            f"  {name}: {out[name]['env_us']:.0f} µs/step in the env, {out[name]['outside_us']:.0f} outside", flush=True
        )
    return out


def robot_table(data: Path) -> str:
    """The robot table (``throughput-robot.md``) from ``throughput-robot.json``."""
    result = json.loads((data / "throughput-robot.json").read_text())
    lines = [
        f"{result['env']}: `learn({result['steps']:,})` of each algorithm (the preset's hyperparameters) against "
        f"`gym.make` stepped with random actions, each paired with its own bare measurement; median of "
        f"{result['repeats']} pairs; {result['date']}, {result['processor']}, Python {result['python']}.",
        "",
        "| algorithm | learn() steps/s | bare env loop steps/s | × bare env loop | the pairs' ratios | bar |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for name, pairs in result["samples"].items():
        ratios = sorted(learn / bare for learn, bare in zip(pairs["learn"], pairs["bare"], strict=True))
        ratio = statistics.median(ratios)
        verdict = "met" if ratio >= ROBOT_BAR else "missed"
        lines.append(
            f"| {name} | {statistics.median(pairs['learn']):,.0f} | {statistics.median(pairs['bare']):,.0f} "
            f"| {ratio:.3f} | {', '.join(f'{r:.2f}' for r in ratios)} | ≥ {ROBOT_BAR}: {verdict} |"
        )
    split_file = data / "throughput-robot-split.json"
    if split_file.exists():
        lines += ["", robot_split_markdown(json.loads(split_file.read_text()))]
    return "\n".join(lines)


def robot_split_markdown(result: dict[str, Any]) -> str:
    """Where a step's time goes, inside the env and outside it (``--physics-split``)."""
    lines = [
        f"Diagnosis (`--physics-split`, one timed run each of {result['steps']:,} steps, apart from the pairs above;"
        f" {result['date']}): µs per step inside the env (its Python and pybullet, `step` and `reset`) and "
        "outside it (wrappers, VecEnv, learner; for the bare loop its wrappers and the random action).",
        "",
        "| loop | in the env (µs/step) | outside (µs/step) | outside ÷ in the env | × bare, at this loop's physics |",
        "|---|---:|---:|---:|---:|",
    ]
    bare_outside = result["split"]["bare env loop"]["outside_us"]
    for name, row in result["split"].items():
        # the ratio the pairs would show if the physics cost this loop's time in both: (env + bare's rest) / total
        implied = (row["env_us"] + bare_outside) / (row["env_us"] + row["outside_us"])
        lines.append(
            f"| {name} | {row['env_us']:.0f} | {row['outside_us']:.0f} | {row['outside_us'] / row['env_us']:.2f} "
            f"| {implied:.2f} |"
        )
    return "\n".join(lines)


# ----------------------------------------------------------------------------- where the time goes
BUCKETS = ("physics", "env wrappers", "VecEnv", "learner", "protocol", "logging")
#: the learner's functions that only the greedy (exploitation) episodes call
PROTOCOL_FUNCTIONS = {
    "predict",
    "greedy_indices",
    "observation_cells",
    "env_actions",
    "most_visited_greedy",
    "pessimistic_greedy",
    "demonstrated_or",
    "is_vectorized_observation",
    "is_vectorized_box_observation",
}
LOGGING_FUNCTIONS = {"_dump_logs", "dump_logs", "_record_update_stats", "_update_info_buffer", "safe_mean"}


def own_bucket(file: str, name: str) -> str | None:
    """The bucket of a function by where it lives; None for numpy, builtins and the standard library, whose
    time goes to their callers' buckets."""
    if "sb3_pwcq_envs" in file or "pybullet" in file or "pybullet" in name:
        return "physics"
    if "/gymnasium/" in file or file.endswith("common/monitor.py"):
        return "env wrappers"
    if "/vec_env/" in file or file.endswith("vec_env.py") or file.endswith("/copy.py"):
        return "VecEnv"
    if file.endswith("sb3_pwcq/protocol.py") or name in PROTOCOL_FUNCTIONS:
        return "protocol"
    if file.endswith("logger.py") or name in LOGGING_FUNCTIONS or "tensorboard" in file:
        return "logging"
    if "/sb3_pwcq/" in file or "stable_baselines3" in file:
        return "learner"
    return None


def split_profile(stats: pstats.Stats) -> dict[str, float]:
    """Seconds of own time per bucket; a function without a bucket splits its time among its callers'."""
    table: dict[tuple, tuple] = stats.stats  # type: ignore[attr-defined]
    resolved: dict[tuple, dict[str, float]] = {}

    def shares(key: tuple, path: frozenset) -> dict[str, float]:
        """The fraction of ``key``'s time that belongs to each bucket."""
        if key in resolved:
            return resolved[key]
        bucket = own_bucket(key[0], key[2])
        if bucket is not None:
            return resolved.setdefault(key, {bucket: 1.0})
        callers = {caller: edge[2] for caller, edge in table[key][4].items() if caller not in path}
        total = sum(callers.values())
        if not callers or total <= 0:
            return resolved.setdefault(key, {"learner": 1.0})  # the entry point: learn() itself
        out: dict[str, float] = {}
        for caller, seconds in callers.items():
            for name, share in shares(caller, path | {key}).items():
                out[name] = out.get(name, 0.0) + share * seconds / total
        resolved[key] = out
        return out

    seconds = dict.fromkeys(BUCKETS, 0.0)
    for key, (_, _, own, _, _) in table.items():
        for name, share in shares(key, frozenset()).items():
            seconds[name] += own * share
    return seconds


def profiled_run(algo_name: str, env_id: str, steps: int, episodes: int) -> tuple[pstats.Stats, str]:
    """cProfile over one run; returns the stats and what ran."""
    if env_id == FROZEN_LAKE:
        model = frozen_lake_model(ALGORITHMS[algo_name], make_env(FROZEN_LAKE))
        run: Callable[[], Any] = lambda: model.learn(total_timesteps=steps)  # noqa: E731
        what = f"{algo_name}.learn({steps:,}) on {env_id} 8x8"
    else:
        config = TwoPhaseConfig(algo=CLI_NAMES[algo_name], env_id=env_id, seed=0, episodes=episodes)
        demonstrations = record_demonstrations(config)  # recorded beforehand, as the grid does
        references = {"sub_optimal": 0.0, "expert": 0.0}  # measured once per grid, not per run
        run = lambda: run_two_phase(config, demonstrations, references)  # noqa: E731
        what = (
            f"one {algo_name} run on {env_id}: {config.demo_episodes} demonstrations replayed, {episodes} learning "
            f"episodes, an exploitation trial every {config.exploit_every}"
        )
    profiler = cProfile.Profile()
    profiler.enable()
    run()
    profiler.disable()
    return pstats.Stats(profiler), what


def profile(algo_name: str, env_id: str, steps: int, episodes: int, top: int, results: Path | None) -> None:
    """Profile one run; print the split and the ``top`` functions; write the robot's split with ``results``."""
    stats, what = profiled_run(algo_name, env_id, steps, episodes)
    seconds = split_profile(stats)
    result = {**machine(), "what": what, "total_seconds": sum(seconds.values()), "seconds": seconds}
    print(f"# cProfile of {what}: {result['total_seconds']:.2f} s under the profiler\n")
    print(profile_markdown(result))
    for key in ("tottime", "cumulative"):
        print(f"\n## top {top} by {key}\n")
        stats.sort_stats(key).print_stats(top)
    if results is not None and env_id == ROBOT:
        publish(result, "profile-robot.json", "profile-robot.md", f"{GENERATOR}:profile_table", results)


def profile_markdown(result: dict[str, Any]) -> str:
    total = result["total_seconds"]
    lines = ["| where | seconds | share |", "|---|---:|---:|"]
    lines += [f"| {name} | {value:.2f} | {value / total:.1%} |" for name, value in result["seconds"].items()]
    return "\n".join([*lines, f"| total | {total:.2f} | 100 % |"])


def profile_table(data: Path) -> str:
    """The split of one robot run (``profile-robot.md``) from ``profile-robot.json``."""
    result = json.loads((data / "profile-robot.json").read_text())
    intro = f"cProfile of {result['what']}; {result['date']}, {result['processor']}, Python {result['python']}."
    return f"{intro}\n\n{profile_markdown(result)}"


# ----------------------------------------------------------------------------- main
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", choices=(FROZEN_LAKE, ROBOT), default=FROZEN_LAKE)
    parser.add_argument("--steps", type=int, help="env steps per measurement (default 100,000; robot 20,000)")
    parser.add_argument("--dqn-steps", type=int, default=5_000, help="env steps per DQN measurement")
    parser.add_argument("--repeats", type=int, help="interleaved repetitions (default 5; robot 3)")
    parser.add_argument("--profile", choices=sorted(ALGORITHMS), default=None, help="profile this algorithm instead")
    parser.add_argument("--episodes", type=int, default=50, help="with --profile on the robot: learning episodes")
    parser.add_argument("--top", type=int, default=15, help="with --profile: functions listed")
    parser.add_argument("--physics-split", action="store_true", help="robot: time inside and outside the env instead")
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    robot = args.env == ROBOT
    steps = args.steps or (20_000 if robot else 100_000)
    repeats = args.repeats or (3 if robot else 5)
    if args.profile:
        profile(args.profile, args.env, steps, args.episodes, args.top, args.results)
        return
    if robot and args.physics_split:
        split = {**machine(), "steps": steps, "split": split_robot(steps)}
        print(robot_split_markdown(split))
        if args.results is not None:  # the robot's table shows the split beside the pairs
            generator = f"{GENERATOR}:robot_table"
            publish(split, "throughput-robot-split.json", "throughput-robot.md", generator, args.results)
        return
    if robot:
        result, name, table = measure_robot(steps, repeats), "throughput-robot", robot_table
    else:
        result, name, table = (
            measure_frozen_lake(steps, args.dqn_steps, repeats),
            "throughput-frozenlake",
            frozen_lake_table,
        )
    print(publish(result, f"{name}.json", f"{name}.md", f"{GENERATOR}:{table.__name__}", args.results))


if __name__ == "__main__":
    main()
