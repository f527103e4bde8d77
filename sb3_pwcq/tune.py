"""Search an algorithm's hyperparameters for an env with Optuna, on the two-phase protocol: ``sb3-pwcq tune``.

    sb3-pwcq tune [--env OmniRobotKickoff-v0] [--algo pwcqlb] [--trials 50] \\
                  [--seeds 100 ... 109] [--episodes 150 --demo-episodes 60 --exploit-every 5] \\
                  [--last 10] [--workers 2] [--out results/tune] [--storage STORAGE] [--space FILE.toml]
    python -m sb3_pwcq.tune ...  (the same)

The objective is the paper's protocol itself: for each seed in turn, one recording of the preset's
demonstrator (made once per seed and kept in ``OUT/demos/``), the supervised phase, then the on-line phase
with an exploitation trial every ``--exploit-every`` episodes; a configuration's value is the mean over
seeds of the mean steps of its last ``--last`` exploitation trials (lower is better; a trial that hits the
time limit counts as its 200 steps). After each seed the running mean is reported to Optuna, and a
configuration whose running mean is worse than the median of the earlier ones at that seed is pruned
(``MedianPruner``); the sampler is TPE.

The search space is the ``[tune.space]`` table of the env's preset (:mod:`sb3_pwcq.presets`), or of
``--space FILE.toml`` for your own robot. One line per hyperparameter of the algorithm's constructor::

    [tune.space]
    learning_rate = { low = 0.03, high = 0.5, log = true }        # a float in [low, high]
    demo_epochs = { low = 1, high = 30, log = true, int = true }  # an int (optional: step = ...)
    exploration_delta = { choices = [[1, 1, 1], [2, 1, 2]] }      # one of these values (any TOML values)

The other hyperparameters are the preset's. The study lives on disk, ``OUT/study.db`` (SQLite) unless
``--storage`` says otherwise: rerunning the same command continues it until it holds ``--trials``
trials (finished, pruned, or running in another worker), so a killed study resumes; ``--workers N``
processes work on the one study, and so can invocations on other machines given the same storage (a
database URL such as ``postgresql://...``, or a journal file ``*.log`` on a shared filesystem — SQLite
over a network filesystem is not safe). A trial left running by a killed process is failed on the next
invocation on the same machine (its process is gone) and its configuration is queued to run again; with a
database storage, one left by another machine is failed after :data:`GRACE_SECONDS` without a heartbeat.
A journal file has no heartbeat: a trial left running by a killed process on another machine stays
running (and counted) until an invocation on that machine fails it.

A study remembers its protocol (env, algorithm, seeds, episodes, ...): resuming it with another protocol
is refused, as its values would not compare; its space may change between invocations (a widened range).
At the end the best trials are printed as a table and the best configuration as a preset snippet
(``[hyperparameters]``, TOML), also written to ``OUT/best_preset.toml``. Tune on seeds the README does not
report (the default 100–109) and report the tuned configuration's bars on seeds 0–19, which the search
never saw. Ten seeds is the least that tells settings apart on the robot (one group of five seeds against
the next moved the same configuration by 8 steps); fewer is warned about. The table gives, per best trial,
the 95 % bootstrap CI of its mean over seeds and the probability that it beats the best trial
(:mod:`sb3_pwcq.stats`, rliable).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shlex
import socket
import statistics
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from sb3_pwcq.extras import require_extra_at_import

# before Optuna's import, so that a plain install gets one line naming the extra, not a traceback
require_extra_at_import("tune", __name__, "sb3_pwcq.tune")
import optuna  # noqa: E402
from optuna.trial import FrozenTrial, Trial, TrialState  # noqa: E402

from sb3_pwcq.learners import DEFAULT_DEMO_EPISODES, LEARNERS  # noqa: E402
from sb3_pwcq.stats import EARLY_TRIALS, REPORTED_SEEDS  # noqa: E402
from sb3_pwcq.usage import OneLineParser, UsageError  # noqa: E402

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

DEFAULT_SEEDS = tuple(range(100, 110))  #: not among the README's seeds 0–19
MIN_SEEDS = 10  #: fewer seeds than this cannot tell the settings apart (warned)
HEARTBEAT_SECONDS = 10  #: a database storage's heartbeat of a running trial
GRACE_SECONDS = 60  #: a running trial without a heartbeat for this long was left by a dead process
JOURNAL_SUFFIXES = (".log", ".journal", ".jsonl")
SQLITE_SUFFIXES = (".db", ".sqlite", ".sqlite3")
#: constructor parameters that are not hyperparameters (what the protocol or the machine sets)
RANGE_KEYS = frozenset({"low", "high", "log", "int", "step"})
STUDY_ATTR = "sb3_pwcq_tune"  #: the study's user attribute holding its protocol
#: the fair fight's studies of before this tuner took the deep learners (``baselines-<name>``) keep it there
FAIR_FIGHT_ATTR = "sb3_pwcq_baselines"
SEED_STEP = 100_000  #: a budgeted run's report step: seed index × this + tenths of the budget spent × TENTH_STEP
TENTH_STEP = 1_000  #: above any greedy trial's index (the fair fight's first rule reported at it)
WARMUP_TENTHS = 5  #: no budgeted trial is pruned before its first seed has spent half its budget
TOP = 5  #: best trials in the printed table
#: trial states counted towards ``--trials`` (a failed trial is not: its place is taken by another)
COUNTED = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)


# ----------------------------------------------------------------------------- the search space
@dataclasses.dataclass(frozen=True)
class Dimension:
    """One hyperparameter's range: a number in ``[low, high]`` (``integer``: an int) or one of ``choices``.

    Optuna's categorical choices must be None, bool, int, float or str; when some choice is not (a list,
    a table), every choice is given to Optuna as its JSON text and decoded back, so the storage and the
    dashboard show ``"[1, 1, 2]"`` and the algorithm gets ``[1, 1, 2]``.
    """

    name: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False
    step: float | None = None
    choices: tuple[Any, ...] = ()

    @property
    def json_choices(self) -> bool:
        """Whether Optuna holds the choices as JSON text (some choice is not a scalar)."""
        return any(not isinstance(choice, str | int | float | bool) for choice in self.choices)

    def encoded_choices(self) -> list[Any]:
        return (
            [json.dumps(choice, sort_keys=True) for choice in self.choices] if self.json_choices else list(self.choices)
        )

    def decode(self, value: Any) -> Any:
        """The hyperparameter's value from what Optuna holds for it."""
        return json.loads(value) if self.choices and self.json_choices else value

    def suggest(self, trial: Trial) -> Any:
        """Sample this hyperparameter in ``trial``."""
        if self.choices:
            return self.decode(trial.suggest_categorical(self.name, self.encoded_choices()))
        if self.integer:
            return trial.suggest_int(self.name, int(self.low), int(self.high), step=int(self.step or 1), log=self.log)
        return trial.suggest_float(self.name, float(self.low), float(self.high), step=self.step, log=self.log)

    def corners(self) -> list[Any]:
        """Values that bound the range (both ends, or every choice), to check them before any work."""
        if self.choices:
            return list(self.choices)
        cast = int if self.integer else float
        return [cast(self.low), cast(self.high)]


def is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def parse_dimension(name: str, entry: Any) -> Dimension:
    """A :class:`Dimension` from its TOML entry; raises ``ValueError`` naming what is wrong."""
    if not isinstance(entry, dict):
        raise ValueError("give a table: { low = ..., high = ... } or { choices = [...] }")
    if "choices" in entry:
        if set(entry) != {"choices"}:
            raise ValueError(f"choices goes alone, without {sorted(set(entry) - {'choices'})}")
        if not isinstance(entry["choices"], list) or not entry["choices"]:
            raise ValueError("choices must be a non-empty array")
        return Dimension(name, choices=tuple(entry["choices"]))
    unknown = set(entry) - RANGE_KEYS
    if unknown or not {"low", "high"} <= set(entry):
        raise ValueError(f"give low and high (and optionally log, int, step), or choices; got {sorted(entry)}")
    low, high, step = entry["low"], entry["high"], entry.get("step")
    integer, log = entry.get("int", False), entry.get("log", False)
    if not (isinstance(integer, bool) and isinstance(log, bool)):
        raise ValueError("int and log are true or false")
    if not (is_number(low) and is_number(high) and (step is None or is_number(step))):
        raise ValueError("low, high and step are numbers")
    if not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise ValueError(f"low = {low}, high = {high}: need finite low ≤ high")
    if integer and not all(isinstance(v, int) for v in (low, high, step or 1)):
        raise ValueError("with int = true, low, high and step are integers")
    if log and low <= 0:
        raise ValueError(f"log = true needs low > 0 (low = {low})")
    if step is not None and (step <= 0 or (log and not integer)):
        raise ValueError("step must be > 0, and a float range cannot have both step and log")
    return Dimension(name, low=low, high=high, log=log, integer=integer, step=step)


def parse_space(table: Any, where: str) -> list[Dimension]:
    """Every :class:`Dimension` of a ``[tune.space]`` table; ``where`` names the table in messages."""
    if not isinstance(table, dict) or not table:
        raise UsageError(
            f"{where} is empty; give one line per hyperparameter, e.g. learning_rate = {{ low = 0.03, "
            "high = 0.5, log = true }."
        )
    dimensions = []
    for name, entry in table.items():
        try:
            dimensions.append(parse_dimension(name, entry))
        except ValueError as error:
            raise UsageError(f"{where}: {name}: {error}.") from None
    return dimensions


def read_space(env_id: str, path: Path | None, algo: str = "pwcqlb") -> tuple[list[Dimension], str]:
    """The search space of ``--space PATH``, else of a preset given for the run (``--preset``), else a deep
    learner's of the list (:data:`sb3_pwcq.learners.LEARNERS`) or a tabular algorithm's of the env's preset;
    and where it was read."""
    from sb3_pwcq.presets import load_preset

    learner, preset = LEARNERS[algo], load_preset(env_id)
    if path is None and not learner.tabular and not (preset.given and preset.tune_space is not None):
        where = f"sb3_pwcq.learners.LEARNERS[{algo!r}].space"
        return parse_space(dict(learner.space or {}), where), where
    if path is None:
        if preset.source is None:
            raise UsageError(
                f"{env_id} has no preset, so no search space; pass --preset FILE.toml or --space FILE.toml with "
                "a [tune.space] table (see sb3_pwcq/presets/omni_robot.toml)."
            )
        option, space = f"{env_id}'s preset {preset.source}", preset.tune_space
    else:
        option = f"--space {path}"
        try:
            data = tomllib.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
            raise UsageError(f"{option} cannot be read as TOML: {error}") from None
        space = data["tune"].get("space") if isinstance(data.get("tune"), dict) else None
    if space is None:
        raise UsageError(
            f"{option} has no [tune.space] table; add one (see sb3_pwcq/presets/omni_robot.toml) "
            "or pass --space FILE.toml with one."
        )
    where = f"[tune.space] of {option}"
    return parse_space(space, where), where


def hyperparameter_names(algo: str) -> list[str]:
    """What the learner takes as hyperparameters (:func:`sb3_pwcq.builder.hyperparameters_of`), but its
    verbosity."""
    from sb3_pwcq.builder import hyperparameters_of

    return [name for name in hyperparameters_of(algo) if name != "verbose"]


def check_space(dimensions: Sequence[Dimension], where: str, env_id: str, algo: str) -> None:
    """Every name is a hyperparameter of ``algo``, and the algorithm accepts both ends of each range and each
    choice (with the other dimensions at their low end, on top of the preset): a bad range is refused in
    milliseconds, not after an hour of trials."""
    from sb3_pwcq.builder import check_config
    from sb3_pwcq.experiment import TwoPhaseConfig

    name = LEARNERS[algo].algorithm_class().__name__
    known = hyperparameter_names(algo)
    for dimension in dimensions:
        if dimension.name not in known:
            raise UsageError(
                f"{where}: {dimension.name} is not a hyperparameter of {name}; choose among {', '.join(known)}."
            )
    low = {d.name: d.corners()[0] for d in dimensions}
    candidates = [low] + [{**low, d.name: value} for d in dimensions for value in d.corners()[1:]]
    for candidate in candidates:  # each built as a run builds it: on the env's preset, or SB3's defaults
        config = TwoPhaseConfig(algo, env_id, demo_episodes=0, episodes=1, hyperparameters=candidate, tuned=False)
        try:
            check_config(config)
        except (ValueError, TypeError) as error:
            shown = ", ".join(f"{k}={json.dumps(v)}" for k, v in candidate.items())
            raise UsageError(f"{where}: {name} refuses {shown}: {error}") from None


# ----------------------------------------------------------------------------- the objective
@dataclasses.dataclass(frozen=True)
class Protocol:
    """What a configuration's value means: a study keeps one protocol (its values compare only then)."""

    env_id: str
    algo: str
    seeds: tuple[int, ...]
    episodes: int
    demo_episodes: int
    exploit_every: int
    last: int
    budget: int | None = None  #: the fair fight's equal env steps (``--budget``; None: ``episodes`` decides)

    def as_json(self) -> dict[str, Any]:
        record = json.loads(json.dumps(dataclasses.asdict(self)))
        if self.budget is None:  # as studies made before the option recorded their protocol
            del record["budget"]
        return record


@dataclasses.dataclass(frozen=True)
class TuneSpec:
    """Everything a worker needs (sent to spawned processes, so plain data)."""

    protocol: Protocol
    space: tuple[Dimension, ...]
    storage: str  #: a database URL or a journal file's path (see :func:`open_storage`)
    study_name: str
    trials: int
    sampler_seed: int
    startup_trials: int
    demos: dict[int, str]  #: seed → recording (``""``: no supervised phase)
    preset: dict[str, Any] | None = None  #: ``--preset``'s tables (registered in every worker)
    preset_file: str | None = None


@cache
def load_recording(path: str) -> Any:
    """A recording read once per process: every trial of a worker learns from the same seeds'."""
    from sb3_pwcq.demonstrations import Demonstrations

    return Demonstrations.load(path)


def run_seed(
    protocol: Protocol, hyperparameters: dict[str, Any], seed: int, demos: str, on_trial: Any = None
) -> list[int]:
    """One run of the two-phase experiment; its exploitation trials' steps, in order.

    :param demos: the seed's recording (``""``: no supervised phase)
    :param on_trial: called with the protocol after each greedy trial of a budgeted run (the pruner's reports)
    """
    from sb3_pwcq.experiment import TwoPhaseConfig, run_two_phase

    config = TwoPhaseConfig(
        algo=protocol.algo,
        env_id=protocol.env_id,
        seed=seed,
        demo_episodes=protocol.demo_episodes,
        episodes=protocol.episodes,
        exploit_every=protocol.exploit_every,
        hyperparameters=hyperparameters,
        budget=protocol.budget,
        tuned=False,  # a deep learner: the sampled values over SB3's defaults (a tabular one: over the preset)
    )
    # references={}: the reference controllers' measurement is not part of the objective
    result = run_two_phase(config, load_recording(demos) if demos else None, references={}, on_trial=on_trial)
    return [trial.steps for trial in result.trials]


class Objective:
    """A trial: the sampled configuration on top of the preset (a deep learner: SB3's defaults), seed after seed,
    pruned when the running mean is bad: after each seed, or in a budgeted run (the fair fight's) at the first
    greedy trial after each further tenth of its budget, so that runs compare at equal robot experience, not at
    equal trial counts. User attributes: ``worker`` (host and pid), ``hyperparameters`` (decoded), and at the
    end (or when pruned) ``seed_last_means``, ``timeouts_after_trial_10`` and ``late_timeouts`` (``[at the
    limit, late trials]``) per seed run, ``wall_seconds``."""

    def __init__(self, spec: TuneSpec) -> None:
        self.spec = spec
        self.time_limit = time_limit_of(spec.protocol.env_id)

    def __call__(self, trial: Trial) -> float:
        start = time.perf_counter()
        # first, so that a killed process's trial can be told from a live one (fail_dead_trials)
        trial.set_user_attr("worker", {"host": socket.gethostname(), "pid": os.getpid()})
        hyperparameters = {dimension.name: dimension.suggest(trial) for dimension in self.spec.space}
        trial.set_user_attr("hyperparameters", hyperparameters)
        protocol, means, timeouts = self.spec.protocol, {}, {}
        try:
            for step, seed in enumerate(protocol.seeds):
                if protocol.budget is None:
                    steps = run_seed(protocol, hyperparameters, seed, self.spec.demos[seed])
                else:
                    report = self.reporter(trial, step, means)
                    steps = run_seed(protocol, hyperparameters, seed, self.spec.demos[seed], on_trial=report)
                means[str(seed)] = self.last_mean(steps)
                late = steps[EARLY_TRIALS:]
                timeouts[str(seed)] = [sum(s >= self.time_limit for s in late), len(late)]
                value = statistics.mean(means.values())
                if protocol.budget is not None:
                    continue  # reported within the run
                trial.report(value, step)
                # after the last seed the value is complete: keep it rather than prune it
                if step < len(protocol.seeds) - 1 and trial.should_prune():
                    raise optuna.TrialPruned(f"running mean {value:.1f} after {step + 1} seed(s)")
        finally:  # pruned or not, what was measured is kept; once per trial: each write is a database commit
            trial.set_user_attr("seed_last_means", means)
            trial.set_user_attr("timeouts_after_trial_10", {seed: k for seed, (k, _) in timeouts.items()})
            trial.set_user_attr("late_timeouts", timeouts)
            trial.set_user_attr("wall_seconds", time.perf_counter() - start)
        return value

    def last_mean(self, steps: Sequence[int]) -> float:
        """The mean steps of a run's last ``--last`` greedy trials (the time limit if it held none)."""
        return statistics.mean(steps[-self.spec.protocol.last :]) if steps else float(self.time_limit)

    def reporter(self, trial: Trial, index: int, done: dict[str, float]) -> Callable[[Any], None]:
        """``on_trial`` for seed number ``index`` of a budgeted run: at the first greedy trial after each further
        tenth of the budget (1 to 9: the run's end is its value, never pruned), report the running value (the
        seeds done and this one's last trials so far) and prune a bad one; a rerun of a trial pruned under the
        fair fight's first rule (``rerun_of``) runs in full."""
        reported = [0]  # the last tenth reported

        def report(protocol: Any) -> None:
            tenth = 10 * protocol.env_steps // protocol.budget
            if tenth <= reported[0] or tenth >= 10:
                return
            reported[0] = tenth
            value = statistics.mean([*done.values(), self.last_mean([t.steps for t in protocol.trials])])
            trial.report(value, index * SEED_STEP + tenth * TENTH_STEP)
            if "rerun_of" not in trial.user_attrs and trial.should_prune():
                raise optuna.TrialPruned(f"running value {value:.1f} at seed {index + 1}, {tenth}/10 of its budget")

        return report


# ----------------------------------------------------------------------------- the study on disk
def resolve_storage(text: str | None, out: Path) -> str:
    """``--storage`` as :func:`open_storage` takes it: a database URL as given, a journal file's absolute path;
    default ``OUT/study.db`` (SQLite)."""
    if text is None:
        return f"sqlite:///{(out / 'study.db').resolve()}"
    if "://" in text:
        return text
    path = Path(text)
    if path.suffix in SQLITE_SUFFIXES:
        return f"sqlite:///{path.resolve()}"
    if path.suffix in JOURNAL_SUFFIXES:
        return str(path.resolve())
    raise UsageError(
        f"--storage {text}: give a database URL (sqlite:///study.db, postgresql://...), a SQLite "
        f"file ({', '.join(SQLITE_SUFFIXES)}) or a journal file ({', '.join(JOURNAL_SUFFIXES)})."
    )


def retry_stale(study: optuna.Study, trial: FrozenTrial) -> None:
    """A trial failed for its lost heartbeat, or left by a killed process: queue its configuration again."""
    study.enqueue_trial(dict(trial.params), user_attrs={"retry_of": trial.number})


@cache  # one per process: opening a database costs half a second
def open_storage(storage: str) -> optuna.storages.BaseStorage:
    """A database URL: Optuna's ``RDBStorage`` with a heartbeat (a running trial whose process died is failed
    :data:`GRACE_SECONDS` later, by whichever worker starts a trial). Else a journal file."""
    if "://" in storage:
        return open_database(storage)
    try:
        from optuna.storages.journal import JournalFileBackend
    except ImportError:  # Optuna < 4
        from optuna.storages import JournalFileStorage as JournalFileBackend
    return optuna.storages.JournalStorage(JournalFileBackend(storage))


def open_database(url: str, attempts: int = 3) -> optuna.storages.RDBStorage:
    """Optuna's ``RDBStorage`` with a heartbeat. Two processes opening a new database at once both create its
    tables and one fails (machines of a job array starting together): it tries again, and finds them."""
    import sqlalchemy.exc

    engine = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {}  # several writers wait
    for attempt in range(attempts):
        try:
            with warnings.catch_warnings():  # the heartbeat is "experimental" since Optuna 2.9; it is what we need
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(
                    url,
                    engine_kwargs=engine,
                    heartbeat_interval=HEARTBEAT_SECONDS,
                    grace_period=GRACE_SECONDS,
                    heartbeat_stale_trial_callback=retry_stale,
                )
        except sqlalchemy.exc.OperationalError:
            if attempt == attempts - 1:
                raise
            time.sleep(0.5 * (attempt + 1))
    raise AssertionError("unreachable")


def worker_seed(sampler_seed: int, finished: int, worker: int) -> int:
    """The sampler's seed in one worker: a resumed study or a second worker does not redraw the first trials'
    configurations (a fixed seed would), yet the same command on a fresh storage draws the same ones."""
    return int(np.random.SeedSequence([sampler_seed, finished, worker]).generate_state(1)[0])


def open_study(spec: TuneSpec, worker: int = 0) -> optuna.Study:
    study = optuna.load_study(study_name=spec.study_name, storage=open_storage(spec.storage))
    seed = worker_seed(spec.sampler_seed, len(study.get_trials(deepcopy=False)), worker)
    study.sampler = optuna.samplers.TPESampler(seed=seed)
    startup = spec.startup_trials
    if spec.protocol.budget is None:
        study.pruner = optuna.pruners.MedianPruner(n_startup_trials=startup, n_warmup_steps=0)
    else:  # against as many earlier trials reported at the same point: the fair fight's first rule's do not count
        warmup = WARMUP_TENTHS * TENTH_STEP
        pruner = optuna.pruners.MedianPruner(n_startup_trials=startup, n_warmup_steps=warmup, n_min_trials=startup)
        study.pruner = pruner
    return study


def counted(study: optuna.Study, budgeted: bool = False) -> int:
    """The trials a study holds: finished, pruned or running; in a budgeted one, less those pruned under the fair
    fight's first rule, which run again in full (:func:`pruned_at_trial_index`)."""
    superseded = len(pruned_at_trial_index(study)) if budgeted else 0
    return len(study.get_trials(deepcopy=False, states=COUNTED)) - superseded


def pruned_at_trial_index(study: optuna.Study) -> list[FrozenTrial]:
    """The trials of a budgeted study pruned under the fair fight's first rule, whose report step was a greedy
    trial's index (every step below :data:`TENTH_STEP`): it set a run against only the runs that had held as many
    greedy trials."""
    pruned = study.get_trials(deepcopy=False, states=(TrialState.PRUNED,))
    return [t for t in pruned if t.intermediate_values and max(t.intermediate_values) % SEED_STEP < TENTH_STEP]


def rerun_pruned_at_trial_index(study: optuna.Study) -> list[int]:
    """Queue each such trial's configuration once, to run in full; their numbers."""
    queued = {t.user_attrs.get("rerun_of") for t in study.get_trials(deepcopy=False)}
    todo = [t for t in pruned_at_trial_index(study) if t.number not in queued]
    for old in todo:
        study.enqueue_trial(dict(old.params), user_attrs={"rerun_of": old.number})
    return [t.number for t in todo]


def work(job: dict[str, Any]) -> int:
    """One worker: trials until the study holds ``spec.trials`` counted ones; returns how many it ran.

    The count is read before each trial from the shared storage, so several workers (or machines) stop
    together; two that read it at the same instant may run one trial more than asked.
    """
    spec, worker = job["spec"], job["worker"]
    if spec.preset is not None:  # a spawned worker starts without what the parent registered
        from sb3_pwcq.presets import register_preset

        register_preset(spec.protocol.env_id, spec.preset, spec.preset_file or "--preset")
    study, objective = open_study(spec, worker), Objective(spec)
    ran = 0
    budgeted = spec.protocol.budget is not None
    # a tabular error stops this worker (its trial is marked failed); a deep configuration that raises (a diverging
    # net) fails alone and the study goes on
    catch = () if LEARNERS[spec.protocol.algo].tabular else (Exception,)
    while counted(study, budgeted) < spec.trials and ran < spec.trials:  # ran: a bound should another worker fail
        study.optimize(objective, n_trials=1, catch=catch)
        ran += 1
    return ran


def process_alive(pid: Any) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return True  # not ours to judge
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def fail_dead_trials(study: optuna.Study) -> list[int]:
    """Fail the running trials whose worker ran on this machine and is gone (a killed study), and queue their
    configurations again; returns their numbers. Trials of live processes and other machines are left."""
    host, failed = socket.gethostname(), []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker = trial.user_attrs.get("worker") or {}
        if worker.get("host") == host and not process_alive(worker.get("pid")):
            study.tell(trial.number, state=TrialState.FAIL, skip_if_finished=True)
            retry_stale(study, trial)
            failed.append(trial.number)
    return failed


def as_option(key: str, value: Any) -> str:
    """A protocol field as the option that sets it: ``seeds``, ``[100, 101]`` → ``--seeds 100 101``."""
    flag = {"env_id": "--env"}.get(key, "--" + key.replace("_", "-"))
    return " ".join([flag, *map(str, value)]) if isinstance(value, list) else f"{flag} {value}"


def fair_fight_protocol(protocol: Protocol) -> dict[str, Any] | None:
    """How the fair fight's studies recorded ``protocol``: a deep learner on its own id, its recording's 60
    episodes (or none), a trial every 5 episodes, the last 10 trials' mean at a budget; None for any other."""
    learner = LEARNERS[protocol.algo]
    fair = (learner.env_id, DEFAULT_DEMO_EPISODES if learner.demonstrations else 0, 5, 10, protocol.budget)
    if (protocol.env_id, protocol.demo_episodes, protocol.exploit_every, protocol.last, protocol.episodes) != fair:
        return None
    return {
        "method": protocol.algo,
        "env_id": protocol.env_id,
        "budget": protocol.budget,
        "seeds": list(protocol.seeds),
        "objective": "mean over seeds of the mean steps of the last 10 greedy trials at the 1x budget "
        f"({protocol.budget})",
    }


def create_or_resume(spec: TuneSpec) -> optuna.Study:
    """The study, created if new; refuse one made with another protocol (its values would not compare)."""
    try:
        study = optuna.create_study(
            storage=open_storage(spec.storage), study_name=spec.study_name, direction="minimize", load_if_exists=True
        )
    except Exception as error:  # a driver not installed, a server not reachable, a file not writable, ...
        raise UsageError(f"--storage {spec.storage} cannot be opened: {type(error).__name__}: {error}") from None
    if study.directions != [optuna.study.StudyDirection.MINIMIZE]:
        raise UsageError(f"study {spec.study_name!r} in {spec.storage} maximizes; give another --study-name.")
    mine, theirs = spec.protocol.as_json(), study.user_attrs.get(STUDY_ATTR)
    fair_fight = study.user_attrs.get(FAIR_FIGHT_ATTR)
    if theirs is None and fair_fight is not None:  # the fair fight's study: the same runs if it was this protocol
        if fair_fight != fair_fight_protocol(spec.protocol):
            raise UsageError(
                f"study {spec.study_name!r} in {spec.storage} is the fair fight's, run with {json.dumps(fair_fight)}; "
                "rerun with its protocol (--budget, its seeds, --episodes as the budget), or give another --study-name."
            )
        theirs = mine
    if theirs is None:
        study.set_user_attr(STUDY_ATTR, mine)
    elif theirs != mine:
        differences = ", ".join(
            f"{as_option(key, theirs.get(key))} (this command: {as_option(key, mine[key])})"
            for key in mine
            if theirs.get(key) != mine[key]
        )
        raise UsageError(
            f"study {spec.study_name!r} in {spec.storage} was run with {differences}; rerun with its "
            "protocol, or give another --study-name or --storage."
        )
    return study


# ----------------------------------------------------------------------------- recordings
def prepare_demonstrations(protocol: Protocol, out: Path, grid: Any) -> dict[int, str]:
    """One recording per seed in ``OUT/demos/`` (as ``sb3-pwcq reproduce`` keeps them: written atomically,
    reused while the env, seed and episode count are the same); seed → path, ``""`` without demonstrations."""
    from sb3_pwcq.reproduce import PrepareStore, prepare_job
    from sb3_pwcq.scaleout import JobFailure, JobsFailed

    if protocol.demo_episodes == 0:
        return {seed: "" for seed in protocol.seeds}
    (out / "demos").mkdir(parents=True, exist_ok=True)
    paths = {seed: str(out / "demos" / f"{protocol.env_id}-s{seed}.npz") for seed in protocol.seeds}
    jobs = [
        {"kind": "demos", "env": protocol.env_id, "seed": seed, "demo_episodes": protocol.demo_episodes, "path": path}
        for seed, path in paths.items()
    ]
    failures = [r for r in PrepareStore(out).map(grid, prepare_job, jobs, "recordings") if isinstance(r, JobFailure)]
    if failures:
        raise JobsFailed(failures, len(jobs), "recordings", f"No trial started; rerun with --out {out}.")
    return paths


# ----------------------------------------------------------------------------- the outputs
def toml_value(value: Any) -> str:
    """``value`` in TOML syntax (JSON's string escapes are TOML's)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | str):
        return json.dumps(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return repr(value) if math.isfinite(value) else ("-inf" if value < 0 else "inf")  # TOML's spelling
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(item) for item in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"{value!r} has no TOML form")


def hyperparameters_of(trial: FrozenTrial, space: Sequence[Dimension]) -> dict[str, Any]:
    """The trial's decoded configuration: as the objective recorded it, else decoded from its params."""
    if "hyperparameters" in trial.user_attrs:
        return dict(trial.user_attrs["hyperparameters"])
    by_name = {dimension.name: dimension for dimension in space}
    return {k: by_name[k].decode(v) if k in by_name else v for k, v in trial.params.items()}


def preset_snippet(study: optuna.Study, spec: TuneSpec) -> str:
    """The best configuration as a preset's ``[hyperparameters]`` table, with where it comes from."""
    best, protocol = study.best_trial, spec.protocol
    finished = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    lines = [
        f"# sb3-pwcq tune, study {spec.study_name!r}: trial {best.number}, the best of {finished} finished trials",
        f"# {best.value:.2f} = mean steps of the last {protocol.last} exploitation trials, seeds "
        + " ".join(map(str, protocol.seeds)),
        f"# ({protocol.demo_episodes} demonstration episodes, {protocol.episodes} learning episodes, an exploitation "
        f"trial every {protocol.exploit_every})",
        f"# Tuned for {protocol.algo}: name the table [hyperparameters.{protocol.algo}] to apply it to {protocol.algo} "
        "alone;",
        "# the other hyperparameters are the preset's. Report it on seeds 0-19, which the search did not see.",
        "[hyperparameters]",
    ]
    if not LEARNERS[protocol.algo].tabular:  # a deep learner has no preset: its values go to train's --set
        lines[3:5] = [
            f"# Tuned for {protocol.algo}: the others are SB3's defaults; give these to train --algo "
            f"{protocol.algo} with --set.",
            "# Report it on seeds 0-19, which the search did not see.",
        ]
    lines += [f"{name} = {toml_value(value)}" for name, value in hyperparameters_of(best, spec.space).items()]
    return "\n".join(lines) + "\n"


def shown(value: Any) -> str:
    """A value in a table cell: floats to 3 digits, the rest as JSON."""
    return f"{value:.3g}" if isinstance(value, float) else json.dumps(value)


def best_table(study: optuna.Study, spec: TuneSpec) -> Any:
    """The :data:`TOP` best finished trials, one column each (a row per hyperparameter reads better than a
    column per hyperparameter in 80 columns): value, per-seed means, 200-step trials, configuration."""
    from rich.table import Table
    from rich.text import Text

    trials = sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.value)[:TOP]
    table = Table(title=f"best trials of {spec.study_name} (lower is better)")
    table.add_column("")
    for trial in trials:
        table.add_column(f"trial {trial.number}", justify="right", overflow="fold")
    configs = [hyperparameters_of(trial, spec.space) for trial in trials]
    rows = {
        f"mean of last {spec.protocol.last}": [f"{trial.value:.1f}" for trial in trials],
        "per seed": [" ".join(f"{v:.0f}" for v in t.user_attrs.get("seed_last_means", {}).values()) for t in trials],
        f"200-step after trial {EARLY_TRIALS}": [
            str(sum(t.user_attrs.get("timeouts_after_trial_10", {}).values())) for t in trials
        ],
        **interval_rows(trials),
        **{d.name: [shown(config.get(d.name)) for config in configs] for d in spec.space},
    }
    for name, cells in rows.items():
        table.add_row(Text(name), *map(Text, cells))  # Text: a value such as "[1, 1, 2]" is not markup
    return table


def interval_rows(trials: list[Trial]) -> dict[str, list[str]]:
    """The 95 % bootstrap CI of each trial's mean over seeds, and P(it beats the best trial) for the per-seed
    means and the per-seed 200-step trials (rliable, :mod:`sb3_pwcq.stats`; — with one seed)."""
    from rliable import metrics

    from sb3_pwcq import stats

    def per_seed(trial: Trial, name: str) -> np.ndarray:
        return np.array(list(trial.user_attrs.get(name, {}).values()), dtype=np.float64)

    means = [per_seed(trial, "seed_last_means") for trial in trials]
    timeouts = [per_seed(trial, "timeouts_after_trial_10") for trial in trials]
    ci, p_steps, p_timeouts = [], [], []
    for index, (mine, late) in enumerate(zip(means, timeouts, strict=True)):
        ci.append(stats.interval(mine, metrics.aggregate_mean).format() if len(mine) > 1 else "—")
        against = index > 0 and len(mine) > 1 and len(means[0]) > 1
        p_steps.append(stats.probability_of_improvement(-mine, -means[0]).format(2) if against else "—")
        p_timeouts.append(stats.probability_of_improvement(-late, -timeouts[0]).format(2) if against else "—")
    return {
        "mean [95 % CI]": ci,
        f"P(beats trial {trials[0].number}): steps": p_steps,
        "P(…): 200-step trials": p_timeouts,
    }


def write_winner(study: optuna.Study, spec: TuneSpec, folder: Path) -> Path:
    """A deep learner's best trial as rl-zoo3 YAML (:func:`sb3_pwcq.tuned.write_tuned`), with the search's
    record in its ``tuning`` block: what ``train`` and the fair fight start from on the learner's id."""
    from sb3_pwcq import tuned

    protocol, learner, best = spec.protocol, LEARNERS[spec.protocol.algo], study.best_trial
    states = {state: len(study.get_trials(deepcopy=False, states=(state,))) for state in TrialState}
    superseded = len(pruned_at_trial_index(study)) if protocol.budget is not None else 0
    pruned = states[TrialState.PRUNED] - superseded
    budget = protocol.budget or protocol.episodes * time_limit_of(protocol.env_id)
    objective = fair_fight_protocol(protocol) or {}
    record = {
        "hyperparameters": hyperparameters_of(best, spec.space),
        "budget": budget,
        "study": spec.study_name,
        "storage": os.path.relpath(spec.storage) if Path(spec.storage).is_absolute() else spec.storage,
        "trials": states[TrialState.COMPLETE] + pruned,
        "complete": states[TrialState.COMPLETE],
        "pruned": pruned,
        "failed": states[TrialState.FAIL],
        "rerun_in_full": superseded,
        "seeds": list(protocol.seeds),
        "best_trial": best.number,
        "best_value": round(float(best.value), 3),
        "best_seed_last_means": best.user_attrs.get("seed_last_means", {}),
        "best_late_timeouts": {seed: f"{k} / {n}" for seed, (k, n) in best.user_attrs.get("late_timeouts", {}).items()},
        "sampler": "TPESampler",
        "pruner": f"MedianPruner(n_startup_trials={spec.startup_trials}, n_min_trials={spec.startup_trials}) at each "
        f"tenth of a run's budget, from the {WARMUP_TENTHS}th on"
        if protocol.budget is not None
        else f"MedianPruner(n_startup_trials={spec.startup_trials}) after each seed",
        "objective": objective.get(
            "objective", f"mean over seeds of the mean steps of the last {protocol.last} trials"
        ),
    }
    name = tuned.hyperparams_file(protocol.algo).name
    header = (
        f"rl-zoo3 hyperparameters of {learner.label} on {protocol.env_id}, tuned by sb3-pwcq tune: Optuna study\n"
        f"{record['study']!r}, {record['trials']} trials ({record['complete']} complete, {record['pruned']} pruned), "
        f"seeds {' '.join(map(str, record['seeds']))};\nbest: trial {record['best_trial']}, value "
        f"{record['best_value']} = {record['objective']} (lower is better).\n"
        "sb3-pwcq train and the fair fight read `tuning:` below; rl-zoo3 reads the env id's entry:\n"
        f"  python -m sb3_pwcq.zoo train --algo {protocol.algo} --env {protocol.env_id} -conf sb3_pwcq/zoo_hyperparams/"
        f"{name}\nThe search space is sb3_pwcq.learners.LEARNERS[...].space (docs/results/baselines-search.md)."
    )
    return tuned.write_tuned(protocol.algo, record, header, Path(folder) / name)


def time_limit_of(env_id: str) -> int:
    """The id's episode limit (imported here: the builder imports torch, which parsing needs not)."""
    from sb3_pwcq.builder import time_limit

    return time_limit(env_id)


def state_counts(study: optuna.Study) -> dict[str, int]:
    counts: dict[str, int] = {}
    for trial in study.get_trials(deepcopy=False):
        counts[trial.state.name.lower()] = counts.get(trial.state.name.lower(), 0) + 1
    return counts


def report(study: optuna.Study, spec: TuneSpec, out: Path) -> str | None:
    """Print the table and the snippet, write ``OUT/best_preset.toml``; the snippet (None: no finished trial)."""
    from rich.console import Console

    from sb3_pwcq.scaleout import write_text_atomically

    counts = ", ".join(f"{n} {state}" for state, n in sorted(state_counts(study).items()))
    print(f"study {spec.study_name!r} in {spec.storage}: {counts}")
    if not study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        print("No trial finished yet: no best configuration.")
        return None
    Console().print(best_table(study, spec))
    snippet = preset_snippet(study, spec)
    write_text_atomically(out / "best_preset.toml", snippet)
    print(f"\n{snippet}")  # plain print: rich would take [hyperparameters] for markup
    print(f"(written to {out / 'best_preset.toml'})")
    reported = " ".join(map(str, REPORTED_SEEDS))
    protocol = spec.protocol
    if LEARNERS[protocol.algo].tabular:
        how = (
            f"put these lines in the preset and run sb3-pwcq reproduce --algos {protocol.algo} --envs "
            f"{protocol.env_id} --seeds {reported} --no-ablations"
            + (f" --preset {shlex.quote(spec.preset_file)}" if spec.preset_file else "")
        )
    else:  # a deep learner's values go to train as they are: the list's search space over SB3's defaults
        best = hyperparameters_of(study.best_trial, spec.space)
        compact = {k: json.dumps(v, separators=(",", ":")) for k, v in best.items()}
        values = " ".join(f"--set {shlex.quote(f'{k}={v}')}" for k, v in compact.items())
        how = f"run sb3-pwcq train --algo {protocol.algo} --env {protocol.env_id} {values} --seed S for each of them"
    print(f"Report it on seeds {reported}, which the search did not see: {how}")
    return snippet


# ----------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="sb3-pwcq tune", description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="OmniRobotKickoff-v0", help="a registered env id with a preset")
    parser.add_argument("--algo", default="pwcqlb", choices=list(LEARNERS), help="a tabular or a deep learner")
    parser.add_argument("--trials", type=int, default=50, help="trials the study should hold (counting earlier ones)")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULT_SEEDS), help="seeds of each trial")
    parser.add_argument("--episodes", type=int, help="learning episodes per run (default 150; --budget's: the budget)")
    parser.add_argument(
        "--demo-episodes", type=int, help="demonstration episodes (0: none; default 60 where the learner takes them)"
    )
    parser.add_argument("--exploit-every", type=int, default=5, help="learning episodes between exploitation trials")
    parser.add_argument("--last", type=int, default=10, help="exploitation trials averaged in the objective")
    parser.add_argument(
        "--budget", type=int, help="env steps a run may take, recording and trials included (the fair fight's)"
    )
    parser.add_argument(
        "--write-yaml",
        type=Path,
        nargs="?",
        const=Path(__file__).parent / "zoo_hyperparams",
        help="a deep learner's winner as rl-zoo3 YAML into this folder (default sb3_pwcq/zoo_hyperparams/)",
    )
    parser.add_argument("--space", type=Path, help="a TOML file with a [tune.space] table (default: the preset's)")
    parser.add_argument(
        "--preset", type=Path, metavar="FILE", help="the env's preset (TOML) instead of the shipped one, as for train"
    )
    parser.add_argument("--out", type=Path, default=Path("results/tune"), help="recordings, study, best preset")
    parser.add_argument("--storage", help="database URL, *.db (SQLite) or *.log (journal); default OUT/study.db")
    parser.add_argument("--study-name", help="default: ALGO-ENV")
    parser.add_argument("--workers", type=int, default=1, help="processes working on the study")
    parser.add_argument("--sampler-seed", type=int, default=0)
    parser.add_argument("--startup-trials", type=int, default=5, help="finished trials before pruning starts")
    return parser


def check_counts(args: argparse.Namespace) -> None:
    minimum = {
        "trials": 1,
        "episodes": 1,
        "demo_episodes": 0,
        "exploit_every": 1,
        "last": 1,
        "workers": 1,
        "startup_trials": 0,
        "budget": 1,
    }
    for name, low in minimum.items():
        if getattr(args, name) is not None and getattr(args, name) < low:
            raise UsageError(
                f"--{name.replace('_', '-')} {getattr(args, name)} is out of range: use an integer ≥ {low}."
            )
    if args.exploit_every > args.episodes:
        raise UsageError(
            f"--exploit-every {args.exploit_every} is more than --episodes {args.episodes}: no "
            "exploitation trial would run."
        )
    trials = args.episodes // args.exploit_every
    if args.last > trials:
        raise UsageError(
            f"--last {args.last}: a run has only {trials} exploitation trials "
            f"(--episodes {args.episodes} // --exploit-every {args.exploit_every}); use --last {trials} or less."
        )
    if len(set(args.seeds)) != len(args.seeds) or not all(0 <= s < 2**32 for s in args.seeds):
        raise UsageError(f"--seeds {' '.join(map(str, args.seeds))}: give distinct integers in [0, 2**32).")


def check_env(env_id: str, algo: str, demo_episodes: int) -> None:
    import gymnasium as gym

    import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
    from sb3_pwcq.builder import controllers_env_id, registered_id
    from sb3_pwcq.presets import load_preset

    try:
        gym.spec(registered_id(env_id))
    except (gym.error.Error, ImportError) as error:
        raise UsageError(f"--env {env_id} is not a registered gymnasium id ({error}).") from None
    if demo_episodes and not LEARNERS[algo].demonstrations:
        raise UsageError(f"--demo-episodes {demo_episodes}: {algo} learns without a recording; use 0.")
    if demo_episodes and load_preset(controllers_env_id(env_id)).demonstration_controller is None:
        raise UsageError(
            f"--demo-episodes {demo_episodes}: {env_id}'s preset has no demonstrator; give --preset FILE.toml "
            "naming one, or use --demo-episodes 0."
        )


def plan(args: argparse.Namespace) -> TuneSpec:
    """Check what was typed (raising :class:`UsageError`) and make the workers' spec, before any work."""
    if args.demo_episodes is None:
        args.demo_episodes = DEFAULT_DEMO_EPISODES if LEARNERS[args.algo].demonstrations else 0
    if args.episodes is None:  # with a budget, the budget stops a run: an episode takes a step at least
        args.episodes = args.budget or 150
    if args.write_yaml is not None and LEARNERS[args.algo].tabular:
        raise UsageError(f"--write-yaml: {args.algo}'s winner goes into a preset (OUT/best_preset.toml), not YAML.")
    check_counts(args)
    preset = read_given_preset(args.preset, args.env)
    check_env(args.env, args.algo, args.demo_episodes)
    space, where = read_space(args.env, args.space, args.algo)
    check_space(space, where, args.env, args.algo)
    storage = resolve_storage(args.storage, args.out)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UsageError(f"--out {args.out} cannot be created ({error.strerror or error}).") from None
    protocol = Protocol(
        args.env,
        args.algo,
        tuple(args.seeds),
        args.episodes,
        args.demo_episodes,
        args.exploit_every,
        args.last,
        args.budget,
    )
    return TuneSpec(
        protocol=protocol,
        space=tuple(space),
        storage=storage,
        study_name=args.study_name or f"{args.algo}-{args.env}",
        trials=args.trials,
        sampler_seed=args.sampler_seed,
        startup_trials=args.startup_trials,
        demos={},
        preset=preset,
        preset_file=str(args.preset) if args.preset is not None else None,
    )


def read_given_preset(path: Path | None, env_id: str) -> dict[str, Any] | None:
    """``--preset FILE`` (:func:`sb3_pwcq.presets.use_preset_file`), or None without it.

    :raises UsageError: if it cannot be read or is not a preset
    """
    from sb3_pwcq.presets import use_preset_file

    try:
        return use_preset_file(path, env_id) if path is not None else None
    except ValueError as error:
        raise UsageError(f"--preset {error}") from None


def run_workers(spec: TuneSpec, out: Path, workers: int) -> int:
    """Record what is missing, then run the workers (in this process if one); the trials they ran."""
    from sb3_pwcq.scaleout import Grid

    with Grid("serial" if workers == 1 else "local", workers=workers, show_progress=False) as grid:
        spec = dataclasses.replace(spec, demos=prepare_demonstrations(spec.protocol, out, grid))
        return sum(grid.map(work, [{"spec": spec, "worker": worker} for worker in range(workers)], "workers"))


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Check the arguments, create or resume the study, run its trials, report the best configuration.

    :return: ``study`` (the Optuna study), ``preset`` (the snippet, None if no trial finished), ``ran``
        (trials this invocation ran), ``failed_dead`` (trials of killed processes failed on resume),
        ``wall_seconds``
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        spec = plan(args)
        study = create_or_resume(spec)
    except UsageError as error:
        parser.error(str(error))
    if set(spec.protocol.seeds) & set(REPORTED_SEEDS):
        print(
            "warning: --seeds includes seeds 0-19, which the README reports; tune on others (default 100-109).",
            file=sys.stderr,
        )
    if len(spec.protocol.seeds) < MIN_SEEDS:
        print(
            f"warning: {len(spec.protocol.seeds)} seed(s) per trial: fewer than {MIN_SEEDS} cannot tell settings "
            "apart on the robot (the default is 100-109; pruning keeps ten affordable).",
            file=sys.stderr,
        )
    failed_dead = fail_dead_trials(study)
    if failed_dead:
        print(f"trials {failed_dead} were left running by a killed process: failed, their configurations queued again")
    rerun = rerun_pruned_at_trial_index(study) if spec.protocol.budget is not None else []
    if rerun:
        print(f"trials {rerun} were pruned at a greedy trial's index: queued to run in full")
    try:
        ran = run_workers(spec, args.out, args.workers)
    except KeyboardInterrupt:
        print(
            f"interrupted; the finished trials are in {spec.storage}: rerun the same command to resume.",
            file=sys.stderr,
        )
        raise SystemExit(130) from None
    wall = time.perf_counter() - start
    print(f"this invocation ran {ran} trials in {wall:.0f} s ({args.workers} worker(s))")
    study = optuna.load_study(study_name=spec.study_name, storage=open_storage(spec.storage))
    snippet = report(study, spec, args.out)
    if args.write_yaml is not None and snippet is not None:
        print(f"wrote {write_winner(study, spec, args.write_yaml)}")
    return {"study": study, "preset": snippet, "ran": ran, "failed_dead": failed_dead, "wall_seconds": wall}


if __name__ == "__main__":
    # run as sb3_pwcq.tune, not __main__: spawned workers then unpickle sb3_pwcq.tune.work and TuneSpec
    from sb3_pwcq.tune import main as tune_main

    tune_main()
