"""Port of SB3's ``tests/test_env_checker.py`` (DLR-RM/stable-baselines3, master at e05d2db, for the 2.9 release
line) to the five tabular algorithms. SB3 is MIT licensed; see README.md in this folder.

SB3's file checks its env checker on small envs, without an algorithm. Ported are the envs a table can meet, each
checked as SB3 does and then given to the five algorithms: the single-step Discrete env learns; the Dict-action env
is refused, with the AssertionError SB3's algorithms raise for an action space they do not support. Also checked:
the discrete stand-ins this suite uses for SB3's continuous-action envs (``tests/sb3_suite/common.py``).

Not ported, as they check only the checker's messages on spaces no table holds (Box out of bounds, wrong dtype or
shape, Sequence, Graph, Tuple, OneOf observations): ``test_check_env_detailed_error``,
``test_check_env_graph_space``, ``test_check_env_sequence_obs``, ``test_check_env_sequence_tuple``,
``test_check_env_oneof``.
"""

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.wrappers import DiscretizeAction
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.envs import IdentityEnvBox

from tests.sb3_suite.common import ALGOS, PENDULUM_ID, table_kwargs


class ActionDictTestEnv(gym.Env):
    metadata = {"render_modes": ["human"]}
    render_mode = None

    action_space = spaces.Dict({"position": spaces.Discrete(1), "velocity": spaces.Discrete(1)})
    observation_space = spaces.Box(low=-1.0, high=2.0, shape=(3,), dtype=np.float32)

    def step(self, action):
        observation = np.array([1.0, 1.5, 0.5], dtype=self.observation_space.dtype)
        reward = 1
        terminated = True
        truncated = False
        info = {}
        return observation, reward, terminated, truncated, info

    def reset(self, *, seed=None, options=None):
        return np.array([1.0, 1.5, 0.5], dtype=self.observation_space.dtype), {}

    def render(self):
        pass


@pytest.mark.parametrize("model_class", ALGOS)
def test_check_env_dict_action(model_class):
    test_env = ActionDictTestEnv()

    with pytest.warns(Warning):
        check_env(env=test_env, warn=True)

    # as SB3's algorithms do for an action space they do not support (supported_action_spaces)
    with pytest.raises(AssertionError, match="Dict"):
        model_class("TabularPolicy", test_env, **table_kwargs(model_class, bins=[2, 2, 2]))


class LimitedStepsTestEnv(gym.Env):
    action_space = spaces.Discrete(n=2)
    observation_space = spaces.Discrete(n=2)

    def __init__(self, steps_before_termination: int = 1):
        super().__init__()

        assert steps_before_termination >= 1
        self._steps_before_termination = steps_before_termination

        self._steps_called = 0
        self._terminated = False

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        super().reset(seed=seed)

        self._steps_called = 0
        self._terminated = False

        return 0, {}

    def step(self, action: np.ndarray) -> tuple[int, float, bool, bool, dict[str, Any]]:
        self._steps_called += 1

        assert not self._terminated

        observation = 0
        reward = 0.0
        self._terminated = self._steps_called >= self._steps_before_termination
        truncated = False

        return observation, reward, self._terminated, truncated, {}

    def render(self) -> None:
        pass


@pytest.mark.parametrize("model_class", ALGOS)
def test_check_env_single_step_env(model_class):
    test_env = LimitedStepsTestEnv(steps_before_termination=1)

    # This should not throw
    check_env(env=test_env, warn=True)

    # every episode is one step long: the learner never steps past a termination (the env asserts it)
    model = model_class("TabularPolicy", test_env, seed=0, **table_kwargs(model_class, max_reward=0.0))
    model.learn(20)
    assert model._episode_num == 20


@pytest.mark.parametrize(
    "make_env",
    [
        lambda: gym.make(PENDULUM_ID),
        lambda: gym.make("CartPole-v1"),
        lambda: DiscretizeAction(IdentityEnvBox(eps=0.5), bins=5),
    ],
    ids=["discretized-pendulum", "cartpole", "discretized-identity-box"],
)
def test_check_env_suite_envs(make_env):
    # the envs this suite gives the tables where SB3's tests use continuous actions
    check_env(make_env(), warn=True, skip_render_check=True)
