"""SB3's deep learners on the robot under the paper's protocol: the methods, their envs, the budget, one run
(resumable mid-run) and what a run's trials say.

``benchmarks/baselines.py`` runs the grid of methods × budgets × seeds and reports it,
``benchmarks/tune_baselines.py`` searches each method's hyperparameters; both run every run through :func:`run`.

**The methods** (:data:`METHODS`), each on one env (one robot), with an exploitation trial every 5 learning
episodes (:class:`BudgetedTrials`, the tabular runs' :class:`~sb3_pwcq.protocol.ExploitationTrials`):

- ``ppo``, ``sac``, ``td3``: SB3's PPO, SAC, TD3 on ``OmniRobotKickoffContinuous-v0`` (a ``Box(-1, 1, (3,))``
  body-frame velocity command, applied to the wheels as given), observation through
  :class:`~sb3_pwcq.wrappers.PolarFeatures` (distance scaled to [-1, 1], cos and sin of the angle);
- ``dqn``: SB3's DQN on ``OmniRobotKickoff-v0``, the 1,296 actions flattened
  (:class:`~sb3_pwcq.wrappers.FlattenMultiDiscreteAction`), the same observation;
- ``sac_demos``: :class:`~sb3_pwcq.deep.DemoSAC` (RLPD's recipe on SB3's SAC) on the continuous id, with the
  tabular runs' recording of the same seed (``record_demonstrations(TwoPhaseConfig(env_id="OmniRobotKickoff-v0",
  seed=seed, demo_episodes=60))``), each recorded action turned into the box command that drives the robot the
  same way (:func:`sb3_pwcq_envs.actions.action_to_box`), in its second replay buffer;
- ``pwc_dqn``: :class:`~sb3_pwcq.PWCDQN` as it is, on the discrete id with the observation rescaled to [-1, 1]
  (:func:`~sb3_pwcq.wrappers.scale_observation`: its grid needs the per-dimension cells of the raw observation,
  which cos / sin do not have) and the preset's 5 × 24 grid mapped onto it.

**The budget** counts every env step the robot takes: the recording (``sac_demos``), learning, and the greedy
trials. 1× is the mean of that count over the reported PWC-Q_LB runs (seeds 0–19) of the Figure 2 kick-off grid
(:func:`budget_steps`, read from ``docs/results/data/figure2-kickoff/runs.csv``, whose ``total_env_steps`` is
``demo_steps + learning steps + trial steps`` of each run); 10× is ten times that. A run stops at the first
step where its count reaches the budget (a trial under way when it does finishes first).

**Resuming**: an off-policy run (DQN, SAC, TD3, ``sac_demos``, PWC-DQN) can checkpoint every
``checkpoint_every`` env steps at the first episode end after them (model, replay buffer with its recording, the
protocol's counters, and every random stream: torch's, numpy's, Python's, the action space's and the env's as it
was before its last reset), atomically, into its folder; :func:`run` continues from the latest checkpoint
there. A resumed run is bit-identical to an uninterrupted one (``tests/test_baselines.py`` checks it) on the
stationary robot; the non-stationary robot's battery is not restored. PPO runs are not checkpointed: its
rollout would be cut at an episode end, and a 10× PPO run takes minutes.
"""

from __future__ import annotations

import hashlib
import json
import math
import random
import shutil
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFrequencyUnit

import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
from sb3_pwcq import stats
from sb3_pwcq.callbacks import ExposureMonitor
from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.exposure import EpisodeExposure, summary_columns
from sb3_pwcq.protocol import ExploitationTrial, ExploitationTrials
from sb3_pwcq.scaleout import software_stack, write_text_atomically
from sb3_pwcq.wrappers import FlattenMultiDiscreteAction, PolarFeatures, scale_observation

KICKOFF = "OmniRobotKickoff-v0"  #: the paper's task, discrete actions (DQN, PWC-DQN, the recording)
CONTINUOUS = "OmniRobotKickoffContinuous-v0"  #: the same task with a Box command (PPO, SAC, TD3)
GRID_DATA = "figure2-kickoff"  #: the Figure 2 kick-off grid's folder in ``docs/results/data/``
DEMO_EPISODES = 60  #: the recording of the tabular runs
EVERY = 5  #: learning episodes between two exploitation trials
TIME_LIMIT = 200
LATE_EPISODE = 50  #: trials after this learning episode are "late" (as the Figure 2 tables count them)
EXPERT_FACTOR = 1.2  #: "expert level": a trial within 1.2× the expert's mean steps
SECONDS_PER_STEP = 0.04  #: the robot's control period: robot time of an env step
BUDGETS = {"1x": 1, "10x": 10}  #: budget name → multiple of the PWC-Q_LB runs' mean env steps
REPORTED_SEEDS = range(20)  #: the runs the docs report; tuning uses seeds from 100 on
NET_ARCHS = [[32, 32], [64, 64], [128, 128], [256, 256]]  #: every method's network sizes in the search


# ----------------------------------------------------------------------------------------------- the methods
@dataclass(frozen=True)
class Method:
    """One deep learner: its algorithm, the env it runs on and how its hyperparameters are searched.

    :param name: the harness's name (``runs.csv``'s ``algorithm``)
    :param label: how tables and figures name it
    :param algorithm: the SB3 class (``"pwc_dqn"`` and ``"sac_demos"`` resolve lazily, see :meth:`algorithm_class`)
    :param env_id: the registered id it learns on
    :param observation: ``"polar"`` (:class:`~sb3_pwcq.wrappers.PolarFeatures`) or ``"scaled"``
    :param flatten: the discrete actions flattened to ``Discrete(1296)``
    :param demonstrations: learns from the tabular runs' recording (its steps count in the budget)
    :param space: the Optuna search space, ``[tune.space]`` entries (see :mod:`sb3_pwcq.tune`); ``net_arch``,
        ``log_std_init`` go into ``policy_kwargs``, ``action_noise_sigma`` becomes a ``NormalActionNoise``
    :param fixed: hyperparameters every run of it takes (not searched)
    """

    name: str
    label: str
    algorithm: str
    env_id: str
    observation: str = "polar"
    flatten: bool = False
    demonstrations: bool = False
    space: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    fixed: Mapping[str, Any] = field(default_factory=dict)

    def algorithm_class(self) -> type[BaseAlgorithm]:
        from sb3_pwcq.deep import PWCDQN, DemoSAC

        return {"ppo": PPO, "sac": SAC, "td3": TD3, "dqn": DQN, "pwc_dqn": PWCDQN, "sac_demos": DemoSAC}[self.algorithm]

    @property
    def off_policy(self) -> bool:
        return issubclass(self.algorithm_class(), OffPolicyAlgorithm)


NETS = {"choices": NET_ARCHS}
GAMMAS = {"choices": [0.95, 0.98, 0.99, 0.995]}
SAC_SPACE = {
    "learning_rate": {"low": 1e-4, "high": 3e-3, "log": True},
    "batch_size": {"choices": [64, 128, 256]},
    "learning_starts": {"choices": [100, 1000, 5000]},
    "gamma": GAMMAS,
    "tau": {"choices": [0.005, 0.01, 0.02, 0.05]},
    "gradient_steps": {"choices": [1, 2]},
    "net_arch": NETS,
}
DQN_SPACE = {
    "learning_rate": {"low": 1e-5, "high": 3e-3, "log": True},
    "batch_size": {"choices": [32, 64, 128, 256]},
    "buffer_size": {"choices": [10_000, 50_000, 300_000]},
    "learning_starts": {"choices": [0, 1000, 5000]},
    "gamma": GAMMAS,
    "target_update_interval": {"choices": [100, 500, 1000, 5000]},
    "train_freq": {"choices": [1, 4, 8]},
    "exploration_fraction": {"low": 0.05, "high": 0.5},
    "exploration_final_eps": {"low": 0.0, "high": 0.2},
    "net_arch": NETS,
}
#: every method, by its name
METHODS: dict[str, Method] = {
    method.name: method
    for method in (
        Method(
            "ppo",
            "PPO",
            "ppo",
            CONTINUOUS,
            space={
                "learning_rate": {"low": 1e-5, "high": 3e-3, "log": True},
                "n_steps": {"choices": [256, 512, 1024, 2048]},
                "batch_size": {"choices": [32, 64, 128, 256]},
                "n_epochs": {"choices": [5, 10, 20]},
                "gamma": {"choices": [0.95, 0.98, 0.99, 0.995, 0.999]},
                "gae_lambda": {"choices": [0.9, 0.95, 0.98, 1.0]},
                "clip_range": {"choices": [0.1, 0.2, 0.3]},
                "ent_coef": {"low": 1e-8, "high": 0.01, "log": True},
                "log_std_init": {"low": -2.0, "high": 0.5},
                "net_arch": NETS,
            },
        ),
        Method("sac", "SAC", "sac", CONTINUOUS, space=SAC_SPACE),
        Method(
            "td3",
            "TD3",
            "td3",
            CONTINUOUS,
            space={
                **{k: v for k, v in SAC_SPACE.items() if k != "gradient_steps"},
                "action_noise_sigma": {"choices": [0.1, 0.2, 0.3, 0.5]},
            },
        ),
        Method("dqn", "DQN", "dqn", KICKOFF, flatten=True, space=DQN_SPACE),
        Method(
            "sac_demos",
            "SAC + recording (RLPD's recipe)",
            "sac_demos",
            CONTINUOUS,
            demonstrations=True,
            # RLPD: an update-to-data ratio above 1; with the recording in the buffer, learning may start at once
            space={**SAC_SPACE, "gradient_steps": {"choices": [2, 4]}, "learning_starts": {"choices": [0, 1000, 5000]}},
            fixed={"demo_fraction": 0.5},
        ),
        Method("pwc_dqn", "PWC-DQN", "pwc_dqn", KICKOFF, observation="scaled", flatten=True, space=DQN_SPACE),
    )
}
#: the bars: runs per method and budget the docs' table reports (issue 26)
PLAN: dict[tuple[str, str], int] = {
    ("ppo", "1x"): 20,
    ("dqn", "1x"): 20,
    ("sac", "1x"): 10,
    ("sac_demos", "1x"): 10,
    ("ppo", "10x"): 5,
    ("sac_demos", "10x"): 2,
}


def make_env(method: Method) -> gym.Env:
    """The method's robot: its registered id, the observation as it learns from it, flattened actions for DQN,
    and :class:`RandomStateAtReset` outermost (what a resumed run needs to start its episode again)."""
    env = gym.make(method.env_id)
    env = PolarFeatures(env) if method.observation == "polar" else scale_observation(env)
    if method.flatten:
        env = FlattenMultiDiscreteAction(env)
    return RandomStateAtReset(env)


class RandomStateAtReset(gym.Wrapper):
    """Keeps the env's random state as it was before its last reset (and its episode count), so that a resumed
    run can reset it again to the very start it had (:func:`restore_reset`); changes nothing else."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.before_reset: dict[str, Any] | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        raw = self.env.unwrapped
        self.before_reset = {
            "np_random": raw.np_random.bit_generator.state,
            "episodes": getattr(raw, "episodes", None),
        }
        return self.env.reset(**kwargs)

    def restore_reset(self, saved: Mapping[str, Any]) -> None:
        """Set the random state (and episode count) the env had before the reset to be made again."""
        raw = self.env.unwrapped
        raw.np_random.bit_generator.state = dict(saved["np_random"])
        if saved.get("episodes") is not None:
            raw.episodes = saved["episodes"]


def model_kwargs(method: Method, hyperparameters: Mapping[str, Any], max_transitions: int) -> dict[str, Any]:
    """The constructor's keyword arguments from the flat hyperparameters (as searched and as the YAML's
    ``tuning`` block keeps them).

    ``buffer_size`` is capped at ``max_transitions`` (the run's on-line steps): a buffer that never fills samples
    the same rows whatever its size, and a smaller one makes a checkpoint smaller.
    """
    kwargs = {**method.fixed, **hyperparameters}
    policy_kwargs = {}
    for name in ("net_arch", "log_std_init"):
        if name in kwargs:
            policy_kwargs[name] = kwargs.pop(name)
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    sigma = kwargs.pop("action_noise_sigma", None)
    if sigma is not None:
        kwargs["action_noise"] = NormalActionNoise(np.zeros(3), np.full(3, float(sigma)))
    if method.off_policy:
        kwargs["buffer_size"] = min(int(kwargs.get("buffer_size", 1_000_000)), max(max_transitions, 1))
    return kwargs


def pwc_bins(env: gym.Env) -> list[Any]:
    """The preset's grid (distance × angle cells of the raw observation) in the units PWC-DQN sees."""
    from sb3_pwcq.deep import rescale_bins

    raw = env.unwrapped
    return rescale_bins(raw.pwcq_defaults["bins"], raw.observation_space, env.observation_space)


def build_model(
    method: Method, env: gym.Env, seed: int, kwargs: Mapping[str, Any], demonstrations: Demonstrations | None = None
) -> BaseAlgorithm:
    """The method's model on ``env`` (``device="cpu"``: the nets are small; ``verbose=0``).

    :param demonstrations: the recording (``sac_demos``), in the spaces of ``env.unwrapped``: the model converts
        it through ``env``'s wrappers into its second buffer
    """
    extra: dict[str, Any] = {}
    if method.algorithm == "pwc_dqn":
        extra["bins"] = pwc_bins(env)
    if demonstrations is not None:
        extra["demonstrations"] = demonstrations
    return method.algorithm_class()("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs, **extra)


# ----------------------------------------------------------------------------------------------- the recording
def recording(seed: int, episodes: int = DEMO_EPISODES) -> Demonstrations:
    """The tabular runs' recording of ``seed``: the kick-off preset's demonstrator, ``episodes`` episodes on the
    discrete id (the same call the Figure 2 grid makes, so the same steps)."""
    from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations

    return record_demonstrations(TwoPhaseConfig(env_id=KICKOFF, seed=seed, demo_episodes=episodes))


def as_box_commands(demonstrations: Demonstrations, env: gym.Env) -> Demonstrations:
    """A recording of the discrete id as the continuous id's raw spaces show it: each recorded action the box
    command that drives the robot the same way; observations, rewards and ends unchanged (the same physics)."""
    from sb3_pwcq_envs.actions import action_to_box

    raw = env.unwrapped
    return Demonstrations(
        observation_space=raw.observation_space,
        action_space=raw.action_space,
        observations=demonstrations.observations,
        actions=action_to_box(demonstrations.actions).astype(np.float32),
        rewards=demonstrations.rewards,
        next_observations=demonstrations.next_observations,
        terminated=demonstrations.terminated,
        truncated=demonstrations.truncated,
        env_id=env.spec.id if env.spec is not None else None,
        meta={**demonstrations.meta, "converted_from": demonstrations.env_id, "actions": "action_to_box"},
    )


# ----------------------------------------------------------------------------------------------- the budget
def pwcqlb_runs(data: Path) -> list[dict[str, Any]]:
    """The reported PWC-Q_LB runs (seeds 0–19) of the Figure 2 kick-off grid, as
    :func:`sb3_pwcq.reproduce.read_grid_data` reads them."""
    from sb3_pwcq.reproduce import read_grid_data

    runs, _ = read_grid_data(Path(data) / GRID_DATA)
    return [r for r in runs if r["name"] == "pwcqlb" and r["env"] == KICKOFF and r["seed"] in REPORTED_SEEDS]


def budget_steps(data: Path, budget: str = "1x") -> int:
    """The budget in env steps: ``BUDGETS[budget]`` × the mean ``total_env_steps`` (recording + learning +
    trials) of the reported PWC-Q_LB runs of the kick-off grid in ``data``, rounded to a step."""
    runs = pwcqlb_runs(data)
    if not runs:
        raise ValueError(f"No PWC-Q_LB run of {KICKOFF} (seeds 0-19) in {Path(data) / GRID_DATA}.")
    return round(BUDGETS[budget] * statistics.mean(r["total_env_steps"] for r in runs))


def grid_references(data: Path) -> dict[str, float]:
    """The kick-off id's reference controllers' mean steps as the Figure 2 grid measured them
    (:func:`sb3_pwcq.experiment.reference_steps`, 20 episodes each)."""
    return json.loads((Path(data) / GRID_DATA / "references.json").read_text())[KICKOFF]


# ----------------------------------------------------------------------------------------------- the protocol
class BudgetedTrials(ExploitationTrials):
    """The paper's protocol (a greedy trial every ``every`` learning episodes on the training env) that stops
    learning once the robot's env steps — ``offset`` (the recording) + learning + trials — reach ``budget``.

    :param budget: env steps the run may take
    :param offset: env steps taken before learning (the recording's)
    :param every: learning episodes between two trials
    :param on_trial: called after each trial with this callback (e.g. to report to Optuna; it may raise)
    :param checkpoint_every: env steps between two checkpoints (None: none); each is taken at the first episode
        end of an off-policy model's rollout after them, by ``on_checkpoint``
    :param on_checkpoint: called with this callback when a checkpoint is due
    """

    def __init__(
        self,
        budget: int,
        offset: int = 0,
        every: int = EVERY,
        on_trial: Callable[[BudgetedTrials], None] | None = None,
        checkpoint_every: int | None = None,
        on_checkpoint: Callable[[BudgetedTrials], None] | None = None,
    ) -> None:
        super().__init__(every)
        self.budget, self.offset = budget, offset
        self.on_trial = on_trial
        self.checkpoint_every, self.on_checkpoint = checkpoint_every, on_checkpoint
        self.trial_steps = 0  #: env steps of the trials so far
        self.last_checkpoint = 0  #: learning steps at the last checkpoint
        self.learn_started = time.perf_counter()  #: when this learn() began (``_on_training_start``)

    @property
    def env_steps(self) -> int:
        """Every env step the robot has taken: recording, learning, trials."""
        return self.offset + self.model.num_timesteps + self.trial_steps

    def _on_training_start(self) -> None:
        self.learn_started = time.perf_counter()

    def _on_step(self) -> bool:
        trials = len(self.trials)
        keep_going = super()._on_step()
        if len(self.trials) > trials:
            self.trial_steps += self.trials[-1].steps
            if self.on_trial is not None:
                self.on_trial(self)
        return keep_going and self.env_steps < self.budget

    def _on_rollout_end(self) -> None:
        # an off-policy rollout ends before its gradient steps, with its last transition stored: at an episode
        # end nothing of the env is left in flight but its fresh start, which RandomStateAtReset can redo
        due = self.checkpoint_every and self.model.num_timesteps - self.last_checkpoint >= self.checkpoint_every
        if due and self.on_checkpoint is not None and self.locals["dones"][0]:
            self.on_checkpoint(self)
            self.last_checkpoint = self.model.num_timesteps

    def trial_env_steps(self) -> list[int]:
        """Env steps the robot had taken when each trial began (recording and earlier trials included)."""
        return trial_x(self.trials, self.offset)


def trial_x(trials: Sequence[ExploitationTrial] | Sequence[Mapping[str, Any]], offset: int) -> list[int]:
    """Env steps taken before each trial: ``offset`` + learning steps + the earlier trials' steps."""
    rows = [t.as_row() if isinstance(t, ExploitationTrial) else t for t in trials]
    before, xs = 0, []
    for row in rows:
        xs.append(offset + int(row["learning_timesteps"]) + before)
        before += int(row["steps"])
    return xs


# ----------------------------------------------------------------------------------------------- one run
def run_key(method: str, budget_name: str, seed: int | str) -> str:
    """A run's name in the data folder (``trials/<key>.csv``) and in a grid's records."""
    return f"{method}-{budget_name}-s{seed}"


@dataclass(frozen=True)
class RunSpec:
    """One run: plain data (sent to spawned workers; its :meth:`config` identifies a finished run).

    :param method: a name of :data:`METHODS`
    :param seed: seeds the model, the env and (``sac_demos``) the recording
    :param budget_name: ``"1x"``, ``"10x"`` (or any label)
    :param budget: env steps (recording + learning + trials)
    :param hyperparameters: flat hyperparameters (see :func:`model_kwargs`)
    :param source: where they come from (the tuned YAML, or "untuned: SB3's defaults")
    :param demo_episodes: the recording's episodes (``sac_demos``; the tabular runs' 60)
    """

    method: str
    seed: int
    budget_name: str
    budget: int
    hyperparameters: Mapping[str, Any]
    source: str = ""
    demo_episodes: int = DEMO_EPISODES

    @property
    def key(self) -> str:
        return run_key(self.method, self.budget_name, self.seed)

    def config(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "env_id": METHODS[self.method].env_id,
            "seed": self.seed,
            "budget_name": self.budget_name,
            "budget": self.budget,
            "hyperparameters": dict(self.hyperparameters),
            "demo_episodes": self.demo_episodes if METHODS[self.method].demonstrations else 0,
        }


@dataclass
class Run:
    """What one run produced (JSON data but the trials, see :meth:`summary`)."""

    spec: RunSpec
    trials: list[ExploitationTrial]
    demo_steps: int
    learning_steps: int
    trial_steps: int
    wall_seconds: float
    learn_seconds: float  #: of which learning and trials (not the recording, not checkpoints)
    resumed: int  #: how many times it continued from a checkpoint
    policy_sha256: str = ""  #: of the final policy's parameters: equal runs end with equal networks
    exposure: list[EpisodeExposure] = field(default_factory=list)  #: every on-line episode's (ExposureMonitor)

    @property
    def env_steps(self) -> int:
        return self.demo_steps + self.learning_steps + self.trial_steps

    def summary(self) -> dict[str, Any]:
        done = self.learning_steps + self.trial_steps
        return {
            **self.spec.config(),
            "source": self.spec.source,
            "demo_steps": self.demo_steps,
            "learning_steps": self.learning_steps,
            "trial_steps": self.trial_steps,
            "env_steps": self.env_steps,
            "wall_seconds": self.wall_seconds,
            "env_steps_per_second": done / self.learn_seconds if self.learn_seconds > 0 else None,
            "resumed": self.resumed,
            "policy_sha256": self.policy_sha256,
            **summary_columns(self.exposure),
            "stack": software_stack(),
        }


def run(
    spec: RunSpec,
    folder: Path | None = None,
    checkpoint_every: int | None = None,
    on_trial: Callable[[BudgetedTrials], None] | None = None,
    interrupt_after_checkpoints: int | None = None,
) -> Run:
    """One run of ``spec`` under the protocol, continuing from the latest checkpoint in ``folder`` if there is one.

    :param folder: the run's working folder (checkpoints); None: no checkpoint
    :param checkpoint_every: env steps between checkpoints (off-policy methods; None: none)
    :param on_trial: called after each exploitation trial (Optuna's pruning)
    :param interrupt_after_checkpoints: raise :class:`Interrupted` right after writing this many checkpoints
        (what a kill leaves on disk; for tests)
    """
    torch.set_num_threads(1)  # two workers on two cores: more threads per worker only contend
    start = time.perf_counter()
    method = METHODS[spec.method]
    demos = recording(spec.seed, spec.demo_episodes) if method.demonstrations else None
    demo_steps = len(demos) if demos is not None else 0
    learning_budget = spec.budget - demo_steps
    if learning_budget <= 0:
        raise ValueError(f"{spec.key}: the budget ({spec.budget}) does not outlast the recording ({demo_steps}).")
    saved = Checkpoint.latest(folder) if folder is not None else None
    env = make_env(method)
    if saved is None:
        kwargs = model_kwargs(method, spec.hyperparameters, learning_budget)
        commands = as_box_commands(demos, env) if demos is not None else None
        model = build_model(method, env, spec.seed, kwargs, commands)
        protocol = BudgetedTrials(spec.budget, demo_steps, on_trial=on_trial)
        monitor = ExposureMonitor(protocol)
        before = (0.0, 0.0, 0)
    else:
        model, protocol, monitor, before = saved.restore(method, env, spec, demo_steps, on_trial)
    if folder is not None and checkpoint_every and method.off_policy:
        writer = Checkpoint.writer(Path(folder), start, before, interrupt_after_checkpoints)
        protocol.checkpoint_every, protocol.on_checkpoint = checkpoint_every, writer
    learn_start = time.perf_counter()
    try:
        model.learn(
            learning_budget - model.num_timesteps, callback=[monitor, protocol], reset_num_timesteps=saved is None
        )
    finally:  # pruned, interrupted or done: the pybullet client goes
        model.get_env().close()
    learn_seconds = time.perf_counter() - learn_start
    if folder is not None:
        Checkpoint.clear(Path(folder))
    return Run(
        spec,
        list(protocol.trials),
        demo_steps,
        model.num_timesteps,
        protocol.trial_steps,
        wall_seconds=before[0] + time.perf_counter() - start,
        learn_seconds=before[1] + learn_seconds,
        resumed=before[2] + (saved is not None),
        policy_sha256=parameters_sha256(model),
        exposure=list(monitor.rows),
    )


def parameters_sha256(model: BaseAlgorithm) -> str:
    """A digest of the policy's parameters and buffers, in their order."""
    digest = hashlib.sha256()
    for name, tensor in model.policy.state_dict().items():
        digest.update(name.encode() + tensor.detach().cpu().numpy().tobytes())
    return digest.hexdigest()


class Interrupted(RuntimeError):
    """Raised by :func:`run` after the checkpoints it was asked to stop after (``interrupt_after_checkpoints``)."""


@dataclass
class Checkpoint:
    """A run's state at an episode end, in ``folder/checkpoint-<learning steps>/``; ``folder/checkpoint.json``
    names the latest complete one (written last, atomically: a checkpoint half written is never read).

    Files: ``model.zip`` (SB3's save), ``replay_buffer.pkl`` (SB3's, with a recording's second buffer),
    ``state.json`` (the protocol's counters and trials, the env's random state before its last reset, the action
    space's, Python's, the wall time so far), ``rng.npz`` (torch's and numpy's global random states).
    """

    folder: Path

    POINTER = "checkpoint.json"

    @classmethod
    def latest(cls, folder: Path) -> Checkpoint | None:
        try:
            name = json.loads((Path(folder) / cls.POINTER).read_text())["latest"]
        except (OSError, ValueError, KeyError):
            return None
        return cls(Path(folder) / name)

    @classmethod
    def clear(cls, folder: Path) -> None:
        """Remove every checkpoint of a finished run."""
        (folder / cls.POINTER).unlink(missing_ok=True)
        for old in folder.glob("checkpoint-*"):
            shutil.rmtree(old, ignore_errors=True)

    @classmethod
    def writer(
        cls, folder: Path, start: float, before: tuple[float, float, int], stop_after: int | None
    ) -> Callable[[BudgetedTrials], None]:
        """``on_checkpoint`` for :class:`BudgetedTrials`: writes one, then drops the older ones."""
        written = [0]

        def write(protocol: BudgetedTrials) -> None:
            wall = before[0] + time.perf_counter() - start
            checkpoint = cls.save(folder, protocol, wall, before)
            for old in folder.glob("checkpoint-*"):
                if old != checkpoint.folder:
                    shutil.rmtree(old, ignore_errors=True)
            written[0] += 1
            if stop_after is not None and written[0] >= stop_after:
                raise Interrupted(f"stopped after {written[0]} checkpoint(s), as asked")

        return write

    @classmethod
    def save(cls, folder: Path, protocol: BudgetedTrials, wall: float, before: tuple[float, float, int]) -> Checkpoint:
        model = protocol.model
        target = folder / f"checkpoint-{model.num_timesteps}"
        shutil.rmtree(target, ignore_errors=True)
        target.mkdir(parents=True)
        model.save(target / "model.zip")
        model.save_replay_buffer(target / "replay_buffer.pkl")
        numpy_state = np.random.get_state()
        np.savez(
            target / "rng.npz",
            torch=torch.get_rng_state().numpy(),
            numpy_keys=numpy_state[1],
            numpy_rest=np.array(numpy_state[2:], dtype=np.float64),
        )
        env = model.get_env().envs[0]
        state = {
            "num_timesteps": model.num_timesteps,
            "learning_episodes": protocol.learning_episodes,
            "trials": [t.as_row() for t in protocol.trials],
            "trial_steps": protocol.trial_steps,
            "exposure": [observer.state() for observer in protocol.observers],
            "env_before_reset": env.get_wrapper_attr("before_reset"),
            "action_space": model.action_space.np_random.bit_generator.state,
            "python_random": _python_state(random.getstate()),
            "wall_seconds": wall,
            "resumed": before[2],
            "learn_seconds": before[1] + time.perf_counter() - protocol.learn_started,
            # PWC-DQN's own stream (its exploration draws), rebuilt from the seed by load()
            "model_rng": _own_stream(model).bit_generator.state if _own_stream(model) is not None else None,
        }
        write_text_atomically(target / "state.json", json.dumps(state))
        write_text_atomically(folder / cls.POINTER, json.dumps({"latest": target.name}) + "\n")
        return cls(target)

    def restore(
        self,
        method: Method,
        env: gym.Env,
        spec: RunSpec,
        demo_steps: int,
        on_trial: Callable[[BudgetedTrials], None] | None,
    ) -> tuple[BaseAlgorithm, BudgetedTrials, ExposureMonitor, tuple[float, float, int]]:
        """The model (with its replay buffer), the protocol, its exposure monitor and every random stream as they
        were at the checkpoint; the gradient steps the interrupted rollout had still to take are taken."""
        from sb3_pwcq.experiment import trial_from_row

        state = json.loads((self.folder / "state.json").read_text())
        model = method.algorithm_class().load(self.folder / "model.zip", env=env, device="cpu")
        model.load_replay_buffer(self.folder / "replay_buffer.pkl")
        # load() reseeded every stream with the model's seed: put back the ones of the moment of the checkpoint
        rng = np.load(self.folder / "rng.npz")
        torch.set_rng_state(torch.from_numpy(rng["torch"]))
        rest = rng["numpy_rest"].tolist()
        np.random.set_state(("MT19937", rng["numpy_keys"], int(rest[0]), int(rest[1]), float(rest[2])))
        random.setstate(_python_state_back(state["python_random"]))
        model.action_space.np_random.bit_generator.state = state["action_space"]
        if state.get("model_rng") is not None:
            _own_stream(model).bit_generator.state = state["model_rng"]
        venv = model.get_env()
        venv._reset_seeds()  # the next reset must not reseed the env: its state is restored instead
        venv.envs[0].get_wrapper_attr("restore_reset")(state["env_before_reset"])
        model._last_obs = None  # learn() resets the env: the same start as the interrupted run's next episode
        model.set_logger(Logger(folder=None, output_formats=[]))
        _finish_rollout(model)
        protocol = BudgetedTrials(spec.budget, demo_steps, on_trial=on_trial)
        protocol.learning_episodes = state["learning_episodes"]
        protocol.trials = [trial_from_row({k: str(v) for k, v in row.items()}) for row in state["trials"]]
        protocol.trial_steps = state["trial_steps"]
        protocol.last_checkpoint = state["num_timesteps"]
        monitor = ExposureMonitor(protocol)
        for observer_state in state.get("exposure", []):
            monitor.restore(observer_state)
        return model, protocol, monitor, (state["wall_seconds"], state["learn_seconds"], state["resumed"])


def _own_stream(model: BaseAlgorithm) -> np.random.Generator | None:
    """A model's own random stream beside the global ones (PWC-DQN's exploration draws), if it has one."""
    stream = getattr(model, "_rng", None)
    return stream if isinstance(stream, np.random.Generator) else None


def _finish_rollout(model: BaseAlgorithm) -> None:
    """The gradient steps SB3's ``learn`` takes after the rollout a checkpoint ended (as in its loop)."""
    assert isinstance(model, OffPolicyAlgorithm)
    if model.train_freq.unit != TrainFrequencyUnit.STEP:
        raise ValueError("A checkpointed run needs train_freq in steps.")
    if model.num_timesteps > 0 and model.num_timesteps > model.learning_starts:
        gradient_steps = model.gradient_steps if model.gradient_steps >= 0 else model.train_freq.frequency
        if gradient_steps > 0:
            model.train(batch_size=model.batch_size, gradient_steps=gradient_steps)


def _python_state(state: tuple) -> list:
    version, internal, gauss = state
    return [version, list(internal), gauss]


def _python_state_back(saved: list) -> tuple:
    version, internal, gauss = saved
    return (version, tuple(internal), gauss)


# ----------------------------------------------------------------------------------------------- a run's scores
def last10_mean(steps: Sequence[int]) -> float:
    return float(np.mean(steps[-stats.LAST :])) if len(steps) else math.nan


def late_timeouts(trials: Sequence[Mapping[str, Any]]) -> tuple[int, int]:
    """The trials after learning episode :data:`LATE_EPISODE` that hit the time limit, and how many there were."""
    late = [int(t["steps"]) for t in trials if int(t["learning_episodes"]) > LATE_EPISODE]
    return sum(s >= TIME_LIMIT for s in late), len(late)


def first_reaching(trials: Sequence[Mapping[str, Any]], offset: int, threshold: float, strictly: bool) -> int | None:
    """Env steps taken before the first trial with fewer (``strictly``) or at most ``threshold`` steps; None if
    no trial got there."""
    for x, trial in zip(trial_x(trials, offset), trials, strict=True):
        steps = int(trial["steps"])
        if steps < threshold or (not strictly and steps <= threshold):
            return x
    return None


def run_row(summary: Mapping[str, Any], trials: Sequence[Mapping[str, Any]], references: Mapping[str, float]) -> dict:
    """One ``runs.csv`` row from a run's summary and its trials."""
    offset = int(summary["demo_steps"])
    steps = [int(t["steps"]) for t in trials]
    timeouts, late = late_timeouts(trials)
    beat = first_reaching(trials, offset, references["sub_optimal"], strictly=True)
    expert = first_reaching(trials, offset, EXPERT_FACTOR * references["expert"], strictly=False)
    return {
        "algorithm": summary["method"],
        "env_id": summary["env_id"],
        "budget": summary["budget_name"],
        "seed": summary["seed"],
        "last10_mean": round(last10_mean(steps), 6) if steps else "",
        "late_timeouts": timeouts,
        "late_trials": late,
        "trials": len(steps),
        "env_steps": summary["env_steps"],
        "budget_steps": summary["budget"],
        "demo_steps": offset,
        "steps_to_beat_demonstrator": "" if beat is None else beat,
        "steps_to_expert_level": "" if expert is None else expert,
        "wall_seconds": round(float(summary["wall_seconds"]), 1),
        "env_steps_per_second": round(float(summary["env_steps_per_second"] or 0.0), 1),
        "resumed": summary.get("resumed", 0),
        "hyperparameters": summary.get("source", ""),
        **{name: summary.get(name, "") for name in EXPOSURE_FIELDS},
    }


RUN_FIELDS = [
    "algorithm",
    "env_id",
    "budget",
    "seed",
    "last10_mean",
    "late_timeouts",
    "late_trials",
    "trials",
    "env_steps",
    "budget_steps",
    "demo_steps",
    "steps_to_beat_demonstrator",
    "steps_to_expert_level",
    "wall_seconds",
    "env_steps_per_second",
    "resumed",
    "hyperparameters",
]
#: runs.csv's exposure columns (:func:`sb3_pwcq.exposure.summary_columns`) and the software the run ran on
EXPOSURE_FIELDS = [*summary_columns([]), "stack"]
RUN_FIELDS += EXPOSURE_FIELDS


# ----------------------------------------------------------------------------------------------- tuned values
HYPERPARAMS_DIR = Path(__file__).parent / "zoo_hyperparams"
TUNING_KEY = "tuning"  #: the YAML's block of the search's record (not an env id: rl-zoo3 never reads it)


def hyperparams_file(method: str) -> Path:
    """The tuned YAML of a method: ``sb3_pwcq/zoo_hyperparams/baselines_<method>.yml`` (not ``<algo>.yml``: rl-zoo3
    keeps its own ``sac.yml``, ... and ``sb3_pwcq.zoo`` reads this folder's files only for the tabular algorithms;
    give it to rl-zoo3 with ``-conf``)."""
    return HYPERPARAMS_DIR / f"baselines_{method}.yml"


def read_tuned(method: str, path: Path | None = None) -> dict[str, Any] | None:
    """The search's record for ``method`` on its env (``hyperparameters``, ``study``, ``trials``, ``seeds``,
    ``best_value``, ...), or None if it was not tuned."""
    import yaml

    path = hyperparams_file(method) if path is None else Path(path)
    if not path.exists():
        return None
    data = yaml.safe_load(path.read_text()) or {}
    return (data.get(TUNING_KEY) or {}).get(METHODS[method].env_id)


def search_table(data: Path) -> str:
    """``baselines-search.md``: every method's search space (from the code) and, once tuned, its winner (from its
    YAML)."""
    lines = ["| method | hyperparameter | searched over | tuned value |", "|---|---|---|---|"]
    for name, method in METHODS.items():
        tuned = read_tuned(name) or {}
        winners = tuned.get("hyperparameters", {})
        for key, entry in method.space.items():
            shown = (
                json.dumps(entry["choices"])
                if "choices" in entry
                else (f"[{entry['low']:g}, {entry['high']:g}]" + (", log" if entry.get("log") else ""))
            )
            value = json.dumps(winners[key]) if key in winners else "—"
            lines.append(f"| {method.label} | `{key}` | {shown} | {value} |")
        if tuned:
            lines.append(
                f"| {method.label} | *the search* | {tuned['trials']} trials ({tuned['pruned']} pruned"
                + (f", {tuned['rerun_in_full']} rerun in full" if tuned.get("rerun_in_full") else "")
                + "), seeds "
                f"{' '.join(map(str, tuned['seeds']))} | best {tuned['best_value']} (trial {tuned['best_trial']}) |"
            )
    return "\n".join(lines) + "\n"

def zoo_entry(method: Method, hyperparameters: Mapping[str, Any], n_timesteps: int) -> dict[str, Any]:
    """rl-zoo3's entry for the method's env id: ``policy``, ``n_timesteps``, ``env_wrapper``, the hyperparameters
    with ``net_arch`` / ``log_std_init`` in a ``policy_kwargs`` string and the TD3 noise as ``noise_type`` /
    ``noise_std`` (rl-zoo3's forms)."""
    wrappers = [
        "sb3_pwcq.wrappers.PolarFeatures" if method.observation == "polar" else "sb3_pwcq.wrappers.scale_observation"
    ]
    if method.flatten:
        wrappers.append("sb3_pwcq.wrappers.FlattenMultiDiscreteAction")
    entry: dict[str, Any] = {"policy": "MlpPolicy", "n_timesteps": int(n_timesteps)}
    entry["env_wrapper"] = wrappers[0] if len(wrappers) == 1 else wrappers
    flat = {**method.fixed, **hyperparameters}
    policy_kwargs = {name: flat.pop(name) for name in ("net_arch", "log_std_init") if name in flat}
    sigma = flat.pop("action_noise_sigma", None)
    entry.update(flat)
    if sigma is not None:
        entry.update(noise_type="normal", noise_std=float(sigma))
    if policy_kwargs:
        entry["policy_kwargs"] = "dict(" + ", ".join(f"{k}={v!r}" for k, v in policy_kwargs.items()) + ")"
    return entry


def write_tuned(method: str, record: Mapping[str, Any], header: str, path: Path | None = None) -> Path:
    """Write the method's tuned YAML: ``header`` as comments, rl-zoo3's entry for its env id, and ``record`` (the
    search's: ``hyperparameters``, ``budget``, ``study``, ``trials``, ...) under :data:`TUNING_KEY`."""
    import yaml

    spec = METHODS[method]
    path = hyperparams_file(method) if path is None else Path(path)
    body = {
        spec.env_id: zoo_entry(spec, record["hyperparameters"], record["budget"]),
        TUNING_KEY: {spec.env_id: dict(record)},
    }
    comments = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    write_text_atomically(path, comments + yaml.safe_dump(body, sort_keys=False, default_flow_style=None, width=100))
    return path
