"""The Figure 2 grid with and without the speed and separation layer: greedy trials and exposure side by side.

Without: the committed grid (``docs/results/data/figure2-kickoff/``, ``sb3-pwcq reproduce --out
results/figure2``). With: the same grid under ``speed_separation=True``, seeds 0-19, into a folder of its own so
that the two never mix::

    sb3-pwcq reproduce --envs OmniRobotKickoff-v0 OmniRobotKickoffNonStationary-v0 --no-ablations \\
        --env-kwargs '{"speed_separation": true}' --out results/figure2-kickoff-speed-separation
    python benchmarks/headline/speed_separation_grid.py --with results/figure2-kickoff-speed-separation \\
        --results docs/results   # the grid's data to docs/results/data/figure2-kickoff-speed-separation/,
                                 # the table, and benchmarks/figures/speed_separation_grid.png

Per algorithm and id: the last-10 mean steps (IQM over runs, 95 % bootstrap CI), late trials at the limit (after
learning episode 50), hard touches of the ball per 100 on-line episodes (mean over runs, CI), episodes touching the
boards, and P(with the layer better) on last-10 steps, late timeouts and hard touches (a run's score, lower is
better, so each is compared negated).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
from collections import defaultdict
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from rliable import metrics

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import publish  # benchmarks/tables.py: the docs' generated tables

from sb3_pwcq import stats
from sb3_pwcq.reproduce import LABELS

DATA = Path(__file__).resolve().parents[2] / "docs" / "results" / "data"
WITHOUT, WITH = "figure2-kickoff", "figure2-kickoff-speed-separation"
FIGURE = Path(__file__).resolve().parents[1] / "figures" / "speed_separation_grid.png"
GRID_FILES = ("trials.csv", "runs.csv", "exposure.csv", "references.json", "starts.csv")
REPS = 2000


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def per_run(folder: Path) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    """Each (algorithm, id)'s runs, by seed: last-10 steps, late timeouts, hard touches per 100 on-line episodes,
    episodes touching the boards."""
    trials = defaultdict(list)
    for row in rows(folder / "trials.csv"):
        trials[(row["name"], row["env"], row["seed"])].append(row)
    scores: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for run in rows(folder / "runs.csv"):
        key = (run["name"], run["env"])
        mine = sorted(trials[(run["name"], run["env"], run["seed"])], key=lambda t: int(t["index"]))
        episodes = int(run["learning_episodes"]) + int(run["trial_episodes"])
        hard = int(run["learning_hard_touches"]) + int(run["trial_hard_touches"])
        scores[key]["last10"].append(stats.last10_mean([int(t["steps"]) for t in mine]))
        scores[key]["late"].append(stats.late_timeouts(mine)[0])
        scores[key]["hard_per_100"].append(100.0 * hard / episodes)
        scores[key]["boards"].append(int(run["learning_wall_episodes"]) + int(run["trial_wall_episodes"]))
    return {key: {name: np.array(values) for name, values in kinds.items()} for key, kinds in scores.items()}


def compare(without: Path, with_layer: Path) -> dict[str, Any]:
    before, after = per_run(without), per_run(with_layer)
    result = {}
    order = list(LABELS)  # the grid's own order of algorithms, id by id
    for key in sorted(after, key=lambda key: (key[1], order.index(key[0]) if key[0] in order else len(order))):
        if key not in before:
            continue
        off, on = before[key], after[key]
        row: dict[str, Any] = {"runs": [len(off["last10"]), len(on["last10"])]}
        for name, aggregate in (("last10", metrics.aggregate_iqm), ("hard_per_100", metrics.aggregate_mean)):
            for side, values in (("without", off), ("with", on)):
                row[f"{name}_{side}"] = asdict(stats.interval(values[name], aggregate, REPS))
        for name in ("late", "boards"):
            row[f"{name}_without"], row[f"{name}_with"] = int(off[name].sum()), int(on[name].sum())
        for name in ("last10", "late", "hard_per_100", "boards"):  # lower is better: compared negated
            row[f"p_better_{name}"] = asdict(stats.probability_of_improvement(-on[name], -off[name], REPS))
        result[" | ".join(key)] = row
    return result


def interval_text(interval: dict[str, float], digits: int = 1) -> str:
    return f"{interval['value']:.{digits}f} [{interval['low']:.{digits}f}, {interval['high']:.{digits}f}]"


def grid_table(data: Path) -> str:
    result = json.loads((data / "speed-separation-grid.json").read_text())
    lines = [
        "Seeds 0-19, 150 learning episodes, a greedy trial every 5; lower is better everywhere; P(with better): the "
        "chance that a run under the layer beats one without, ties half (a verdict when its CI excludes 0.5).",
        "",
        "| id | algorithm | last-10 steps without | with | P(with better) | late at 200 without / with | P(with "
        "better) | hard touches per 100 episodes without | with | P(with better) | board episodes without / with |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for key, row in result.items():
        name, env = key.split(" | ")
        lines.append(
            f"| `{env}` | {LABELS.get(name, name)} | {interval_text(row['last10_without'])} | "
            f"{interval_text(row['last10_with'])} | {interval_text(row['p_better_last10'], 2)} | "
            f"{row['late_without']} / {row['late_with']} | {interval_text(row['p_better_late'], 2)} | "
            f"{interval_text(row['hard_per_100_without'])} | {interval_text(row['hard_per_100_with'])} | "
            f"{interval_text(row['p_better_hard_per_100'], 2)} | {row['boards_without']} / {row['boards_with']} |"
        )
    return "\n".join(lines) + "\n"


def plot(data: Path, path: Path) -> Path:
    """Last-10 steps against hard touches per 100 on-line episodes, each algorithm with and without the layer (its
    IQM and mean with their 95 % CIs), one panel per id."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    result = json.loads((data / "speed-separation-grid.json").read_text())
    envs = sorted({key.split(" | ")[1] for key in result})
    fig, axes = plt.subplots(1, len(envs), figsize=(6 * len(envs), 4.5), constrained_layout=True, squeeze=False)
    for ax, env in zip(axes[0], envs, strict=True):
        for index, (key, row) in enumerate(item for item in result.items() if item[0].endswith(env)):
            color = f"C{index}"
            for side, marker in (("without", "o"), ("with", "s")):
                x, y = row[f"hard_per_100_{side}"], row[f"last10_{side}"]
                ax.errorbar(
                    x["value"], y["value"], xerr=[[x["value"] - x["low"]], [x["high"] - x["value"]]],
                    yerr=[[y["value"] - y["low"]], [y["high"] - y["value"]]], fmt=marker, color=color,
                    mfc="white" if side == "with" else color, capsize=2,
                    label=f"{LABELS.get(key.split(' | ')[0], key)} ({side} the layer)",
                )
        ax.set(title=env, xlabel="hard touches per 100 on-line episodes", ylabel="last-10 steps (IQM)")
        ax.legend(fontsize=6)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--with", dest="with_layer", type=Path, default=DATA / WITH, help="the grid under the layer")
    parser.add_argument("--without", type=Path, default=DATA / WITHOUT, help="the committed grid without it")
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    if args.results is not None and args.with_layer.resolve() != (args.results / "data" / WITH).resolve():
        target = args.results / "data" / WITH  # the grid's own data, committed beside the comparison
        target.mkdir(parents=True, exist_ok=True)
        for name in GRID_FILES:
            shutil.copy(args.with_layer / name, target / name)
    result = compare(args.without, args.with_layer)
    generator = "benchmarks/headline/speed_separation_grid.py:grid_table"
    print(publish(result, "speed-separation-grid.json", "speed-separation-grid.md", generator, args.results))
    if args.results is not None:
        print(f"wrote {plot(args.results / 'data', FIGURE)}")


if __name__ == "__main__":
    main()
