"""``sb3-pwcq compare OUT...``: runs of ``sb3-pwcq train`` side by side, whatever their learners, on the
protocol's counts. What a robot owner runs after training two learners on their robot.

Per learner (the runs' ``--algo``; several seeds of one learner are pooled):

- **last-10 steps**: the mean steps of each run's last 10 greedy trials; with several runs, their IQM and its
  95 % stratified-bootstrap interval (rliable, :mod:`sb3_pwcq.stats`);
- **late trials at the limit**: greedy trials after ``late_episode`` learning episodes (50, as the Figure 2
  tables count them) that hit the env's time limit, over all late trials;
- **exposure** (where the env reports it, ``exposure.csv``): hard ball touches per 100 on-line episodes
  (learning and trials), on-line episodes touching the boards, steps beyond the field lines;
- **env steps to beat the demonstrator**: every env step the robot took (recording, learning, earlier trials)
  before the first trial shorter than the demonstrator's mean; the median over runs ("never" if the median
  run never did).

With two learners or more that each have two runs or more, P(the first learner's run beats another's) on the
last-10 steps, with its interval. The figure: each run's trial steps against the env steps taken, per learner,
with the reference controllers.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_pwcq import builder
from sb3_pwcq.exposure import EPISODE_KINDS, EpisodeExposure, read_exposure_csv, run_summary
from sb3_pwcq.protocol import ExploitationTrial, trial_x
from sb3_pwcq.stats import LATE_EPISODE, first_reaching, last10_mean, late_timeouts, reached_median


class NotARun(ValueError):
    """A folder that holds no run of ``sb3-pwcq train``."""


@dataclass
class TrainedRun:
    """What one ``train`` wrote, as ``compare`` reads it."""

    folder: Path
    learner: str  #: its ``--algo``
    env_id: str
    seed: int
    demo_steps: int
    total_env_steps: int
    trials: list[ExploitationTrial]
    references: dict[str, float]
    demonstrator: str | None  #: the key of ``references`` that is the demonstrator's
    time_limit: int
    exposure: list[EpisodeExposure] = field(default_factory=list)

    @property
    def trial_env_steps(self) -> list[int]:
        return trial_x(self.trials, self.demo_steps)


def read_trained_run(folder: Path) -> TrainedRun:
    """:raises NotARun: if ``folder`` lacks ``run.json`` or ``exploit.csv`` of a finished ``train``"""
    from sb3_pwcq.experiment import RUN_FORMAT, read_trials_csv
    from sb3_pwcq.presets import register_preset

    try:
        record = json.loads((folder / "run.json").read_text())
    except (OSError, ValueError) as error:
        raise NotARun(f"{folder} holds no finished run of sb3-pwcq train (run.json: {error}).") from None
    if not isinstance(record, dict) or record.get("format") != RUN_FORMAT:
        raise NotARun(f"{folder / 'run.json'} is not a run record of sb3-pwcq train ({RUN_FORMAT}).")
    if not (folder / "exploit.csv").is_file():
        raise NotARun(f"{folder} has run.json but no exploit.csv: not a finished run.")
    config = record["config"]
    if config.get("preset"):  # the run's own preset names its demonstrator
        register_preset(config["env_id"], config["preset"], config.get("preset_file") or "the run's preset")
    references_path = folder / "references.json"
    references = json.loads(references_path.read_text()) if references_path.is_file() else {}
    exposure_path = folder / "exposure.csv"
    return TrainedRun(
        folder=folder,
        learner=config["algo"],
        env_id=config["env_id"],
        seed=int(config["seed"]),
        demo_steps=int(record["demo_steps"]),
        total_env_steps=int(record["total_env_steps"]),
        trials=read_trials_csv(folder / "exploit.csv"),
        references=references,
        demonstrator=demonstrator_key(config["env_id"], references),
        time_limit=builder.time_limit(config["env_id"]),
        exposure=read_exposure_csv(exposure_path) if exposure_path.is_file() else [],
    )


def demonstrator_key(env_id: str, references: dict[str, float]) -> str | None:
    """The reference controller that is the preset's demonstrator (``sub_optimal`` on the robot; a run that
    measured its own teacher, ``demonstrator``)."""
    import gymnasium as gym  # noqa: F401  (the registry)

    from sb3_pwcq.presets import DEMONSTRATOR, load_preset

    if DEMONSTRATOR in references:
        return DEMONSTRATOR
    preset = load_preset(builder.controllers_env_id(env_id))
    keys = [k for k, name in preset.reference_controllers.items() if name == preset.demonstration_controller]
    return next((k for k in keys if k in references), None)


# ----------------------------------------------------------------------------------------------- the counts
def last10(run: TrainedRun) -> float:
    return last10_mean([t.steps for t in run.trials])


def late_at_limit(run: TrainedRun, late_episode: int) -> tuple[int, int]:
    return late_timeouts([t.as_row() for t in run.trials], late_episode, run.time_limit)


def steps_to_beat_demonstrator(run: TrainedRun) -> int | None:
    if run.demonstrator is None:
        return None
    rows = [t.as_row() for t in run.trials]
    return first_reaching(rows, run.demo_steps, run.references[run.demonstrator], strictly=True)


def exposure_counts(run: TrainedRun) -> dict[str, float] | None:
    """Hard touches per 100 on-line episodes, episodes touching the boards, steps beyond the lines: the
    learning episodes' and the trials' :func:`sb3_pwcq.exposure.run_summary` together."""
    if not run.exposure:
        return None
    kinds = [run_summary(run.exposure, kind) for kind in EPISODE_KINDS]
    total = {name: sum(kind[name] for kind in kinds) for name in ("episodes", "hard_touches", "wall_episodes")}
    return {
        "hard_per_100": 100.0 * total["hard_touches"] / total["episodes"],
        "board_episodes": float(total["wall_episodes"]),
        "outside_steps": float(sum(kind["outside_steps"] for kind in kinds)),
    }


# ----------------------------------------------------------------------------------------------- the table
COLUMNS = (
    "learner",
    "runs",
    "last-10 steps",
    "late trials at the limit",
    "hard touches / 100 episodes",
    "episodes on the boards",
    "steps beyond the lines",
    "env steps to beat the demonstrator",
)


def by_learner(runs: Sequence[TrainedRun]) -> dict[str, list[TrainedRun]]:
    groups: dict[str, list[TrainedRun]] = {}
    for run in runs:
        groups.setdefault(run.learner, []).append(run)
    return groups


def learner_row(runs: Sequence[TrainedRun], late_episode: int) -> list[str]:
    """One learner's cells of :data:`COLUMNS` (several runs: intervals and medians, see the module)."""
    from rliable import metrics

    from sb3_pwcq.stats import interval

    scores = np.array([last10(run) for run in runs])
    steps = f"{scores[0]:.1f}" if len(runs) == 1 else f"IQM {interval(scores, metrics.aggregate_iqm).format()}"
    timeouts = [late_at_limit(run, late_episode) for run in runs]
    exposures = [exposure_counts(run) for run in runs]

    def exposure(name: str, digits: int) -> str:
        known = [e[name] for e in exposures if e is not None]
        if not known:
            return "not reported"
        value = known[0] if len(known) == 1 else statistics.median(known)
        return f"{value:.{digits}f}" + ("" if len(known) == 1 else " (median)")

    return [
        runs[0].learner,
        str(len(runs)),
        steps,
        f"{sum(t[0] for t in timeouts)} / {sum(t[1] for t in timeouts)}",
        exposure("hard_per_100", 1),
        exposure("board_episodes", 0),
        exposure("outside_steps", 0),
        median_reached([steps_to_beat_demonstrator(run) for run in runs]),
    ]


def median_reached(values: Sequence[int | None]) -> str:
    """:func:`sb3_pwcq.stats.reached_median`'s text, with how many runs got there when there are several."""
    _, text = reached_median(values)
    reached = sum(v is not None for v in values)
    return text if len(values) == 1 else f"{text} ({reached}/{len(values)} runs)"


def improvement_lines(groups: dict[str, list[TrainedRun]]) -> list[str]:
    """P(a run of the first learner has fewer last-10 steps than one of each other), where both have 2+ runs."""
    from sb3_pwcq.stats import probability_of_improvement

    names = [name for name, runs in groups.items() if len(runs) >= 2]
    if len(names) < 2:
        return []
    first = np.array([last10(run) for run in groups[names[0]]])
    lines = []
    for other in names[1:]:
        theirs = np.array([last10(run) for run in groups[other]])
        p = probability_of_improvement(-first, -theirs)
        lines.append(f"P({names[0]} has fewer last-10 steps than {other}) = {p.format(digits=2)}")
    return lines


def comparison(runs: Sequence[TrainedRun], late_episode: int = LATE_EPISODE) -> tuple[list[list[str]], list[str]]:
    """The table's rows (one per learner, in the order first given) and the lines under it."""
    groups = by_learner(runs)
    rows = [learner_row(group, late_episode) for group in groups.values()]
    notes = improvement_lines(groups)

    tasks = sorted({builder.controllers_env_id(run.env_id) for run in runs})  # an id and its action twin: one task
    if len(tasks) > 1:
        notes.append(f"the runs are on different tasks ({', '.join(tasks)}): compare with care")
    return rows, notes


# ----------------------------------------------------------------------------------------------- the figure
def comparison_figure(runs: Sequence[TrainedRun], path: Path) -> Path:
    """Each run's trial steps against the env steps taken before it, coloured by learner, with the reference
    controllers' means."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7.5, 4.2))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for index, (learner, group) in enumerate(by_learner(runs).items()):
        colour = colours[index % len(colours)]
        for number, run in enumerate(group):
            label = f"{learner} ({len(group)} run{'s' if len(group) > 1 else ''})" if number == 0 else None
            xs, ys = run.trial_env_steps, [t.steps for t in run.trials]
            axes.plot(xs, ys, color=colour, alpha=0.8, lw=1.2, marker="o", ms=2.5, label=label)
    references: dict[str, float] = {}
    for run in runs:
        references.update(run.references)
    for name, steps in references.items():
        axes.axhline(steps, color="grey", ls="--", lw=0.8)
        axes.text(0.01, steps, f"{name} {steps:.0f}", transform=axes.get_yaxis_transform(), fontsize=8, color="grey")
    axes.set_xlabel("env steps taken (recording, learning, trials)")
    axes.set_ylabel("greedy trial steps (fewer is better)")
    axes.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def describe(runs: Sequence[TrainedRun]) -> list[str]:
    """One line per run: folder, learner, env, seed, trials, env steps."""
    return [
        f"{run.folder}: {run.learner} on {run.env_id}, seed {run.seed}, {len(run.trials)} trials, "
        f"{run.total_env_steps:,} env steps"
        for run in runs
    ]


def as_records(runs: Sequence[TrainedRun], late_episode: int = LATE_EPISODE) -> list[dict[str, Any]]:
    """Each run's counts as plain data (for a CSV or a test)."""
    records = []
    for run in runs:
        at_limit, late = late_at_limit(run, late_episode)
        records.append(
            {
                "folder": str(run.folder),
                "learner": run.learner,
                "seed": run.seed,
                "last10_steps": last10(run),
                "late_at_limit": at_limit,
                "late_trials": late,
                "steps_to_beat_demonstrator": steps_to_beat_demonstrator(run),
                **(exposure_counts(run) or {}),
            }
        )
    return records
