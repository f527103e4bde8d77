"""SB3's deep learners against PWC-Q_LB on the paper's task, under the paper's protocol (issue 26).

Question: given the robot's env steps of a PWC-Q_LB run (1×, demonstrations included) or ten times that (10×),
how good are the greedy exploitation trials of a tuned deep learner, and how much robot time does it take to
beat the demonstrator or to come within 1.2× the expert?

The methods are the deep learners of :data:`sb3_pwcq.learners.LEARNERS` (``ppo``, ``sac``, ``td3``, ``dqn``,
``sac_demos``, ``pwc_dqn``): one env (one robot) per run, a greedy trial every 5 learning episodes, every env
step counted in the budget (recording, learning, trials). The budget is computed from the Figure 2 kick-off
grid's committed data (:func:`sb3_pwcq.fair_fight.budget_steps`); the hyperparameters are each method's tuned YAML
(``sb3_pwcq/zoo_hyperparams/baselines_<method>.yml``, written by ``sb3-pwcq tune --write-yaml``). A run
without one is refused, unless ``--untuned`` (SB3's defaults; its data then go to ``OUT/data``, not the docs).

    python benchmarks/headline/baselines.py run --plan --workers 2              # the bars' runs (PLAN), longest first
    python benchmarks/headline/baselines.py run --methods sac --budgets 1x --seeds 0 1 2 --workers 2
    python benchmarks/headline/baselines.py report                              # table and figure from the data
    python benchmarks/headline/baselines.py throughput --seconds 30             # env steps/s per method and net
    python benchmarks/headline/baselines.py check --methods sac_demos --seeds 0 1 --trials 10  # reproduced here?

Resumable, and nothing finished is lost: each run's record and trials CSV (``OUT/records/``, ``OUT/runs/``) are
written when it finishes, and a rerun with the same ``--out`` skips what finished with the same config
(:class:`~sb3_pwcq.scaleout.ResultStore`); a run also checkpoints every ``--checkpoint-every`` env
steps into ``OUT/work/<run>/`` and a rerun continues it from there, bit-identical to an uninterrupted run.
Stop it with Ctrl-C (or kill it) at any time. Each finished run is published at once into ``--data``
(``docs/results/data/baselines/``): its row of ``runs.csv`` and its ``trials/<run>.csv`` (one row per
exploitation trial, with ``env_steps``: the robot's env steps when the trial began). ``report`` then renders
``docs/results/deep-baselines.md`` (``benchmarks/tables.py``, as every docs table) and
``benchmarks/figures/baselines.png``.

A seed's run is bit-identical on one machine and software stack, not necessarily across them: torch's matrix products go
through MKL, which picks its kernels by CPU, and a deep learner's runs part from the first difference in a float
(``MKL_CBWR=COMPATIBLE``, another kernel path, parts sac_demos' seed 0 at its second trial). ``check`` reruns the
first trials of committed runs and names the trial where they part; it prints the stack it ran on. Trials at the
time limit after learning episodes at the limit agree whatever the floats: a run that never reaches the ball in
them checks little, and ``check`` says how many of the trials it compared ended below the limit.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import multiprocessing
import os
import platform
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_pwcq import builder, fair_fight, learners, stats, tuned
from sb3_pwcq.experiment import read_trials_csv, trial_from_row
from sb3_pwcq.exposure import read_exposure_csv, row_from_dict, write_exposure_csv
from sb3_pwcq.protocol import BudgetedTrials, ExploitationTrial, trial_x
from sb3_pwcq.scaleout import Grid, Job, JobFailure, ResultStore, replacing, software_stack

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))  # tables.py: the docs' tables, imported where used
DATA = ROOT / "docs" / "results" / "data"  #: the docs' data folder (the grid's data and ours)
OURS = "baselines"  #: our folder in it
#: the 1x runs made again on this project's current machine with exposure counted (docs/exposure.md): they part
#: from the committed runs, made on another machine, so they are published beside them
HERE = "baselines-exposure"
FIGURE = ROOT / "benchmarks" / "figures" / "baselines.png"
TABLE = "deep-baselines.md"
TRIAL_FIELDS = [*ExploitationTrial.__dataclass_fields__, "env_steps"]
#: env steps/s per worker (two workers on this 2-core machine), to submit the longest runs first
SPEED = {"ppo": 700.0, "dqn": 400.0, "pwc_dqn": 400.0, "sac": 60.0, "td3": 80.0, "sac_demos": 25.0, "td3_demos": 30.0}


# ----------------------------------------------------------------------------------------------- the runs to make
def hyperparameters_for(method: str, untuned: bool) -> tuple[dict[str, Any], str]:
    """The method's tuned values and where they come from; SB3's defaults with ``untuned``."""
    if untuned:
        return {}, "untuned: SB3's defaults"
    record = tuned.read_tuned(method)
    if record is None:
        raise SystemExit(
            f"{method} has no tuned hyperparameters ({tuned.hyperparams_file(method)}): run "
            f"sb3-pwcq tune --algo {method} --budget ... --write-yaml first (docs/deep.md), or pass --untuned (SB3's "
            "defaults, not published)."
        )
    source = f"{tuned.hyperparams_file(method).name}: study {record['study']}, best of {record['trials']} trials"
    return dict(record["hyperparameters"]), source


def planned(args: argparse.Namespace) -> list[fair_fight.RunSpec]:
    """The runs asked for: ``--plan`` (the bars, :data:`sb3_pwcq.fair_fight.PLAN`) or methods × budgets × seeds."""
    if args.env_kwargs and args.data is None:  # never into the committed runs' folder
        raise SystemExit(
            "--env-kwargs: give --data a folder of its own (e.g. docs/results/data/baselines-speed-separation)"
        )
    if args.plan:
        wanted = [(method, budget, range(n)) for (method, budget), n in fair_fight.PLAN.items()]
    else:
        wanted = [(method, budget, args.seeds) for method in args.methods for budget in args.budgets]
    specs = []
    for method, budget, seeds in wanted:
        hyperparameters, source = hyperparameters_for(method, args.untuned)
        steps = fair_fight.budget_steps(args.grid_data, budget) if args.budget_steps is None else args.budget_steps
        specs += [
            fair_fight.RunSpec(
                method, seed, budget, steps, hyperparameters, source, args.demo_episodes, env_kwargs=args.env_kwargs
            )
            for seed in seeds
        ]
    return specs


def expected_seconds(spec: fair_fight.RunSpec) -> float:
    return spec.budget / SPEED.get(spec.method, 50.0)


# ----------------------------------------------------------------------------------------------- running them
def as_data(spec: fair_fight.RunSpec) -> dict[str, Any]:
    """A spec as a job carries it to a spawned worker (plain data; :class:`~sb3_pwcq.fair_fight.RunSpec` again
    there)."""
    return {**spec.__dict__, "hyperparameters": dict(spec.hyperparameters), "env_kwargs": dict(spec.env_kwargs)}


def run_job(job: Job) -> dict[str, Any]:
    """One run (in a worker): continues from its checkpoint in ``job["work"]`` if there is one."""
    spec = fair_fight.RunSpec(**job["spec"])
    result = fair_fight.run(spec, Path(job["work"]), job["checkpoint_every"])
    return {
        "summary": result.summary(),
        "trials": [trial.as_row() for trial in result.trials],
        "exposure": [row.as_row() for row in result.exposure],
    }


class RunStore(ResultStore):
    """Finished runs: trials in ``OUT/runs/<run>.csv``, the summary in the record; each is published into the
    data folder as it finishes."""

    def __init__(self, out: Path, data: Path) -> None:
        super().__init__(out / "records", key=lambda job: job["key"], config=lambda job: job["config"])
        self.runs, self.exposure, self.data = out / "runs", out / "exposure", data

    def write(self, job: Job, result: dict[str, Any]) -> tuple[dict[str, Any], list[Path]]:
        path, exposure = self.runs / f"{job['key']}.csv", self.exposure / f"{job['key']}.csv"
        exposure.parent.mkdir(parents=True, exist_ok=True)
        write_trials(result["trials"], int(result["summary"]["demo_steps"]), path)
        with replacing(exposure) as temporary:
            write_exposure_csv([row_from_dict(row) for row in result["exposure"]], temporary)
        return result["summary"], [path, exposure]

    def read(self, job: Job, stored: dict[str, Any]) -> dict[str, Any]:
        trials = [t.as_row() for t in read_trials_csv(self.runs / f"{job['key']}.csv")]
        exposure = [r.as_row() for r in read_exposure_csv(self.exposure / f"{job['key']}.csv")]
        return {"summary": stored, "trials": trials, "exposure": exposure}

    def save(self, job: Job, result: dict[str, Any]) -> None:
        super().save(job, result)
        publish([result], self.data)


def write_trials(trials: Sequence[dict[str, Any]], offset: int, path: Path) -> None:
    """A run's trials, one row each, with the env steps the robot had taken when it began."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as temporary, temporary.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=TRIAL_FIELDS)
        writer.writeheader()
        for row, x in zip(trials, trial_x(trials, offset), strict=True):
            writer.writerow({**row, "env_steps": x})


def run_all(specs: Sequence[fair_fight.RunSpec], args: argparse.Namespace) -> list[Any]:
    """Every run not finished before, longest first, on ``--workers`` processes."""
    store = RunStore(args.out, args.data)
    jobs = [
        {
            "key": spec.key,
            "config": {**spec.config(), "counts": "trials, exposure"},  # a record without exposure runs again
            "spec": as_data(spec),
            "work": str(args.out / "work" / spec.key),
            "checkpoint_every": args.checkpoint_every,
        }
        for spec in sorted(specs, key=expected_seconds, reverse=True)
    ]
    print(f"{len(jobs)} runs on {args.workers} workers (os.nice {os.nice(0)}); out {args.out}, data {args.data}")
    with Grid("local", args.workers, show_progress=not args.no_progress) as grid:
        results = store.map(grid, run_job, jobs, "baseline runs")
    # every run of the command into --data, those read back too (each finished one was published as it ended)
    publish([r for r in results if not isinstance(r, JobFailure)], args.data)
    failures = [r for r in results if isinstance(r, JobFailure)]
    for failure in failures:
        print(f"failed: {failure.job}: {failure.error} (rerun the same command to retry it)")
    return results


# ----------------------------------------------------------------------------------------------- the committed data
def publish(results: Iterable[dict[str, Any]], data: Path) -> None:
    """Each finished run into the data folder: its trials file and its ``runs.csv`` row (replacing the row of the
    same algorithm, budget and seed; the other rows stay, whichever invocation made them)."""
    references = fair_fight.grid_references(DATA)
    rows = {(r["algorithm"], r["budget"], r["seed"]): r for r in read_runs(data)}
    for result in results:
        summary = result["summary"]
        key = fair_fight.run_key(summary["method"], summary["budget_name"], summary["seed"])
        write_trials(result["trials"], int(summary["demo_steps"]), data / "trials" / f"{key}.csv")
        if "exposure" in result:  # a run counted before exposure was has none
            (data / "exposure").mkdir(parents=True, exist_ok=True)
            with replacing(data / "exposure" / f"{key}.csv") as temporary:
                write_exposure_csv([row_from_dict(row) for row in result["exposure"]], temporary)
        row = {k: str(v) for k, v in fair_fight.run_row(summary, result["trials"], references).items()}
        rows[(row["algorithm"], row["budget"], row["seed"])] = row
    order = {name: i for i, name in enumerate(learners.LEARNERS)}
    ordered = sorted(rows.values(), key=lambda r: (r["budget"], order.get(r["algorithm"], 99), int(r["seed"])))
    data.mkdir(parents=True, exist_ok=True)
    with replacing(data / "runs.csv") as temporary, temporary.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fair_fight.RUN_FIELDS)
        writer.writeheader()
        writer.writerows(ordered)


def read_runs(data: Path) -> list[dict[str, str]]:
    path = Path(data) / "runs.csv"
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def row_key(row: dict[str, str]) -> str:
    """The run a ``runs.csv`` row is of, named as its trials file."""
    return fair_fight.run_key(row["algorithm"], row["budget"], row["seed"])


def read_run_trials(data: Path, row: dict[str, str]) -> list[dict[str, Any]]:
    """A run's trials from ``trials/<run>.csv``, as the grid's runs hold theirs (ints, floats)."""
    path = Path(data) / "trials" / f"{row_key(row)}.csv"
    with path.open(newline="") as handle:
        return [{**trial_from_row(raw).as_row(), "env_steps": int(raw["env_steps"])} for raw in csv.DictReader(handle)]


# ----------------------------------------------------------------------------------------------- reproducing them
class Enough(Exception):
    """Raised after the trials a check compares: the rest of the run is not needed."""


def first_trials(job: Job) -> list[dict[str, Any]]:
    """The first ``job["trials"]`` greedy trials of a fresh run of ``job["spec"]`` (in a worker), as rows."""
    trials: list[dict[str, Any]] = []

    def collect(protocol: BudgetedTrials) -> None:
        trials[:] = [trial.as_row() for trial in protocol.trials]
        if len(trials) >= job["trials"]:
            raise Enough

    with contextlib.suppress(Enough):
        fair_fight.run(fair_fight.RunSpec(**job["spec"]), on_trial=collect)
    return trials[: job["trials"]]


def first_difference(committed: Sequence[dict[str, Any]], here: Sequence[dict[str, Any]]) -> int | None:
    """The number of the first trial at which two runs part (its fields of :class:`ExploitationTrial`), None if
    they agree as far as the shorter goes."""
    for number, (a, b) in enumerate(zip(committed, here, strict=False), start=1):
        if any(a[field] != b[field] for field in ExploitationTrial.__dataclass_fields__):
            return number
    return None


def check(args: argparse.Namespace) -> int:
    """Reruns the first ``--trials`` greedy trials of each committed run asked for and says whether they are the
    committed ones; the number of runs that part (a seed's run is bit-identical on one machine and software,
    not necessarily across CPU kernels or library versions)."""
    committed = {row_key(row): row for row in read_runs(args.data)}
    specs = [spec for spec in planned(args) if spec.key in committed]
    jobs = [{"spec": as_data(spec), "trials": args.trials} for spec in specs]
    print(f"{len(jobs)} committed runs, their first {args.trials} trials; here: {software_stack()}")
    with Grid("local", args.workers, show_progress=not args.no_progress) as grid:
        results = grid.map(first_trials, jobs, "reproduction check")
    parted = 0
    for spec, here in zip(specs, results, strict=True):
        before = read_run_trials(args.data, committed[spec.key])[: args.trials]
        number = first_difference(before, here)
        if number is None:
            compared = before[: len(here)]
            reached = sum(int(trial["steps"]) < stats.TIME_LIMIT for trial in compared)
            print(f"{spec.key}: reproduces its first {len(compared)} trials ({reached} of them below the limit)")
            continue
        parted += 1
        a, b = before[number - 1], here[number - 1]
        print(
            f"{spec.key}: parts at trial {number}: committed {a['steps']} steps after {a['learning_timesteps']} "
            f"learning steps, here {b['steps']} after {b['learning_timesteps']}"
        )
    return parted


# ----------------------------------------------------------------------------------------------- the table
def robot_time(steps: float) -> str:
    """Env steps as robot minutes at 40 ms a step."""
    return f"{steps * fair_fight.SECONDS_PER_STEP / 60:.0f} min"


def time_to(values: Sequence[int | None]) -> str:
    """:func:`sb3_pwcq.stats.reached_median` of the runs, with robot minutes and how many runs got there."""
    median, text = stats.reached_median(values)
    reached = sum(v is not None for v in values)
    shown = text if median is None else f"{text} · {robot_time(median)}"
    return f"{shown} ({reached}/{len(values)} runs)"


def grid_rows(data: Path) -> list[dict[str, Any]]:
    """The reported PWC-Q_LB runs as ours are read: seed, trials, recording steps."""
    return [
        {"seed": r["seed"], "trials": r["trials"], "demo_steps": r["demo_steps"], "env_steps": r["total_env_steps"]}
        for r in fair_fight.pwcqlb_runs(data)
    ]


def scores(runs: Sequence[dict[str, Any]]) -> stats.RunScores:
    """Per-run scores as the Figure 2 tables compute them (late trials: after learning episode 50)."""
    from sb3_pwcq.reproduce import run_scores

    return run_scores(runs)


def row_cells(runs: Sequence[dict[str, Any]], pwcqlb: stats.RunScores | None, references: dict[str, float]) -> list:
    """A table row's cells (after the method and budget): runs, IQM, mean, late 200-step trials, P(PWC-Q_LB
    better), steps to the demonstrator and to the expert level, the best and worst run's last 10."""
    mine = scores(runs)
    summary = stats.summarize(mine, references)
    p = stats.improvement(pwcqlb, mine) if pwcqlb is not None else None
    beat = [stats.first_reaching(r["trials"], r["demo_steps"], references["sub_optimal"], True) for r in runs]
    bar = stats.EXPERT_FACTOR * references["expert"]
    expert = [stats.first_reaching(r["trials"], r["demo_steps"], bar, False) for r in runs]
    return [
        summary.iqm.format(),
        summary.mean.format(),
        f"{summary.late_timeouts} / {summary.late_trials}",
        p.steps.format(2) if p else "—",
        p.timeouts.format(2) if p else "—",
        time_to(beat),
        time_to(expert),
        spread([stats.last10_mean([t["steps"] for t in r["trials"]]) for r in runs]),
    ]


def spread(values: Sequence[float]) -> str:
    """The best and the worst run: an all-or-nothing learner's IQM hides what its runs that learn reach."""
    return f"{min(values):.1f} – {max(values):.1f}"


HEADER = [
    "method",
    "budget",
    "runs",
    "last-10 IQM [95 % CI]",
    "last-10 mean [95 % CI]",
    "late trials at 200",
    "P(PWC-Q_LB better): last-10 steps",
    "P(PWC-Q_LB better): late 200-step rate",
    "env steps to beat the demonstrator (median)",
    "env steps to ≤ 1.2× expert (median)",
    "last-10 per run: best – worst",
    "hyperparameters",
]


def baselines_table(data: Path, folder: str = OURS) -> str:
    """``deep-baselines.md``: each method × budget of ``<folder>/runs.csv`` beside PWC-Q_LB's reported runs."""
    references = fair_fight.grid_references(data)
    budget = fair_fight.budget_steps(data)
    rows = read_runs(data / folder)
    pwcqlb = grid_rows(data)
    pwc_scores = scores(pwcqlb)
    lines = [
        f"`{learners.KICKOFF}` and its continuous-command twin `{learners.CONTINUOUS}`; budget 1× = {budget:,} env "
        f"steps (the mean of the {len(pwcqlb)} reported PWC-Q_LB runs, recording and trials included), 10× = "
        f"{fair_fight.budget_steps(data, '10x'):,}. Reference controllers: demonstrator "
        f"{references['sub_optimal']:.1f}, expert {references['expert']:.1f} (the bar: {stats.EXPERT_FACTOR}× = "
        f"{stats.EXPERT_FACTOR * references['expert']:.1f}) steps. {stats_note()}",
        "",
        "| " + " | ".join(HEADER) + " |",
        "|---|---|---|" + "---:|" * (len(HEADER) - 4) + "---|",
    ]
    pwc = ["PWC-Q_LB (tabular, 60 demonstrations)", "own", f"{len(pwcqlb)} (seeds 0–19)"]
    lines.append("| " + " | ".join([*pwc, *row_cells(pwcqlb, None, references), "the preset"]) + " |")
    for (method, budget_name), runs in grouped(rows, data, folder).items():
        planned_runs = fair_fight.PLAN.get((method, budget_name))
        count = f"{len(runs)} of {planned_runs} seeds" if planned_runs else f"{len(runs)} seeds"
        label = learners.LEARNERS[method].label if method in learners.LEARNERS else method
        cells = row_cells(runs, pwc_scores, references) if runs else ["—"] * (len(HEADER) - 4)
        source = tuned_cell(method, rows)
        lines.append("| " + " | ".join([label, budget_name, count, *cells, source]) + " |")
    return "\n".join(lines) + "\n"


def rerun_table(data: Path) -> str:
    """``deep-baselines-here.md``: :func:`baselines_table` of the 1x runs made again here (:data:`HERE`)."""
    return baselines_table(data, HERE)


#: the README's short form of the table: these of its columns
HEADLINE = [
    "method",
    "budget",
    "runs",
    "last-10 IQM [95 % CI]",
    "late trials at 200",
    "P(PWC-Q_LB better): last-10 steps",
]


def headline_table(data: Path) -> str:
    """``fair-fight.md``, the README's: :func:`baselines_table`'s rows with :data:`HEADLINE`'s columns only."""
    lines = baselines_table(data).splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| method |"))
    keep = [HEADER.index(name) for name in HEADLINE]
    out = ["| " + " | ".join(HEADLINE) + " |", "|---|---|---|---:|---:|---:|"]
    for line in lines[start + 2 :]:
        cells = [cell.strip() for cell in line.strip("|").split(" | ")]
        out.append("| " + " | ".join(cells[i] for i in keep) + " |")
    return "\n".join(out) + "\n"


def stats_note() -> str:
    return (
        "Per run: the mean steps of its last 10 greedy trials (the best and the worst run's in the last column but "
        "one), its late trials (after learning episode "
        f"{stats.LATE_EPISODE}) at the {stats.TIME_LIMIT}-step limit, and the env steps taken (recording and trials "
        "included) before its first trial below the demonstrator's mean and its first within 1.2× the expert's; robot "
        "time at "
        "40 ms a step. Over runs: IQM and mean with 95 % stratified bootstrap CIs and P(PWC-Q_LB better) with theirs "
        "(rliable, the Figure 2 tables' functions); a comparison is decided only when its CI excludes 0.5. A median "
        "of env steps counts a run that never got there as never."
    )


def grouped(
    rows: Sequence[dict[str, str]], data: Path, folder: str = OURS
) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """The planned rows first (empty ones too: "0 of N seeds"), then any other method × budget with runs."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {key: [] for key in fair_fight.PLAN}
    for row in rows:
        trials = read_run_trials(data / folder, row)
        if trials:  # a run too short for a trial has no score
            run = {"seed": int(row["seed"]), "trials": trials, "demo_steps": int(row["demo_steps"])}
            run["env_steps"] = int(row["env_steps"])
            groups.setdefault((row["algorithm"], row["budget"]), []).append(run)
    return groups


def tuned_cell(method: str, rows: Sequence[dict[str, str]]) -> str:
    sources = sorted({r["hyperparameters"] for r in rows if r["algorithm"] == method})
    return "; ".join(sources) if sources else "—"


# ----------------------------------------------------------------------------------------------- the figure
def curve(runs: Sequence[dict[str, Any]], points: np.ndarray) -> np.ndarray:
    """Each run's greedy-trial steps at each env-step point: the mean of its trials since the previous point, or
    (none there) its value at the previous point; NaN before its first trial and after the first point at or past
    its end (``env_steps``, the robot's steps when it stopped). Up to its end a run counts with its last trial's
    value: a run whose trials time out holds fewer of them, and dropping it after its last would leave the late
    points to the runs that learn. Shape (runs, points)."""
    values = np.full((len(runs), len(points)), np.nan)
    for i, run in enumerate(runs):
        xs = np.array(trial_x(run["trials"], run["demo_steps"]), dtype=float)
        ys = np.array([t["steps"] for t in run["trials"]], dtype=float)
        previous, last = 0.0, np.nan
        for j, point in enumerate(points):
            if previous >= max(xs.max(), run["env_steps"]):  # the run had ended
                break
            inside = (xs > previous) & (xs <= point)
            last = ys[inside].mean() if inside.any() else last
            values[i, j], previous = last, point
    return values


def iqm_band(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point, the IQM over the runs that have a value there and its 95 % stratified bootstrap CI."""
    from rliable import metrics

    middle, low, high = (np.full(values.shape[1], np.nan) for _ in range(3))
    for j in range(values.shape[1]):
        column = values[:, j][~np.isnan(values[:, j])]
        if len(column) >= 2:
            found = stats.interval(column, metrics.aggregate_iqm, reps=500)
            middle[j], low[j], high[j] = found.value, found.low, found.high
        elif len(column) == 1:  # one run: its curve, no band
            middle[j] = column[0]
    return middle, low, high


def plot_sample_efficiency(data: Path, path: Path) -> Path:
    """Greedy-trial steps against the robot's env steps: every method × budget and PWC-Q_LB on one plot (log x),
    the IQM over runs with its bootstrap band."""
    from sb3_pwcq.plots import draw_references, plt

    references = fair_fight.grid_references(data)
    groups = {("pwcqlb", "own"): grid_rows(data), **grouped(read_runs(data / OURS), data)}
    top = fair_fight.budget_steps(data, "10x")
    points = np.geomspace(1_000, top, 40)
    fig, ax = plt.subplots(figsize=(9, 5), constrained_layout=True)
    # not orange, green or red: the reference lines' colours
    palette = ["tab:blue", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "black", "tab:gray"]
    colours = dict(zip(["pwcqlb", *learners.DEEP], palette, strict=True))
    for (method, budget_name), runs in groups.items():
        if not runs:
            continue
        middle, low, high = iqm_band(curve(runs, points))
        label = "PWC-Q_LB" if method == "pwcqlb" else f"{learners.LEARNERS[method].label}, {budget_name}"
        style = "--" if budget_name == "10x" else "-"
        ax.plot(points, middle, style, color=colours[method], label=f"{label} ({len(runs)} runs)", linewidth=1.8)
        ax.fill_between(points, low, high, color=colours[method], alpha=0.15, linewidth=0)
    draw_references(ax, references, stats.TIME_LIMIT)
    ax.axvline(fair_fight.budget_steps(data), color="grey", linewidth=0.8, linestyle=":")
    ax.set(xscale="log", xlabel="the robot's env steps (recording, learning and greedy trials)", ylim=(0, 210))
    ax.set_xlim(points[0], top * 1.05)  # to the 10x budget (the dotted line: 1x)
    ax.set(ylabel="greedy-trial steps: IQM over runs, 95 % CI", title=f"{learners.KICKOFF}: sample efficiency")
    ax.legend(fontsize=7, loc="lower left")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------------------------- throughput
#: where the time goes: (method, hyperparameters) pairs measured by ``throughput``; ``gradient_steps=0`` is the
#: collection alone (acting, the env, the buffer), the rest of a run's time is its gradient steps
THROUGHPUT_CASES: list[tuple[str, dict[str, Any]]] = [
    *[("ppo", {"net_arch": net}) for net in ([64, 64], [256, 256])],
    *[("dqn", {"net_arch": net, "train_freq": tf}) for net in ([64, 64], [256, 256]) for tf in (1, 4)],
    ("dqn", {"net_arch": [64, 64], "gradient_steps": 0}),
    *[("sac", {"net_arch": net, "batch_size": 256}) for net in learners.NET_ARCHS],
    ("sac", {"net_arch": [64, 64], "batch_size": 64}),
    ("sac", {"net_arch": [64, 64], "gradient_steps": 0}),
    *[("sac_demos", {"net_arch": net, "batch_size": 256, "gradient_steps": 4}) for net in ([64, 64], [256, 256])],
    ("sac_demos", {"net_arch": [64, 64], "batch_size": 256, "gradient_steps": 2}),
]


def measure(case: dict[str, Any]) -> dict[str, Any]:
    """One timing (in a worker): env steps/s of ``learn`` on the method's robot for ``case["seconds"]``, after a
    warm-up past ``learning_starts``, one torch thread; and of the bare env loop (random actions) beside it."""
    import torch

    torch.set_num_threads(1)
    method = learners.LEARNERS[case["method"]]
    env = builder.make_env(method)
    hyperparameters = dict(case["hyperparameters"])
    if method.off_policy:
        hyperparameters["learning_starts"] = 0
    demos = builder.as_box_commands(fair_fight.recording(0, 5), env) if method.demonstrations else None
    model = builder.build_model(method, env, 0, builder.model_kwargs(method, hyperparameters, 10**6), demos)
    chunk = model.n_steps if method.name == "ppo" else 200  # whole rollouts for PPO
    model.learn(chunk)
    start, steps = time.perf_counter(), 0
    while time.perf_counter() - start < case["seconds"]:
        model.learn(chunk, reset_num_timesteps=False)
        steps += chunk
    learn = steps / (time.perf_counter() - start)
    bare, start = builder.make_env(method), time.perf_counter()
    bare.reset(seed=0)
    for _ in range(2000):
        _, _, terminated, truncated, _ = bare.step(bare.action_space.sample())
        if terminated or truncated:
            bare.reset()
    return {
        **case,
        "steps": steps,
        "steps_per_second": learn,
        "bare_steps_per_second": 2000 / (time.perf_counter() - start),
    }


def throughput(args: argparse.Namespace) -> Path:
    """Every case of :data:`THROUGHPUT_CASES` on ``--workers`` processes at once (as the runs share the machine),
    written to ``DATA/baselines-throughput.json`` and its table."""
    from tables import publish as publish_table

    cases = [{"method": m, "hyperparameters": h, "seconds": args.seconds} for m, h in THROUGHPUT_CASES]
    with Grid("local", args.workers, show_progress=not args.no_progress) as grid:
        samples = grid.map(measure, cases, "throughput")
    result = {
        "seconds": args.seconds,
        "workers": args.workers,
        "date": time.strftime("%Y-%m-%d"),
        "processor": platform.machine(),
        "cpus": multiprocessing.cpu_count(),
        "samples": samples,
    }
    text = publish_table(
        result, "baselines-throughput.json", "baselines-throughput.md", THROUGHPUT_GENERATOR, DATA.parent
    )
    print(text)
    return DATA / "baselines-throughput.json"


THROUGHPUT_GENERATOR = "benchmarks/headline/baselines.py:throughput_table"


def throughput_table(data: Path) -> str:
    """``baselines-throughput.md`` from ``baselines-throughput.json``."""
    result = json.loads((data / "baselines-throughput.json").read_text())
    lines = [
        f"`learn()` env steps/s per worker, {result['workers']} workers at once on {result['cpus']} cores, one torch "
        f"thread each, for {result['seconds']} s after a warm-up past `learning_starts`, the greedy trials not "
        f"included; the bare env loop (random actions) beside; {result['date']}, {result['processor']}. The 1× run's "
        "minutes are the budget at that rate (a recording's steps are not learned: `sac_demos` learns fewer).",
        "",
        "| method | hyperparameters | learn() steps/s | bare env steps/s | 1× run (min) |",
        "|---|---|---:|---:|---:|",
    ]
    budget = fair_fight.budget_steps(data)
    for sample in result["samples"]:
        shown = ", ".join(f"{k}={v}" for k, v in sample["hyperparameters"].items())
        minutes = budget / sample["steps_per_second"] / 60
        lines.append(
            f"| {sample['method']} | {shown} | {sample['steps_per_second']:,.0f} | "
            f"{sample['bare_steps_per_second']:,.0f} | {minutes:.1f} |"
        )
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------- main
def add_run_selection(parser: argparse.ArgumentParser) -> None:
    """The options that say which runs, as ``run`` and ``check`` share them."""
    parser.add_argument("--plan", action="store_true", help="the bars' runs (sb3_pwcq.fair_fight.PLAN)")
    parser.add_argument("--methods", nargs="+", choices=list(learners.DEEP), default=["ppo", "dqn", "sac", "sac_demos"])
    parser.add_argument("--budgets", nargs="+", choices=list(fair_fight.BUDGETS), default=["1x"])
    parser.add_argument("--seeds", nargs="+", type=int, default=list(range(5)))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--untuned", action="store_true", help="SB3's defaults; data to OUT/data unless --data")
    parser.add_argument("--budget-steps", type=int, help="override the computed budget (tests, smoke runs)")
    parser.add_argument(
        "--demo-episodes", type=int, default=learners.DEFAULT_DEMO_EPISODES, help="sac_demos' recording (tests)"
    )
    parser.add_argument("--data", type=Path, help="published data (default: docs/results/data/baselines)")
    parser.add_argument("--grid-data", type=Path, default=DATA, help="the folder holding figure2-kickoff/")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument(
        "--env-kwargs",
        type=json.loads,
        default={},
        help="JSON keyword arguments of every run's env, e.g. '{\"speed_separation\": true}' (in each run's key in "
        "OUT; give --data a folder of its own, where the files are named as in any data folder)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="make runs (resumable)")
    add_run_selection(run)
    run.add_argument("--checkpoint-every", type=int, default=20_000, help="env steps between checkpoints (0: none)")
    run.add_argument("--out", type=Path, default=Path("results/baselines"))
    again = commands.add_parser("check", help="do the committed runs' first trials reproduce here?")
    add_run_selection(again)
    again.add_argument("--trials", type=int, default=10, help="greedy trials compared per run")
    report = commands.add_parser("report", help="the table and the figure from the committed data")
    report.add_argument("--figure", type=Path, default=FIGURE)
    speed = commands.add_parser("throughput", help="env steps/s per method and net size")
    speed.add_argument("--seconds", type=float, default=30.0, help="timed seconds per case")
    speed.add_argument("--workers", type=int, default=2)
    speed.add_argument("--no-progress", action="store_true")
    return parser


def main(argv: Sequence[str] | None = None) -> Any:
    args = build_parser().parse_args(argv)
    if args.command == "run":
        if args.data is None:  # untuned runs never reach the docs' data unless asked
            args.data = args.out / "data" if args.untuned else DATA / OURS
        return run_all(planned(args), args)
    if args.command == "check":
        args.data = args.data or DATA / OURS
        parted = check(args)
        if parted:
            raise SystemExit(f"{parted} run(s) part from the committed data here")
        return parted
    if args.command == "report":
        from tables import write_table

        print(write_table(TABLE, "benchmarks/headline/baselines.py:baselines_table").read_text())
        print(f"wrote {plot_sample_efficiency(DATA, args.figure)}")
        return None
    return throughput(args)


if __name__ == "__main__":
    # through the module, not __main__: spawned workers then unpickle baselines.* by that name
    import baselines

    baselines.main()
