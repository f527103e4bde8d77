"""The paper's two-phase experiment as one function: demonstrations → supervised phase → on-line learning
with an exploitation trial every k episodes. The CLI's ``train`` and the benchmark grid both call it.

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
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import sb3_pwcq_envs
from sb3_pwcq.algorithms import PWCQ, PWCQLB, QLB, QHat, QLearning
from sb3_pwcq.callbacks import ControlPeriodLogger, ExposureMonitor
from sb3_pwcq.checkpoints import Checkpointer, latest_name, read_run, restore_checkpoint, run_text, write_run
from sb3_pwcq.demonstrations import Demonstrations, collect_demonstrations
from sb3_pwcq.exposure import EpisodeExposure, write_exposure_csv
from sb3_pwcq.presets import load_preset
from sb3_pwcq.protocol import ExploitationTrial, ExploitationTrials, run_episode
from sb3_pwcq.stopping import OperatorStop
from sb3_pwcq.tabular import TabularAlgorithm
from sb3_pwcq.wrappers import ControlPeriod

#: the CLI's names of the five algorithms
ALGORITHMS: dict[str, type[TabularAlgorithm]] = {
    "q": QLearning,
    "qhat": QHat,
    "qlb": QLB,
    "pwcq": PWCQ,
    "pwcqlb": PWCQLB,
}
DEFAULT_TIME_LIMIT = 1000  # env steps, for envs registered without one


@dataclass
class TwoPhaseConfig:
    """One run of the experiment.

    :param algo: one of :data:`ALGORITHMS` (``q``, ``qhat``, ``qlb``, ``pwcq``, ``pwcqlb``)
    :param env_id: a registered gymnasium id
    :param seed: seeds the recording, the model and the learning env
    :param demo_episodes: demonstration episodes (0: no supervised phase)
    :param episodes: on-line learning episodes
    :param exploit_every: learning episodes between two exploitation trials
    :param hyperparameters: overrides of the env's preset (see :mod:`sb3_pwcq.presets`)
    :param env_kwargs: keyword arguments of ``gym.make``
    :param tensorboard_log: folder for tensorboard logs, or None
    """

    algo: str = "pwcqlb"
    env_id: str = "OmniRobotKickoff-v0"
    seed: int = 0
    demo_episodes: int = 60
    episodes: int = 150
    exploit_every: int = 5
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    tensorboard_log: str | None = None

    def __post_init__(self) -> None:
        if self.algo not in ALGORITHMS:
            raise ValueError(f"algo={self.algo!r}: choose one of {sorted(ALGORITHMS)}.")
        for name in ("demo_episodes", "episodes", "exploit_every"):
            if getattr(self, name) < (0 if name == "demo_episodes" else 1):
                raise ValueError(f"{name}={getattr(self, name)} is out of range.")


@dataclass
class TwoPhaseResult:
    """What one run produced."""

    config: TwoPhaseConfig
    model: TabularAlgorithm
    demonstrations: Demonstrations | None
    trials: list[ExploitationTrial]
    reference_steps: dict[str, float]
    learning_steps: int  #: env steps of the on-line phase (exploitation trials excluded)
    wall_seconds: float
    protocol: ExploitationTrials | None = None  #: the exploitation protocol that ran (a subclass records more)
    stopped: str | None = None  #: what stopped learning early (an operator stop: ``"SIGINT"``, ...), or None
    exposure: list[EpisodeExposure] = field(default_factory=list)  #: every on-line episode's, in order

    @property
    def total_env_steps(self) -> int:
        """Every env step the run took: demonstrations, learning and exploitation trials."""
        demo = len(self.demonstrations) if self.demonstrations is not None else 0
        return demo + self.learning_steps + sum(t.steps for t in self.trials)


def make_controller(name: str, env: gym.Env) -> Any:
    """A reference controller of :mod:`sb3_pwcq_envs` by class name."""
    try:
        return getattr(sb3_pwcq_envs, name)(env)
    except AttributeError:
        raise ValueError(f"No controller named {name!r} in sb3_pwcq_envs.") from None


def record_demonstrations(config: TwoPhaseConfig) -> Demonstrations | None:
    """The preset's demonstrator drives a fresh env for ``demo_episodes`` episodes (None if 0)."""
    if config.demo_episodes == 0:
        return None
    preset = load_preset(config.env_id)
    if preset.demonstration_controller is None:
        raise ValueError(f"{config.env_id} has no demonstration controller in its preset; use demo_episodes=0.")
    env = gym.make(config.env_id, **config.env_kwargs)
    try:
        expert = make_controller(preset.demonstration_controller, env)
        return collect_demonstrations(
            env, expert, config.demo_episodes, seed=config.seed, reset_options=preset.demonstration_reset_options
        )
    finally:
        env.close()


def reference_steps(env_id: str, n_episodes: int = 20, seed: int = 10_000, **env_kwargs: Any) -> dict[str, float]:
    """Mean episode length of each of the preset's reference controllers from the default start."""
    means = {}
    for label, name in load_preset(env_id).reference_controllers.items():
        env = gym.make(env_id, **env_kwargs)
        controller = make_controller(name, env)
        lengths = [run_episode(controller, env, seed if episode == 0 else None)[0] for episode in range(n_episodes)]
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
    """
    start = time.perf_counter()
    if checkpoints is not None:
        run_text(dataclasses.asdict(config))  # a run that cannot be written down fails now, not after recording
    if demonstrations is None:
        demonstrations = record_demonstrations(config)
    env = gym.make(config.env_id, **config.env_kwargs)
    env.reset(seed=config.seed)  # seeds the learning env's random stream; learn() resets it again
    # the constructor fills what is not overridden from the env's preset (one source for CLI and Python)
    model = ALGORITHMS[config.algo](
        env,
        seed=config.seed,
        tensorboard_log=config.tensorboard_log,
        demonstrations=demonstrations,
        **config.hyperparameters,
    )  # learn() replays the demonstrations first
    protocol = make_protocol(config, on_episode, stop, protocol_class)
    if checkpoints is not None:
        write_run(checkpoints, dataclasses.asdict(config), demonstrations)
    return learn_with_trials(config, model, protocol, demonstrations, references, checkpoints, stop, start, False)


def resume_two_phase(
    checkpoints: Path,
    references: dict[str, float] | None = None,
    on_episode: Callable[[int], None] | None = None,
    stop: OperatorStop | None = None,
    tensorboard_log: str | None = None,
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
    :raises ~sb3_pwcq.checkpoints.CheckpointError: if the folder holds no run
    """
    start = time.perf_counter()
    run, demonstrations = read_run(checkpoints)
    config = TwoPhaseConfig(**run)
    if tensorboard_log is not None:
        config = dataclasses.replace(config, tensorboard_log=tensorboard_log)
    if latest_name(checkpoints) is None:
        return run_two_phase(config, demonstrations, references, on_episode, checkpoints=checkpoints, stop=stop)
    protocol = make_protocol(config, on_episode, stop)
    model = restore_checkpoint(checkpoints, gym.make(config.env_id, **config.env_kwargs), protocol)
    model.tensorboard_log = config.tensorboard_log
    return learn_with_trials(config, model, protocol, demonstrations, references, checkpoints, stop, start, True)


def make_protocol(
    config: TwoPhaseConfig,
    on_episode: Callable[[int], None] | None,
    stop: OperatorStop | None,
    protocol_class: Callable[..., ExploitationTrials] = ExploitationTrials,
) -> ExploitationTrials:
    """The run's exploitation protocol, with an :class:`~sb3_pwcq.callbacks.ExposureMonitor` watching its
    trials (:func:`exposure_monitor`); an operator stop also abandons a trial in progress."""
    abandon = stop.is_requested if stop is not None else None
    protocol = protocol_class(config.exploit_every, config.episodes, on_episode=on_episode, abandon=abandon)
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
    start: float,
    resumed: bool,
) -> TwoPhaseResult:
    """The on-line phase of a new or a resumed run, then the references."""
    env = model.get_env().envs[0]
    time_limit = env.spec.max_episode_steps if env.spec and env.spec.max_episode_steps else DEFAULT_TIME_LIMIT
    if protocol.learning_episodes < config.episodes:
        checkpointer = Checkpointer(checkpoints, protocol, stop, resumed) if checkpoints is not None else None
        # a robot's env that keeps its control period has it logged (tensorboard's time/control_* keys)
        periods = ControlPeriodLogger() if any(model.get_env().env_is_wrapped(ControlPeriod)) else None
        # the monitor before the protocol, the checkpointer after both: a checkpoint holds the episode's rows
        monitor = exposure_monitor(protocol)
        callbacks = [c for c in (stop, monitor, protocol, checkpointer, periods) if c is not None]
        try:
            # the ε and α schedules run over the whole run's steps: a resumed learn() gets the rest of them
            model.learn(
                total_timesteps=config.episodes * time_limit - model.num_timesteps,
                callback=callbacks if len(callbacks) > 1 else protocol,
                log_interval=config.exploit_every,
                reset_num_timesteps=not resumed,
            )
        except BaseException:  # an interrupt outside a step (the first reset), or a failure: leave the robot standing
            model.get_env().close()
            raise
    stopped = stop.requested if stop is not None else None
    if references is None and stopped is None:
        references = reference_steps(config.env_id, **config.env_kwargs)
    return TwoPhaseResult(
        config=config,
        model=model,
        demonstrations=demonstrations,
        trials=protocol.trials,
        reference_steps=references or {},
        learning_steps=model.num_timesteps,
        wall_seconds=time.perf_counter() - start,
        protocol=protocol,
        stopped=stopped,
        exposure=list(monitor.rows) if (monitor := exposure_monitor(protocol)) is not None else [],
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
    ``references.json`` (the reference controllers'
    mean steps), ``learning_curve.png`` and the model's pictures (``policy_map.png`` where the grid allows,
    ``q_values.png``; also logged as tensorboard images)."""
    from sb3_pwcq.pictures import log_pictures, save_pictures
    from sb3_pwcq.plots import plot_learning_curve

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"model": out_dir / "model.zip"}
    result.model.save(paths["model"])
    if result.demonstrations is not None:
        paths["demonstrations"] = result.demonstrations.save(out_dir / "demonstrations.npz")
    paths["exploit"] = write_trials_csv(result.trials, out_dir / "exploit.csv")
    paths["exposure"] = write_exposure_csv(result.exposure, out_dir / "exposure.csv")
    paths["references"] = out_dir / "references.json"
    paths["references"].write_text(json.dumps(result.reference_steps, indent=1) + "\n")
    title = f"{type(result.model).__name__} on {result.config.env_id}, seed {result.config.seed}"
    time_limit = result.model.env.envs[0].spec.max_episode_steps if result.model.env is not None else None
    paths["learning_curve"] = plot_learning_curve(
        result.trials, result.reference_steps, out_dir / "learning_curve.png", title, time_limit
    )
    for picture in save_pictures(result.model, out_dir, type(result.model).__name__):
        paths[picture.stem] = picture
    log_pictures(result.model)  # the same pictures as tensorboard images
    return paths


def check_config(config: TwoPhaseConfig, demonstrations: Demonstrations | None = None) -> None:
    """Build the run's model as :func:`run_two_phase` would, on a fresh env, then close it: the env's and the
    constructor's own validation of the spaces and hyperparameters, in milliseconds, before any recording.

    :param config: the run
    :param demonstrations: a recording to be reused: its spaces must be the env's
    :raises ValueError, TypeError: what ``gym.make`` or the constructor raise (and a recording of other spaces)
    """
    env = gym.make(config.env_id, **config.env_kwargs)
    try:
        ALGORITHMS[config.algo](env, seed=config.seed, **config.hyperparameters)  # the preset fills the rest
        if demonstrations is not None:
            for kind in ("observation_space", "action_space"):
                theirs, ours = getattr(demonstrations, kind), getattr(env, kind)
                if theirs != ours:
                    raise ValueError(f"the recording's {kind} {theirs} is not {config.env_id}'s {ours}.")
    finally:
        env.close()
