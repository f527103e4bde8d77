"""Tune each deep baseline's hyperparameters with Optuna, one rule for all (issue 26).

The rule, the same for every method: the same number of Optuna trials (``--trials``), on tuning seeds only
(``--seeds``, 100 and up: never the reported 0–19), TPE's sampler and the median pruner on the run's
intermediate results, a search space that includes the network size (:data:`sb3_pwcq.baselines.NET_ARCHS`) and
the objective the table reports: the mean steps of the run's last 10 greedy trials at the 1× budget (lower is
better; the run exactly as ``benchmarks/baselines.py`` makes it, :func:`sb3_pwcq.baselines.run`). A trial's value
is the mean over its seeds; each time a run has spent another tenth of its budget, the running value (the mean
of the seeds done and of the current seed's last 10 greedy trials so far) is reported to Optuna, which prunes a
trial worse than the median of the earlier trials at the same point (``MedianPruner``: not among the first
``--startup-trials`` trials nor against fewer reports at that point, not before half the first seed's budget,
never at a run's end; Optuna compares a trial's best report so far). The point is the
robot's experience, not the greedy trials' count: a run whose trials all time out holds fewer trials at the
same env steps, and comparing at a trial index would set a learner against the few runs that get that far.
Trials pruned under that earlier rule (the studies' first days) are run again in full (never pruned), once,
and replace their pruned record in the count (:func:`pruned_at_trial_index`); the earlier rule's reports enter
no median. The late trials at the 200-step limit of
each seed are recorded with the trial (``late_timeouts``), not optimised.

    python benchmarks/tune_baselines.py --methods ppo dqn sac sac_demos --trials 20 --seeds 100 --workers 2
    python benchmarks/tune_baselines.py --methods sac --report-only     # rewrite the YAML from the study

The studies live in one Optuna journal file (``--storage``, default :data:`STUDIES`, committed: JSON lines, no
pickle), one study per method (``baselines-<method>``); rerunning the same command continues each study until it
holds ``--trials`` trials (finished or pruned; a failed one is replaced), and a trial left running by a killed
process is failed and its configuration queued again (:func:`sb3_pwcq.tune.fail_dead_trials`). A study remembers
its protocol (method, env, budget, seeds): resuming it with another is refused. After each method the best
trial is written as rl-zoo3 YAML, ``sb3_pwcq/zoo_hyperparams/baselines_<method>.yml`` (``--yaml-dir``), keyed by
the method's env id, with the search's record (study, trial counts, seeds, budget, best value and its late
timeouts) in its ``tuning`` block and in its comments; ``benchmarks/baselines.py`` reads it.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_pwcq.extras import require_extra

# before Optuna's import: without the extra, one line naming it rather than a traceback
require_extra("tune", "benchmarks/tune_baselines.py", command=__name__ == "__main__")
import optuna  # noqa: E402
from optuna.trial import FrozenTrial, Trial, TrialState  # noqa: E402

from sb3_pwcq import fair_fight, learners, stats, tuned  # noqa: E402
from sb3_pwcq.protocol import BudgetedTrials  # noqa: E402
from sb3_pwcq.scaleout import Grid  # noqa: E402
from sb3_pwcq.tune import Dimension, counted, fail_dead_trials, open_storage, parse_space, worker_seed  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "results" / "data"
#: the studies, committed with the results: a search spread over several working sessions continues from them
STUDIES = DATA / "baselines" / "tune-studies.jsonl"
STUDY_ATTR = "sb3_pwcq_baselines"  #: the study's user attribute holding its protocol
SEED_STEP = 100_000  #: Optuna's step of a report: seed index × this + the tenths of the budget spent × TENTH_STEP
TENTH_STEP = 1_000  #: above any greedy trial's index: the earlier rule's reports (:func:`pruned_at_trial_index`)
WARMUP_TENTHS = 5  #: no pruning before the first seed has spent half its budget


def space(method: str) -> list[Dimension]:
    """The method's search space as :mod:`sb3_pwcq.tune` samples it."""
    return parse_space(dict(learners.LEARNERS[method].space), f"sb3_pwcq.baselines.METHODS[{method!r}].space")


def study_name(method: str) -> str:
    return f"baselines-{method}"


def protocol(method: str, budget: int, seeds: Sequence[int]) -> dict[str, Any]:
    """What a study's values mean: its trials compare only under one protocol."""
    return {
        "method": method,
        "env_id": learners.LEARNERS[method].env_id,
        "budget": budget,
        "seeds": list(seeds),
        "objective": f"mean over seeds of the mean steps of the last 10 greedy trials at the 1x budget ({budget})",
    }


# ----------------------------------------------------------------------------------------------- the objective
class Objective:
    """One Optuna trial: the sampled configuration, run seed after seed, reported after every exploitation trial.

    User attributes: ``worker`` (host and pid, first: :func:`~sb3_pwcq.tune.fail_dead_trials` needs it),
    ``hyperparameters``, and at the end or when pruned ``seed_last_means``, ``late_timeouts`` (per seed:
    ``[at the limit, late trials]``), ``env_steps_per_second``, ``wall_seconds``.
    """

    def __init__(self, method: str, budget: int, seeds: Sequence[int]) -> None:
        self.method, self.budget, self.seeds = method, budget, list(seeds)
        self.space = space(method)

    def __call__(self, trial: Trial) -> float:
        start = time.perf_counter()
        trial.set_user_attr("worker", {"host": socket.gethostname(), "pid": os.getpid()})
        hyperparameters = {dimension.name: dimension.suggest(trial) for dimension in self.space}
        trial.set_user_attr("hyperparameters", hyperparameters)
        means: dict[str, float] = {}
        late: dict[str, list[int]] = {}
        speeds: list[float] = []
        try:
            for index, seed in enumerate(self.seeds):
                report = self.reporter(trial, index, means)
                spec = fair_fight.RunSpec(self.method, seed, "1x", self.budget, hyperparameters, "tuning")
                result = fair_fight.run(spec, on_trial=report)
                rows = [t.as_row() for t in result.trials]
                means[str(seed)] = stats.last10_mean([t.steps for t in result.trials]) if rows else stats.TIME_LIMIT
                late[str(seed)] = list(stats.late_timeouts(rows))
                speeds.append(result.summary()["env_steps_per_second"] or 0.0)
        finally:  # pruned or not: what was measured is kept
            trial.set_user_attr("seed_last_means", means)
            trial.set_user_attr("late_timeouts", late)
            trial.set_user_attr("env_steps_per_second", speeds)
            trial.set_user_attr("wall_seconds", time.perf_counter() - start)
        return statistics.mean(means.values())

    def reporter(self, trial: Trial, index: int, done: dict[str, float]) -> Any:
        """``on_trial`` for seed number ``index``: at the first greedy trial after each further tenth of the budget
        (1 to 9: the run's end is its value, never pruned), report the running value and prune a bad one."""
        reported = [0]  # the last tenth reported

        def report(protocol: BudgetedTrials) -> None:
            tenth = 10 * protocol.env_steps // protocol.budget
            if tenth <= reported[0] or tenth >= 10:  # the trial that ends the run: its value, not a report
                return
            reported[0] = tenth
            steps = [t.steps for t in protocol.trials]
            value = statistics.mean([*done.values(), stats.last10_mean(steps)])
            trial.report(value, index * SEED_STEP + tenth * TENTH_STEP)
            if "rerun_of" not in trial.user_attrs and trial.should_prune():  # a rerun runs in full
                raise optuna.TrialPruned(f"running value {value:.1f} at seed {index + 1}, {tenth}/10 of its budget")

        return report


# ----------------------------------------------------------------------------------------------- the studies
def open_study(method: str, storage: str, budget: int, seeds: Sequence[int]) -> optuna.Study:
    """The method's study, created if new; one made with another protocol is refused."""
    study = optuna.create_study(
        storage=open_storage(storage), study_name=study_name(method), direction="minimize", load_if_exists=True
    )
    mine, theirs = protocol(method, budget, seeds), study.user_attrs.get(STUDY_ATTR)
    if theirs is None:
        study.set_user_attr(STUDY_ATTR, mine)
    elif theirs != mine:
        raise SystemExit(
            f"study {study.study_name!r} in {storage} was run with {theirs}, not {mine}: rerun with its "
            "protocol or give another --storage."
        )
    return study


def pruned_at_trial_index(study: optuna.Study) -> list[FrozenTrial]:
    """The trials pruned under the earlier rule, whose reports' step was the greedy trial's index (every step
    below :data:`TENTH_STEP`): it compared a run against only the runs that had held as many greedy trials."""
    pruned = study.get_trials(deepcopy=False, states=(TrialState.PRUNED,))
    return [t for t in pruned if t.intermediate_values and max(t.intermediate_values) % SEED_STEP < TENTH_STEP]


def rerun_pruned_at_trial_index(study: optuna.Study) -> list[int]:
    """Queue each such trial's configuration once, to run in full; returns their numbers."""
    queued = {t.user_attrs.get("rerun_of") for t in study.get_trials(deepcopy=False)}
    todo = [t for t in pruned_at_trial_index(study) if t.number not in queued]
    for old in todo:
        study.enqueue_trial(dict(old.params), user_attrs={"rerun_of": old.number})
    return [t.number for t in todo]


def holds(study: optuna.Study) -> int:
    """The trials the study counts: finished, pruned or running, less those pruned under the earlier rule."""
    return counted(study) - len(pruned_at_trial_index(study))


def work(job: dict[str, Any]) -> int:
    """One worker on one method's study: trials until it holds ``trials``; returns how many it ran."""
    import torch

    torch.set_num_threads(1)
    method, storage, budget, seeds = job["method"], job["storage"], job["budget"], job["seeds"]
    study = optuna.load_study(study_name=study_name(method), storage=open_storage(storage))
    seed = worker_seed(job["sampler_seed"], len(study.get_trials(deepcopy=False)), job["worker"])
    study.sampler = optuna.samplers.TPESampler(seed=seed)
    warmup = WARMUP_TENTHS * TENTH_STEP
    startup = job["startup_trials"]  # and as many trials reported at the same point: the old rule's do not
    study.pruner = optuna.pruners.MedianPruner(n_startup_trials=startup, n_warmup_steps=warmup, n_min_trials=startup)
    objective, ran = Objective(method, budget, seeds), 0
    while holds(study) < job["trials"] and ran < job["trials"]:
        # a configuration that raises (a diverging net) fails alone: the study goes on
        study.optimize(objective, n_trials=1, catch=(Exception,))
        ran += 1
    return ran


def tune(method: str, args: argparse.Namespace, budget: int) -> optuna.Study:
    """Create or resume the method's study and run ``--workers`` workers on it until it holds ``--trials``."""
    study = open_study(method, args.storage, budget, args.seeds)
    failed = fail_dead_trials(study)
    if failed:
        print(f"{method}: trials {failed} were left running by a killed process: failed, queued again")
    rerun = rerun_pruned_at_trial_index(study)
    if rerun:
        print(f"{method}: trials {rerun} were pruned at a greedy trial's index: queued to run in full")
    jobs = [
        {
            "method": method,
            "storage": args.storage,
            "budget": budget,
            "seeds": list(args.seeds),
            "trials": args.trials,
            "sampler_seed": args.sampler_seed,
            "startup_trials": args.startup_trials,
            "worker": worker,
        }
        for worker in range(args.workers)
    ]
    start = time.perf_counter()
    with Grid("serial" if args.workers == 1 else "local", args.workers, show_progress=False) as grid:
        ran = sum(grid.map(work, jobs, f"tuning {method}"))
    print(f"{method}: {ran} trials in {time.perf_counter() - start:.0f} s")
    return optuna.load_study(study_name=study_name(method), storage=open_storage(args.storage))


# ----------------------------------------------------------------------------------------------- the winners
def record(
    study: optuna.Study, method: str, budget: int, seeds: Sequence[int], storage: str, startup: int
) -> dict[str, Any]:
    """The YAML's ``tuning`` entry: the best trial's hyperparameters and how the search found them."""
    states = {state: len(study.get_trials(deepcopy=False, states=(state,))) for state in TrialState}
    superseded = len(pruned_at_trial_index(study))
    states[TrialState.PRUNED] -= superseded
    best: FrozenTrial = study.best_trial
    late = best.user_attrs.get("late_timeouts", {})
    return {
        "hyperparameters": dict(best.user_attrs["hyperparameters"]),
        "budget": budget,
        "study": study.study_name,
        "storage": os.path.relpath(storage, ROOT) if Path(storage).is_absolute() else storage,
        "trials": states[TrialState.COMPLETE] + states[TrialState.PRUNED],
        "complete": states[TrialState.COMPLETE],
        "pruned": states[TrialState.PRUNED],
        "failed": states[TrialState.FAIL],
        "rerun_in_full": superseded,
        "seeds": list(seeds),
        "best_trial": best.number,
        "best_value": round(float(best.value), 3),
        "best_seed_last_means": best.user_attrs.get("seed_last_means", {}),
        "best_late_timeouts": {seed: f"{k} / {n}" for seed, (k, n) in late.items()},
        "sampler": "TPESampler",
        "pruner": f"MedianPruner(n_startup_trials={startup}, n_min_trials={startup}) at each tenth of a run's "
        f"budget, from the {WARMUP_TENTHS}th on",
        "objective": protocol(method, budget, seeds)["objective"],
    }


def header(method: str, entry: dict[str, Any]) -> str:
    spec = learners.LEARNERS[method]
    return (
        f"rl-zoo3 hyperparameters of {spec.label} on the robot's kick-off task ({spec.env_id}), tuned by\n"
        f"benchmarks/tune_baselines.py: Optuna study {entry['study']!r}, {entry['trials']} trials ({entry['complete']} "
        f"complete, {entry['pruned']} pruned), seeds {' '.join(map(str, entry['seeds']))};\n"
        f"best: trial {entry['best_trial']}, value {entry['best_value']} = {entry['objective']} (lower is better).\n"
        "benchmarks/baselines.py reads `tuning:` below; rl-zoo3 reads the env id's entry:\n"
        f"  python -m sb3_pwcq.zoo train --algo {spec.algorithm} --env {spec.env_id} "
        f"-conf sb3_pwcq/zoo_hyperparams/{tuned.hyperparams_file(method).name}\n"
        "The search space is sb3_pwcq.baselines.METHODS[...].space (docs/results/baselines-search.md)."
    )


def write_winner(study: optuna.Study, method: str, args: argparse.Namespace, budget: int) -> Path | None:
    if not study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        print(f"{method}: no finished trial yet, no YAML written")
        return None
    entry = record(study, method, budget, args.seeds, args.storage, args.startup_trials)
    path = tuned.write_tuned(method, entry, header(method, entry), args.yaml_dir / tuned.hyperparams_file(method).name)
    print(f"{method}: best trial {entry['best_trial']} ({entry['best_value']}) of {entry['trials']} → {path}")
    return path


# ----------------------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", nargs="+", choices=list(learners.DEEP), default=["ppo", "dqn", "sac", "sac_demos"])
    parser.add_argument("--trials", type=int, default=20, help="trials each study should hold (the same for all)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[100], help="tuning seeds (100 and up)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--startup-trials", type=int, default=5, help="finished trials before pruning starts")
    parser.add_argument("--sampler-seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/tune_baselines"))
    parser.add_argument("--storage", help=f"an Optuna journal file (default {STUDIES.relative_to(ROOT)})")
    parser.add_argument("--yaml-dir", type=Path, default=tuned.HYPERPARAMS_DIR, help="where the winners' YAML go")
    parser.add_argument("--budget-steps", type=int, help="override the computed 1x budget (tests, smoke runs)")
    parser.add_argument("--report-only", action="store_true", help="only rewrite the YAML from the studies")
    return parser


def main(argv: Sequence[str] | None = None) -> dict[str, optuna.Study]:
    args = build_parser().parse_args(argv)
    if set(args.seeds) & set(stats.REPORTED_SEEDS):
        sys.exit("--seeds: tune on seeds the docs do not report (100 and up), not 0-19.")
    args.out.mkdir(parents=True, exist_ok=True)
    args.storage = str(Path(args.storage or STUDIES).resolve())
    budget = args.budget_steps or fair_fight.budget_steps(DATA, "1x")
    studies = {}
    for method in args.methods:
        if args.report_only:
            studies[method] = optuna.load_study(study_name=study_name(method), storage=open_storage(args.storage))
        else:
            studies[method] = tune(method, args, budget)
        write_winner(studies[method], method, args, budget)
    return studies


if __name__ == "__main__":
    # through the module, not __main__: spawned workers then unpickle tune_baselines.* by that name
    import tune_baselines

    tune_baselines.main()
