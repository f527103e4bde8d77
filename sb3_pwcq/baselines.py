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

**One runner**: :func:`run` makes each run through :func:`sb3_pwcq.experiment.run_two_phase`, the one behind
``sb3-pwcq train`` (:func:`run_config` says how a :class:`RunSpec` becomes its config), so its checkpoints are
:mod:`sb3_pwcq.checkpoints`' (the model, its replay buffer or PPO's rollout in progress with its recording,
the protocol's counters, every random stream and the robot's state between episodes): a run continues from
the latest one in its folder, bit-identical to a run never stopped (``tests/test_baselines.py`` checks it).
"""

from __future__ import annotations

import hashlib
import json
import math
import statistics
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3 import DQN, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
from sb3_pwcq import stats
from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.exposure import EpisodeExposure, summary_columns
from sb3_pwcq.protocol import BudgetedTrials, ExploitationTrial, trial_x
from sb3_pwcq.scaleout import software_stack, write_text_atomically
from sb3_pwcq.stopping import OperatorStop
from sb3_pwcq.wrappers import FlattenMultiDiscreteAction, PolarFeatures, scale_observation

if TYPE_CHECKING:
    from sb3_pwcq.experiment import TwoPhaseConfig

__all__ = ["BudgetedTrials", "trial_x"]  # the protocol's, kept importable from here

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
    :param actions: the action spaces it learns in: ``"box"``, ``"discrete"`` (``Discrete``, or
        ``MultiDiscrete`` flattened) or ``"any"`` of them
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
    actions: str = "box"

    def algorithm_class(self) -> type[BaseAlgorithm]:
        from sb3_pwcq.deep import PWCDQN, DemoSAC, DemoTD3

        classes = {"ppo": PPO, "sac": SAC, "td3": TD3, "dqn": DQN, "pwc_dqn": PWCDQN}
        return {**classes, "sac_demos": DemoSAC, "td3_demos": DemoTD3}[self.algorithm]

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
TD3_SPACE = {
    **{k: v for k, v in SAC_SPACE.items() if k != "gradient_steps"},
    "action_noise_sigma": {"choices": [0.1, 0.2, 0.3, 0.5]},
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
            actions="any",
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
        Method("td3", "TD3", "td3", CONTINUOUS, space=TD3_SPACE),
        Method("dqn", "DQN", "dqn", KICKOFF, flatten=True, space=DQN_SPACE, actions="discrete"),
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
        Method(
            "pwc_dqn",
            "PWC-DQN",
            "pwc_dqn",
            KICKOFF,
            observation="scaled",
            flatten=True,
            space=DQN_SPACE,
            actions="discrete",
        ),
        Method(
            "td3_demos",
            "TD3 + recording",
            "td3_demos",
            CONTINUOUS,
            demonstrations=True,
            space={**TD3_SPACE, "learning_starts": {"choices": [0, 1000, 5000]}},
            fixed={"demo_fraction": 0.5},
        ),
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


def make_env(method: Method, env_id: str | None = None, env_kwargs: Mapping[str, Any] | None = None) -> gym.Env:
    """The method's robot (``env_id``, default its own), as it learns from it: the observation through
    :class:`~sb3_pwcq.wrappers.PolarFeatures` (``"polar"``, where the observation is the robot's ``[distance,
    angle]``; any other is left as it is) or rescaled to [-1, 1] (``"scaled"``), and ``MultiDiscrete`` actions
    flattened for DQN.

    :raises UnfitSpaces: if the env's action space is not one the method learns in (naming the twin that is)
    """
    env = gym.make(env_id or method.env_id, **(env_kwargs or {}))
    try:
        check_spaces(method, env)
        if method.observation == "scaled":
            env = scale_observation(env)
        elif fits_polar(env.observation_space):
            env = PolarFeatures(env)
        if method.flatten and isinstance(env.action_space, spaces.MultiDiscrete):
            env = FlattenMultiDiscreteAction(env)
    except BaseException:
        env.close()
        raise
    return env


class UnfitSpaces(ValueError):
    """An env whose spaces a deep learner cannot learn in."""


def fits_polar(space: spaces.Space) -> bool:
    """Whether ``space`` is the robot's ``[distance, angle deg]`` (what :class:`PolarFeatures` takes)."""
    try:
        PolarFeatures.check_space(space)
    except TypeError:
        return False
    return True


def check_spaces(method: Method, env: gym.Env) -> None:
    """:raises UnfitSpaces: if ``env``'s action space is not one ``method`` learns in; the message names the
    env's twin of the other action type where there is one."""
    action_space = env.action_space
    discrete = (spaces.Discrete, spaces.MultiDiscrete)
    wanted = {"box": (spaces.Box,), "discrete": discrete, "any": (spaces.Box, *discrete)}[method.actions]
    if isinstance(action_space, wanted) and (method.observation != "scaled" or _bounded_box(env.observation_space)):
        return
    env_id = env.spec.id if env.spec is not None else "this env"
    if not isinstance(action_space, wanted):
        kind = {"box": "continuous (Box)", "discrete": "discrete", "any": "Box or discrete"}[method.actions]
        twin = action_twin(env_id)
        hint = f": use its twin {twin}" if twin else ""
        raise UnfitSpaces(f"{method.name} learns {kind} actions; {env_id} has {action_space}{hint}.")
    raise UnfitSpaces(f"{method.name} needs a bounded Box observation; {env_id} has {env.observation_space}.")


def _bounded_box(space: spaces.Space) -> bool:
    return isinstance(space, spaces.Box) and bool(space.is_bounded("both"))


def action_twin(env_id: str) -> str | None:
    """The registered id of the same task with the other action type: ``OmniRobotKickoff-v0`` ↔
    ``OmniRobotKickoffContinuous-v0`` (the name with or without ``Continuous`` before its version), or None."""
    name, dash, version = env_id.rpartition("-v")
    if not dash:
        return None
    twin = name.removesuffix("Continuous") if name.endswith("Continuous") else f"{name}Continuous"
    candidate = f"{twin}-v{version}"
    return candidate if candidate in gym.registry else None


def controllers_env_id(env_id: str) -> str:
    """The id whose preset's controllers (the demonstrator, the reference controllers) drive ``env_id``'s task:
    ``env_id`` itself, or for a continuous-command id without them, its discrete twin (the same physics)."""
    from sb3_pwcq.presets import load_preset

    preset = load_preset(env_id)
    twin = action_twin(env_id)
    if preset.demonstration_controller is None and not preset.reference_controllers and twin is not None:
        return twin
    return env_id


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
    method: Method,
    env: gym.Env,
    seed: int,
    kwargs: Mapping[str, Any],
    demonstrations: Demonstrations | None = None,
    tensorboard_log: str | None = None,
) -> BaseAlgorithm:
    """The method's model on ``env`` (``device="cpu"``: the nets are small; ``verbose=0``).

    :param demonstrations: the recording (``sac_demos``, ``td3_demos``), in the spaces of ``env.unwrapped``: the
        model converts it through ``env``'s wrappers into its second buffer
    :param tensorboard_log: SB3's ``tensorboard_log``
    """
    extra: dict[str, Any] = {"tensorboard_log": tensorboard_log}
    if method.algorithm == "pwc_dqn":
        extra["bins"] = pwc_bins(env)
    if demonstrations is not None:
        extra["demonstrations"] = demonstrations
    model = method.algorithm_class()("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs, **extra)
    # saved with it, as plain JSON: the class to load it with (load_learner), the wrappers to export it with
    model.sb3_pwcq_learner = method.name
    model.sb3_pwcq_wrappers = wrappers_record(env)
    return model


def wrappers_record(env: gym.Env) -> dict[str, Any]:
    """What :func:`make_env` put between the robot and the learner, as JSON data (what
    :func:`sb3_pwcq.network_policy.export_network` puts into an exported policy): the raw spaces, the
    observation wrappers from the raw observation in, and the nvec of flattened actions (or None)."""
    from gymnasium.wrappers import TransformObservation

    from sb3_pwcq.demonstrations import space_to_json

    observation: list[dict[str, Any]] = []
    flatten = None
    layer = env
    while isinstance(layer, gym.Wrapper):
        if isinstance(layer, PolarFeatures):
            observation.append(layer.constants())
        elif isinstance(layer, TransformObservation):
            observation.append({"kind": "affine", **affine_constants(layer)})
        elif isinstance(layer, FlattenMultiDiscreteAction):
            flatten = layer.env.action_space.nvec.tolist()
        layer = layer.env
    raw = env.unwrapped
    return {
        "env_id": env.spec.id if env.spec is not None else None,
        "observation_space": space_to_json(raw.observation_space),
        "action_space": space_to_json(raw.action_space),
        "observation": observation[::-1],
        "flatten": flatten,
    }


def affine_constants(wrapper: Any) -> dict[str, list[float]]:
    """The ``gradient`` and ``intercept`` of gymnasium's ``RescaleObservation`` (its transform is ``gradient *
    obs + intercept``, their values held in the closure gymnasium 1.x builds).

    :raises ValueError: for another transform (it cannot be exported)
    """
    function = wrapper.func
    constants = dict(
        zip(function.__code__.co_freevars, (c.cell_contents for c in function.__closure__ or ()), strict=True)
    )
    if set(constants) != {"gradient", "intercept"}:
        raise ValueError(f"{type(wrapper).__name__}'s transform is not gymnasium's affine rescaling.")
    return {name: np.asarray(value).tolist() for name, value in constants.items()}


def tuned_hyperparameters(method: str, env_id: str) -> tuple[dict[str, Any], str]:
    """The method's tuned values on the id they were tuned on (its YAML, :func:`read_tuned`), and where they
    come from; elsewhere, or before any search, none (SB3's defaults), and the line that says so."""
    record = read_tuned(method) if env_id == METHODS[method].env_id else None
    if record is None:
        where = f"tuned on {METHODS[method].env_id} only" if read_tuned(method) is not None else "not tuned yet"
        return {}, f"untuned: SB3's defaults ({method} is {where})"
    source = f"{hyperparams_file(method).name}: study {record['study']}, best of {record['trials']} trials"
    return dict(record["hyperparameters"]), source


def demonstrations_for(env: gym.Env, demonstrations: Demonstrations | None) -> Demonstrations | None:
    """A recording in ``env.unwrapped``'s spaces: as it is, or, recorded on the discrete twin of a
    continuous-command id, each action the box command that drives the robot the same way."""
    if demonstrations is None or demonstrations.action_space == env.unwrapped.action_space:
        return demonstrations
    if isinstance(env.unwrapped.action_space, spaces.Box) and isinstance(
        demonstrations.action_space, spaces.MultiDiscrete
    ):
        return as_box_commands(demonstrations, env)
    raise ValueError(
        f"the recording's actions ({demonstrations.action_space}) are not the env's ({env.unwrapped.action_space})."
    )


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


def run_config(spec: RunSpec, checkpoint_every: int = 0) -> TwoPhaseConfig:
    """The run as the one runner (:func:`sb3_pwcq.experiment.run_two_phase`) takes it: the method's env,
    ``spec``'s hyperparameters in full, a trial every :data:`EVERY` learning episodes, and the budget, which
    stops learning before any episode count could (``episodes`` is the budget: an episode takes a step at
    least)."""
    from sb3_pwcq.experiment import TwoPhaseConfig

    method = METHODS[spec.method]
    return TwoPhaseConfig(
        algo=spec.method,
        env_id=method.env_id,
        seed=spec.seed,
        demo_episodes=spec.demo_episodes if method.demonstrations else 0,
        episodes=spec.budget,
        exploit_every=EVERY,
        hyperparameters=dict(spec.hyperparameters),
        budget=spec.budget,
        checkpoint_every=checkpoint_every,
        tuned=False,
    )


def run(
    spec: RunSpec,
    folder: Path | None = None,
    checkpoint_every: int | None = None,
    on_trial: Callable[[BudgetedTrials], None] | None = None,
    stop: OperatorStop | None = None,
) -> Run:
    """One run of ``spec`` through the one runner, continuing from the latest checkpoint in ``folder`` if
    there is one (:mod:`sb3_pwcq.checkpoints`, as ``sb3-pwcq train --resume`` does).

    :param folder: the run's checkpoint folder; None: no checkpoint
    :param checkpoint_every: learning env steps between checkpoints (None or 0: none)
    :param on_trial: called after each exploitation trial (Optuna's pruning)
    :param stop: an operator stop (:class:`~sb3_pwcq.stopping.OperatorStop`; a test's e-stop)
    :raises Interrupted: if ``stop`` ended the run (its checkpoints stay in ``folder``)
    """
    from sb3_pwcq.checkpoints import RUN_FILE, remove_checkpoints
    from sb3_pwcq.experiment import resume_two_phase, run_two_phase

    checkpoints = Path(folder) if folder is not None and checkpoint_every else None
    if checkpoints is not None and (checkpoints / RUN_FILE).exists():
        result = resume_two_phase(checkpoints, references={}, stop=stop, on_trial=on_trial)
    else:
        config = run_config(spec, checkpoint_every or 0)
        result = run_two_phase(config, references={}, checkpoints=checkpoints, stop=stop, on_trial=on_trial)
    result.model.get_env().close()  # the pybullet client goes
    if result.stopped is not None:
        raise Interrupted(f"{spec.key}: stopped by {result.stopped}; its checkpoints are in {checkpoints}")
    if checkpoints is not None:
        remove_checkpoints(checkpoints)
    return Run(
        spec,
        list(result.trials),
        result.demo_steps,
        result.learning_steps,
        result.trial_steps,
        wall_seconds=result.wall_seconds,
        learn_seconds=result.learn_seconds,
        resumed=result.resumed,
        policy_sha256=parameters_sha256(result.model),
        exposure=list(result.exposure),
    )


def parameters_sha256(model: BaseAlgorithm) -> str:
    """A digest of the policy's parameters and buffers, in their order."""
    digest = hashlib.sha256()
    for name, tensor in model.policy.state_dict().items():
        digest.update(name.encode() + tensor.detach().cpu().numpy().tobytes())
    return digest.hexdigest()


class Interrupted(RuntimeError):
    """Raised by :func:`run` when an operator stop ended it."""


# ----------------------------------------------------------------------------------------------- a run's scores
def last10_mean(steps: Sequence[int]) -> float:
    return float(np.mean(steps[-stats.LAST :])) if len(steps) else math.nan


def late_timeouts(
    trials: Sequence[Mapping[str, Any]], late_episode: int = LATE_EPISODE, time_limit: int = TIME_LIMIT
) -> tuple[int, int]:
    """The trials after learning episode ``late_episode`` that hit the time limit, and how many there were."""
    late = [int(t["steps"]) for t in trials if int(t["learning_episodes"]) > late_episode]
    return sum(s >= time_limit for s in late), len(late)


def first_reaching(trials: Sequence[Mapping[str, Any]], offset: int, threshold: float, strictly: bool) -> int | None:
    """Env steps taken before the first trial with fewer (``strictly``) or at most ``threshold`` steps; None if
    no trial got there."""
    for x, trial in zip(trial_x(trials, offset), trials, strict=True):
        steps = int(trial["steps"])
        if steps < threshold or (not strictly and steps <= threshold):
            return x
    return None


def reached_median(values: Sequence[int | None]) -> tuple[float | None, str]:
    """The median over runs of the env steps until a bar was first reached, a run that never did counting as
    never (after every number): the median (None when it is never) and its text ("never" when fewer than half
    the runs got there, "≥ X" when exactly half did, X the last of them)."""
    reached = sorted(v for v in values if v is not None)
    n, k = len(values), len(reached)
    if 2 * k <= n:  # the median run never got there
        return None, "never" if k == 0 or 2 * k < n else f"≥ {reached[-1]:,}"
    median = statistics.median(reached + [math.inf] * (n - k))
    return median, f"{median:,.0f}"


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
