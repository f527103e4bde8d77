"""The algorithms as SB3 citizens: save/load, callbacks, VecEnvs, logging, determinism, interruptions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback, StopTrainingOnMaxEpisodes
from stable_baselines3.common.env_util import is_wrapped, make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_pwcq import PWCQ, PWCQLB, QLB, QHat, QLearning
from sb3_pwcq.vec_env import ArrayCopyDummyVecEnv
from tests.toy_envs import Faulty, Ramp

ALL = [QLearning, QHat, QLB, PWCQ, PWCQLB]


def lake() -> gym.Env:
    return gym.make("FrozenLake-v1", is_slippery=False)


def trained(algo_class: type, steps: int = 3000, **kwargs) -> object:
    extra = {"q_init": 1.0} if algo_class is QHat else {}
    return algo_class(lake(), seed=0, **extra, **kwargs).learn(total_timesteps=steps)


def greedy(model, observations) -> np.ndarray:
    return model.predict(observations, deterministic=True)[0]


class Recorder(KVWriter):
    """A logger output that keeps every dumped key and value."""

    def __init__(self) -> None:
        self.dumps: list[dict] = []

    def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
        self.dumps.append(dict(key_values))


def test_issue_snippet(tmp_path) -> None:
    env = gym.make("FrozenLake-v1", map_name="8x8")
    model = PWCQLB(env, verbose=1, tensorboard_log=str(tmp_path / "runs"), seed=0)
    assert model.learn(total_timesteps=50_000, progress_bar=True) is model
    model.save(tmp_path / "pwcqlb_frozenlake")
    model = PWCQLB.load(tmp_path / "pwcqlb_frozenlake", env=env)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))
    assert model.q_table.shape == (64, 4)
    model = QLB(policy="TabularPolicy", env=env, gamma=0.99)
    assert model.gamma == 0.99
    events = list((tmp_path / "runs").glob("PWCQLB_1/events.out.tfevents.*"))
    assert events and events[0].stat().st_size > 0


@pytest.mark.parametrize("algo_class", ALL)
def test_save_load_round_trip(algo_class: type, tmp_path) -> None:
    model = trained(algo_class)
    model.save(tmp_path / "model")
    loaded = algo_class.load(tmp_path / "model", env=lake())
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    np.testing.assert_array_equal(loaded.policy.visits, model.policy.visits)
    states = np.arange(16)
    np.testing.assert_array_equal(greedy(loaded, states), greedy(model, states))
    assert loaded.num_timesteps == model.num_timesteps and loaded.exploration_rate == model.exploration_rate
    assert loaded._rng.random() == model._rng.random()  # the exploration stream continues where it stopped
    before = int(loaded.policy.visits.sum())
    loaded.learn(total_timesteps=100, reset_num_timesteps=False)
    assert loaded.num_timesteps == model.num_timesteps + 100
    assert loaded.policy.visits.sum() > before
    assert greedy(algo_class.load(tmp_path / "model"), 3) == greedy(model, 3)  # without an env, for predict


def test_sb3_positional_order_and_policy_class() -> None:
    from sb3_pwcq import TabularPolicy

    assert isinstance(PWCQ("TabularPolicy", lake()).policy, TabularPolicy)
    assert isinstance(PWCQ(lake(), TabularPolicy).policy, TabularPolicy)


def test_get_and_set_parameters() -> None:
    source, target = trained(QLearning), QLearning(lake(), seed=1)
    target.set_parameters(source.get_parameters())
    np.testing.assert_array_equal(target.q_table, source.q_table)
    states = np.arange(16)
    np.testing.assert_array_equal(greedy(target, states), greedy(source, states))


def test_q_table_is_live_and_read_only() -> None:
    model = QLearning(lake(), seed=0)
    view = model.q_table
    model.learn(total_timesteps=5000)
    assert view.any()  # updated in place
    with pytest.raises(ValueError, match="read-only"):
        view[0, 0] = 1.0
    values = np.zeros((16, 4))
    values[5, 2] = 3.0
    model.q_table = values
    assert model.predict(5, deterministic=True)[0] == 2


def test_vec_env_two_envs_and_batched_predict() -> None:
    venv = make_vec_env(lake, n_envs=2, seed=0)
    model = PWCQLB(venv, seed=0).learn(total_timesteps=2000)
    actions, _ = model.predict(venv.reset(), deterministic=True)
    assert actions.shape == (2,)
    assert model.num_timesteps == 2000


def test_multidiscrete_actions_come_back_in_env_format() -> None:
    class TwoActuators(Ramp):
        action_space = spaces.MultiDiscrete([2, 3])

        def step(self, action):
            assert self.action_space.contains(np.asarray(action)), action
            return super().step(0)

    model = PWCQ(TwoActuators(), policy_kwargs=dict(bins=[4]), exploration_delta=1, seed=0).learn(total_timesteps=200)
    single, _ = model.predict(np.array([1.0], dtype=np.float32), deterministic=True)
    batch, _ = model.predict(np.array([[1.0], [11.0]], dtype=np.float32), deterministic=False)
    assert single.shape == (2,) and batch.shape == (2, 2)


def test_callbacks_and_evaluate_policy(tmp_path) -> None:
    model = QLearning(lake(), seed=0)
    eval_callback = EvalCallback(
        make_vec_env(lake, n_envs=1), eval_freq=500, n_eval_episodes=2, log_path=str(tmp_path), verbose=0
    )
    checkpoints = CheckpointCallback(save_freq=1000, save_path=str(tmp_path), name_prefix="ql")
    model.learn(total_timesteps=3000, callback=[eval_callback, checkpoints], progress_bar=True)
    assert len(eval_callback.evaluations_timesteps) == 6
    assert len(list(tmp_path.glob("ql_*_steps.zip"))) == 3
    mean_reward, _ = evaluate_policy(model, lake(), n_eval_episodes=3)
    assert 0.0 <= mean_reward <= 1.0
    stop = QLearning(lake(), seed=0)
    stop.learn(total_timesteps=100_000, callback=StopTrainingOnMaxEpisodes(max_episodes=5))
    assert stop._episode_num == 5


def test_callback_sees_the_table_including_its_step() -> None:
    from stable_baselines3.common.callbacks import BaseCallback

    class Count(BaseCallback):
        def _on_step(self) -> bool:
            assert self.model.policy.visits.sum() == self.model.num_timesteps  # per-step: one update a step
            return True

    QLearning(lake(), seed=0).learn(total_timesteps=300, callback=Count())


def test_set_env() -> None:
    model = trained(PWCQ)
    model.set_env(lake())
    model.learn(total_timesteps=200, reset_num_timesteps=False)
    assert isinstance(model.get_env(), ArrayCopyDummyVecEnv)


def test_plain_env_is_wrapped_like_sb3_and_learns_the_same_table() -> None:
    plain = PWCQLB(Ramp(), policy_kwargs=dict(bins=[4]), seed=3)
    assert isinstance(plain.get_env(), ArrayCopyDummyVecEnv)
    assert is_wrapped(plain.get_env().envs[0], Monitor)
    # SB3's own DummyVecEnv around the same env: the same observations, so the same table, bit for bit
    sb3 = PWCQLB(DummyVecEnv([lambda: Monitor(Ramp())]), policy_kwargs=dict(bins=[4]), seed=3)
    for model in (plain, sb3):
        model.learn(total_timesteps=800)
    assert plain.q_table.tobytes() == sb3.q_table.tobytes()
    # the observations handed out are copies: changing one does not change the buffer
    vec_env = plain.get_env()
    first = vec_env.reset()
    first[:] = -99.0
    assert not np.any(vec_env.buf_obs[None] == -99.0)


def test_logger_keys_and_silent_logger_before_learning() -> None:
    model = PWCQLB(lake(), seed=0)
    model.logger.record("anything", 1)  # a logger exists before learn()
    recorder = Recorder()
    model.set_logger(Logger(folder=None, output_formats=[recorder]))
    model.learn(total_timesteps=3000, log_interval=10)
    keys = set().union(*recorder.dumps)
    for key in [
        "rollout/ep_rew_mean",
        "rollout/ep_len_mean",
        "rollout/exploration_rate",
        "time/fps",
        "time/total_timesteps",
        "train/learning_rate",
        "train/n_updates",
        "train/td_error",
        "train/q_mean",
        "train/hold_steps_mean",
        "train/lower_bound_fraction",
    ]:
        assert key in keys, key
    assert 0.0 <= recorder.dumps[-1]["train/lower_bound_fraction"] <= 1.0
    assert recorder.dumps[-1]["train/hold_steps_mean"] >= 1.0
    plain = QLearning(lake(), seed=0)
    plain.set_logger(Logger(folder=None, output_formats=[recorder := Recorder()]))
    plain.learn(total_timesteps=500)
    assert not {"train/hold_steps_mean", "train/lower_bound_fraction"} & set().union(*recorder.dumps)


@pytest.mark.parametrize("algo_class", ALL)
def test_same_seed_same_table(algo_class: type) -> None:
    first = trained(algo_class, steps=2000, exploration_delta=1)
    second = trained(algo_class, steps=2000, exploration_delta=1)
    assert first.q_table.tobytes() == second.q_table.tobytes()
    assert first.policy.visits.tobytes() == second.policy.visits.tobytes()


def test_same_seed_same_trajectory() -> None:
    runs = []
    for _ in range(2):
        env = Ramp()
        PWCQ(env, policy_kwargs=dict(bins=[4]), seed=7, exploration_final_eps=0.3).learn(total_timesteps=600)
        runs.append(env.actions)
    assert runs[0] == runs[1]


def test_predict_explores_unless_deterministic() -> None:
    model = QLearning(lake(), seed=0, exploration_initial_eps=1.0)
    explored = {int(model.predict(0, deterministic=False)[0]) for _ in range(200)}
    greedy = {int(model.predict(0, deterministic=True)[0]) for _ in range(50)}
    assert explored == {0, 1, 2, 3} and greedy == {0}  # deterministic: first of the tied maxima


def test_learning_breaks_ties_uniformly() -> None:
    from collections import Counter

    from scipy.stats import chisquare

    model = QLearning(lake(), seed=0)
    counts = Counter(model.policy.sample_greedy(0, model._rng) for _ in range(4000))
    assert sorted(counts) == [0, 1, 2, 3] and chisquare(list(counts.values())).pvalue > 0.001
    values = np.zeros((16, 4))
    values[0] = [1.0, 3.0, 3.0, 2.0]
    model.q_table = values
    assert {model.policy.sample_greedy(0, model._rng) for _ in range(100)} == {1, 2}


def test_greedy_cache_stays_exact_under_random_writes() -> None:
    model = QLB(lake(), seed=0)
    policy, rng = model.policy, np.random.default_rng(0)
    for _ in range(5000):
        cell, action = int(rng.integers(16)), int(rng.integers(4))
        policy.write(cell, action, float(rng.integers(-3, 3)))  # small integers: many ties
        row = policy.q_values[cell]
        assert policy.row_max[cell] == row.max() and policy.row_greedy[cell] == row.argmax()
        assert policy.row_ties[cell] == np.count_nonzero(row == row.max())


@pytest.mark.parametrize("exception", [RuntimeError, KeyboardInterrupt])
@pytest.mark.parametrize("algo_class", [QLearning, PWCQLB])
def test_interrupted_learn_leaves_a_saveable_consistent_model(algo_class: type, exception: type, tmp_path) -> None:
    model = algo_class(Faulty(fail_at=50, exception=exception), seed=0)
    with pytest.raises(exception):
        model.learn(total_timesteps=1000)
    assert model.num_timesteps == 49
    if algo_class is QLearning:
        assert model.policy.visits.sum() == 49  # every completed step is in the table, the failed one is not
    model.save(tmp_path / "after_crash")
    loaded = algo_class.load(tmp_path / "after_crash", env=Faulty(fail_at=10**9))
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    np.testing.assert_array_equal(loaded.policy.visits, model.policy.visits)
    loaded.learn(total_timesteps=100, reset_num_timesteps=False)
    assert loaded.num_timesteps == 149


def test_box_observation_with_nan_raises_at_run_time() -> None:
    class Broken(Ramp):
        def step(self, action):
            obs, *rest = super().step(action)
            return np.array([np.nan], dtype=np.float32) if self.x == 3 else obs, *rest

    model = QLearning(Broken(), policy_kwargs=dict(bins=[4]), seed=0)
    with pytest.raises(ValueError, match="NaN"):
        model.learn(total_timesteps=10)
    assert model._last_obs is None  # the env moved on: the next learn() resets it instead of continuing


class Hooked(Ramp):
    """A Box-observation env that offers its own grid through the hook."""

    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.MultiDiscrete([3, 4])
        self.pwcq_defaults = {"bins": [[0, 3, 6, 9, 12]], "circular_actions": [False, True], "max_reward": 12.0}

    def step(self, action):
        return super().step(0)


def test_env_hook_defaults_and_explicit_arguments_win() -> None:
    model = PWCQLB(Hooked())
    assert model.policy.grid.n_states == 4 and model.explorer.circular == [False, True]
    assert QHat(Hooked(), gamma=0.5).q_table.max() == 24.0
    explicit = PWCQLB(Hooked(), policy_kwargs=dict(bins=[2]), circular_actions=[True, True])
    assert explicit.policy.grid.n_states == 2 and explicit.explorer.circular == [True, True]
    PWCQLB(gym.wrappers.TimeLimit(Hooked(), 5)).learn(total_timesteps=50)  # found through wrappers too


class DictObservations(gym.Env):
    """Dict observations (a counter and its parity), to compare both VecEnvs' copies."""

    observation_space = spaces.Dict({"count": spaces.Box(0.0, 9.0, (2,)), "odd": spaces.Discrete(2)})
    action_space = spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self.count = 0
        return self._observation(), {}

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        self.count += 1 + int(action)
        return self._observation(), 1.0, self.count >= 5, False, {}

    def _observation(self) -> dict:
        return {"count": np.full(2, self.count, dtype=np.float32), "odd": self.count % 2}


def test_array_copy_vec_env_hands_out_what_dummy_vec_env_does() -> None:
    ours, sb3 = ArrayCopyDummyVecEnv([DictObservations]), DummyVecEnv([DictObservations])
    outputs = [[venv.reset()] + [venv.step(np.array([a]))[0] for a in (1, 0, 1, 1, 0)] for venv in (ours, sb3)]
    for mine, theirs in zip(*outputs, strict=True):
        assert type(mine) is type(theirs) and list(mine) == list(theirs)
        for key in theirs:
            assert mine[key].dtype == theirs[key].dtype
            np.testing.assert_array_equal(mine[key], theirs[key])


def test_a_single_prediction_is_an_array_that_plain_toy_text_envs_can_step() -> None:
    from sb3_pwcq import collect_demonstrations
    from sb3_pwcq.protocol import run_episode

    model = trained(QLearning)
    action, _ = model.predict(0, deterministic=True)
    assert isinstance(action, np.ndarray) and action.shape == ()  # as SB3's policies return it
    assert run_episode(model, lake(), seed=0)[1:] == (1.0, True)  # FrozenLake's step looks the action up in a dict
    demos = collect_demonstrations(lake(), model, n_episodes=2, seed=0)
    assert demos.actions.shape == (len(demos),)
