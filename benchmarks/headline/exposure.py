"""What the robot goes through while it learns, for every learner of the Figure 2 grid and of the fair fight, with
the reference controllers beside them: the exposure tables and the cumulative figure.

The data are the committed runs' on-line episodes (every learning episode and every greedy trial, counted by
:class:`sb3_pwcq.callbacks.ExposureMonitor` from the env's ``info["exposure"]``):

- the grid: ``docs/results/data/figure2-kickoff/exposure.csv`` (``sb3-pwcq reproduce --out results/figure2``,
  five algorithms × seeds 0-19 on both kick-off ids);
- the fair fight: ``docs/results/data/baselines-exposure/exposure/<method>-1x-s<seed>.csv`` (``python
  benchmarks/headline/baselines.py run --methods ... --budgets 1x --data docs/results/data/baselines-exposure``: the
  committed fair-fight runs were made on another machine and do not reproduce here trial for trial);
- the controllers: ``docs/results/data/exposure-references.json`` (``benchmarks/calibration/exposure_references.py``).

Per run, over its whole on-line phase: episodes at the 200-step limit, hard touches per 100 episodes and per
1,000 env steps (SAC + recording takes about twice the episodes in the same steps), episodes touching the
boards, steps beyond the field lines, and the 95th percentile of its episodes' farthest distance from their
start. Each is a mean over runs with its 95 % stratified-bootstrap CI (rliable; counts are mostly small
integers, so the mean, not the IQM), and P(PWC-Q_LB safer): the probability that a PWC-Q_LB run has fewer than
a run of the other learner (a tie counts one half; a verdict needs the CI to exclude 0.5). The paper's claim,
"reach the termination condition without touching the ball", is the share of late greedy trials (after
learning episode 50) that reach the ball with no touch of it.

    python benchmarks/headline/exposure.py figure   # benchmarks/figures/exposure.png
    python benchmarks/tables.py            # the tables (docs/results/exposure-*.md)
"""

from __future__ import annotations

import argparse
import csv
import json
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from rliable import metrics

from sb3_pwcq import stats
from sb3_pwcq.exposure import EpisodeExposure, read_exposure_csv, row_from_dict
from sb3_pwcq.reproduce import ALGOS, FIGURE2_DATA, LABELS, LATE_EPISODE
from sb3_pwcq_envs import KICKOFF_IDS

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "results" / "data"
FIGURE = ROOT / "benchmarks" / "figures" / "exposure.png"
REFERENCE = "pwcqlb"  #: the learner every other is compared with
#: the fair fight's runs made with exposure counted (on this project's current machine: they part from the committed
#: fair-fight runs, made on another, at trial 2 or 3; docs/exposure.md)
DEEP_DATA = "baselines-exposure"
DEEP_LABELS = {"ppo": "PPO", "dqn": "DQN", "sac": "SAC", "sac_demos": "SAC + recording"}
CONTROLLER_LABELS = {"SuboptimalController": "sub-optimal controller", "ExpertController": "expert controller"}
Runs = list[list[EpisodeExposure]]


# ----------------------------------------------------------------------------------------------- the data
def grid_runs(data: Path, env_id: str) -> dict[str, Runs]:
    """The grid's runs on ``env_id`` by algorithm (its five, not the ablations), each its episodes in order."""
    runs: dict[tuple[str, int], list[EpisodeExposure]] = {}
    path = data / FIGURE2_DATA[KICKOFF_IDS] / "exposure.csv"
    if not path.is_file():
        return {}
    with path.open(newline="") as handle:
        for row in csv.DictReader(handle):
            if row["env"] == env_id and row["name"] in ALGOS:
                runs.setdefault((row["name"], int(row["seed"])), []).append(row_from_dict(row))
    by_algo: dict[str, Runs] = {}
    for (name, _), episodes in sorted(runs.items(), key=lambda item: (item[0][0], item[0][1])):
        by_algo.setdefault(name, []).append(episodes)
    return {name: by_algo[name] for name in ALGOS if name in by_algo}


def deep_runs(data: Path, budget: str = "1x") -> dict[str, Runs]:
    """The fair fight's runs at ``budget`` that were made with exposure, by method."""
    folder = data / DEEP_DATA / "exposure"
    found: dict[str, Runs] = {}
    for method in DEEP_LABELS:
        paths = sorted(folder.glob(f"{method}-{budget}-s*.csv"), key=lambda p: int(p.stem.rpartition("-s")[2]))
        if paths:
            found[method] = [read_exposure_csv(path) for path in paths]
    return found


def controller_rows(data: Path, env_id: str) -> dict[str, list[dict]]:
    references = json.loads((data / "exposure-references.json").read_text(encoding="utf-8"))
    return references["episodes"].get(env_id, {})


# ----------------------------------------------------------------------------------------------- per run
def per_run(runs: Runs, measure: Callable[[list[EpisodeExposure]], float]) -> np.ndarray:
    return np.array([measure(episodes) for episodes in runs], dtype=np.float64)


def hard_per_100_episodes(episodes: Sequence[EpisodeExposure]) -> float:
    return 100.0 * sum(e.hard_touches for e in episodes) / len(episodes)


def hard_per_1000_steps(episodes: Sequence[EpisodeExposure]) -> float:
    return 1000.0 * sum(e.hard_touches for e in episodes) / sum(e.steps for e in episodes)


def late_clean_reach(episodes: Sequence[EpisodeExposure]) -> float:
    """The share of late trials (after learning episode 50) that reached the ball without touching it."""
    learning, late = 0, []
    for e in episodes:
        learning += e.kind == "learning"
        if e.kind == "trial" and learning > LATE_EPISODE:
            late.append(e)
    return sum(bool(e.success) and e.ball_touches == 0 for e in late) / len(late) if late else float("nan")


#: the counts of the table: name, per-run measure, digits (fewer is safer for every one of them)
MEASURES: list[tuple[str, Callable[[Sequence[EpisodeExposure]], float], int]] = [
    ("episodes at 200", lambda eps: sum(e.at_limit for e in eps), 1),
    ("hard touches / 100 episodes", hard_per_100_episodes, 2),
    ("hard touches / 1,000 steps", hard_per_1000_steps, 3),
    ("episodes touching the boards", lambda eps: sum(e.wall_touch_steps > 0 for e in eps), 1),
    ("steps beyond the lines", lambda eps: sum(e.outside_steps for e in eps), 1),
    ("farthest, 95th pct (m)", lambda eps: float(np.percentile([e.max_distance_m for e in eps], 95)), 2),
]


# ----------------------------------------------------------------------------------------------- the tables
def learners(data: Path, env_id: str, continuous_twin: bool) -> list[tuple[str, Runs]]:
    rows = [(LABELS[name], runs) for name, runs in grid_runs(data, env_id).items()]
    if continuous_twin:  # the fair fight ran on the paper's task only
        rows += [(f"{DEEP_LABELS[m]} (1x)", runs) for m, runs in deep_runs(data).items()]
    return rows


def controller_line(name: str, episodes: list[dict]) -> str:
    rows = [row_from_dict(e) for e in episodes]
    cells = [f"{measure(rows):.{digits}f}" for _, measure, digits in MEASURES]
    clean = 100 * sum(bool(r.success) and r.ball_touches == 0 for r in rows) / len(rows)
    return f"| {CONTROLLER_LABELS[name]} | {len(rows)} episodes | " + " | ".join(cells) + f" | {clean:.0f} |"


def exposure_table(data: Path, env_id: str, continuous_twin: bool) -> str:
    """Per learner: each count's mean over runs [95 % CI]; then P(PWC-Q_LB safer) on each, one row per learner."""
    rows = learners(data, env_id, continuous_twin)
    names = [name for name, _, _ in MEASURES]
    untouched = "late trials reaching the ball untouched %"
    lines = ["| method | runs | " + " | ".join([*names, untouched]) + " |", "|---|---:|" + "---:|" * (len(names) + 1)]
    lines += [controller_line(name, eps) for name, eps in controller_rows(data, env_id).items()]
    for label, runs in rows:
        cells = [stats.interval(per_run(runs, m), metrics.aggregate_mean).format(d) for _, m, d in MEASURES]
        cells.append(stats.interval(100 * per_run(runs, late_clean_reach), metrics.aggregate_mean).format(0))
        lines.append(f"| {label} | {len(runs)} | " + " | ".join(cells) + " |")
    reference = dict(rows).get(LABELS[REFERENCE])
    if reference is not None and len(rows) > 1:
        lines += [
            "",
            f"P(PWC-Q_LB safer than …) on `{env_id}`: the probability that a PWC-Q_LB run has fewer (a tie counts "
            "one half; above 0.5 with its CI: PWC-Q_LB safer, below: the other), and for the late trials that "
            "reach the ball untouched, more.",
            "",
            "| than | " + " | ".join([*names, untouched]) + " |",
            "|---|" + "---:|" * (len(names) + 1),
        ]
        for label, runs in rows:
            if runs is reference:
                continue
            cells = [
                stats.probability_of_improvement(-per_run(reference, m), -per_run(runs, m)).format(2)
                for _, m, _ in MEASURES
            ]
            ours, theirs = per_run(reference, late_clean_reach), per_run(runs, late_clean_reach)
            cells.append(stats.probability_of_improvement(ours, theirs).format(2))
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    note = (
        f"\nOn `{env_id}`, every on-line episode of each run: learning episodes and greedy trials. The controllers' "
        "rows are their reference episodes from the trial start (`benchmarks/calibration/exposure_references.py`); "
        "a hard touch closes faster than 0.5 m/s, chosen from them alone (docs/exposure.md).\n"
    )
    return "\n".join(lines) + "\n" + note


def exposure_kickoff_table(data: Path) -> str:
    return exposure_table(data, "OmniRobotKickoff-v0", continuous_twin=True)


def exposure_kickoff_nonstationary_table(data: Path) -> str:
    return exposure_table(data, "OmniRobotKickoffNonStationary-v0", continuous_twin=False)


# ----------------------------------------------------------------------------------------------- the figure
def cumulative(runs: Runs, count: Callable[[EpisodeExposure], int], grid: np.ndarray) -> np.ndarray:
    """Per run, the count summed over its episodes up to each env step of ``grid`` (an episode counts at its end)."""
    curves = []
    for episodes in runs:
        ends = np.array([e.env_steps for e in episodes])
        totals = np.cumsum([count(e) for e in episodes])
        index = np.searchsorted(ends, grid, side="right") - 1
        curves.append(np.where(index >= 0, totals[np.clip(index, 0, None)], 0))
    return np.array(curves, dtype=np.float64)


def plot(data: Path, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = learners(data, "OmniRobotKickoff-v0", continuous_twin=True)
    end = max(e.env_steps for _, runs in rows for episodes in runs for e in episodes[-1:])
    grid = np.linspace(0, end, 200)
    counts = [
        ("hard touches of the ball", lambda e: e.hard_touches),
        ("episodes touching the boards", lambda e: int(e.wall_touch_steps > 0)),
    ]
    figure, axes = plt.subplots(1, 2, figsize=(11, 4))
    for axis, (title, count) in zip(axes, counts, strict=True):
        for label, runs in rows:
            curves = cumulative(runs, count, grid)
            mean = curves.mean(axis=0)
            low, high = np.percentile(curves, [25, 75], axis=0)
            (line,) = axis.plot(grid, mean, label=f"{label} ({len(runs)} runs)")
            axis.fill_between(grid, low, high, color=line.get_color(), alpha=0.15)
        axis.set_title(f"{title}, cumulative")
        axis.set_ylabel("mean over runs (band: quartiles)")
        axis.set_xlabel("on-line env steps (learning and trials)")
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    figure.suptitle("What the robot goes through while it learns: OmniRobotKickoff-v0 (the deep learners: its twins)")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", choices=["figure", "print"])
    parser.add_argument("--data", type=Path, default=DATA)
    args = parser.parse_args()
    if args.command == "figure":
        print(f"wrote {plot(args.data, FIGURE)}")
    else:
        print(exposure_kickoff_table(args.data))
        print(exposure_kickoff_nonstationary_table(args.data))


if __name__ == "__main__":
    main()
