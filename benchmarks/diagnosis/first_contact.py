"""Why is tuned SAC all or nothing on the kick-off task: does a run learn exactly when its exploration reaches
the ball?

Hypothesis: SAC learns nothing until one of its learning episodes reaches the ball (the only reward above −1
per step is the +10 there), and with the ball 250 cm away, 200 steps of its Gaussian exploration reach it in some
runs and in others never. Refuted if runs that stay at the limit did reach the ball while learning, or if runs
that learn had not reached it before their greedy trials improved.

The measurement, from the committed per-run data alone (``docs/results/data/baselines/``, the Figure 2 kick-off
grid for PWC-Q_LB): an episode ends before the 200-step limit only by reaching the ball (``GoToBallEnv.step``),
so between two greedy trials the learning steps are fewer than 5 × 200 exactly when one of those 5 learning
episodes reached it. Per method × budget: the runs whose learning ever reached the ball, the learning episode
when one first did (median), the runs whose first greedy trial below the demonstrator came after that contact
(of those with both), and the last-10 mean of the runs that did reach it and of those that did not.

    python benchmarks/diagnosis/first_contact.py
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from headline.baselines import OURS, grid_rows, grouped, read_runs

from sb3_pwcq import fair_fight, learners, stats

DATA = Path(__file__).resolve().parents[2] / "docs" / "results" / "data"
CYCLE = (
    fair_fight.EVERY * stats.TIME_LIMIT
)  #: the learning steps between two greedy trials when no episode reaches the ball


def first_contact(trials: list[dict]) -> int | None:
    """The learning episode count at the end of the first cycle that reached the ball; None if none did."""
    before = 0
    for trial in trials:
        if trial["learning_timesteps"] - before < CYCLE:
            return trial["learning_episodes"]
        before = trial["learning_timesteps"]
    return None


def first_below(trials: list[dict], steps: float) -> int | None:
    """The learning episode count of the first greedy trial shorter than ``steps``; None if none was."""
    return next((t["learning_episodes"] for t in trials if t["steps"] < steps), None)


def last10(trials: list[dict]) -> float:
    return stats.last10_mean([t["steps"] for t in trials])


def shown(values: list[float]) -> str:
    return f"{statistics.median(values):.1f} (n={len(values)})" if values else "—"


def main() -> None:
    groups = {("pwcqlb", "own"): grid_rows(DATA), **grouped(read_runs(DATA / OURS), DATA)}
    print(
        "| method | budget | runs | learning reached the ball | first reached by episode (median) "
        "| below the demonstrator only after it | last-10: runs that reached it (median) "
        "| last-10: runs that never did (median) |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    demonstrator = fair_fight.grid_references(DATA)["sub_optimal"]
    for (method, budget), runs in groups.items():
        if not runs:
            continue
        contacts = [first_contact(run["trials"]) for run in runs]
        reached = [last10(run["trials"]) for run, c in zip(runs, contacts, strict=True) if c is not None]
        never = [last10(run["trials"]) for run, c in zip(runs, contacts, strict=True) if c is None]
        episodes = [c for c in contacts if c is not None]
        first = f"{statistics.median(episodes):.0f}" if episodes else "—"
        below = [first_below(run["trials"], demonstrator) for run in runs]
        both = [(c, b) for c, b in zip(contacts, below, strict=True) if c is not None and b is not None]
        after = f"{sum(b >= c for c, b in both)} of {len(both)}"
        label = "PWC-Q_LB" if method == "pwcqlb" else learners.LEARNERS[method].label
        cells = [label, budget, len(runs), len(episodes), f"≤ {first}", after, shown(reached), shown(never)]
        print("| " + " | ".join(map(str, cells)) + " |")


if __name__ == "__main__":
    main()
