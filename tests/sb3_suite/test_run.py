"""Port of SB3's ``tests/test_run.py`` (DLR-RM/stable-baselines3, master at e05d2db, for the 2.9 release line) to
the five tabular algorithms. SB3 is MIT licensed; see README.md in this folder."""

import gymnasium as gym
import pytest
from stable_baselines3.common.env_util import make_vec_env

from tests.sb3_suite.common import ALGOS, PENDULUM_ID, PIECEWISE_CONSTANT, table_kwargs


@pytest.mark.skip(reason="action noise (Normal, Ornstein-Uhlenbeck) on continuous actions; ours explore ε-greedily")
def test_deterministic_pg():
    pass


# SB3's test_a2c: A2C on both envs; here each of the five
@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("env_id", ["CartPole-v1", PENDULUM_ID])
def test_a2c(model_class, env_id):
    model = model_class("TabularPolicy", env_id, seed=0, verbose=1, **table_kwargs(model_class, env_id))
    model.learn(total_timesteps=64)


@pytest.mark.skip(reason="A2C/PPO's advantage normalization; a table has no advantage estimate")
def test_advantage_normalization():
    pass


@pytest.mark.skip(reason="PPO's value-function clipping (clip_range_vf); a table has no value network")
def test_ppo():
    pass


@pytest.mark.skip(reason="SAC's entropy coefficient; ours explore ε-greedily")
def test_sac():
    pass


@pytest.mark.skip(reason="SAC's number of critic networks; a table has none")
def test_n_critics():
    pass


# SB3's test_dqn: DQN on CartPole-v1; here each of the five
@pytest.mark.parametrize("model_class", ALGOS)
def test_dqn(model_class):
    # SB3: net_arch=[64, 64], learning_starts=100, buffer_size=500
    model = model_class(
        "TabularPolicy",
        "CartPole-v1",
        learning_rate=3e-4,
        verbose=1,
        **table_kwargs(model_class, "CartPole-v1"),
    )
    model.learn(total_timesteps=200)


@pytest.mark.skip(reason="off-policy train_freq (steps or episodes between gradient steps); a table updates as it goes")
def test_train_freq():
    pass


@pytest.mark.skip(reason="invalid off-policy train_freq values; the table has no train_freq")
def test_train_freq_fail():
    pass


# SB3: SAC, TD3, DDPG on Pendulum-v1 (with action noise) and DQN on CartPole-v1; here each of the five on CartPole-v1
@pytest.mark.parametrize("model_class", ALGOS)
def test_offpolicy_multi_env(model_class):
    env_id = "CartPole-v1"
    kwargs = table_kwargs(model_class, env_id)  # SB3: net_arch=[64] (policy_kwargs), learning_starts, buffer_size

    def make_env():
        env = gym.make(env_id)
        # to check that the code handling timeouts runs
        env = gym.wrappers.TimeLimit(env, 50)
        return env

    env = make_vec_env(make_env, n_envs=2)
    model = model_class(
        "TabularPolicy",
        env,
        verbose=0,
        **kwargs,
    )
    model.learn(total_timesteps=150)

    if model_class in PIECEWISE_CONSTANT:
        pytest.skip("second half (updates == transitions): a piecewise-constant learner updates per held action")

    # Check that gradient_steps=-1 works as expected:
    # perform as many gradient_steps as transitions collected
    # (SB3: gradient_steps=-1, train_freq=3 steps per env; the per-step table updates on every transition)
    train_freq = 3
    model = model_class(
        "TabularPolicy",
        env,
        verbose=0,
        **kwargs,
    )
    # SB3 collects train_freq steps of each env whatever total_timesteps; ours count the steps of all envs
    model.learn(total_timesteps=train_freq * env.num_envs)
    assert model.logger.name_to_value["train/n_updates"] == train_freq * env.num_envs


@pytest.mark.skip(reason="DQN's warning: more envs than the target network's update interval; no target network")
def test_warn_dqn_multi_env():
    pass


@pytest.mark.skip(reason="PPO's rollout-buffer and mini-batch sizes, and its GPU warning; a table has neither")
def test_ppo_warnings():
    pass
