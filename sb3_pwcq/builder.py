"""The builder: a learner's env(s) and model from its name and hyperparameters, for every learner of
:data:`sb3_pwcq.learners.LEARNERS`.

A tabular algorithm learns on the env as it is, from the env's preset with the run's values over it. A deep
learner sees the robot as in the fair fight (:func:`make_env`: :class:`~sb3_pwcq.wrappers.PolarFeatures`, the
rescaling for PWC-DQN, flattened actions for the DQNs), starts from its tuned values on the id they were tuned
on (:mod:`sb3_pwcq.tuned`), and takes a recording in its second buffer (``*_demos``); a continuous-command id's
recording and reference controllers are its discrete twin's (:func:`controllers_env_id`). The runner
(:mod:`sb3_pwcq.experiment`), the CLI's checks and the tuner build through here.
"""

from __future__ import annotations

import importlib
import inspect
import typing
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import sb3_pwcq_envs
from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.learners import LEARNERS, Learner, learner_class
from sb3_pwcq.tuned import tuned_hyperparameters
from sb3_pwcq.wrappers import FlattenMultiDiscreteAction, PolarFeatures, scale_observation

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

    from sb3_pwcq.experiment import TwoPhaseConfig

DEFAULT_TIME_LIMIT = 1000  #: env steps, for envs registered without one


def registered_id(env_id: str) -> str:
    """The id as gymnasium's registry holds it: for ``module:Id``, ``Id``, once ``module`` is imported (it
    registers the id), as ``gym.make`` does."""
    module, _, name = env_id.rpartition(":")
    if module:
        importlib.import_module(module)
    return name


def time_limit(env_id: str) -> int:
    """The id's episode limit in env steps (:data:`DEFAULT_TIME_LIMIT` for an id registered without one)."""
    return gym.spec(registered_id(env_id)).max_episode_steps or DEFAULT_TIME_LIMIT


# ----------------------------------------------------------------------------------------------- the env
def make_env(method: Learner, env_id: str | None = None, env_kwargs: Mapping[str, Any] | None = None) -> gym.Env:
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


def check_spaces(method: Learner, env: gym.Env) -> None:
    """Refuse an env whose spaces ``method`` cannot learn in.

    :raises UnfitSpaces: if ``env``'s action space is not one ``method`` learns in; the message names the env's twin
        of the other action type where there is one
    """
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
    return candidate if registered_id(candidate) in gym.registry else None


def controllers_env_id(env_id: str) -> str:
    """The id whose preset's controllers (the demonstrator, the reference controllers) drive ``env_id``'s task:
    ``env_id`` itself, or for a continuous-command id without them, its discrete twin (the same physics)."""
    from sb3_pwcq.presets import load_preset

    preset = load_preset(env_id)
    twin = action_twin(env_id)
    if preset.demonstration_controller is None and not preset.reference_controllers and twin is not None:
        return twin
    return env_id


def model_kwargs(method: Learner, hyperparameters: Mapping[str, Any], max_transitions: int) -> dict[str, Any]:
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
        from stable_baselines3.common.noise import NormalActionNoise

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
    method: Learner,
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
    if method.name == "pwc_dqn":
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


def as_box_commands(demonstrations: Demonstrations, env: gym.Env) -> Demonstrations:
    """A recording of the discrete id as the continuous id's raw spaces show it: each recorded action the box
    command that drives the robot the same way (the env's own ``action_to_box``, as the simulated robot's);
    observations, rewards and ends unchanged (the same physics).

    :raises ValueError: if the env has no ``action_to_box``
    """
    raw = env.unwrapped
    try:
        action_to_box = env.get_wrapper_attr("action_to_box")
    except AttributeError:
        raise ValueError(
            f"{raw.spec.id if raw.spec else type(raw).__name__} has no action_to_box(actions) to turn the discrete "
            "twin's recording into box commands; give the env one, or record with box commands."
        ) from None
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


def make_controller(name: str, env: gym.Env) -> Any:
    """A controller on ``env``: a class of :mod:`sb3_pwcq_envs` by name, or ``module:Class`` (a robot's own
    teacher, its module imported as ``python -m`` would import it), called with the env."""
    module_name, _, class_name = name.rpartition(":")
    try:
        module = importlib.import_module(module_name) if module_name else sb3_pwcq_envs
        return getattr(module, class_name)(env)
    except ImportError as error:
        raise ValueError(f"controller {name!r}: cannot import {module_name!r} ({error}).") from None
    except AttributeError:
        where = module_name or "sb3_pwcq_envs"
        raise ValueError(f"controller {name!r}: no {class_name!r} in {where} (give module:Class).") from None


# ----------------------------------------------------------------------------------------------- the model
def build_learner(
    config: TwoPhaseConfig, demonstrations: Demonstrations | None
) -> tuple[BaseAlgorithm, dict[str, Any], str]:
    """The run's model on a fresh env of its id, its hyperparameters and where they come from.

    A tabular one takes the env's preset with ``config.hyperparameters`` over it (its constructor fills the
    rest: one source for the CLI and Python). A deep one: :func:`make_env`, its tuned
    values (:func:`sb3_pwcq.tuned.tuned_hyperparameters`) with ``config.hyperparameters`` over them, the
    replay buffer capped at the run's on-line steps, the recording (``*_demos``) in its second buffer.
    """
    env = make_learning_env(config)
    if not config.deep:
        env.reset(seed=config.seed)  # seeds the learning env's random stream; learn() resets it again
        model = learner_class(config.algo)(
            env,
            seed=config.seed,
            tensorboard_log=config.tensorboard_log,
            demonstrations=demonstrations,
            **config.hyperparameters,
        )
        return model, dict(config.hyperparameters), f"the preset of {config.env_id}"
    import torch

    torch.set_num_threads(1)  # a deep run's results then do not depend on the machine's cores
    method = LEARNERS[config.algo]
    hyperparameters, source = deep_hyperparameters(config)
    try:
        demo_steps = len(demonstrations) if demonstrations is not None else 0
        kwargs = model_kwargs(method, hyperparameters, learning_steps_bound(config, env, demo_steps))
        commands = demonstrations_for(env, demonstrations)
        model = build_model(method, env, config.seed, kwargs, commands, config.tensorboard_log)
    except BaseException:
        env.close()
        raise
    return model, hyperparameters, source


def deep_hyperparameters(config: TwoPhaseConfig) -> tuple[dict[str, Any], str]:
    """A deep run's flat hyperparameters: the tuned ones (``config.tuned``) with ``config.hyperparameters``
    over them, and where they come from."""
    from sb3_pwcq.presets import load_preset

    tuned_from = load_preset(config.env_id).tuned_from  # a robot of your own, with a shipped id's spaces
    base, source = tuned_hyperparameters(config.algo, tuned_from or config.env_id) if config.tuned else ({}, "")
    if tuned_from and base:
        source += f" (the preset's tuned_from = {tuned_from!r})"
    if not config.tuned:
        source = "given in full" if config.hyperparameters else "untuned: SB3's defaults"
    elif config.hyperparameters:
        source += "; with " + ", ".join(f"{key}={value!r}" for key, value in config.hyperparameters.items())
    return {**base, **config.hyperparameters}, source


def learning_steps_bound(config: TwoPhaseConfig, env: gym.Env, demo_steps: int) -> int:
    """The on-line phase's env steps at most: what the budget leaves after the recording, or ``episodes`` ×
    the time limit (``learn``'s ``total_timesteps``: the schedules run over it)."""
    if config.budget is not None:
        if config.budget <= demo_steps:
            raise ValueError(f"budget={config.budget} does not outlast the recording ({demo_steps} env steps).")
        return config.budget - demo_steps
    limit = env.spec.max_episode_steps if env.spec and env.spec.max_episode_steps else DEFAULT_TIME_LIMIT
    return config.episodes * limit


def make_learning_env(config: TwoPhaseConfig) -> gym.Env:
    """A fresh env of the run, as its learner sees it (the deep learners' wrappers)."""
    if config.deep:
        return make_env(LEARNERS[config.algo], config.env_id, config.env_kwargs)
    return gym.make(config.env_id, **config.env_kwargs)


def load_for_run(config: TwoPhaseConfig) -> Callable[..., BaseAlgorithm]:
    """``load(path, env=..., force_reset=...)`` for the run's learner."""
    learner = learner_class(config.algo)
    return lambda path, **kwargs: learner.load(path, device="cpu", **kwargs)


def check_config(
    config: TwoPhaseConfig, demonstrations: Demonstrations | None = None
) -> tuple[float, float] | None:
    """Build the run's model as :func:`run_two_phase` would, on a fresh env, then close it: the env's and the
    constructor's own validation of the spaces and hyperparameters, in milliseconds, before any recording.

    :param config: the run
    :param demonstrations: a recording to be reused: its spaces must be the env's
    :return: for a table and a recording, the table's start value and the recording's best discounted return
        (a start above it makes the greedy policy ignore the recording); else None
    :raises ValueError, TypeError: what ``gym.make`` or the constructor raise (and a recording of other spaces)
    """
    if config.deep:
        model, _, _ = build_learner(config, demonstrations)
        model.get_env().close()
        return None
    env = gym.make(config.env_id, **config.env_kwargs)
    try:
        model = learner_class(config.algo)(env, seed=config.seed, **config.hyperparameters)  # the preset fills the rest
        if demonstrations is None:
            return None
        for kind in ("observation_space", "action_space"):
            theirs, ours = getattr(demonstrations, kind), getattr(env, kind)
            if theirs != ours:
                raise ValueError(f"the recording's {kind} {theirs} is not {config.env_id}'s {ours}.")
        return model.initial_q_value(), demonstrations.best_return(model.gamma)
    finally:
        env.close()


# ----------------------------------------------------------------------------------------------- hyperparameters
NOT_HYPERPARAMETERS: dict[str, str | None] = {
    "self": None,
    "env": "--env",
    "policy": None,
    "seed": "--seed",
    "tensorboard_log": "--out (OUT/tensorboard)",
    "device": None,
    "_init_setup_model": None,
}


def keyword_parameters(function: Any) -> tuple[list[str], bool]:
    """The names ``function`` takes by keyword, and whether it also takes ``**kwargs``."""
    try:
        parameters = inspect.signature(function).parameters.values()
    except (TypeError, ValueError):
        return [], True
    names = [p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name != "self"]
    return names, any(p.kind is p.VAR_KEYWORD for p in parameters)


def type_hints(function: Any) -> dict[str, Any]:
    """``function``'s evaluated annotations, or none if they cannot be evaluated."""
    try:
        return typing.get_type_hints(function)
    except Exception:  # an annotation naming what its module does not import: nothing to check against
        return {}


#: the deep learners' flat hyperparameters that are not constructor arguments (:func:`model_kwargs`)
DEEP_EXTRAS: dict[str, Any] = {"net_arch": list[int], "log_std_init": float, "action_noise_sigma": float}


def hyperparameters_of(algo: str) -> dict[str, Any]:
    """The hyperparameters ``--set`` takes for ``algo``: the constructor's parameters (through the classes it
    hands ``**kwargs`` on to) and their annotations; for a deep learner also :data:`DEEP_EXTRAS`."""
    found: dict[str, Any] = {}
    for cls in learner_class(algo).__mro__:
        if "__init__" not in vars(cls):
            continue
        init = cls.__init__
        names, takes_more = keyword_parameters(init)
        hints = type_hints(init)
        for name in names:
            if name not in NOT_HYPERPARAMETERS and name != "demonstrations":
                found.setdefault(name, hints.get(name, Any))
        if not takes_more:
            break
    if not LEARNERS[algo].tabular:
        found.update(DEEP_EXTRAS)
    return found
