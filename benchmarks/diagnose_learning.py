"""Why does on-line learning not close the gap to the expert? Vary one thing at a time and measure.

Conditions (each a full two-phase run: 60 sub-optimal demonstrations, then learning episodes with an
exploitation trial every 5), for PWC-Q_LB and Q-learning, tuning seeds 100–109, with the robot preset:
- ``paper``: the default env;
- ``no sensor noise``: the camera's distance and angle noise off (a flicker across a cell edge no longer
  ends a held action by chance);
- ``no noise``: sensor and wheel noise off;
- ``600 episodes``: the default env, four times the paper's learning budget.

The table gives each condition's intervals and P(better than the first condition) (``sb3_pwcq.stats``).

    python benchmarks/diagnose_learning.py [--seeds 100 ... 109] [--workers 2]
"""

from __future__ import annotations

import argparse

from sb3_pwcq.experiment import reference_steps
from sb3_pwcq.reproduce import Report, markdown_table, run_job
from sb3_pwcq.scaleout import run_grid

ENV = "OmniRobotGoToBall-v0"
CONDITIONS = {
    "paper": ({}, 150),
    "no sensor noise": ({"distance_noise_fraction": 0.0, "angle_noise_deg": 0.0}, 150),
    "no noise": ({"distance_noise_fraction": 0.0, "angle_noise_deg": 0.0, "actuator_noise": 0.0}, 150),
    "600 episodes": ({}, 600),
}

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--seeds", type=int, nargs="+", default=list(range(100, 110)))
parser.add_argument("--algos", nargs="+", default=["pwcqlb", "q"])
parser.add_argument("--workers", type=int, default=2)
args = parser.parse_args()

references = {ENV: reference_steps(ENV)}
jobs = [
    {
        "name": f"{algo} / {condition}",
        "config": {"algo": algo, "env_id": ENV, "seed": seed, "episodes": episodes, "env_kwargs": env_kwargs},
        "demos": "",  # each run records its own 60 demonstrations on its own env settings
        "references": references[ENV],
    }
    for condition, (env_kwargs, episodes) in CONDITIONS.items()
    for algo in args.algos
    for seed in args.seeds
]
runs = run_grid(run_job, jobs, workers=args.workers, description="diagnostic runs")
for run in runs:  # one env id for every condition: the table groups by name
    run["env"] = ENV
names = [f"{algo} / {condition}" for algo in args.algos for condition in CONDITIONS]
print(markdown_table(Report(runs, references, reps=2000), names, [ENV], names[0], tested_first=False))
