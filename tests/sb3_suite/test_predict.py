"""Port of SB3's ``tests/test_predict.py`` (DLR-RM/stable-baselines3, master at e05d2db, for the 2.9 release line)
to the five tabular algorithms. SB3 is MIT licensed; see README.md in this folder."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.envs import IdentityEnv
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import DummyVecEnv

from tests.sb3_suite.common import ALGOS, PENDULUM_ID, table_kwargs

MODEL_LIST = ALGOS


class SubClassedBox(spaces.Box):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)


class SubClassedDiscrete(spaces.Discrete):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)


class CustomSubClassedSpaceEnv(gym.Env):
    # SB3: a subclassed Box action space; a table needs a discrete one, so it is a subclassed Discrete here
    def __init__(self):
        super().__init__()
        self.observation_space = SubClassedBox(-1, 1, shape=(2,), dtype=np.float32)
        self.action_space = SubClassedDiscrete(3)

    def reset(self, seed=None):
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, np.random.rand() > 0.5, False, {}


@pytest.mark.parametrize("env_cls", [CustomSubClassedSpaceEnv])
def test_env(env_cls):
    # Check the env used for testing
    check_env(env_cls(), skip_render_check=True)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_auto_wrap(model_class):
    """Test auto wrapping of env into a VecEnv."""
    env_id = "CartPole-v1"  # SB3: CartPole-v1 for DQN (discrete actions), as for all five here
    env = gym.make(env_id)
    model = model_class("TabularPolicy", env, **table_kwargs(model_class, env_id))
    model.learn(100)


@pytest.mark.parametrize("model_class", MODEL_LIST)
@pytest.mark.parametrize("env_id", [PENDULUM_ID, "CartPole-v1"])
@pytest.mark.parametrize("device", ["cpu", "cuda", "auto"])
def test_predict(model_class, env_id, device):
    if device == "cuda" and not th.cuda.is_available():
        pytest.skip("CUDA not available")
    if get_device(device).type != "cpu":
        pytest.skip("the table always lives on the CPU, whatever device is asked (README)")

    # Test detection of different shapes by the predict method
    model = model_class("TabularPolicy", env_id, device=device, **table_kwargs(model_class, env_id))
    # Check that the policy is on the right device
    assert get_device(device).type == model.policy.device.type

    env = gym.make(env_id)
    vec_env = DummyVecEnv([lambda: gym.make(env_id), lambda: gym.make(env_id)])

    obs, _ = env.reset()
    action, _ = model.predict(obs)
    assert isinstance(action, np.ndarray)
    assert action.shape == env.action_space.shape
    assert env.action_space.contains(action)

    vec_env_obs = vec_env.reset()
    action, _ = model.predict(vec_env_obs)
    assert isinstance(action, np.ndarray)
    assert action.shape[0] == vec_env_obs.shape[0]

    # SB3: "Special case for DQN to check the epsilon greedy exploration"; all five explore ε-greedily as DQN does
    model.exploration_rate = 1.0
    action, _ = model.predict(obs, deterministic=False)
    assert action.shape == env.action_space.shape
    assert env.action_space.contains(action)

    action, _ = model.predict(vec_env_obs, deterministic=False)
    assert action.shape[0] == vec_env_obs.shape[0]


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_dqn_epsilon_greedy(model_class):
    env = IdentityEnv(2)
    model = model_class("TabularPolicy", env, **table_kwargs(model_class))
    model.exploration_rate = 1.0
    obs, _ = env.reset()
    # is vectorized should not crash with discrete obs
    action, _ = model.predict(obs, deterministic=False)
    assert env.action_space.contains(action)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_subclassed_space_env(model_class):
    env = CustomSubClassedSpaceEnv()
    model = model_class("TabularPolicy", env, **table_kwargs(model_class, bins=[4, 4]))
    model.learn(300)
    obs, _ = env.reset()
    env.step(model.predict(obs))


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_mixing_gym_vecenv_api(model_class):
    env = gym.make("CartPole-v1")
    model = model_class("TabularPolicy", env, **table_kwargs(model_class, "CartPole-v1"))
    # Reset return a tuple (obs, info)
    wrong_obs = env.reset()
    with pytest.raises(ValueError, match=r"mixing Gym API"):
        model.predict(wrong_obs)
