"""Reproduce the paper's Figure 2 on the simulated robot: ``sb3-pwcq reproduce`` (= ``benchmarks/headline/figure2.py``).

Reads top to bottom: the grid; one demonstration recording per env and seed (60 sub-optimal trials,
reused by every algorithm, as the paper did); every run (150 learning trials, an exploitation trial every
5) on a process pool or Ray; then the aggregate CSV, the tables and the figures.

Nothing finished is lost (see :class:`~sb3_pwcq.scaleout.ResultStore`): each run's CSV
(``OUT/runs/<name>-<env>-s<seed>.csv``) and its record (``OUT/records/runs/``: the run's config, demo
steps, env steps, wall seconds) are written as soon as the run finishes, as are each recording
(``OUT/demos/``) and each env's reference measurements (``OUT/records/prepare/``). Rerun with the same
``--out`` and what finished with the same parameters is read back instead of run: an interrupted grid
loses only its runs in flight. A run that raises does not stop the others; the tables are written for the
runs that finished, then :class:`~sb3_pwcq.scaleout.JobsFailed` lists the failed ones (name, env, seed);
rerun to retry them.

Outputs in ``OUT``: ``trials.csv`` (every exploitation trial of every run), ``aggregate.csv`` (one row per
table row: each interval's value, low and high, and the row's probability of improvement), ``table.md``,
``figure2.png``, rliable's ``performance_profile.png`` and ``intervals-<env>.png``, and ``wheel_fault.png``.
Apart from the wall-clock figures they depend on the runs alone, not on the order the runs finished in.

Table columns, per algorithm and env, over its runs (one per seed; :mod:`sb3_pwcq.stats` says how, with
95 % stratified bootstrap CIs from rliable):
- last-10 IQM and mean: of each run's mean steps over its last 10 exploitation trials;
- late 200-step trials: exploitation trials after learning episode 50 that hit the time limit, and their rate;
- gap closed: ``(sub − learned) / (sub − expert)`` with ``learned`` a run's last-10 mean and ``sub``,
  ``expert`` the reference controllers' mean steps (1 = as good as the expert, 0 = no better than the
  demonstrator, < 0 = worse), averaged over runs;
- P(PWC-Q_LB better) (Figure 2) or P(better than PWC-Q_LB) (ablations): the probability of improvement, for
  the last-10 steps and for the late-timeout rate; a verdict needs its CI to exclude 0.5;
- first trial within 1.2× expert: median over seeds of the first exploitation trial that took at most
  1.2 × the expert's mean steps (— if no seed got there);
- wall: mean seconds per run (each run on one core).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_pwcq import stats
from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.experiment import (
    TwoPhaseConfig,
    env_kwargs_key,
    read_trials_csv,
    record_demonstrations,
    reference_steps,
    run_two_phase,
    trial_from_row,
)
from sb3_pwcq.exposure import COLUMNS as EXPOSURE_COLUMNS
from sb3_pwcq.exposure import read_exposure_csv, row_from_dict, summary_columns, write_exposure_csv
from sb3_pwcq.learners import LEARNERS, TABULAR
from sb3_pwcq.presets import load_preset, register_preset, use_preset_file
from sb3_pwcq.protocol import ExploitationTrial, ExploitationTrials
from sb3_pwcq.scaleout import (
    BACKENDS,
    Grid,
    Job,
    JobFailure,
    JobsFailed,
    ResultStore,
    replacing,
    software_stack,
    write_text_atomically,
)
from sb3_pwcq.stats import LATE_EPISODE, REPORTED_SEEDS, TIME_LIMIT
from sb3_pwcq_envs import ANY_BEARING_IDS, KICKOFF_IDS

ENVS = KICKOFF_IDS  #: the default grid: the paper's task (the kick-off start) on the stationary and the faulty robot
ALGOS = TABULAR  #: the grid's algorithms
LABELS = {
    **{name: LEARNERS[name].label for name in TABULAR},
    "pwcqlb-paper-exact": "PWC-Q_LB, paper-exact (first-index ties; the preset's α, ε, δ)",
    "pwcqlb-earlier-preset": "PWC-Q_LB, paper-exact with the earlier preset's α, ε, δ",
    "pwcqlb-reverse-replay": "PWC-Q_LB + reverse replay, 10 passes (a departure)",
    "pwcqlb-ordinary-eps": "PWC-Q_LB, ordinary ε-greedy (δ = None)",
    "pwcqlb-no-demos": "PWC-Q_LB, no demonstration phase",
    "pwcqlb-demonstrated": "PWC-Q_LB + the demonstrated action in cells without evidence (a departure)",
}
#: ablations the paper lacks, on the stationary env: name → (algo, overrides of TwoPhaseConfig)
PAPER_EXACT = {"demo_replay_order": "chronological", "demo_epochs": 1, "policy_kwargs": {"tie_break": "first"}}
#: the previous preset: the paper's algorithm with α, ε and δ chosen on seeds 0–2 before the learning-level work
EARLIER_PRESET = {
    **PAPER_EXACT,
    "learning_rate": 0.3,
    "visit_decay": 0.8,
    "exploration_initial_eps": 0.3,
    "exploration_final_eps": 0.05,
    "exploration_fraction": 0.5,
    "exploration_delta": [1, 1, 1],
}
#: ablations on the stationary env: name → (algo, overrides of TwoPhaseConfig). The recommended PWC-Q_LB
#: (the preset, whose one departure is the most-visited tie break) beside the paper-exact algorithm, the
#: earlier preset, two other departures (reverse replay; the greedy policy's fallback to the demonstrated
#: action where the table holds no evidence), and the paper's two safety ingredients taken away.
ABLATIONS: dict[str, tuple[str, dict[str, Any]]] = {
    "pwcqlb-paper-exact": ("pwcqlb", {"hyperparameters": PAPER_EXACT}),
    "pwcqlb-earlier-preset": ("pwcqlb", {"hyperparameters": EARLIER_PRESET}),
    "pwcqlb-reverse-replay": ("pwcqlb", {"hyperparameters": {"demo_replay_order": "reverse", "demo_epochs": 10}}),
    "pwcqlb-ordinary-eps": ("pwcqlb", {"hyperparameters": {"exploration_delta": None}}),
    "pwcqlb-no-demos": ("pwcqlb", {"demo_episodes": 0}),
    "pwcqlb-demonstrated": ("pwcqlb", {"hyperparameters": {"policy_kwargs": {"uninformed_action": "demonstrated"}}}),
}


# ----------------------------------------------------------------------------- the jobs (run in workers)
def prepare_job(job: dict[str, Any]) -> dict[str, float] | int:
    """The first stage: one env's reference controllers' mean steps, or one env × seed's recording (saved to
    ``job["path"]``; returns its steps)."""
    if job.get("preset"):
        register_preset(job["env"], job["preset"], job["preset_file"])
    env_kwargs = job.get("env_kwargs", {})
    if job["kind"] == "references":
        return reference_steps(job["env"], n_episodes=job["episodes"], **env_kwargs)
    config = TwoPhaseConfig(
        env_id=job["env"], seed=job["seed"], demo_episodes=job["demo_episodes"], env_kwargs=env_kwargs
    )
    demos = record_demonstrations(config)
    with replacing(Path(job["path"]), ".partial.npz") as temporary:  # .npz: savez would append it
        demos.save(temporary)
    return len(demos)


class StartRecordingTrials(ExploitationTrials):
    """The protocol; also keeps the observation each trial started from (on the robot: where the ball was)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.starts: list[list[float]] = []

    def _run_trial(self, observation: np.ndarray) -> None:
        self.starts.append(np.asarray(observation[0], dtype=float).ravel().tolist())
        super()._run_trial(observation)


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """One run of the two-phase experiment; returns plain data (the same whichever backend ran it)."""
    demos = Demonstrations.load(job["demos"]) if job["demos"] else None
    config = TwoPhaseConfig(**job["config"])
    result = run_two_phase(config, demos, job["references"], protocol_class=StartRecordingTrials)
    return {
        "name": job["name"],
        "env": job["config"]["env_id"],
        "seed": job["config"]["seed"],
        "trials": [trial.as_row() for trial in result.trials],
        "starts": result.protocol.starts,
        "demo_steps": len(demos) if demos is not None else 0,
        "total_env_steps": result.total_env_steps,
        "wall_seconds": result.wall_seconds,
        "exposure": [row.as_row() for row in result.exposure],
        "stack": software_stack(),
    }


#: seconds per run, measured (the Figure 2 grid on the stationary env, 2 workers); the non-stationary env's
#: runs take ~1.1x, a run without demonstrations ~1.1x (31.5 s against 28.6 s). Only the order in which runs
#: are submitted depends on these.
RUN_SECONDS = {"q": 12.6, "qhat": 15.1, "qlb": 11.5, "pwcq": 10.9, "pwcqlb": 10.2}


def expected_seconds(job: dict[str, Any]) -> float:
    """A run's expected length, to submit the longest first: then the pool does not end on one long run
    while the other workers idle."""
    config = job["config"]
    seconds = RUN_SECONDS.get(config["algo"], max(RUN_SECONDS.values()))
    if "NonStationary" in config["env_id"]:
        seconds *= 1.1
    return seconds * 1.1 if config["demo_episodes"] == 0 else seconds


def changes_the_preset(ablation: dict[str, Any], algo: str, env: str) -> bool:
    """Whether an ablation changes anything against ``env``'s preset (one that only sets the preset's own values
    would repeat the preset's runs: an env whose preset already takes a departure has no row for it)."""
    preset = load_preset(env).hyperparameters_for(algo)
    overrides = ablation.get("hyperparameters", {})
    return set(ablation) != {"hyperparameters"} or any(preset.get(key) != value for key, value in overrides.items())


def build_jobs(args: argparse.Namespace, demo_paths: dict[tuple[str, int], str], references: dict) -> list[dict]:
    common = {"demo_episodes": args.demo_episodes, "episodes": args.episodes, "exploit_every": args.exploit_every}
    if args.env_kwargs:  # only then: the committed grids' jobs and records stay as they were
        common["env_kwargs"] = args.env_kwargs
    runs = [(algo, algo, env, {}) for env in args.envs for algo in args.algos]
    if args.ablations:
        env = args.envs[0]
        runs += [
            (name, algo, env, extra)
            for name, (algo, extra) in ABLATIONS.items()
            if changes_the_preset(extra, algo, env)
        ]
    jobs = []
    for name, algo, env, extra in runs:
        for seed in args.seeds:
            config = {**common, "algo": algo, "env_id": env, "seed": seed, **extra, **given_preset(args, env)}
            demos = demo_paths[(env, seed)] if config["demo_episodes"] else ""
            jobs.append({"name": name, "config": config, "demos": demos, "references": references[env]})
    return jobs


# ----------------------------------------------------------------------------- what finished, on disk
TRIAL_FIELDS = list(ExploitationTrial.__dataclass_fields__)


def run_key(job: Job) -> str:
    """A run's name in ``OUT``: ``<name>-<env>-s<seed>``, its env's keyword arguments after the env if any
    (``pwcqlb-OmniRobotKickoff-v0+speed_separation=true-s0``)."""
    config = job["config"]
    return f"{job['name']}-{config['env_id']}{env_kwargs_key(config.get('env_kwargs'))}-s{config['seed']}"


def run_identity(job: Job) -> dict[str, Any]:
    """What a finished run must share with a job to be reused: its config and the preset values it ran with."""
    config = job["config"]
    preset = load_preset(config["env_id"]).hyperparameters_for(config["algo"])
    return {**config, "preset": preset, "counts": "trials; exposure"}  # a record without exposure runs again


class RunStore(ResultStore):
    """Finished runs: the trials in ``OUT/runs/<key>.csv``, the exposure of its on-line episodes in
    ``OUT/exposure/<key>.csv``, the rest of the run's dict in its record.

    A run is reused only if its whole :class:`TwoPhaseConfig` (algorithm, env, seed, demo episodes,
    episodes, exploitation period, hyperparameters) is the same, and so are the env preset's values that
    the constructor fills in (a changed preset reruns the runs it changes); the recording it learned from
    is determined by the same config. The reference measurements are not part of it: they do not change a run.
    """

    def __init__(self, out: Path) -> None:
        super().__init__(out / "records" / "runs", key=run_key, config=run_identity)
        self.runs, self.exposure = out / "runs", out / "exposure"

    def write(self, job: Job, run: dict[str, Any]) -> tuple[dict[str, Any], list[Path]]:
        path = self.runs / f"{run_key(job)}.csv"
        with replacing(path) as temporary, temporary.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=TRIAL_FIELDS)
            writer.writeheader()
            writer.writerows(run["trials"])
        exposure = self.exposure / f"{run_key(job)}.csv"
        exposure.parent.mkdir(parents=True, exist_ok=True)
        with replacing(exposure) as temporary:
            write_exposure_csv([row_from_dict(row) for row in run["exposure"]], temporary)
        return {name: value for name, value in run.items() if name not in ("trials", "exposure")}, [path, exposure]

    def read(self, job: Job, stored: dict[str, Any]) -> dict[str, Any]:
        trials = read_trials_csv(self.runs / f"{run_key(job)}.csv")
        exposure = read_exposure_csv(self.exposure / f"{run_key(job)}.csv")
        return {**stored, "trials": [trial.as_row() for trial in trials], "exposure": [r.as_row() for r in exposure]}

    def describe(self, job: Job) -> str:
        return f"{job['name']} on {job['config']['env_id']}, seed {job['config']['seed']}"


class PrepareStore(ResultStore):
    """Finished recordings (the ``.npz`` in ``OUT/demos/``) and reference measurements (in the record).

    A recording is reused only for the same env, seed and number of demonstration episodes, the
    references only for the same env and number of episodes per controller.
    """

    def __init__(self, out: Path) -> None:
        super().__init__(out / "records" / "prepare", key=prepare_key, config=prepare_config)

    def write(self, job: Job, result: Any) -> tuple[Any, list[Path]]:
        return result, [Path(job["path"])] if job["kind"] == "demos" else []

    def describe(self, job: Job) -> str:
        what = "the reference controllers" if job["kind"] == "references" else f"the recording, seed {job['seed']}"
        return f"{what} on {job['env']}"


def given_preset(args: argparse.Namespace, env: str) -> dict[str, Any]:
    """A job's ``preset`` and ``preset_file`` (what ``--preset`` gave for ``env``), or nothing: the committed
    grids' jobs and records stay as they were."""
    if not getattr(args, "preset_tables", None):
        return {}
    return {"preset": args.preset_tables[env], "preset_file": str(args.preset)}


def with_env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """A preparation job's ``env_kwargs`` (``--env-kwargs``: the recordings and references made under them)."""
    return {"env_kwargs": args.env_kwargs} if getattr(args, "env_kwargs", None) else {}


def prepare_key(job: Job) -> str:
    return f"references-{job['env']}" if job["kind"] == "references" else f"demos-{job['env']}-s{job['seed']}"


def prepare_config(job: Job) -> dict[str, Any]:
    # the path is where the recording goes, not what it is: a moved OUT keeps its recordings
    return {name: value for name, value in job.items() if name != "path"}


# ----------------------------------------------------------------------------- outputs
def write_trials(runs: Sequence[dict[str, Any]], path: Path) -> None:
    """Every run's trials in one CSV, with the run's name, env, seed and demo steps on each row."""
    with replacing(path) as temporary, temporary.open("w", newline="") as handle:
        all_rows = csv.DictWriter(handle, fieldnames=["name", "env", "seed", "demo_steps", *TRIAL_FIELDS])
        all_rows.writeheader()
        for run in runs:
            ids = {"name": run["name"], "env": run["env"], "seed": run["seed"], "demo_steps": run["demo_steps"]}
            all_rows.writerows({**ids, **row} for row in run["trials"])


RUN_FIELDS = ["name", "env", "seed", "demo_steps", "total_env_steps", "wall_seconds"]
#: runs.csv's exposure columns (sb3_pwcq.exposure.summary_columns) and the software each run ran on
RUN_EXPOSURE_FIELDS = [*summary_columns([]), "stack"]
START_FIELDS = ["name", "env", "seed", "index", "start"]


def write_starts(runs: Sequence[dict[str, Any]], path: Path) -> None:
    """Where every trial started: its first observation, the values separated by spaces (on the robot:
    the ball's distance in cm and its angle in degrees)."""
    with replacing(path) as temporary, temporary.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=START_FIELDS)
        writer.writeheader()
        for run in runs:
            for index, start in enumerate(run.get("starts", []), 1):
                ids = {"name": run["name"], "env": run["env"], "seed": run["seed"]}
                writer.writerow({**ids, "index": index, "start": " ".join(repr(value) for value in start)})


def read_starts(path: Path) -> dict[tuple[str, str, int], list[list[float]]]:
    """:func:`write_starts`' file, by run: each trial's first observation, in trial order."""
    starts: dict[tuple[str, str, int], list[list[float]]] = {}
    with path.open(newline="") as handle:
        for row in csv.DictReader(handle):
            starts.setdefault((row["name"], row["env"], int(row["seed"])), []).append(
                [float(value) for value in row["start"].split()]
            )
    return starts


def write_grid_data(runs: Sequence[dict[str, Any]], references: dict[str, dict[str, float]], out: Path) -> None:
    """What the tables are made of, and nothing else: ``trials.csv``, ``runs.csv`` (one row per run: its env
    steps, wall seconds, exposure summed over its learning episodes and over its trials, and the software it ran
    on), ``exposure.csv`` (every on-line episode's exposure), ``starts.csv`` (where each trial started) and
    ``references.json`` (each env's reference controllers' mean steps)."""
    write_trials(runs, out / "trials.csv")
    write_starts(runs, out / "starts.csv")
    write_exposure(runs, out / "exposure.csv")
    with replacing(out / "runs.csv") as temporary, temporary.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=RUN_FIELDS + RUN_EXPOSURE_FIELDS, extrasaction="ignore")
        writer.writeheader()
        for run in runs:
            exposure = [row_from_dict(row) for row in run.get("exposure", [])]
            writer.writerow({**run, **summary_columns(exposure)})
    write_text_atomically(out / "references.json", json.dumps(references, indent=1) + "\n")


def write_exposure(runs: Sequence[dict[str, Any]], path: Path) -> None:
    """Every run's on-line episodes' exposure (:mod:`sb3_pwcq.exposure`) in one CSV, with the run's name, env
    and seed on each row."""
    with replacing(path) as temporary, temporary.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["name", "env", "seed", *EXPOSURE_COLUMNS])
        writer.writeheader()
        for run in runs:
            ids = {"name": run["name"], "env": run["env"], "seed": run["seed"]}
            writer.writerows({**ids, **row} for row in run.get("exposure", []))


def read_grid_data(folder: Path) -> tuple[list[dict[str, Any]], dict[str, dict[str, float]]]:
    """The runs (with their trials) and references :func:`write_grid_data` wrote, as :func:`run_job` made them."""
    trials: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    with (folder / "trials.csv").open(newline="") as handle:
        for row in csv.DictReader(handle):
            trials.setdefault((row["name"], row["env"], int(row["seed"])), []).append(trial_from_row(row).as_row())
    exposure = read_exposure(folder / "exposure.csv")
    with (folder / "runs.csv").open(newline="") as handle:
        runs = [
            {
                "name": row["name"],
                "env": row["env"],
                "seed": int(row["seed"]),
                "demo_steps": int(row["demo_steps"]),
                "total_env_steps": int(row["total_env_steps"]),
                "wall_seconds": float(row["wall_seconds"]),
                "trials": trials[(row["name"], row["env"], int(row["seed"]))],
                "exposure": exposure.get((row["name"], row["env"], int(row["seed"])), []),
                "stack": row.get("stack", ""),
            }
            for row in csv.DictReader(handle)
        ]
    return runs, json.loads((folder / "references.json").read_text())


def read_exposure(path: Path) -> dict[tuple[str, str, int], list[dict[str, Any]]]:
    """:func:`write_exposure`'s file by run (empty for a grid made before exposure was counted)."""
    exposure: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    if path.is_file():
        with path.open(newline="") as handle:
            for row in csv.DictReader(handle):
                key = (row["name"], row["env"], int(row["seed"]))
                exposure.setdefault(key, []).append(row_from_dict(row).as_row())
    return exposure


def run_scores(runs: Sequence[dict[str, Any]]) -> stats.RunScores:
    """The per-run scores of one setting's runs, in seed order; late trials are those after learning episode
    :data:`LATE_EPISODE`."""
    runs = sorted(runs, key=lambda run: run["seed"])
    early = [sum(row["learning_episodes"] <= LATE_EPISODE for row in run["trials"]) for run in runs]
    curves = [[row["steps"] for row in run["trials"]] for run in runs]
    return stats.RunScores.from_curves(curves, early, TIME_LIMIT)


def first_within(runs: Sequence[dict[str, Any]], expert: float | None) -> str:
    """The median over seeds of the first exploitation trial within 1.2× the expert's steps."""
    firsts = [
        next((row["index"] for row in run["trials"] if expert and row["steps"] <= 1.2 * expert), None) for run in runs
    ]
    reached = [first for first in firsts if first is not None]
    return f"{statistics.median(reached):.0f} ({len(reached)}/{len(runs)} seeds)" if reached else "—"


class Report:
    """The grid's statistics, each computed once (the bootstraps are the slow part): per setting and env its
    :class:`~sb3_pwcq.stats.Summary`, between two settings their :class:`~sb3_pwcq.stats.Improvement`."""

    def __init__(self, runs: Sequence[dict[str, Any]], references: dict[str, dict[str, float]], reps: int) -> None:
        self.runs, self.references, self.reps = runs, references, reps
        self._scores: dict[tuple[str, str], stats.RunScores | None] = {}
        self._summaries: dict[tuple[str, str], stats.Summary] = {}
        self._improvements: dict[tuple[str, str, str], stats.Improvement] = {}

    def mine(self, name: str, env: str) -> list[dict[str, Any]]:
        return [run for run in self.runs if run["name"] == name and run["env"] == env]

    def scores(self, name: str, env: str) -> stats.RunScores | None:
        if (name, env) not in self._scores:
            mine = self.mine(name, env)
            self._scores[(name, env)] = run_scores(mine) if mine else None
        return self._scores[(name, env)]

    def summary(self, name: str, env: str) -> stats.Summary:
        if (name, env) not in self._summaries:
            self._summaries[(name, env)] = stats.summarize(self.scores(name, env), self.references[env], self.reps)
        return self._summaries[(name, env)]

    def improvement(self, better: str, than: str, env: str) -> stats.Improvement | None:
        """P(``better`` beats ``than``) on ``env``; None if either has no run or they are the same."""
        if better == than or self.scores(better, env) is None or self.scores(than, env) is None:
            return None
        if (better, than, env) not in self._improvements:
            self._improvements[(better, than, env)] = stats.improvement(
                self.scores(better, env), self.scores(than, env), self.reps
            )
        return self._improvements[(better, than, env)]


def comparison(name: str, reference: str, tested_first: bool) -> tuple[str, str]:
    """Who is tested against whom in a table row: the reference against the row (the Figure 2 table asks
    whether PWC-Q_LB beats each algorithm), or the row against the reference (an ablation against the preset)."""
    return (reference, name) if tested_first else (name, reference)


def markdown_table(
    report: Report, names: Sequence[str], envs: Sequence[str], reference: str, tested_first: bool
) -> str:
    """Per env, a row per setting: its summary with CIs, and the probability of improvement between the row and
    ``reference`` (P(reference better than the row) if ``tested_first``, else P(row better than reference))."""
    who = LABELS.get(reference, reference)
    p_header = f"P({who} better)" if tested_first else f"P(better than {who})"
    header = [
        *stats.SUMMARY_COLUMNS,
        f"{p_header}: last-10 steps",
        f"{p_header}: late 200-step rate",
        "first trial ≤ 1.2× expert",
        "wall s/run",
    ]
    lines = []
    for env in envs:
        present = [name for name in names if report.scores(name, env) is not None]
        seeds = sorted({run["seed"] for run in report.runs if run["env"] == env})
        refs = ", ".join(f"{k} {v:.1f}" for k, v in report.references[env].items())
        lines += [f"**{env}** — seeds {seeds}; reference controllers: {refs}", ""]
        if not present:
            lines += ["No run finished.", ""]
            continue
        lines += ["| algorithm | " + " | ".join(header) + " |", "|---|" + "---:|" * len(header)]
        for name in present:
            p = report.improvement(*comparison(name, reference, tested_first), env)
            mine = report.mine(name, env)
            cells = [
                *stats.summary_cells(report.summary(name, env)),
                *(stats.improvement_cells(p) if p else ["—", "—"]),
                first_within(mine, report.references[env].get("expert")),
                f"{statistics.mean(run['wall_seconds'] for run in mine):.1f}",
            ]
            lines.append(f"| {LABELS.get(name, name)} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_aggregate(report: Report, tables: Sequence[tuple[str, Sequence[str], Sequence[str], str, bool]], path: Path):
    """One row per table row (setting and env): its summary's intervals (value, low, high) and the probability of
    improvement of the table's comparison; no wall-clock figure, so the same runs give the same bytes."""
    rows = []
    for table, names, envs, reference, tested_first in tables:
        for env in envs:
            for name in names:
                if report.scores(name, env) is None:
                    continue
                better, than = comparison(name, reference, tested_first)
                p = report.improvement(better, than, env)
                row = {"table": table, "name": name, "env": env, **stats.summary_record(report.summary(name, env))}
                row.update({"p_better": better if p else "", "p_than": than if p else ""})
                row.update(stats.improvement_record(p, "p") if p else {})
                rows.append(row)
    fields = list(dict.fromkeys(field for row in rows for field in row)) or ["table", "name", "env"]
    with replacing(path) as temporary, temporary.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields, restval="")
        writer.writeheader()
        writer.writerows(rows)


def plot_intervals(report: Report, algos: Sequence[str], envs: Sequence[str], out: Path) -> list[Path]:
    """rliable's performance profiles (one panel per env) and interval estimates (one figure per env) of the
    algorithms."""
    from sb3_pwcq.plots import plot_interval_estimates, plot_performance_profiles

    thresholds = np.linspace(0, TIME_LIMIT, 201)
    panels, written = [], []
    for env in envs:
        present = [algo for algo in algos if report.scores(algo, env) is not None]
        if not present:
            continue
        scores = {LABELS.get(algo, algo): report.scores(algo, env) for algo in present}
        profiles, cis = stats.performance_profiles(scores, thresholds, report.reps)
        panels.append((env, profiles, cis, report.references[env]))
        points, intervals = {}, {}
        for algo in present:
            summary = report.summary(algo, env)
            estimates = [summary.iqm, summary.mean, summary.timeout_rate.scaled(100)]
            points[LABELS.get(algo, algo)] = np.array([e.value for e in estimates])
            intervals[LABELS.get(algo, algo)] = np.array([[e.low for e in estimates], [e.high for e in estimates]])
        title = f"{env}: 95 % stratified bootstrap CIs over {summary.n_runs} runs"
        path = out / f"intervals-{env}.png"
        written.append(plot_interval_estimates(points, intervals, INTERVAL_METRICS, path, title))
    if panels:
        path = out / "performance_profile.png"
        written.append(plot_performance_profiles([p[:3] for p in panels], thresholds, path, [p[3] for p in panels]))
    return written


INTERVAL_METRICS = ("last-10 IQM (steps)", "last-10 mean (steps)", "late 200-step trials (%)")


def plot_figure2(runs: Sequence[dict[str, Any]], algos: Sequence[str], envs: Sequence[str], references, path: Path):
    """One panel per algorithm (rows: envs): every seed a thin line, the mean a thick one, reference lines."""
    from sb3_pwcq.plots import draw_references, plt

    fig, axes = plt.subplots(
        len(envs),
        len(algos),
        figsize=(3.2 * len(algos), 2.8 * len(envs)),
        sharey=True,
        squeeze=False,
        constrained_layout=True,
    )
    for row, env in enumerate(envs):
        for col, algo in enumerate(algos):
            ax, mine = axes[row][col], [r for r in runs if r["name"] == algo and r["env"] == env]
            curves = [[t["steps"] for t in run["trials"]] for run in mine]
            for curve in curves:
                ax.plot(range(1, len(curve) + 1), curve, color="tab:blue", alpha=0.3, linewidth=0.8)
            if curves:
                length = min(map(len, curves))
                mean = np.mean([c[:length] for c in curves], axis=0)
                ax.plot(range(1, length + 1), mean, color="tab:blue", linewidth=2, label="mean of seeds")
            draw_references(ax, references[env], TIME_LIMIT)
            ax.set_title(f"{LABELS.get(algo, algo)}" + (f"\n{env}" if col == 0 else ""), fontsize=9)
            ax.set_xlabel("exploitation trial", fontsize=8)
            if col == 0:
                ax.set_ylabel("steps")
    axes[0][-1].legend(fontsize=6, loc="upper right")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fault_learning_episode(fault_after: int, every: int) -> int:
    """The first learning episode that runs with the wheel fault, counting the env's resets as
    ``run_two_phase`` makes them: one seeding reset, learn()'s reset, then one per episode and per trial."""
    resets, learning_episode = 2, 1
    while resets <= fault_after:
        resets += 1 + (learning_episode % every == 0)  # the episode's auto-reset, and the trial's
        learning_episode += 1
    return learning_episode


def plot_fault(runs: Sequence[dict[str, Any]], env: str, every: int, path: Path, references) -> bool:
    """Exploitation steps around the wheel fault: PWC-Q_LB against Q-learning on the non-stationary env."""
    from sb3_pwcq.plots import draw_references, plt

    fault_after = gym.spec(env).kwargs.get("wheel_fault_after_episodes")
    if fault_after is None:
        return False
    fault = fault_learning_episode(fault_after, every)
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for algo, color in (("q", "tab:purple"), ("pwcqlb", "tab:blue")):
        mine = [r for r in runs if r["name"] == algo and r["env"] == env]
        if not mine:
            continue
        episodes = [t["learning_episodes"] for t in mine[0]["trials"]]
        for run in mine:
            ax.plot(episodes, [t["steps"] for t in run["trials"]], color=color, alpha=0.25, linewidth=0.8)
        mean = np.mean([[t["steps"] for t in run["trials"]] for run in mine], axis=0)
        ax.plot(episodes, mean, color=color, linewidth=2, label=f"{LABELS[algo]} (mean of {len(mine)} seeds)")
    ax.axvline(fault, color="black", linestyle="-.", linewidth=1, label=f"wheel loses grip (ep. {fault})")
    draw_references(ax, references, TIME_LIMIT)
    ax.set(xlabel="learning episodes", ylabel="exploitation-trial steps", title=f"Wheel fault on {env}")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


# ----------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-pwcq reproduce", description=__doc__.splitlines()[0])
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--envs", nargs="+", default=list(ENVS))
    parser.add_argument("--seeds", nargs="+", type=int, default=list(REPORTED_SEEDS), help="default: 0-19")
    parser.add_argument("--demo-episodes", type=int, default=60)
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--exploit-every", type=int, default=5)
    parser.add_argument("--reference-episodes", type=int, default=20, help="episodes per reference controller")
    parser.add_argument("--no-ablations", dest="ablations", action="store_false", help="skip the ablation runs")
    parser.add_argument("--backend", default="local", choices=BACKENDS)
    parser.add_argument("--address", help="Ray cluster address (with --backend ray)")
    parser.add_argument("--workers", type=int, help="parallel workers (default: all cores)")
    parser.add_argument("--out", type=Path, default=Path("results/figure2"))
    parser.add_argument(
        "--preset", type=Path, metavar="FILE", help="a preset (TOML) for every id of --envs, instead of the shipped"
    )
    parser.add_argument(
        "--env-kwargs",
        type=json.loads,
        default={},
        help="JSON keyword arguments of every env, e.g. '{\"speed_separation\": true}' (in every run's key)",
    )
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument(
        "--bootstrap-reps", type=int, default=stats.REPS, help="bootstrap replications per confidence interval"
    )
    return parser


def prepare(grid: Grid, args: argparse.Namespace, demo_paths: dict[tuple[str, int], str]) -> dict[str, dict]:
    """The first stage: the reference controllers' mean steps per env, and one recording per env and seed
    (into ``demo_paths``); returns the references. A failure here stops the grid before its runs (which
    need both); what finished is kept."""
    jobs: dict[tuple, dict[str, Any]] = {
        ("references", env): {
            "kind": "references",
            "env": env,
            "episodes": args.reference_episodes,
            **given_preset(args, env),
            **with_env_kwargs(args),
        }
        for env in args.envs
    }
    if args.demo_episodes:
        for (env, seed), path in demo_paths.items():
            jobs[("demos", env, seed)] = {
                "kind": "demos",
                "env": env,
                "seed": seed,
                "demo_episodes": args.demo_episodes,
                "path": path,
                **given_preset(args, env),
                **with_env_kwargs(args),
            }
    results = PrepareStore(args.out).map(grid, prepare_job, list(jobs.values()), "references, demos")
    failures = [result for result in results if isinstance(result, JobFailure)]
    if failures:
        hint = f"No run started; what finished is saved: rerun with --out {args.out} after the fix."
        raise JobsFailed(failures, len(results), "recordings and reference measurements", hint)
    prepared = dict(zip(jobs, results, strict=True))
    # in the preset's order: a record read back from disk has its keys sorted
    return {env: in_preset_order(env, prepared[("references", env)]) for env in args.envs}


def in_preset_order(env: str, references: dict[str, float]) -> dict[str, float]:
    """The reference controllers' steps in the order the env's preset lists them."""
    order = list(load_preset(env).reference_controllers)
    return dict(sorted(references.items(), key=lambda item: order.index(item[0]) if item[0] in order else len(order)))


def run_all(grid: Grid, jobs: Sequence[Job], out: Path) -> tuple[list[dict[str, Any]], list[JobFailure], int]:
    """Every run not finished before, longest first; returns the finished runs (in job order), the
    failures and how many runs were read back from ``out``."""
    store = RunStore(out)
    order = sorted(range(len(jobs)), key=lambda i: expected_seconds(jobs[i]), reverse=True)
    by_index = dict(zip(order, store.map(grid, run_job, [jobs[i] for i in order], "runs"), strict=True))
    results = [by_index[i] for i in range(len(jobs))]
    runs = [result for result in results if not isinstance(result, JobFailure)]
    return runs, [result for result in results if isinstance(result, JobFailure)], store.skipped


def write_outputs(args: argparse.Namespace, runs: list[dict], references: dict, summary: str) -> bool:
    """``trials.csv`` (every trial of every run), ``aggregate.csv`` (the intervals), ``table.md`` (also
    printed), ``figure2.png``, rliable's ``performance_profile.png`` and ``intervals-<env>.png`` and, with two
    envs, ``wheel_fault.png``; returns whether the wheel-fault figure was drawn.

    Everything but the wall-clock figures depends on the runs alone, not on the order they finished in."""
    runs = sorted(runs, key=lambda run: (run["name"], run["env"], run["seed"]))
    report = Report(runs, references, args.bootstrap_reps)
    write_grid_data(runs, references, args.out)
    tables = [("figure2", list(args.algos), args.envs, "pwcqlb", True)]
    if args.ablations:
        tables.append(("ablations", ablation_names(runs), args.envs[:1], "pwcqlb", False))
    texts = [markdown_table(report, names, envs, reference, first) for _, names, envs, reference, first in tables]
    write_aggregate(report, tables, args.out / "aggregate.csv")
    plot_figure2(runs, args.algos, args.envs, references, args.out / "figure2.png")
    plot_intervals(report, args.algos, args.envs, args.out)
    fault_plotted = len(args.envs) > 1 and plot_fault(
        runs, args.envs[1], args.exploit_every, args.out / "wheel_fault.png", references[args.envs[1]]
    )
    text = f"# Figure 2 reproduction\n\n{summary}\n\n{STATISTICS_NOTE}\n\n{texts[0]}\n"
    if len(texts) > 1:
        text += f"\n## Ablations\n\n{texts[1]}\n"
    write_text_atomically(args.out / "table.md", text)
    print(text)
    return fault_plotted


def ablation_names(runs: Sequence[dict[str, Any]]) -> list[str]:
    """The ablation table's rows that have runs: the preset, the ablations, then PWC-Q and Q̂ for scale."""
    return [name for name in ("pwcqlb", *ABLATIONS, "pwcq", "qhat") if any(run["name"] == name for run in runs)]


# ----------------------------------------------------------------------------- the docs' tables
# ``benchmarks/tables.py`` makes them from the committed copy of a grid's data (``write_grid_data``), one folder per
# task: ``cp results/figure2/{trials.csv,runs.csv,starts.csv,references.json} docs/results/data/figure2-kickoff/``.
#: each task's grid folder in the docs' data: the paper's task (the default grid) and the any-bearing one
FIGURE2_DATA = {KICKOFF_IDS: "figure2-kickoff", ANY_BEARING_IDS: "figure2"}


def grid_report(data: Path, task: tuple[str, str] = KICKOFF_IDS) -> Report:
    """The Figure 2 grid of ``task`` (its two env ids) from its folder of the docs' data."""
    runs, references = read_grid_data(data / FIGURE2_DATA[task])
    return Report(runs, references, stats.REPS)


def task_of(env: str) -> tuple[str, str]:
    return next(task for task in FIGURE2_DATA if env in task)


def figure2_table(data: Path, env: str = KICKOFF_IDS[0]) -> str:
    return markdown_table(grid_report(data, task_of(env)), ALGOS, [env], "pwcqlb", tested_first=True)


def figure2_nonstationary_table(data: Path) -> str:
    return figure2_table(data, KICKOFF_IDS[1])


def any_bearing_table(data: Path) -> str:
    return figure2_table(data, ANY_BEARING_IDS[0])


def any_bearing_nonstationary_table(data: Path) -> str:
    return figure2_table(data, ANY_BEARING_IDS[1])


def ablations_table(data: Path, task: tuple[str, str] = KICKOFF_IDS) -> str:
    report = grid_report(data, task)
    return markdown_table(report, ablation_names(report.runs), task[:1], "pwcqlb", tested_first=False)


def any_bearing_ablations_table(data: Path) -> str:
    return ablations_table(data, ANY_BEARING_IDS)


#: where the ball starts, by the absolute angle of the trial's first observation (deg): the any-bearing task's breakdown
START_SECTORS = {
    "ahead (< 45°)": (0.0, 45.0),
    "side (45–135°)": (45.0, 135.0),
    "behind (≥ 135°)": (135.0, 181.0),
}


def start_sector(angle_deg: float) -> str:
    return next(name for name, (low, high) in START_SECTORS.items() if low <= abs(angle_deg) < high)


def start_bearing_table(data: Path, env: str = ANY_BEARING_IDS[0]) -> str:
    """The any-bearing task's late trials by where the ball started (``starts.csv`` of its grid): per algorithm
    and sector, the trials, their mean steps and how many hit the limit."""
    folder = data / FIGURE2_DATA[task_of(env)]
    runs, _ = read_grid_data(folder)
    starts = read_starts(folder / "starts.csv")
    header = " | ".join(f"{sector}: mean steps · at 200" for sector in START_SECTORS)
    lines = [
        f"`{env}`: the exploitation trials after learning episode {LATE_EPISODE} by the ball's angle at the trial's "
        "start (its first observation), over the seeds' runs.",
        "",
        f"| | {header} |",
        "|---|" + "---:|" * len(START_SECTORS),
    ]
    for name in ALGOS:
        by_sector: dict[str, list[int]] = {sector: [] for sector in START_SECTORS}
        for run in runs:
            key = (run["name"], run["env"], run["seed"])
            if run["name"] != name or run["env"] != env or key not in starts:
                continue
            for row, start in zip(run["trials"], starts[key], strict=True):
                if row["learning_episodes"] > LATE_EPISODE:
                    by_sector[start_sector(start[1])].append(row["steps"])
        if not any(by_sector.values()):
            continue
        cells = [
            f"{statistics.mean(steps):.1f} · {sum(s >= TIME_LIMIT for s in steps)} / {len(steps)}" if steps else "—"
            for steps in by_sector.values()
        ]
        lines.append(f"| {LABELS[name]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def headline_table(data: Path) -> str:
    """The README's table: PWC-Q_LB against Q-learning and the reference controllers, on the paper's task and on
    the any-bearing one, each on the stationary and the faulty robot (one column per env id)."""
    reports = {env: grid_report(data, task) for task in (KICKOFF_IDS, ANY_BEARING_IDS) for env in task}
    lines = [
        "| last-10 steps: IQM [95 % CI] · late trials at 200 | " + " | ".join(f"`{env}`" for env in reports) + " |",
        "|---|" + "---:|" * len(reports),
    ]
    for controller, label in (
        ("sub_optimal", "sub-optimal controller (the demonstrator)"),
        ("expert", "expert controller"),
    ):
        lines.append(
            f"| {label} | " + " | ".join(f"{r.references[e][controller]:.1f}" for e, r in reports.items()) + " |"
        )
    for name in ("q", "pwcqlb"):
        cells = []
        for env, report in reports.items():
            summary = report.summary(name, env)
            cells.append(f"{summary.iqm.format(1)} · {summary.late_timeouts} / {summary.late_trials}")
        lines.append(f"| {LABELS[name]} | " + " | ".join(cells) + " |")
    gaps = [report.summary("pwcqlb", env).gap.format(2) for env, report in reports.items()]
    lines.append("| PWC-Q_LB: gap closed, sub-optimal → expert | " + " | ".join(gaps) + " |")
    p = [report.improvement("pwcqlb", "q", env) for env, report in reports.items()]
    lines.append(
        "| P(PWC-Q_LB better than Q-learning): steps · late timeouts | "
        + " | ".join(f"{i.steps.format(2)} · {i.timeouts.format(2)}" for i in p if i is not None)
        + " |"
    )
    return "\n".join(lines) + "\n"


STATISTICS_NOTE = (
    "Per run (seed): the mean steps of its last 10 exploitation trials, and its late trials (after learning "
    f"episode {LATE_EPISODE}) at the {TIME_LIMIT}-step limit. Over runs: IQM and mean with 95 % stratified "
    "bootstrap CIs, and probabilities of improvement P(X better than Y) with theirs (rliable; see "
    "`sb3_pwcq.stats`). A comparison is decided only when its CI excludes 0.5."
)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the grid (skipping what finished before in ``--out``) and write its outputs.

    :raises JobsFailed: after writing the outputs of the finished runs, if some runs raised
    """
    args = build_parser().parse_args(argv)
    start = time.perf_counter()
    # the file's tables go with every job, so that a worker in another process or machine has them
    args.preset_tables = {env: use_preset_file(args.preset, env) for env in args.envs} if args.preset else {}
    (args.out / "runs").mkdir(parents=True, exist_ok=True)
    (args.out / "demos").mkdir(exist_ok=True)
    grid_options = {
        "backend": args.backend,
        "workers": args.workers,
        "address": args.address,
        "show_progress": not args.no_progress,
    }
    demo_paths = {
        (env, seed): str(args.out / "demos" / f"{env}-s{seed}.npz") for env in args.envs for seed in args.seeds
    }
    with Grid(**grid_options) as grid:
        references = prepare(grid, args, demo_paths)
        jobs = build_jobs(args, demo_paths, references)
        runs, failures, reused = run_all(grid, jobs, args.out)
    wall = time.perf_counter() - start

    summary = f"{len(runs)} runs, {sum(r['total_env_steps'] for r in runs)} env steps, wall {wall:.0f} s " + (
        f"({args.backend} backend, {args.workers or 'all'} workers)"
    )
    if reused:
        summary += f"; {reused} of them read back from an earlier invocation, not rerun"
    if failures:
        summary += "\n\n**Failed** (not in the tables): " + "; ".join(failure.job for failure in failures)
    fault_plotted = write_outputs(args, runs, references, summary)
    if failures:
        hint = f"The other runs are saved; rerun with --out {args.out} to run only what did not finish."
        raise JobsFailed(failures, len(jobs), "runs", hint)
    return {
        "runs": runs,
        "wall_seconds": wall,
        "fault_plot": fault_plotted,
        "references": references,
        "reused_runs": reused,
    }


if __name__ == "__main__":
    main()
