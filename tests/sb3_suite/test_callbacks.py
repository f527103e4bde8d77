"""Port of SB3's ``tests/test_callbacks.py`` (DLR-RM/stable-baselines3, master at e05d2db, for the 2.9 release
line) to the five tabular algorithms. SB3 is MIT licensed; see README.md in this folder."""

import os
import shutil

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium.wrappers import FlattenObservation
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    EveryNTimesteps,
    LogEveryNTimesteps,
    StopTrainingOnMaxEpisodes,
    StopTrainingOnNoModelImprovement,
    StopTrainingOnRewardThreshold,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import BitFlippingEnv, IdentityEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from tests.sb3_suite.common import ALGOS, PENDULUM_ID, table_kwargs


def select_env(model_class) -> str:
    # SB3: CartPole-v1 for DQN, Pendulum-v1 for the others. Its multi-env check below needs Pendulum's fixed
    # episode length, so all five take Pendulum here, with its torque discretized.
    return PENDULUM_ID


@pytest.mark.parametrize("model_class", ALGOS)
def test_callbacks(tmp_path, model_class):
    log_folder = tmp_path / "logs/callbacks/"

    # DQN only support discrete actions
    env_id = select_env(model_class)
    # Create RL model
    # Small network for fast test
    model = model_class("TabularPolicy", env_id, **table_kwargs(model_class, env_id))

    checkpoint_callback = CheckpointCallback(save_freq=512, save_path=log_folder)

    eval_env = gym.make(env_id)
    # Stop training if the performance is good enough
    callback_on_best = StopTrainingOnRewardThreshold(reward_threshold=-1200, verbose=1)

    # Stop training if there is no model improvement after 2 evaluations
    callback_no_model_improvement = StopTrainingOnNoModelImprovement(max_no_improvement_evals=2, min_evals=1, verbose=1)

    eval_callback = EvalCallback(
        eval_env,
        callback_on_new_best=callback_on_best,
        callback_after_eval=callback_no_model_improvement,
        best_model_save_path=log_folder,
        log_path=log_folder,
        eval_freq=32,
        warn=False,
    )
    # Equivalent to the `checkpoint_callback`
    # but here in an event-driven manner
    checkpoint_on_event = CheckpointCallback(save_freq=1, save_path=log_folder, name_prefix="event")

    event_callback = EveryNTimesteps(n_steps=128, callback=checkpoint_on_event)
    log_callback = LogEveryNTimesteps(n_steps=64)

    # Stop training if max number of episodes is reached
    callback_max_episodes = StopTrainingOnMaxEpisodes(max_episodes=100, verbose=1)

    callback = CallbackList([checkpoint_callback, eval_callback, event_callback, log_callback, callback_max_episodes])
    model.learn(128, callback=callback)

    # Check access to local variables
    assert model.env.observation_space.contains(callback.locals["new_obs"][0])
    # Check that the child callback was called
    assert checkpoint_callback.locals["new_obs"] is callback.locals["new_obs"]
    assert event_callback.locals["new_obs"] is callback.locals["new_obs"]
    assert checkpoint_on_event.locals["new_obs"] is callback.locals["new_obs"]
    # Check that internal callback counters match models' counters
    assert event_callback.num_timesteps == model.num_timesteps
    assert event_callback.n_calls == model.num_timesteps

    model.learn(128, callback=None)
    # Transform callback into a callback list automatically and use progress bar
    model.learn(128, callback=[checkpoint_callback, eval_callback], progress_bar=True)
    # Automatic wrapping, old way of doing callbacks
    model.learn(128, callback=lambda _locals, _globals: True)

    # Testing models that support multiple envs (SB3: A2C and PPO; all five do)
    max_episodes = 1
    n_envs = 2
    # Force Pendulum-v1 to have a timelimit of 100 timesteps
    max_episode_length = 100
    envs = make_vec_env(env_id, n_envs=n_envs, seed=0, env_kwargs=dict(max_episode_steps=max_episode_length))
    model = model_class("TabularPolicy", envs, **table_kwargs(model_class, env_id))

    callback_max_episodes = StopTrainingOnMaxEpisodes(max_episodes=max_episodes, verbose=1)
    callback = CallbackList([callback_max_episodes])
    model.learn(512, callback=callback)

    # Check that the actual number of episodes and timesteps per env matches the expected one
    episodes_per_env = callback_max_episodes.n_episodes // n_envs
    assert episodes_per_env == max_episodes
    timesteps_per_env = model.num_timesteps // n_envs
    assert timesteps_per_env == max_episode_length
    print(f"{timesteps_per_env=}, {episodes_per_env=}")

    if os.path.exists(log_folder):
        shutil.rmtree(log_folder)


@pytest.mark.parametrize("model_class", ALGOS)
def test_eval_callback_vec_env(model_class):
    # tests that eval callback does not crash when given a vector
    n_eval_envs = 3
    train_env = IdentityEnv()
    eval_env = DummyVecEnv([lambda: IdentityEnv()] * n_eval_envs)
    model = model_class("TabularPolicy", train_env, seed=0, **table_kwargs(model_class))

    eval_callback = EvalCallback(
        eval_env,
        eval_freq=100,
        warn=False,
    )
    model.learn(300, callback=eval_callback)
    assert eval_callback.last_mean_reward == 100.0


class AlwaysFailCallback(BaseCallback):
    def __init__(self, *args, callback_false_value, **kwargs):
        super().__init__(*args, **kwargs)
        self.callback_false_value = callback_false_value

    def _on_step(self) -> bool:
        return self.callback_false_value


# SB3: (A2C, dict(n_steps=1, stats_window_size=1)) and (SAC, dict(learning_starts=1, buffer_size=1, batch_size=1))
@pytest.mark.parametrize("model_class,model_kwargs", [(algo, dict(stats_window_size=1)) for algo in ALGOS])
@pytest.mark.parametrize("callback_false_value", [False, np.bool_(0), th.tensor(0, dtype=th.bool)])
def test_callbacks_can_cancel_runs(model_class, model_kwargs, callback_false_value):
    assert not callback_false_value  # Sanity check to ensure parametrized values are valid
    env_id = select_env(model_class)
    model = model_class("TabularPolicy", env_id, **model_kwargs, **table_kwargs(model_class, env_id))
    alwaysfailcallback = AlwaysFailCallback(callback_false_value=callback_false_value)
    model.learn(10, callback=alwaysfailcallback)

    assert alwaysfailcallback.n_calls == 1


def flat_bit_flipping_env(n_bits):
    # SB3's BitFlippingEnv has Dict observations, which SB3 learns with MultiInputPolicy and HerReplayBuffer;
    # the table takes them flattened: 3 * n_bits bits, each 0 or 1
    return FlattenObservation(BitFlippingEnv(n_bits=n_bits))


@pytest.mark.parametrize("model_class", ALGOS)
def test_eval_success_logging(tmp_path, model_class):
    n_bits = 2
    n_envs = 2
    env = flat_bit_flipping_env(n_bits)
    eval_env = DummyVecEnv([lambda: flat_bit_flipping_env(n_bits)] * n_envs)
    eval_callback = EvalCallback(
        eval_env,
        eval_freq=250,
        log_path=tmp_path,
        warn=False,
    )
    model = model_class(
        "TabularPolicy",
        env,
        seed=0,
        **table_kwargs(model_class, bins=[[0, 0.5, 1]] * (3 * n_bits), max_reward=0.0),
    )
    model.learn(500, callback=eval_callback)
    assert len(eval_callback._is_success_buffer) > 0
    # More than 50% success rate
    assert np.mean(eval_callback._is_success_buffer) > 0.5


@pytest.mark.parametrize("model_class", ALGOS)
def test_eval_callback_logs_are_written_with_the_correct_timestep(tmp_path, model_class):
    # Skip if no tensorboard installed
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    env_id = "CartPole-v1"  # SB3: select_env(DQN)
    model = model_class(
        "TabularPolicy",
        env_id,
        tensorboard_log=tmp_path,
        verbose=1,
        seed=1,
        **table_kwargs(model_class, env_id),
    )

    eval_env = gym.make(env_id)
    eval_freq = 101
    eval_callback = EvalCallback(eval_env, eval_freq=eval_freq, warn=False)
    model.learn(500, callback=eval_callback)

    acc = EventAccumulator(str(tmp_path / f"{model_class.__name__}_1"))  # SB3: "DQN_1", its default run name
    acc.Reload()
    for event in acc.scalars.Items("eval/mean_reward"):
        assert event.step % eval_freq == 0


@pytest.mark.parametrize("model_class", ALGOS)
def test_eval_friendly_error(model_class):
    # tests that eval callback does not crash when given a vector
    train_env = VecNormalize(DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    eval_env = DummyVecEnv([lambda: gym.make("CartPole-v1")])
    eval_env = VecNormalize(eval_env, training=False, norm_reward=False)
    _ = train_env.reset()
    original_obs = train_env.get_original_obs()
    model = model_class("TabularPolicy", train_env, seed=0, **table_kwargs(model_class, "CartPole-v1"))

    eval_callback = EvalCallback(
        eval_env,
        eval_freq=100,
        warn=False,
    )
    model.learn(100, callback=eval_callback)

    # Check synchronization
    assert np.allclose(train_env.normalize_obs(original_obs), eval_env.normalize_obs(original_obs))

    wrong_eval_env = gym.make("CartPole-v1")
    eval_callback = EvalCallback(
        wrong_eval_env,
        eval_freq=100,
        warn=False,
    )

    with pytest.warns(Warning), pytest.raises(AssertionError, match="Error while synchronizing normalization stats"):
        model.learn(100, callback=eval_callback)


@pytest.mark.parametrize("model_class", ALGOS)
def test_checkpoint_additional_info(tmp_path, model_class):
    # tests if the replay buffer and the VecNormalize stats are saved with every checkpoint
    dummy_vec_env = DummyVecEnv([lambda: gym.make("CartPole-v1")])
    env = VecNormalize(dummy_vec_env)

    checkpoint_dir = tmp_path / "checkpoints"
    checkpoint_callback = CheckpointCallback(
        save_freq=200,
        save_path=checkpoint_dir,
        save_replay_buffer=True,
        save_vecnormalize=True,
        verbose=2,
    )

    model = model_class("TabularPolicy", env, seed=0, **table_kwargs(model_class, "CartPole-v1"))
    model.learn(200, callback=checkpoint_callback)

    assert os.path.exists(checkpoint_dir / "rl_model_200_steps.zip")
    # SB3 checks rl_model_replay_buffer_200_steps.pkl here: test_checkpoint_additional_info_replay_buffer
    assert os.path.exists(checkpoint_dir / "rl_model_vecnormalize_200_steps.pkl")
    # Check that checkpoints can be properly loaded
    model = model_class.load(checkpoint_dir / "rl_model_200_steps.zip")
    VecNormalize.load(checkpoint_dir / "rl_model_vecnormalize_200_steps.pkl", dummy_vec_env)


@pytest.mark.skip(reason="the replay-buffer half of SB3's test_checkpoint_additional_info; no replay buffer")
def test_checkpoint_additional_info_replay_buffer():
    pass


@pytest.mark.parametrize("model_class", ALGOS)
def test_eval_callback_chaining(tmp_path, model_class):
    class DummyCallback(BaseCallback):
        def _on_step(self):
            # Check that the parent callback is an EvalCallback
            assert isinstance(self.parent, EvalCallback)
            assert hasattr(self.parent, "best_mean_reward")
            return True

    stop_on_threshold_callback = StopTrainingOnRewardThreshold(reward_threshold=-200, verbose=1)

    eval_callback = EvalCallback(
        gym.make(PENDULUM_ID),
        best_model_save_path=tmp_path,
        log_path=tmp_path,
        eval_freq=32,
        deterministic=True,
        render=False,
        callback_on_new_best=CallbackList([DummyCallback(), stop_on_threshold_callback]),
        callback_after_eval=CallbackList([DummyCallback()]),
        warn=False,
    )

    model = model_class("TabularPolicy", PENDULUM_ID, **table_kwargs(model_class, PENDULUM_ID))
    model.learn(64, callback=eval_callback)
