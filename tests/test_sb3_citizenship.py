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
from tests.toy_envs import Chain, Faulty, Ramp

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


@pytest.mark.slow  # a 50,000-step learning run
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

    for model in (
        PWCQ("TabularPolicy", lake()),  # SB3's positional order
        PWCQ(lake(), TabularPolicy),  # ours
        PWCQ("TabularPolicy", env=lake()),  # SB3's, with env as a keyword
        PWCQ(TabularPolicy, "FrozenLake-v1"),  # a policy class, then an env id
        PWCQ("FrozenLake-v1", TabularPolicy),  # an env id, then a policy class
        PWCQ(policy=TabularPolicy, env="FrozenLake-v1"),
    ):
        assert isinstance(model.policy, TabularPolicy) and model.q_table.shape == (16, 4)
        assert model.observation_space == spaces.Discrete(16) and model.env_id in (None, "FrozenLake-v1")


def test_set_random_seed_reseeds_the_exploration_and_none_leaves_it() -> None:
    runs = []
    for construction_seed in (1, 2):
        model = QLearning(lake(), seed=construction_seed)
        model.set_random_seed(7)  # as SB3's: reseeds every generator, ours (exploration, tie draws) too
        model.learn(total_timesteps=500)
        runs.append(model)
    assert runs[0].q_table.tobytes() == runs[1].q_table.tobytes()
    np.testing.assert_array_equal(runs[0].policy.visits, runs[1].policy.visits)
    state = runs[0]._rng.bit_generator.state
    runs[0].set_random_seed(None)  # None: nothing reseeded
    assert runs[0]._rng.bit_generator.state == state
    reseeded = QLearning(lake(), seed=7)
    first = reseeded._rng.random()
    reseeded.set_random_seed(7)
    assert reseeded._rng.random() == first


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
    observations = venv.reset()
    actions, _ = model.predict(observations, deterministic=True)
    assert actions.shape == (2,)
    assert actions.tolist() == [int(model.predict(o, deterministic=True)[0]) for o in observations]
    assert actions.tolist() == [int(model.q_table[o].argmax()) for o in observations.tolist()]
    assert model.num_timesteps == 2000  # 1000 steps of each sub-env
    episodes = sum(len(env.get_episode_lengths()) for env in venv.envs)
    assert model._episode_num == episodes and sum(sum(env.get_episode_lengths()) for env in venv.envs) <= 2000


def test_multidiscrete_actions_come_back_in_env_format() -> None:
    class TwoActuators(Ramp):
        action_space = spaces.MultiDiscrete([2, 3])

        def step(self, action):
            assert self.action_space.contains(np.asarray(action)), action
            return super().step(0)

    model = PWCQ(TwoActuators(), policy_kwargs=dict(bins=[4]), exploration_delta=1, seed=0).learn(total_timesteps=200)
    values = np.zeros((4, 6))
    values[0, 5] = values[3, 1] = 1.0  # cell 0 (x = 1): index 5 = (1, 2); cell 3 (x = 11): index 1 = (0, 1)
    model.q_table = values
    single, _ = model.predict(np.array([1.0], dtype=np.float32), deterministic=True)
    assert single.shape == (2,) and single.tolist() == [1, 2]
    batch, _ = model.predict(np.array([[1.0], [11.0]], dtype=np.float32), deterministic=True)
    assert batch.shape == (2, 2) and batch.tolist() == [[1, 2], [0, 1]]
    explored, _ = model.predict(np.array([[1.0], [11.0]], dtype=np.float32), deterministic=False)
    assert explored.shape == (2, 2) and all(model.action_space.contains(a) for a in explored)


def test_callbacks_and_evaluate_policy(tmp_path) -> None:
    model = QLearning(lake(), seed=0)
    eval_callback = EvalCallback(
        make_vec_env(lake, n_envs=1), eval_freq=500, n_eval_episodes=2, log_path=str(tmp_path), verbose=0
    )
    checkpoints = CheckpointCallback(save_freq=1000, save_path=str(tmp_path), name_prefix="ql")
    model.learn(total_timesteps=3000, callback=[eval_callback, checkpoints], progress_bar=True)
    assert eval_callback.evaluations_timesteps == [500, 1000, 1500, 2000, 2500, 3000]
    assert sorted(p.name for p in tmp_path.glob("ql_*_steps.zip")) == [f"ql_{n}_steps.zip" for n in (1000, 2000, 3000)]
    # FrozenLake 4x4 without slip: the trained greedy policy reaches the goal (return 1) every time; an untrained
    # table's greedy action is 0 (left) everywhere, which never leaves the start (return 0), as does a random walk
    # of the same length most of the time
    mean_reward, std_reward = evaluate_policy(model, lake(), n_eval_episodes=3)
    assert (mean_reward, std_reward) == (1.0, 0.0)
    assert eval_callback.last_mean_reward == 1.0 and eval_callback.best_mean_reward == 1.0
    np.testing.assert_array_equal(QLearning.load(tmp_path / "ql_3000_steps").q_table, model.q_table)
    assert evaluate_policy(QLearning(lake(), seed=0), lake(), n_eval_episodes=3) == (0.0, 0.0)
    random_returns = [
        evaluate_policy(QLearning(lake(), seed=s), lake(), n_eval_episodes=20, deterministic=False)[0] for s in range(2)
    ]
    assert max(random_returns) < 0.5  # ε = 1 before learning: a random walk rarely finds the goal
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
    visits = int(model.policy.visits.sum())
    model.set_env(lake())
    assert model._last_obs is None and model.collector.held == [-1]  # the new env starts afresh
    model.learn(total_timesteps=200, reset_num_timesteps=False)
    assert isinstance(model.get_env(), ArrayCopyDummyVecEnv)
    assert model.num_timesteps == 3200 and model.policy.visits.sum() > visits  # it learns on the new env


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


def recorded(model) -> Recorder:
    recorder = Recorder()
    model.set_logger(Logger(folder=None, output_formats=[recorder]))
    return recorder


NO_EXPLORATION = dict(exploration_initial_eps=0.0, exploration_final_eps=0.0)
EVERY_3 = dict(bins=[[0, 3, 6, 9, 12]])  # Ramp's cell changes every 3 steps


def test_logger_keys_and_silent_logger_before_learning() -> None:
    model = PWCQLB(lake(), seed=0)
    model.logger.record("anything", 1)  # a logger exists before learn()
    recorder = recorded(model)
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
    assert recorder.dumps[-1]["time/total_timesteps"] == 3000 and recorder.dumps[-1]["train/learning_rate"] == 0.5
    assert recorder.dumps[-1]["train/n_updates"] == int(model.policy.visits.sum())
    plain = QLearning(lake(), seed=0)
    recorder = recorded(plain)
    plain.learn(total_timesteps=500)
    assert not {"train/hold_steps_mean", "train/lower_bound_fraction"} & set().union(*recorder.dumps)


def test_logged_td_error_lower_bound_fraction_and_hold_steps_by_hand() -> None:
    """``train/td_error`` = mean |U − Q|, ``train/lower_bound_fraction`` = share of updates with U < Q,
    ``train/hold_steps_mean`` = env steps per held action, on one Ramp episode (γ = α = .5, table at 10)."""
    model = PWCQLB(
        Ramp(), policy_kwargs=EVERY_3, seed=0, learning_rate=0.5, gamma=0.5, visit_decay=0.0, **NO_EXPLORATION
    )
    model.q_table = np.array([[10.0, -50.0]] * 4)
    recorder = recorded(model)
    model.learn(total_timesteps=12, log_interval=1)
    # returns of the 3-step segments: G = 2.75, 8, 13.25, 18.5 (test_collectors.py::test_smdp_update_by_hand);
    # max Q(s',·) = 10 when each is applied:
    # (s0): U = 2.75 + .125·10 = 4     < 10 → Q = 4      |U − Q| = 6
    # (s1): U = 8 + .125·10 = 9.25     < 10 → Q = 9.25   |U − Q| = .75
    # (s2): U = 13.25 + .125·10 = 14.5 ≥ 10 → Q = 12.25  |U − Q| = 4.5
    # (s3): terminal, U = 18.5         ≥ 10 → Q = 14.25  |U − Q| = 8.5
    np.testing.assert_array_equal(model.q_table[:, 0], [4.0, 9.25, 12.25, 14.25])
    (dump,) = recorder.dumps
    assert dump["train/td_error"] == (6 + 0.75 + 4.5 + 8.5) / 4
    assert dump["train/lower_bound_fraction"] == 0.5
    assert dump["train/hold_steps_mean"] == 3.0
    assert dump["train/n_updates"] == 4 and dump["train/q_mean"] == pytest.approx((39.75 - 200) / 8)
    assert (dump["rollout/ep_rew_mean"], dump["rollout/ep_len_mean"]) == (78.0, 12.0)  # 1 + 2 + ... + 12
    # a truncated episode: the held action of cell 1 is cut after 2 steps, so 5 steps over 2 segments
    cut = PWCQLB(gym.wrappers.TimeLimit(Ramp(), max_episode_steps=5), policy_kwargs=EVERY_3, seed=0, **NO_EXPLORATION)
    cut_recorder = recorded(cut)
    cut.learn(total_timesteps=5, log_interval=1)
    assert cut_recorder.dumps[0]["train/hold_steps_mean"] == 2.5


def test_per_step_statistics_by_hand_and_no_pwc_or_lower_bound_keys() -> None:
    model = QLearning(Chain(), seed=0, learning_rate=0.5, gamma=0.9, visit_decay=0.0, **NO_EXPLORATION)
    model.q_table = np.array([[0.0, -50.0]] * 3)
    recorder = recorded(model)
    model.learn(total_timesteps=2, log_interval=1)
    # |U − Q|: step 1: |−1 − 0| = 1 ; step 2: |10 − 0| = 10
    (dump,) = recorder.dumps
    assert dump["train/td_error"] == 5.5 and dump["train/n_updates"] == 2
    assert not {"train/hold_steps_mean", "train/lower_bound_fraction"} & set(dump)
    qlb = QLB(Chain(), seed=0, learning_rate=0.5, gamma=0.9, visit_decay=0.0, **NO_EXPLORATION)
    qlb.q_table = np.array([[0.0, -50.0]] * 3)
    qlb_recorder = recorded(qlb)
    qlb.learn(total_timesteps=2, log_interval=1)
    assert qlb_recorder.dumps[0]["train/lower_bound_fraction"] == 0.5  # U = −1 < 0 once, U = 10 ≥ 0 once
    assert "train/hold_steps_mean" not in qlb_recorder.dumps[0]
    hat = QHat(Chain(), seed=0, q_init=20.0, gamma=0.9, **NO_EXPLORATION)
    hat.q_table = np.array([[20.0, 15.0]] * 3)
    hat_recorder = recorded(hat)
    hat.learn(total_timesteps=2, log_interval=1)
    # Heger: |U − Q| = |−1 + .9·20 − 20| = 3, |10 − 20| = 10; no step size, so no train/learning_rate
    assert hat_recorder.dumps[0]["train/td_error"] == 6.5 and "train/learning_rate" not in hat_recorder.dumps[0]
    assert "train/lower_bound_fraction" not in hat_recorder.dumps[0]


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
    assert {int(model.predict(0)[0]) for _ in range(200)} == {0, 1, 2, 3}  # by default, as SB3's: not deterministic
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
    with pytest.raises(exception, match="sensor cable unplugged"):  # Faulty's own exception, not another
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
    held = PWCQ(Broken(), policy_kwargs=dict(bins=[4]), seed=0)
    with pytest.raises(ValueError, match="NaN"):
        held.learn(total_timesteps=10)
    assert held._last_obs is None and held.collector.held == [-1]  # ... and the held action is dropped
    held.learn(total_timesteps=2)  # x = 0 → 2: a new episode, no NaN yet
    assert held.num_timesteps == 2 and held.collector.steps == [2]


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
