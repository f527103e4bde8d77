"""Port of SB3's ``tests/test_identity.py`` (DLR-RM/stable-baselines3, master at e05d2db, for the 2.9 release
line) to the five tabular algorithms. SB3 is MIT licensed; see README.md in this folder."""

import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.wrappers import DiscretizeAction
from stable_baselines3.common.envs import IdentityEnv, IdentityEnvBox, IdentityEnvMultiBinary, IdentityEnvMultiDiscrete
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

from tests.sb3_suite.common import ALGOS, table_kwargs

DIM = 4


# SB3: A2C, PPO and DQN, DQN returning early on the MultiDiscrete and MultiBinary envs; all five take those actions
@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("env", [IdentityEnv(DIM), IdentityEnvMultiDiscrete(DIM), IdentityEnvMultiBinary(DIM)])
def test_discrete(model_class, env):
    env_ = DummyVecEnv([lambda: env])
    kwargs = table_kwargs(model_class)  # SB3: learning_starts (DQN), n_epochs / n_steps (PPO)
    # SB3: 1200 steps for all. A table learns each (state, action) pair on its own, where A2C/PPO generalize over
    # the actuators: the MultiDiscrete / MultiBinary identities have 16 x 16 pairs (IdentityEnv: 4 x 4).
    n_steps = 1200 if isinstance(env.action_space, spaces.Discrete) else 10_000

    # SB3 also passes learning_rate=0.002, a network's step size; a table so slow ranks actions by how often they were
    # taken, not by their reward, so the table's own default α (0.5) is kept
    model = model_class("TabularPolicy", env_, gamma=0.4, seed=3, **kwargs).learn(n_steps)

    evaluate_policy(model, env_, n_eval_episodes=20, reward_threshold=90, warn=False)
    obs, _ = env.reset()

    assert np.shape(model.predict(obs)[0]) == np.shape(obs)


# SB3: A2C, PPO, SAC, DDPG, TD3 on the continuous identity; here its action in 5 steps (-1, -0.5, 0, 0.5, 1), each
# within eps = 0.5 of the observations of one of 4 cells
@pytest.mark.parametrize("model_class", ALGOS)
def test_continuous(model_class):
    env = DiscretizeAction(IdentityEnvBox(eps=0.5), bins=5)
    env.unwrapped.observation_space.seed(0)  # its observations are drawn from this space, which nothing else seeds

    # SB3: A2C 2000, PPO 1000, SAC / TD3 / DDPG 400. With gamma=0.95 the values (about 20) dwarf the reward gap
    # between the actions (below 1), which the table resolves only near convergence: 2000 steps miss it on some
    # observation streams (IdentityEnvBox's observation space is not seeded).
    n_steps = 5000

    # SB3: net_arch=[64, 64], action noise (TD3), log_std_init (A2C)
    kwargs = dict(seed=0, gamma=0.95, **table_kwargs(model_class, bins=[4]))

    # SB3 also passes learning_rate=1e-3, a network's step size; the table keeps its own default α (0.5), see above
    model = model_class("TabularPolicy", env, **kwargs).learn(n_steps)

    evaluate_policy(model, env, n_eval_episodes=20, reward_threshold=90, warn=False)
