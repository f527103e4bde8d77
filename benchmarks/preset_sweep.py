"""How the robot preset's unreadable values (α, ε, δ) were chosen: a small sweep, measured.

For each setting, the two-phase experiment (60 sub-optimal demonstrations, 150 learning episodes, an
exploitation trial every 5) runs for each seed; one recording per seed is shared by all settings. The table
reports, per setting, the mean steps of the last 10 exploitation trials and how many trials after the 10th
hit the 200-step limit (median over seeds and their spread). Runs in a process pool.

    python benchmarks/preset_sweep.py [--algo pwcqlb] [--seeds 0 1 2] [--workers 2]
"""

from __future__ import annotations

import argparse
import itertools
import statistics

from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations, reference_steps, run_two_phase
from sb3_pwcq.scaleout import process_pool

GRID = {
    "learning_rate": [0.1, 0.3],
    "exploration_initial_eps": [0.1, 0.3],
    "exploration_delta": [[1, 1, 1], [1, 2, 1]],
}


def one_run(algo: str, seed: int, setting: dict, references: dict) -> tuple[float, int]:
    config = TwoPhaseConfig(algo=algo, seed=seed, hyperparameters=setting)
    result = run_two_phase(config, record_demonstrations(config), references)
    steps = [t.steps for t in result.trials]
    return statistics.mean(steps[-10:]), sum(s >= 200 for s in steps[10:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="pwcqlb")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    references = reference_steps("OmniRobotGoToBall-v0")
    settings = [dict(zip(GRID, values, strict=True)) for values in itertools.product(*GRID.values())]
    jobs = [(args.algo, seed, setting, references) for setting in settings for seed in args.seeds]
    with process_pool(args.workers) as pool:
        results = list(pool.map(one_run, *zip(*jobs, strict=True)))

    print(f"# {args.algo} on OmniRobotGoToBall-v0, seeds {args.seeds}; references {references}\n")
    print("| " + " | ".join(GRID) + " | last-10 mean steps (median over seeds) | min–max | 200-step trials after 10 |")
    print("|" + "---|" * (len(GRID) + 3))
    for index, setting in enumerate(settings):
        mine = results[index * len(args.seeds) : (index + 1) * len(args.seeds)]
        last = [m for m, _ in mine]
        limits = [h for _, h in mine]
        cells = " | ".join(str(v) for v in setting.values())
        print(f"| {cells} | {statistics.median(last):.1f} | {min(last):.0f}–{max(last):.0f} | {sum(limits)} |")


if __name__ == "__main__":
    main()
