"""Port of SB3's ``tests/test_spaces.py`` (DLR-RM/stable-baselines3, master at e05d2db, for the 2.9 release line)
to the five tabular algorithms. SB3 is MIT licensed; see README.md in this folder."""

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.spaces.space import Space
from gymnasium.wrappers import DiscretizeAction, FlattenObservation
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from tests.sb3_suite.common import ALGOS, ENV_NEEDS, table_kwargs

BOX_SPACE_FLOAT64 = spaces.Box(low=-1, high=1, shape=(2,), dtype=np.float64)
BOX_SPACE_FLOAT32 = spaces.Box(low=-1, high=1, shape=(2,), dtype=np.float32)


@dataclass
class DummyEnv(gym.Env):
    observation_space: Space
    action_space: Space

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            super().reset(seed=seed)
        return self.observation_space.sample(), {}


class DummyMultidimensionalAction(DummyEnv):
    def __init__(self):
        super().__init__(
            BOX_SPACE_FLOAT32,
            spaces.Box(low=-1, high=1, shape=(2, 2), dtype=np.float32),
        )


class DummyMultiBinary(DummyEnv):
    def __init__(self, n):
        super().__init__(
            spaces.MultiBinary(n),
            BOX_SPACE_FLOAT32,
        )


class DummyMultiDiscreteSpace(DummyEnv):
    def __init__(self, nvec):
        super().__init__(
            spaces.MultiDiscrete(nvec),
            BOX_SPACE_FLOAT32,
        )


@pytest.mark.parametrize(
    "env",
    [
        DummyMultiDiscreteSpace([4, 3]),
        DummyMultiBinary(8),
        DummyMultiBinary((3, 2)),
        DummyMultidimensionalAction(),
    ],
)
def test_env(env):
    # Check the env used for testing
    check_env(env, skip_render_check=True)


# SB3: SAC, TD3 and DQN; DQN with the env's action space replaced by Discrete(4), as for all five here
@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("env", [DummyMultiDiscreteSpace([4, 3]), DummyMultiBinary(8), DummyMultiBinary((3, 2))])
def test_identity_spaces(model_class, env):
    """
    Additional tests for DQ/SAC/TD3 to check observation space support
    for MultiDiscrete and MultiBinary.
    """
    # DQN only support discrete actions
    env.action_space = spaces.Discrete(4)

    env = gym.wrappers.TimeLimit(env, max_episode_steps=100)

    model = model_class("TabularPolicy", env, gamma=0.5, seed=1, **table_kwargs(model_class, max_reward=0.0))
    model.learn(total_timesteps=500)

    evaluate_policy(model, env, n_eval_episodes=5, warn=False)


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("env", ["Pendulum-v1", "CartPole-v1", DummyMultidimensionalAction()])
def test_action_spaces(model_class, env):
    # SB3's DQN branch, which all five follow: only CartPole-v1's Discrete actions are supported
    supported_action_space = env == "CartPole-v1"

    if supported_action_space:
        model = model_class("TabularPolicy", env, **table_kwargs(model_class, env))
        if isinstance(env, DummyMultidimensionalAction):
            model.learn(64)
    else:
        with pytest.raises(AssertionError, match="needs Discrete, MultiDiscrete or MultiBinary actions"):
            model_class("TabularPolicy", env)


@pytest.mark.skip(reason="gSDE (state-dependent exploration noise) on multi-dimensional continuous actions")
def test_sde_multi_dim():
    pass


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("env", ["Taxi-v3"])
def test_discrete_obs_space(model_class, env):
    env = _make_env_safe(env, n_envs=2, seed=0)
    kwargs = table_kwargs(model_class, "Taxi-v3")  # SB3: buffer_size / learning_starts (DQN), n_steps
    model_class("TabularPolicy", env, **kwargs).learn(256)


# SB3: SAC, TD3, PPO, DDPG, A2C with these Box action spaces; here the Box actions are discretized
# (DiscretizeAction), and the Box observations gridded
@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize(
    "obs_space",
    [
        BOX_SPACE_FLOAT32,
        BOX_SPACE_FLOAT64,
        spaces.Dict({"a": BOX_SPACE_FLOAT32, "b": BOX_SPACE_FLOAT32}),
        spaces.Dict({"a": BOX_SPACE_FLOAT32, "b": BOX_SPACE_FLOAT64}),
    ],
)
@pytest.mark.parametrize(
    "action_space",
    [
        BOX_SPACE_FLOAT32,
        BOX_SPACE_FLOAT64,
    ],
)
def test_float64_action_space(model_class, obs_space, action_space):
    env = DummyEnv(obs_space, action_space)
    env = gym.wrappers.TimeLimit(env, max_episode_steps=200)
    env = DiscretizeAction(env, bins=3)
    if isinstance(env.observation_space, spaces.Dict):
        # SB3: "MultiInputPolicy"; the table takes a Dict observation flattened (one 4-D Box)
        env = FlattenObservation(env)
    bins = [4] * env.observation_space.shape[0]

    kwargs = table_kwargs(model_class, bins=bins)  # SB3: n_steps / learning_starts, net_arch=[12]

    model = model_class("TabularPolicy", env, **kwargs)
    model.learn(64)
    initial_obs, _ = env.reset()
    action, _ = model.predict(initial_obs, deterministic=False)
    assert action.dtype == env.action_space.dtype


@pytest.mark.parametrize("model_class", ALGOS)
def test_multidim_binary_not_supported(model_class):
    env = DummyEnv(BOX_SPACE_FLOAT32, spaces.MultiBinary([2, 3]))
    with pytest.raises(AssertionError, match=r"Multi-dimensional MultiBinary\(.*\) action space is not supported"):
        model_class("TabularPolicy", env)


def _make_env_safe(env_id, **kwargs):
    try:
        return make_vec_env(env_id, **kwargs)
    except gym.error.DeprecatedEnv:
        # map deprecated to new (better extendability for this)
        fallback_map = {
            # as of gymnasium 1.3.0 Taxi-v3 is deprecated
            "Taxi-v3": "Taxi-v4",
        }
        if env_id in fallback_map:
            return make_vec_env(fallback_map[env_id], **kwargs)
        raise


assert ENV_NEEDS["Taxi-v3"] == ENV_NEEDS["Taxi-v4"]  # whichever _make_env_safe makes
