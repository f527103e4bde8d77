"""The runner: the paper's two-phase experiment as one function, for every learner of
:data:`sb3_pwcq.learners.LEARNERS`: demonstrations → supervised phase → on-line learning with an exploitation
trial every k episodes. The CLI's ``train`` and ``--resume``, the tuner, the Figure 2 grid and the fair fight
(:func:`sb3_pwcq.fair_fight.run`) all call it, and :func:`run_or_resume` makes their one "resume or start"
decision. The model and its env come from :mod:`sb3_pwcq.builder`; checkpoints are :mod:`sb3_pwcq.checkpoints`'.

Env instances: the demonstrations are recorded on their own fresh env instance (a recording session), and
learning runs on another fresh instance; so a recording can be reused across algorithms and each run's
non-stationarity (battery, wheel fault after N episodes) counts the same episodes: the learning episodes
and the exploitation trials, in order.

The ε and α schedules run over ``episodes × time limit`` env steps, an upper bound of the on-line phase
(which stops after ``episodes`` learning episodes).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from sb3_pwcq.builder import (
    build_learner,
    controllers_env_id,
    deep_hyperparameters,
    learning_steps_bound,
    load_for_run,
    make_controller,
    make_learning_env,
)
from sb3_pwcq.callbacks import ControlPeriodLogger, ExposureMonitor, ScheduleHorizon
from sb3_pwcq.checkpoints import (
    RUN_FILE,
    Checkpointer,
    checkpoint_elapsed,
    latest_name,
    read_run,
    restore_checkpoint,
    run_text,
    write_run,
)
from sb3_pwcq.demonstrations import Demonstrations, collect_demonstrations
from sb3_pwcq.exposure import EpisodeExposure, write_exposure_csv
from sb3_pwcq.learners import DEFAULT_DEMO_EPISODES, LEARNERS, check_name
from sb3_pwcq.presets import DEMONSTRATOR, load_preset, register_preset
from sb3_pwcq.protocol import BudgetedTrials, ExploitationTrial, ExploitationTrials, run_episode
from sb3_pwcq.saving import save_learner
from sb3_pwcq.scaleout import software_stack
from sb3_pwcq.stopping import EStopPressed, OperatorStop, refuse_pressed_e_stop
from sb3_pwcq.tabular import TabularAlgorithm
from sb3_pwcq.wrappers import ControlPeriod

RUN_FORMAT = "sb3-pwcq-run/1"  #: ``OUT/run.json``'s format


def env_kwargs_key(env_kwargs: Mapping[str, Any] | None) -> str:
    """The env's keyword arguments as a part of a run's name: ``+key=value`` each, sorted, a string value bare
    (a file name holds no quotes), anything else as JSON (``+speed_separation=true``, ``+speed_separation=reach``)."""
    pairs = sorted((env_kwargs or {}).items())
    return "".join(f"+{key}={value if isinstance(value, str) else json.dumps(value)}" for key, value in pairs)


@dataclass
class TwoPhaseConfig:
    """One run of the experiment.

    :param algo: a name of :data:`sb3_pwcq.learners.LEARNERS`: a tabular algorithm (``q``, ``qhat``, ``qlb``,
        ``pwcq``, ``pwcqlb``) or a deep learner (``sac``, ``sac_demos``, ``td3``, ``td3_demos``, ``ppo``, ``dqn``,
        ``pwc_dqn``)
    :param env_id: a registered gymnasium id
    :param seed: seeds the recording, the model and the learning env
    :param demo_episodes: demonstration episodes (0: no supervised phase); default 60 for a learner that
        learns from a recording (:attr:`~sb3_pwcq.learners.Learner.demonstrations`), 0 for the others (they take none)
    :param episodes: on-line learning episodes
    :param exploit_every: learning episodes between two exploitation trials
    :param hyperparameters: overrides of the env's preset (tabular, see :mod:`sb3_pwcq.presets`) or of the
        deep learner's tuned values (flat, as :func:`sb3_pwcq.builder.model_kwargs` takes them)
    :param env_kwargs: keyword arguments of ``gym.make``
    :param tensorboard_log: folder for tensorboard logs, or None
    :param budget: env steps the run may take, the recording's, learning's and the trials' together (the fair
        fight's equal budget; learning stops at the first of it and ``episodes``); None: ``episodes`` decides
    :param checkpoint_every: learning env steps between two checkpoints at least (0: at every episode end)
    :param tuned: a deep learner starts from its tuned values on the id they were tuned on (False: from
        SB3's defaults; ``hyperparameters`` then hold all there is)
    :param preset: a preset's tables for ``env_id`` (:func:`sb3_pwcq.presets.read_preset_file`, ``train
        --preset``), used instead of the shipped one; kept in ``run.json``, so a resumed run needs no file
    :param preset_file: where ``preset`` was read from, as given (what ``train``'s summary names)
    """

    algo: str = "pwcqlb"
    env_id: str = "OmniRobotKickoff-v0"
    seed: int = 0
    demo_episodes: int | None = None
    episodes: int = 150
    exploit_every: int = 5
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    tensorboard_log: str | None = None
    budget: int | None = None
    checkpoint_every: int = 0
    tuned: bool = True
    preset: dict[str, Any] | None = None
    preset_file: str | None = None

    def __post_init__(self) -> None:
        if self.preset is not None:  # in every process that runs the config: a worker's, a resumed run's
            register_preset(self.env_id, self.preset, self.preset_file or "the run's preset")
        recording = check_name(self.algo).demonstrations
        if self.demo_episodes is None:
            self.demo_episodes = DEFAULT_DEMO_EPISODES if recording else 0
        if self.demo_episodes and not recording:
            raise ValueError(
                f"demo_episodes={self.demo_episodes}: {self.algo} learns without a recording; use 0, or "
                f"{self.algo}_demos (the recording in a second replay buffer) where there is one."
            )
        for name in ("demo_episodes", "episodes", "exploit_every", "checkpoint_every"):
            if getattr(self, name) < (1 if name in ("episodes", "exploit_every") else 0):
                raise ValueError(f"{name}={getattr(self, name)} is out of range.")
        if self.budget is not None and self.budget < 1:
            raise ValueError(f"budget={self.budget} is out of range: use a positive number of env steps, or None.")

    @property
    def deep(self) -> bool:
        """Whether the learner is one of SB3's deep ones (else a tabular algorithm)."""
        return not LEARNERS[self.algo].tabular


@dataclass
class TwoPhaseResult:
    """What one run produced."""

    config: TwoPhaseConfig
    model: TabularAlgorithm
    demonstrations: Demonstrations | None
    trials: list[ExploitationTrial]
    reference_steps: dict[str, float]
    learning_steps: int  #: env steps of the on-line phase (exploitation trials excluded)
    wall_seconds: float  #: of the whole run, over every process that took part in it
    protocol: ExploitationTrials | None = None  #: the exploitation protocol that ran (a subclass records more)
    stopped: str | None = None  #: what stopped learning early (an operator stop: ``"SIGINT"``, ...), or None
    exposure: list[EpisodeExposure] = field(default_factory=list)  #: every on-line episode's, in order
    resumed: int = 0  #: how many times the run continued from a checkpoint
    learn_seconds: float = 0.0  #: of which on-line learning and trials
    hyperparameters: dict[str, Any] = field(default_factory=dict)  #: the deep learner's, as it was built
    source: str = ""  #: where the deep learner's hyperparameters come from (its tuned YAML, SB3's defaults)

    @property
    def demo_steps(self) -> int:
        return len(self.demonstrations) if self.demonstrations is not None else 0

    @property
    def trial_steps(self) -> int:
        return sum(t.steps for t in self.trials)

    @property
    def total_env_steps(self) -> int:
        """Every env step the run took: demonstrations, learning and exploitation trials."""
        return self.demo_steps + self.learning_steps + self.trial_steps


def record_demonstrations(config: TwoPhaseConfig) -> Demonstrations | None:
    """The preset's demonstrator drives a fresh env for ``demo_episodes`` episodes (None if 0)."""
    if config.demo_episodes == 0:
        return None
    env_id = controllers_env_id(config.env_id)  # a continuous id's demonstrator drives its twin
    preset = load_preset(env_id)
    if preset.demonstration_controller is None:
        raise ValueError(f"{config.env_id} has no demonstration controller in its preset; use demo_episodes=0.")
    env = gym.make(env_id, **config.env_kwargs)
    try:
        expert = make_controller(preset.demonstration_controller, env)
        return collect_demonstrations(
            env, expert, config.demo_episodes, seed=config.seed, reset_options=preset.demonstration_reset_options
        )
    finally:
        env.close()


def reference_steps(env_id: str, n_episodes: int = 20, seed: int = 10_000, **env_kwargs: Any) -> dict[str, float]:
    """Mean episode length of each of the preset's reference controllers from the default start (a
    continuous-command id's: its discrete twin's, :func:`sb3_pwcq.builder.controllers_env_id`). The numbers a
    preset gives (``[references]``) are taken as they are; a preset that names no reference controller has its
    demonstrator measured (``"demonstrator"``: your own teacher is what a run must beat)."""
    env_id = controllers_env_id(env_id)
    preset = load_preset(env_id)
    controllers = preset.reference_controllers
    if not controllers and not preset.references and preset.demonstration_controller is not None:
        controllers = {DEMONSTRATOR: preset.demonstration_controller}
    means = dict(preset.references)
    for label, name in controllers.items():
        if label in means:
            continue
        env = gym.make(env_id, **env_kwargs)
        try:
            controller = make_controller(name, env)
            lengths = [run_episode(controller, env, seed if episode == 0 else None)[0] for episode in range(n_episodes)]
        finally:
            env.close()
        means[label] = float(np.mean(lengths))
    return means


def run_two_phase(
    config: TwoPhaseConfig,
    demonstrations: Demonstrations | None = None,
    references: dict[str, float] | None = None,
    on_episode: Callable[[int], None] | None = None,
    protocol_class: Callable[..., ExploitationTrials] = ExploitationTrials,
    checkpoints: Path | None = None,
    stop: OperatorStop | None = None,
    on_trial: Callable[[ExploitationTrials], None] | None = None,
) -> TwoPhaseResult:
    """Run the experiment: record (unless ``demonstrations`` are given), pretrain, learn with trials.

    :param config: the run
    :param demonstrations: a recording to reuse instead of recording one
    :param references: reference controllers' mean steps to reuse instead of measuring them
    :param on_episode: called after each learning episode with their count (a progress bar)
    :param protocol_class: the exploitation protocol's class (a subclass of
        :class:`~sb3_pwcq.protocol.ExploitationTrials` that also records something, for a benchmark)
    :param checkpoints: a folder to write a checkpoint into at every learning episode's end, for
        :func:`resume_two_phase` (:mod:`sb3_pwcq.checkpoints`); None: none
    :param stop: an operator stop (:class:`~sb3_pwcq.stopping.OperatorStop`) that can end learning early;
        the result then says so in ``stopped`` and has no references
    :param on_trial: called with the protocol after each exploitation trial (Optuna's pruning; it may raise)
    """
    start = time.perf_counter()
    if checkpoints is not None:
        run_text(dataclasses.asdict(config))  # a run that cannot be written down fails now, not after recording
    if demonstrations is None:
        demonstrations = record_demonstrations(config)
    model, hyperparameters, source = build_learner(config, demonstrations)  # learn() replays a recording first
    protocol = make_protocol(config, on_episode, stop, protocol_class, demonstrations, on_trial)
    if checkpoints is not None:
        write_run(checkpoints, dataclasses.asdict(config), demonstrations)
    spent = Spent(start)
    result = learn_with_trials(config, model, protocol, demonstrations, references, checkpoints, stop, spent, False)
    return dataclasses.replace(result, hyperparameters=hyperparameters, source=source)


@dataclass
class Spent:
    """What a run has spent: wall time since ``start`` in this process, on top of what earlier processes spent
    (``before``, a checkpoint's ``elapsed``), and of which the on-line phase."""

    start: float
    before: dict[str, Any] = field(default_factory=dict)
    resumed: bool = False
    learn_start: float | None = None

    def now(self) -> dict[str, Any]:
        now = time.perf_counter()
        learning = now - self.learn_start if self.learn_start is not None else 0.0
        return {
            "wall_seconds": float(self.before.get("wall_seconds", 0.0)) + now - self.start,
            "learn_seconds": float(self.before.get("learn_seconds", 0.0)) + learning,
            "resumed": int(self.before.get("resumed", 0)) + int(self.resumed),
        }


def resume_two_phase(
    checkpoints: Path,
    references: dict[str, float] | None = None,
    on_episode: Callable[[int], None] | None = None,
    stop: OperatorStop | None = None,
    tensorboard_log: str | None = None,
    on_trial: Callable[[ExploitationTrials], None] | None = None,
) -> TwoPhaseResult:
    """Continue a run of :func:`run_two_phase` from its newest checkpoint, as if it had never stopped. A run
    that stopped before its first checkpoint (while its learning env was being reset) starts again from its
    recording: the same run, without recording the demonstrations again.

    :param checkpoints: the folder the run wrote its checkpoints into (its ``run.json`` at least)
    :param references: as for :func:`run_two_phase`
    :param on_episode: as for :func:`run_two_phase` (first called with the episode after the checkpoint's)
    :param stop: as for :func:`run_two_phase`
    :param tensorboard_log: where the logs go from now on (default: where the run put them), e.g. the run's
        folder seen from another working directory
    :param on_trial: as for :func:`run_two_phase`
    :raises ~sb3_pwcq.checkpoints.CheckpointError: if the folder holds no run
    :raises ~sb3_pwcq.stopping.EStopPressed: if the robot's e-stop is pressed (nothing is sent to it)
    """
    start = time.perf_counter()
    run, demonstrations = read_run(checkpoints)
    config = TwoPhaseConfig(**run)
    if tensorboard_log is not None:
        config = dataclasses.replace(config, tensorboard_log=tensorboard_log)
    env = make_learning_env(config)
    try:
        refuse_pressed_e_stop(env)  # before any reset or command
    except EStopPressed:
        env.close()
        raise
    if latest_name(checkpoints) is None:
        env.close()
        return run_two_phase(config, demonstrations, references, on_episode, checkpoints=checkpoints, stop=stop)
    protocol = make_protocol(config, on_episode, stop, demonstrations=demonstrations, on_trial=on_trial)
    if config.deep:
        torch.set_num_threads(1)  # as build_learner: the results do not depend on the machine's cores
    model = restore_checkpoint(checkpoints, env, protocol, load_for_run(config))
    model.tensorboard_log = config.tensorboard_log
    spent = Spent(start, checkpoint_elapsed(checkpoints), resumed=True)
    result = learn_with_trials(config, model, protocol, demonstrations, references, checkpoints, stop, spent, True)
    hyperparameters, source = deep_hyperparameters(config) if config.deep else (dict(config.hyperparameters), "")
    return dataclasses.replace(result, hyperparameters=hyperparameters, source=source)


def run_or_resume(
    config: TwoPhaseConfig,
    checkpoints: Path | None,
    demonstrations: Demonstrations | None = None,
    references: dict[str, float] | None = None,
    on_episode: Callable[[int], None] | None = None,
    stop: OperatorStop | None = None,
    on_trial: Callable[[ExploitationTrials], None] | None = None,
    tensorboard_log: str | None = None,
) -> TwoPhaseResult:
    """The one "resume or start" decision (``train``, ``train --resume``, the fair fight): continue the run whose
    ``run.json`` is in ``checkpoints`` (:func:`resume_two_phase`: the folder holds the run, its recording and
    its logs' place, ``tensorboard_log`` if given), else start ``config`` (:func:`run_two_phase`, with
    ``demonstrations`` if given, writing checkpoints into ``checkpoints`` unless it is None)."""
    if checkpoints is not None and (checkpoints / RUN_FILE).exists():
        return resume_two_phase(checkpoints, references, on_episode, stop, tensorboard_log, on_trial)
    return run_two_phase(
        config, demonstrations, references, on_episode, checkpoints=checkpoints, stop=stop, on_trial=on_trial
    )


def make_protocol(
    config: TwoPhaseConfig,
    on_episode: Callable[[int], None] | None,
    stop: OperatorStop | None,
    protocol_class: Callable[..., ExploitationTrials] = ExploitationTrials,
    demonstrations: Demonstrations | None = None,
    on_trial: Callable[[ExploitationTrials], None] | None = None,
) -> ExploitationTrials:
    """The run's exploitation protocol (with a ``budget``, :class:`~sb3_pwcq.protocol.BudgetedTrials`, the
    recording's steps counted in it), with an :class:`~sb3_pwcq.callbacks.ExposureMonitor` watching its trials
    (:func:`exposure_monitor`); an operator stop also abandons a trial in progress."""
    abandon = stop.is_requested if stop is not None else None
    if config.budget is not None:
        demo_steps = len(demonstrations) if demonstrations is not None else 0
        protocol = BudgetedTrials(
            config.budget,
            demo_steps,
            config.exploit_every,
            config.episodes,
            on_trial,
            on_episode=on_episode,
            abandon=abandon,
        )
    else:
        protocol = protocol_class(config.exploit_every, config.episodes, on_episode=on_episode, abandon=abandon)
        if on_trial is not None:
            raise ValueError("on_trial needs a budgeted run (config.budget).")
    ExposureMonitor(protocol)
    return protocol


def exposure_monitor(protocol: ExploitationTrials) -> ExposureMonitor | None:
    """The exposure monitor that :func:`make_protocol` attached to ``protocol``."""
    return next((o for o in protocol.observers if isinstance(o, ExposureMonitor)), None)


def learn_with_trials(
    config: TwoPhaseConfig,
    model: TabularAlgorithm,
    protocol: ExploitationTrials,
    demonstrations: Demonstrations | None,
    references: dict[str, float] | None,
    checkpoints: Path | None,
    stop: OperatorStop | None,
    spent: Spent,
    resumed: bool,
) -> TwoPhaseResult:
    """The on-line phase of a new or a resumed run, then the references."""
    env = model.get_env().envs[0]
    demo_steps = len(demonstrations) if demonstrations is not None else 0
    horizon = learning_steps_bound(config, env, demo_steps)
    # episodes stopped on a robot do not count: their steps come on top, the schedules' horizon stays
    total_timesteps = horizon + (protocol.stopped_steps if config.budget is None else 0)
    if protocol.learning_episodes < config.episodes or protocol.trial_due:
        checkpointer = (
            Checkpointer(checkpoints, protocol, stop, resumed, config.checkpoint_every, spent.now)
            if checkpoints is not None
            else None
        )
        # a robot's env that keeps its control period has it logged (tensorboard's time/control_* keys)
        periods = ControlPeriodLogger() if any(model.get_env().env_is_wrapped(ControlPeriod)) else None
        # the monitor before the protocol, the checkpointer after both: a checkpoint holds the episode's rows
        monitor = exposure_monitor(protocol)
        kept = ScheduleHorizon(horizon) if total_timesteps > horizon else None
        callbacks = [c for c in (stop, monitor, protocol, checkpointer, periods, kept) if c is not None]
        spent.learn_start = time.perf_counter()
        try:
            # the ε and α schedules run over the whole run's steps: a resumed learn() gets the rest of them
            model.learn(
                total_timesteps=total_timesteps - model.num_timesteps,
                callback=callbacks if len(callbacks) > 1 else protocol,
                log_interval=config.exploit_every,
                reset_num_timesteps=not resumed,
            )
        except BaseException:  # an interrupt outside a step (the first reset), or a failure: leave the robot standing
            model.get_env().close()
            raise
    stopped = stop.requested if stop is not None else None
    elapsed = spent.now()
    if references is None and stopped is None:
        references = reference_steps(config.env_id, **config.env_kwargs)
    return TwoPhaseResult(
        config=config,
        model=model,
        demonstrations=demonstrations,
        trials=protocol.trials,
        reference_steps=references or {},
        learning_steps=model.num_timesteps,
        wall_seconds=elapsed["wall_seconds"],
        protocol=protocol,
        stopped=stopped,
        exposure=list(monitor.rows) if (monitor := exposure_monitor(protocol)) is not None else [],
        resumed=elapsed["resumed"],
        learn_seconds=elapsed["learn_seconds"],
    )


def write_trials_csv(trials: list[ExploitationTrial], path: Path) -> Path:
    """One row per exploitation trial: index, learning episodes so far, steps, return, success (empty when
    the env does not say), timesteps."""
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(ExploitationTrial.__dataclass_fields__))
        writer.writeheader()
        writer.writerows(trial.as_row() for trial in trials)
    return path


def trial_from_row(row: dict[str, str]) -> ExploitationTrial:
    """One trial from a CSV row of :class:`ExploitationTrial`'s fields (other columns are ignored)."""
    return ExploitationTrial(
        int(row["index"]),
        int(row["learning_episodes"]),
        int(row["steps"]),
        float(row["episode_return"]),
        {"True": True, "False": False}.get(row["success"]),  # an empty cell: unknown (None)
        int(row["learning_timesteps"]),
    )


def read_trials_csv(path: Path) -> list[ExploitationTrial]:
    with path.open(newline="") as handle:
        return [trial_from_row(row) for row in csv.DictReader(handle)]


def write_outputs(result: TwoPhaseResult, out_dir: Path) -> dict[str, Path]:
    """``model.zip``, ``demonstrations.npz``, ``exploit.csv``, ``exposure.csv`` (:mod:`sb3_pwcq.exposure`),
    ``references.json`` (the reference controllers' mean steps), ``run.json`` (:func:`run_record`),
    ``learning_curve.png`` and a tabular model's pictures (``policy_map.png`` where the grid allows,
    ``q_values.png``; also logged as tensorboard images)."""
    from sb3_pwcq.pictures import log_pictures, save_pictures
    from sb3_pwcq.plots import plot_learning_curve

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"model": out_dir / "model.zip"}
    save_learner(result.model, paths["model"])  # the same bytes for the same model (a resumed run's too)
    if result.demonstrations is not None:
        paths["demonstrations"] = result.demonstrations.save(out_dir / "demonstrations.npz")
    paths["exploit"] = write_trials_csv(result.trials, out_dir / "exploit.csv")
    paths["exposure"] = write_exposure_csv(result.exposure, out_dir / "exposure.csv")
    paths["references"] = out_dir / "references.json"
    paths["references"].write_text(json.dumps(result.reference_steps, indent=1) + "\n")
    paths["run"] = out_dir / "run.json"
    paths["run"].write_text(json.dumps(run_record(result), indent=1) + "\n")
    title = f"{type(result.model).__name__} on {result.config.env_id}, seed {result.config.seed}"
    time_limit = result.model.env.envs[0].spec.max_episode_steps if result.model.env is not None else None
    paths["learning_curve"] = plot_learning_curve(
        result.trials, result.reference_steps, out_dir / "learning_curve.png", title, time_limit
    )
    if isinstance(result.model, TabularAlgorithm):
        for picture in save_pictures(result.model, out_dir, type(result.model).__name__):
            paths[picture.stem] = picture
        log_pictures(result.model)  # the same pictures as tensorboard images
    return paths


def run_record(result: TwoPhaseResult) -> dict[str, Any]:
    """``run.json``: what the run was (its config, its learner's class and hyperparameters) and what it took
    (env steps of each phase, wall time, resumes, the software it ran on); ``sb3-pwcq compare`` reads it."""
    return {
        "format": RUN_FORMAT,
        "config": dataclasses.asdict(result.config),
        "learner": type(result.model).__name__,
        "hyperparameters": result.hyperparameters,
        "source": result.source,
        "demo_steps": result.demo_steps,
        "learning_steps": result.learning_steps,
        "trial_steps": result.trial_steps,
        "total_env_steps": result.total_env_steps,
        "wall_seconds": round(result.wall_seconds, 1),
        "resumed": result.resumed,
        "stack": software_stack(),
    }
