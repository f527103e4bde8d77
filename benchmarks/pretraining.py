"""What the supervised phase alone gives: pretrain on 60 sub-optimal demonstrations, then act greedily.

For each seed, one recording (the robot preset's demonstrator, ball anywhere 60–400 cm); each algorithm
(with the robot preset) replays it once and then runs 20 greedy trials from the paper's start (ball at
250 cm). Reports, per algorithm, the success rate and mean steps over all seeds' trials.

    python benchmarks/pretraining.py [--seeds 0 1 2 3 4] [--trials 20]
"""

from __future__ import annotations

import argparse
import statistics

import gymnasium as gym

from sb3_pwcq.experiment import ALGORITHMS, TwoPhaseConfig, record_demonstrations
from sb3_pwcq.presets import load_preset
from sb3_pwcq.protocol import run_episode

ENV = "OmniRobotGoToBall-v0"

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
parser.add_argument("--trials", type=int, default=20)
args = parser.parse_args()

results: dict[str, list[tuple[int, bool]]] = {algo: [] for algo in ALGORITHMS}
for seed in args.seeds:
    demos = record_demonstrations(TwoPhaseConfig(env_id=ENV, seed=seed))
    for algo, algo_class in ALGORITHMS.items():
        env = gym.make(ENV)
        model = algo_class(env, seed=seed, **load_preset(ENV).hyperparameters_for(algo)).pretrain(demos)
        for trial in range(args.trials):
            steps, _, success = run_episode(model, env, seed=1000 * seed + trial)
            results[algo].append((steps, success))
        env.close()

print(f"# Pretraining only: {len(args.seeds)} recordings of 60 demonstrations, {args.trials} greedy trials each\n")
print("| algorithm | success | mean steps (successful trials) | trials |")
print("|---|---:|---:|---:|")
for algo, trials in results.items():
    successes = [steps for steps, success in trials if success]
    mean = f"{statistics.mean(successes):.1f}" if successes else "—"
    print(f"| {ALGORITHMS[algo].__name__} | {len(successes) / len(trials):.0%} | {mean} | {len(trials)} |")
