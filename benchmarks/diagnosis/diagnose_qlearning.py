"""Why does Q-learning stay at its teacher on the paper's task? Measurements that could refute each story.

On ``OmniRobotKickoff-v0`` with the preset, Q-learning's greedy trials end near the demonstrator's steps and
never at the limit, where the paper's Q-learning "alternate[s] good trials to bad trials". Three stories:

- **ties** — per-step updates inside a coarse cell are mostly self-updates, ``Q ← (1−α)Q + α(−1 + γQ)``, whose
  fixed point is the −100 start: the row collapses to the floor, every action ties, and the preset's tie rule
  (``tie_break="most_visited"``, a departure) returns the most-tried action, which is the demonstrator's. If
  so, the traced trials' steps sit mostly in tied rows at −100 whose chosen action is the demonstrated one,
  and the paper-exact tie rule (the first index: speed 0, "stop") brings the paper's failures back;
- **step size** — α = 0.05 is too small for an explored action to overtake the demonstrated one in 150
  episodes: then α = 0.3 (the earlier preset's) moves the trials off the teacher;
- **exploration** — the local ε-greedy never tries what would help: then ordinary ε-greedy does;
- **the start** — the observation came from a probe's start, the ball straight ahead (0°) with a smaller
  start error than the kick-off ids': then Q-learning stays at its teacher there and not on the ids' start.

Each setting runs the unchanged protocol on tuning seeds (never 0–19); its greedy trials after the tenth are
traced (the model's ``predict`` wrapped: nothing the trial does changes): per step, whether the cell's row is
tied at its maximum, whether that maximum is still the −100 start, and whether the action taken is the
demonstrator's most frequent one in that cell.

    python benchmarks/diagnosis/diagnose_qlearning.py [--seeds 100 ... 109] [--workers 2] \
        [--results docs/results]   # writes data/diagnose-qlearning.json and diagnose-qlearning.md
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from options.option_sweep import TUNING_SEEDS
from tables import publish  # benchmarks/tables.py

from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations, run_two_phase
from sb3_pwcq.protocol import ExploitationTrials
from sb3_pwcq.scaleout import process_pool

ENV = "OmniRobotKickoff-v0"
TIME_LIMIT, LATE_TRIAL = 200, 10  # late: after exploitation trial 10 (learning episode 50)
#: every setting replays the demonstrations once, in order (the paper's, and the any-bearing preset's): the
#: diagnosis was made before the kick-off ids' preset took ten reverse passes, with which Q-learning stays at
#: its teacher from every start (docs/figure2.md)
ONE_PASS = {"demo_replay_order": "chronological", "demo_epochs": 1}
AHEAD = {"ball_bearing_deg": 0.0}
#: name: (algorithm, overrides of the preset, keyword arguments of the env: another start)
SETTINGS: dict[str, tuple[str, dict[str, Any], dict[str, float]]] = {
    "Q-learning, the preset": ("q", {}, {}),
    "Q-learning, first-index ties (paper-exact)": ("q", {"policy_kwargs": {"tie_break": "first"}}, {}),
    "Q-learning, α = 0.3": ("q", {"learning_rate": 0.3}, {}),
    "Q-learning, ordinary ε-greedy": ("q", {"exploration_delta": None}, {}),
    "Q-learning, ball at 0°": ("q", {}, AHEAD),
    "Q-learning, ball at 0°, reset error 10 cm / 10°": (
        "q",
        {},
        {**AHEAD, "start_position_noise_cm": 10.0, "start_heading_noise_deg": 10.0},
    ),
    "PWC-Q_LB, the preset": ("pwcqlb", {}, {}),
}
#: per traced step: what it counts (a key of ``StepShares.counts``) and the table's column
SHARES = {"tied": "row tied at its max", "floor": "max still at −100", "demonstrated": "the demonstrated action"}


class StepShares(ExploitationTrials):
    """The protocol; counts, over the steps of its trials after the tenth, the three kinds of :data:`SHARES`."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.counts = dict.fromkeys(["steps", *SHARES], 0)

    def _run_trial(self, observation: np.ndarray) -> None:
        if len(self.trials) < LATE_TRIAL:
            super()._run_trial(observation)
            return
        policy, original, counts = self.model.policy, self.model.predict, self.counts

        def traced(obs: np.ndarray, *args: Any, **kwargs: Any) -> Any:
            action, state = original(obs, *args, **kwargs)
            cell, index = policy.grid.cell(obs[0]), int(policy.codec.to_index(np.asarray(action))[0])
            counts["steps"] += 1
            counts["tied"] += policy.row_ties[cell] > 1
            counts["floor"] += policy.row_max[cell] <= policy.start_value + 1e-9
            counts["demonstrated"] += policy.demonstrated[cell] == index
            return action, state

        self.model.predict = traced  # an instance attribute: the trial's greedy episode calls this one
        try:
            super()._run_trial(observation)
        finally:
            del self.model.predict


def run(job: tuple[str, int]) -> dict[str, Any]:
    name, seed = job
    algo, overrides, env_kwargs = SETTINGS[name]
    hyperparameters = {**ONE_PASS, **overrides}
    config = TwoPhaseConfig(algo=algo, env_id=ENV, seed=seed, hyperparameters=hyperparameters, env_kwargs=env_kwargs)
    result = run_two_phase(config, record_demonstrations(config), {}, protocol_class=StepShares)
    steps, counts = [t.steps for t in result.trials], result.protocol.counts
    return {
        "name": name,
        "seed": seed,
        "last10": statistics.mean(steps[-10:]),
        "late_timeouts": sum(s >= TIME_LIMIT for s in steps[LATE_TRIAL:]),
        "late_trials": len(steps[LATE_TRIAL:]),
        **{key: counts[key] / counts["steps"] for key in SHARES},
    }


def diagnosis_table(data: Path) -> str:
    saved = json.loads((data / "diagnose-qlearning.json").read_text(encoding="utf-8"))
    runs, seeds = saved["runs"], saved["seeds"]
    lines = [
        f"`{ENV}`, seeds {seeds[0]}–{seeds[-1]} (tuning seeds), one run each; the shares are over the steps of "
        f"the greedy trials after the {LATE_TRIAL}th; every setting replays the demonstrations once, in order.",
        "",
        "| setting | last-10 mean | late trials at 200 | " + " | ".join(SHARES.values()) + " |",
        "|---|---:|---:|" + "---:|" * len(SHARES),
    ]
    for name in SETTINGS:
        mine = [run for run in runs if run["name"] == name]
        if not mine:
            continue
        timeouts = f"{sum(r['late_timeouts'] for r in mine)} / {sum(r['late_trials'] for r in mine)}"
        shares = " | ".join(f"{statistics.mean(r[key] for r in mine):.0%}" for key in SHARES)
        lines.append(f"| {name} | {statistics.mean(r['last10'] for r in mine):.1f} | {timeouts} | {shares} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", nargs="+", type=int, default=list(TUNING_SEEDS[:10]))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--settings", nargs="+", choices=list(SETTINGS), default=list(SETTINGS), metavar="NAME")
    parser.add_argument("--results", type=Path, metavar="DIR", help="write DIR/data/diagnose-qlearning.json, its table")
    args = parser.parse_args()
    data = args.results / "data" / "diagnose-qlearning.json" if args.results else None
    kept = json.loads(data.read_text())["runs"] if data and data.exists() else []  # other settings' runs stay
    kept = [r for r in kept if r["name"] not in args.settings and r["seed"] in args.seeds]
    with process_pool(args.workers) as pool:
        runs = kept + list(pool.map(run, [(name, seed) for name in args.settings for seed in args.seeds]))
    table = "diagnose-qlearning.md", "benchmarks/diagnosis/diagnose_qlearning.py:diagnosis_table"
    print(publish({"seeds": args.seeds, "runs": runs}, "diagnose-qlearning.json", *table, args.results))


if __name__ == "__main__":
    main()
