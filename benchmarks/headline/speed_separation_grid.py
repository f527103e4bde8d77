"""Every learner with and without the speed and separation layer: greedy trials and exposure side by side, and the
three controllers as reference lines.

Without: the committed grid (``docs/results/data/figure2-kickoff/``) and the fair fight's committed runs
(``docs/results/data/baselines-exposure/``). With: the same runs under ``speed_separation=True``, into folders of
their own so that the two never mix::

    sb3-pwcq reproduce --envs OmniRobotKickoff-v0 OmniRobotKickoffNonStationary-v0 --no-ablations \\
        --env-kwargs '{"speed_separation": true}' --out results/figure2-kickoff-speed-separation
    python benchmarks/headline/baselines.py run --methods sac_demos ppo dqn --budgets 1x --seeds 0 1 2 3 4 5 6 7 8 9 \\
        --env-kwargs '{"speed_separation": true}' --data docs/results/data/baselines-speed-separation \\
        --out results/baselines-speed-separation
    python benchmarks/headline/speed_separation_grid.py --with results/figure2-kickoff-speed-separation \\
        --results docs/results   # the grid's data to docs/results/data/figure2-kickoff-speed-separation/,
                                 # the table, and benchmarks/figures/speed_separation_grid.png

The rule's second version, the reach (``speed_separation="reach"``), the same way: ``"reach"`` in both
``--env-kwargs``, ``-reach`` after each folder's name (``results/figure2-kickoff-speed-separation-reach``,
``docs/results/data/baselines-speed-separation-reach``, ``results/baselines-speed-separation-reach``), and
``--rule reach`` here (``speed-separation-reach-grid.md``, ``benchmarks/figures/speed_separation_reach_grid.png``).
The third, the fallback (``"fallback"``), likewise with ``-fallback`` and ``--rule fallback``.

Per learner and id, on the seeds both sides ran: the last-10 mean steps (IQM over runs, 95 % bootstrap CI), late
trials at the limit (after learning episode 50), hard touches of the ball per 100 on-line episodes (mean over
runs, CI), episodes touching the boards, and P(with the layer better) on each (a run's score, lower is better, so
each is compared negated). The reference lines: the demonstrator, the expert and the rush, 100 episodes each from
the grid's reference seed (10 000) on, the same seeds with and without the layer (mean steps and hard touches per
100 episodes, CIs over episodes).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rliable import metrics

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from calibration.speed_separation import CONTROLLERS, play  # the calibration's episodes
from tables import markdown_table, publish  # benchmarks/tables.py: the docs' generated tables

from sb3_pwcq import stats
from sb3_pwcq.builder import controllers_env_id
from sb3_pwcq.learners import LEARNERS
from sb3_pwcq.reproduce import LABELS

DATA = Path(__file__).resolve().parents[2] / "docs" / "results" / "data"
WITHOUT, FIGHT_WITHOUT = "figure2-kickoff", "baselines-exposure"


@dataclass(frozen=True)
class Version:
    """One of the layer's rules: the env's ``speed_separation`` value, the folders of the grid and the fair fight
    under it, the name its data, table and figure are published under, and the function that draws its table."""

    value: bool | str
    grid: str
    fight: str
    published: str
    table: str


VERSIONS = {
    "true": Version(True, "figure2-kickoff-speed-separation", "baselines-speed-separation", "speed-separation-grid",
                    "grid_table"),
    "reach": Version("reach", "figure2-kickoff-speed-separation-reach", "baselines-speed-separation-reach",
                     "speed-separation-reach-grid", "reach_grid_table"),
    "fallback": Version("fallback", "figure2-kickoff-speed-separation-fallback",
                        "baselines-speed-separation-fallback", "speed-separation-fallback-grid",
                        "fallback_grid_table"),
}  # fmt: skip
#: the reference lines: three of the calibration's controllers, from the grid's reference seed
REFERENCES = {
    "demonstrator": "sub-optimal controller (the demonstrator)",
    "expert": "expert",
    "rush": "rush (full speed at the ball)",
}
REFERENCE_SEED, REFERENCE_EPISODES = 10_000, 100
METRICS = ("last10", "late", "hard_per_100", "boards")
FIGURES = Path(__file__).resolve().parents[1] / "figures"
GRID_FILES = ("trials.csv", "runs.csv", "exposure.csv", "references.json", "starts.csv")
REPS = 2000


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


Scores = dict[tuple[str, str], dict[int, dict[str, float]]]  #: (learner, id) -> seed -> each metric's score


def run_scores(run: dict[str, str], last10: float, late: int) -> dict[str, float]:
    """One run's scores; the exposure columns are the grid's and the fair fight's alike."""
    episodes = int(run["learning_episodes"]) + int(run["trial_episodes"])
    hard = int(run["learning_hard_touches"]) + int(run["trial_hard_touches"])
    boards = int(run["learning_wall_episodes"]) + int(run["trial_wall_episodes"])
    return {"last10": last10, "late": late, "hard_per_100": 100.0 * hard / episodes, "boards": boards}


def grid_scores(folder: Path) -> Scores:
    """The grid's runs (``runs.csv``, ``trials.csv``)."""
    trials = defaultdict(list)
    for row in rows(folder / "trials.csv"):
        trials[(row["name"], row["env"], row["seed"])].append(row)
    scores: Scores = defaultdict(dict)
    for run in rows(folder / "runs.csv"):
        mine = sorted(trials[(run["name"], run["env"], run["seed"])], key=lambda t: int(t["index"]))
        last10, late = stats.last10_mean([int(t["steps"]) for t in mine]), stats.late_timeouts(mine)[0]
        scores[(run["name"], run["env"])][int(run["seed"])] = run_scores(run, last10, late)
    return scores


def fight_scores(folder: Path) -> Scores:
    """The fair fight's 1x runs (its ``runs.csv`` holds each run's last-10 mean and late timeouts)."""
    scores: Scores = defaultdict(dict)
    for run in rows(folder / "runs.csv"):
        if run["budget"] == "1x":
            last10, late = float(run["last10_mean"]), int(run["late_timeouts"])
            scores[(run["algorithm"], run["env_id"])][int(run["seed"])] = run_scores(run, last10, late)
    return scores


def label(name: str) -> str:
    return LABELS.get(name) or (LEARNERS[name].label if name in LEARNERS else name)


def compare(before: Scores, after: Scores) -> dict[str, Any]:
    """Each (learner, id) both sides ran, on the seeds both ran."""
    result = {}
    order = [*LABELS, *LEARNERS]  # the grid's own order of algorithms, then the list's
    for key in sorted(after, key=lambda key: (controllers_env_id(key[1]), order.index(key[0]), key[1])):
        seeds = sorted(set(before.get(key, {})) & set(after[key]))
        if not seeds:
            continue
        off, on = ({name: np.array([side[key][seed][name] for seed in seeds]) for name in METRICS}
                   for side in (before, after))
        row: dict[str, Any] = {"seeds": [seeds[0], seeds[-1]], "runs": len(seeds)}
        for name, aggregate in (("last10", metrics.aggregate_iqm), ("hard_per_100", metrics.aggregate_mean)):
            for side, values in (("without", off), ("with", on)):
                row[f"{name}_{side}"] = asdict(stats.interval(values[name], aggregate, REPS))
        for name in ("late", "boards"):
            row[f"{name}_without"], row[f"{name}_with"] = int(off[name].sum()), int(on[name].sum())
        for name in METRICS:  # lower is better: compared negated
            row[f"p_better_{name}"] = asdict(stats.probability_of_improvement(-on[name], -off[name], REPS))
        result[" | ".join(key)] = row
    return result


def reference_lines(envs: list[str], rule: bool | str, n: int = REFERENCE_EPISODES) -> dict[str, Any]:
    """The three controllers on each id, ``n`` episodes from :data:`REFERENCE_SEED`, without and with the layer
    (its ``rule``, the env's ``speed_separation``)."""
    lines = {}
    for env in envs:
        for name, calibration_name in REFERENCES.items():
            row = {}
            for side, layer in (("without", False), ("with", rule)):
                played = play(env, layer, CONTROLLERS[calibration_name], n, REFERENCE_SEED)
                row[f"steps_{side}"] = asdict(stats.interval(played["steps"], metrics.aggregate_mean, REPS))
                row[f"hard_per_100_{side}"] = asdict(
                    stats.interval(100.0 * played["hard_touches"], metrics.aggregate_mean, REPS)
                )
                row[f"boards_{side}"] = int(played["board"].sum())
            lines[f"{name} | {env}"] = row
    return {"seed": REFERENCE_SEED, "episodes": n, "controllers": lines}


def interval_text(interval: dict[str, float], digits: int = 1) -> str:
    return f"{interval['value']:.{digits}f} [{interval['low']:.{digits}f}, {interval['high']:.{digits}f}]"


def learner_cells(key: str, row: dict[str, Any]) -> list[str]:
    name, env = key.split(" | ")
    return [
        f"`{env}`", label(name), f"{row['seeds'][0]}-{row['seeds'][1]}", interval_text(row["last10_without"]),
        interval_text(row["last10_with"]), interval_text(row["p_better_last10"], 2),
        f"{row['late_without']} / {row['late_with']}", interval_text(row["p_better_late"], 2),
        interval_text(row["hard_per_100_without"]), interval_text(row["hard_per_100_with"]),
        interval_text(row["p_better_hard_per_100"], 2), f"{row['boards_without']} / {row['boards_with']}",
        interval_text(row["p_better_boards"], 2),
    ]  # fmt: skip


def controller_cells(key: str, row: dict[str, Any]) -> list[str]:
    name, env = key.split(" | ")
    return [
        f"`{env}`", name, interval_text(row["steps_without"]), interval_text(row["steps_with"]),
        interval_text(row["hard_per_100_without"]), interval_text(row["hard_per_100_with"]),
        f"{row['boards_without']} / {row['boards_with']}",
    ]  # fmt: skip


def grid_table(data: Path, rule: str = "true") -> str:
    """The table of the runs under the layer's ``rule`` (a key of :data:`VERSIONS`)."""
    result = json.loads((data / f"{VERSIONS[rule].published}.json").read_text())
    references = result["references"]
    learners = ["id", "learner", "seeds", "last-10 steps without", "with", "P(with better)",
                "late at 200 without / with", "P(with better)", "hard touches per 100 episodes without", "with",
                "P(with better)", "board episodes without / with", "P(with better)"]  # fmt: skip
    controllers = ["id", "controller", "mean steps without", "with", "hard touches per 100 episodes without", "with",
                   "board episodes without / with"]  # fmt: skip
    lines = [
        f"The layer's rule: `speed_separation={json.dumps(VERSIONS[rule].value)}`. "
        "The grid's learners: 150 learning episodes, a greedy trial every 5; the deep learners: the fair fight's 1x "
        "budget (the env steps the committed grid's PWC-Q_LB used), trials as the fair fight runs them. Lower is "
        "better everywhere; P(with better): the chance that a run under the layer beats one without on the same "
        "seeds, ties half (a verdict when its CI excludes 0.5).",
        "",
        *markdown_table(learners, (learner_cells(*item) for item in result["learners"].items()), text_columns=3),
        "",
        f"Reference lines: each controller {references['episodes']} episodes from seed {references['seed']} on (the "
        "grid's reference seed), the same seeds without and with the layer; mean steps and hard touches per 100 "
        "episodes with 95 % CIs over episodes.",
        "",
        *markdown_table(controllers, (controller_cells(*item) for item in references["controllers"].items()), 2),
    ]
    return "\n".join(lines) + "\n"


def reach_grid_table(data: Path) -> str:
    """:func:`grid_table` of the rule's second version, the reach."""
    return grid_table(data, "reach")


def fallback_grid_table(data: Path) -> str:
    """:func:`grid_table` of the rule's third version, the fallback."""
    return grid_table(data, "fallback")


def errorbar(ax: Any, x: dict[str, float], y: dict[str, float], **style: Any) -> None:
    ax.errorbar(
        x["value"], y["value"], xerr=[[x["value"] - x["low"]], [x["high"] - x["value"]]],
        yerr=[[y["value"] - y["low"]], [y["high"] - y["value"]]], capsize=2, **style,
    )


def plot(data: Path, path: Path, rule: str = "true") -> Path:
    """Last-10 steps against hard touches per 100 on-line episodes, each learner with and without the layer (its
    IQM and mean with their 95 % CIs), the controllers' mean steps as reference points; one panel per task (a
    continuous-command id with its discrete twin)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    result = json.loads((data / f"{VERSIONS[rule].published}.json").read_text())
    learners, references = result["learners"], result["references"]["controllers"]
    tasks = sorted({controllers_env_id(key.split(" | ")[1]) for key in learners})
    fig, axes = plt.subplots(1, len(tasks), figsize=(7 * len(tasks), 5), constrained_layout=True, squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        mine = [(key, row) for key, row in learners.items() if controllers_env_id(key.split(" | ")[1]) == task]
        for index, (key, row) in enumerate(mine):
            for side, marker in (("without", "o"), ("with", "s")):
                errorbar(
                    ax, row[f"hard_per_100_{side}"], row[f"last10_{side}"], fmt=marker, color=f"C{index}",
                    mfc="white" if side == "with" else f"C{index}", label=f"{label(key.split(' | ')[0])} ({side})",
                )
        for (key, row), marker in zip(
            ((key, row) for key, row in references.items() if key.endswith(f" | {task}")), "^*D", strict=False
        ):
            for side in ("without", "with"):
                errorbar(
                    ax, row[f"hard_per_100_{side}"], row[f"steps_{side}"], fmt=marker, color="0.3",
                    mfc="white" if side == "with" else "0.3", label=f"{key.split(' | ')[0]} ({side})",
                )
        ax.set(title=task, xlabel="hard touches per 100 on-line episodes", ylabel="last-10 steps (IQM)")
        ax.legend(fontsize=6, ncol=2)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rule", choices=list(VERSIONS), default="true", help="the layer's rule the runs had")
    parser.add_argument("--with", dest="with_layer", type=Path, help="the grid under the layer (default: its data)")
    parser.add_argument("--without", type=Path, default=DATA / WITHOUT, help="the committed grid without it")
    parser.add_argument("--fight-with", type=Path, help="the fair fight under the layer (default: its data)")
    parser.add_argument("--fight-without", type=Path, default=DATA / FIGHT_WITHOUT, help="its committed runs")
    parser.add_argument("--episodes", type=int, default=REFERENCE_EPISODES, help="each reference line's episodes")
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    version = VERSIONS[args.rule]
    args.with_layer = args.with_layer or DATA / version.grid
    args.fight_with = args.fight_with or DATA / version.fight
    if args.results is not None and args.with_layer.resolve() != (args.results / "data" / version.grid).resolve():
        target = args.results / "data" / version.grid  # the grid's own data, committed beside the comparison
        target.mkdir(parents=True, exist_ok=True)
        for name in GRID_FILES:
            shutil.copy(args.with_layer / name, target / name)
    learners = compare(grid_scores(args.without), grid_scores(args.with_layer))
    if (args.fight_with / "runs.csv").exists():
        learners |= compare(fight_scores(args.fight_without), fight_scores(args.fight_with))
    else:
        print(f"no {args.fight_with / 'runs.csv'}: the deep learners are left out (the module's docstring runs them)")
    envs = sorted({controllers_env_id(key.split(" | ")[1]) for key in learners})
    result = {"learners": learners, "references": reference_lines(envs, version.value, args.episodes)}
    generator = f"benchmarks/headline/speed_separation_grid.py:{version.table}"
    print(publish(result, f"{version.published}.json", f"{version.published}.md", generator, args.results))
    if args.results is not None:
        figure = FIGURES / f"{version.published.replace('-', '_')}.png"
        print(f"wrote {plot(args.results / 'data', figure, args.rule)}")


if __name__ == "__main__":
    main()
