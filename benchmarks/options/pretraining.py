"""What the supervised phase alone gives: pretrain on 60 sub-optimal demonstrations, then act greedily.

For each seed, one recording (the robot preset's demonstrator, ball anywhere 60–400 cm); each algorithm
(with the robot preset) replays it once and then runs 20 greedy trials from the any-bearing start (ball at
250 cm). Reports, per algorithm, the success rate and mean steps over all seeds' trials.

    python benchmarks/options/pretraining.py [--seeds 0 1 2 3 4] [--trials 20] [--results docs/results]

With ``--results docs/results`` the trials (one row per algorithm, recording and trial) go to
``docs/results/data/pretraining.csv`` and the table to ``docs/results/pretraining.md``
(:func:`pretraining_table`; ``python benchmarks/tables.py`` remakes it).
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
from pathlib import Path

import gymnasium as gym

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import write_table  # benchmarks/tables.py: the docs' generated tables

from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations
from sb3_pwcq.learners import TABULAR, learner_class
from sb3_pwcq.presets import load_preset
from sb3_pwcq.protocol import run_episode

ENV = "OmniRobotGoToBall-v0"
GENERATOR = "benchmarks/options/pretraining.py"  #: this script, as the docs' tables name it
DATA_FILE = "pretraining.csv"  # in the results' data folder
COLUMNS = ["algorithm", "recording_seed", "demonstrations", "trial", "env_seed", "steps", "success"]


def table(rows: list[dict]) -> str:
    """Per algorithm over all its trials: the success rate and the mean steps of the successful ones."""
    lines = ["| algorithm | success | mean steps (successful trials) | trials |", "|---|---:|---:|---:|"]
    for algo in dict.fromkeys(r["algorithm"] for r in rows):
        trials = [r for r in rows if r["algorithm"] == algo]
        successes = [r["steps"] for r in trials if r["success"]]
        mean = f"{statistics.mean(successes):.1f}" if successes else "—"
        lines.append(f"| {algo} | {len(successes) / len(trials):.0%} | {mean} | {len(trials)} |")
    return "\n".join(lines) + "\n"


def caption(rows: list[dict]) -> str:
    recordings = {r["recording_seed"]: r["demonstrations"] for r in rows}
    trials = {(r["recording_seed"], r["trial"]) for r in rows}
    sizes = " / ".join(map(str, sorted(set(recordings.values()))))
    return (
        f"{len(recordings)} recordings (seeds {', '.join(map(str, recordings))}) of {sizes} demonstrations, "
        f"then {len(trials) // len(recordings)} greedy trials each from the any-bearing start, with the robot preset."
    )


def pretraining_table(data: Path) -> str:
    """The generated table of ``data/pretraining.csv``: its caption and the table."""
    with (data / DATA_FILE).open(newline="", encoding="utf-8") as file:
        rows = [
            {**r, **{key: int(r[key]) for key in COLUMNS[1:-1]}, "success": r["success"] == "1"}
            for r in csv.DictReader(file)
        ]
    return f"{caption(rows)}\n\n{table(rows)}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument(
        "--results", type=Path, metavar="DIR", help=f"write DIR/data/{DATA_FILE} and DIR/pretraining.md"
    )
    args = parser.parse_args()

    rows = []
    for seed in args.seeds:
        demos = record_demonstrations(TwoPhaseConfig(env_id=ENV, seed=seed))
        for algo, algo_class in ((name, learner_class(name)) for name in TABULAR):
            env = gym.make(ENV)
            model = algo_class(env, seed=seed, **load_preset(ENV).hyperparameters_for(algo)).pretrain(demos)
            for trial in range(args.trials):
                steps, _, success = run_episode(model, env, seed=1000 * seed + trial)
                rows.append(
                    {
                        "algorithm": algo_class.__name__,
                        "recording_seed": seed,
                        "demonstrations": demos.n_episodes,
                        "trial": trial,
                        "env_seed": 1000 * seed + trial,
                        "steps": steps,
                        "success": int(bool(success)),
                    }
                )
            env.close()

    print(f"# Pretraining only: {len(args.seeds)} recordings of 60 demonstrations, {args.trials} greedy trials each\n")
    print(table(rows))
    if args.results:
        (args.results / "data").mkdir(parents=True, exist_ok=True)
        with (args.results / "data" / DATA_FILE).open("w", newline="", encoding="utf-8") as file:
            writer = csv.DictWriter(file, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(rows)
        print(f"wrote {write_table('pretraining.md', f'{GENERATOR}:pretraining_table', args.results)}")


if __name__ == "__main__":
    main()
