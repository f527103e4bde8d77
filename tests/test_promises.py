"""The README's promises that no other test reads, each checked on its value: the ε and α schedules at known points
of training, the defaults, the preset as the constructor and the CLI load it, the table's shared buffer,
``pretrain(n_epochs=...)``, a held action dropped by ``load``, and the logged statistics on tiny envs.

Each test names the mutant of ``benchmarks/test_strength/mutation.py`` (or the promise) it pins."""

from __future__ import annotations

import inspect
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.utils import LinearSchedule

from sb3_pwcq import PWCQ, PWCQLB, QLB, QHat, QLearning
from sb3_pwcq.tabular import TabularAlgorithm
from tests.toy_envs import Chain, Ramp

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROBOT = "OmniRobotGoToBall-v0"
ROOT = Path(__file__).resolve().parents[1]
PRESET_FILE = ROOT / "sb3_pwcq" / "presets" / "omni_robot.toml"
ALGOS = {"q": QLearning, "qhat": QHat, "qlb": QLB, "pwcq": PWCQ, "pwcqlb": PWCQLB}
EVERY_3 = dict(bins=[[0, 3, 6, 9, 12]])  # Ramp's cell changes every 3 steps
NO_EXPLORATION = dict(exploration_initial_eps=0.0, exploration_final_eps=0.0)


class Recorder(KVWriter):
    """A logger output that keeps every dumped key and value."""

    def __init__(self) -> None:
        self.dumps: list[dict] = []

    def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
        self.dumps.append(dict(key_values))


def recorded(model: TabularAlgorithm) -> Recorder:
    recorder = Recorder()
    model.set_logger(Logger(folder=None, output_formats=[recorder]))
    return recorder


def record_epsilons(model: TabularAlgorithm) -> list[float]:
    """The ε the learner hands to its explorer at each choice."""
    seen: list[float] = []
    choose = model.explorer.choose

    def recording(greedy: int, epsilon: float, rng: np.random.Generator) -> int:
        seen.append(epsilon)
        return choose(greedy, epsilon, rng)

    model.explorer.choose = recording
    return seen


def default_epsilon(done: float) -> float:
    """DQN's default schedule, by hand: 1.0 → 0.05 linearly over the first 10 % of training, then 0.05."""
    return 1.0 - 0.95 * done / 0.1 if done <= 0.1 else 0.05


# ----------------------------------------------------------------------------------------- the ε schedule
def test_default_epsilon_decays_from_one_to_005_over_ten_percent_of_training() -> None:
    """Pins the mutant 'ε never decays' (the schedule not applied after a step, or built flat)."""
    model = QLearning(Chain(), seed=0)  # default exploration arguments
    epsilons = record_epsilons(model)
    recorder = recorded(model)
    model.learn(total_timesteps=1000, log_interval=1)  # Chain: 2 steps an episode, a dump after each
    assert len(epsilons) == 1000  # a per-step learner chooses once a step
    # the choice of step k (1-based) uses the rate after k − 1 steps of 1000
    expected = [default_epsilon((k - 1) / 1000) for k in range(1, 1001)]
    np.testing.assert_allclose(epsilons, expected, atol=1e-12)
    assert epsilons[0] == 1.0 and epsilons[50] == pytest.approx(0.525) and epsilons[101:] == [0.05] * 899
    # the logger's rollout/exploration_rate after each episode (2k steps done)
    logged = [d["rollout/exploration_rate"] for d in recorder.dumps]
    assert len(logged) == 500
    np.testing.assert_allclose(logged, [default_epsilon(2 * e / 1000) for e in range(1, 501)], atol=1e-12)
    assert logged[:3] == pytest.approx([0.981, 0.962, 0.943]) and model.exploration_rate == 0.05


def test_a_given_epsilon_schedule_is_followed_by_a_piecewise_constant_learner() -> None:
    """A PWC learner draws its coin once per held action, with the rate of the step that starts it."""
    model = PWCQ(
        Ramp(),
        policy_kwargs=EVERY_3,
        seed=0,
        exploration_initial_eps=0.8,
        exploration_final_eps=0.2,
        exploration_fraction=0.5,
    )
    epsilons = record_epsilons(model)
    recorder = recorded(model)
    model.learn(total_timesteps=120, log_interval=1)  # 10 episodes of 12 steps, 4 held actions each
    schedule = LinearSchedule(0.8, 0.2, 0.5)
    # held actions begin at steps 1, 4, 7, 10, 13, ...: after 0, 3, 6, 9, 12, ... steps
    np.testing.assert_allclose(epsilons, [schedule(1 - 3 * j / 120) for j in range(40)], atol=1e-12)
    np.testing.assert_allclose(
        [d["rollout/exploration_rate"] for d in recorder.dumps], [schedule(1 - 12 * e / 120) for e in range(1, 11)]
    )


# ----------------------------------------------------------------------------------------- the α schedule
def test_learning_rate_as_an_sb3_schedule_by_hand() -> None:
    """``learning_rate`` may be a schedule of the remaining progress: the update of step k uses α(1 − (k−1)/T);
    ``train/learning_rate`` logs α after the dump's step."""
    model = QLearning(
        Chain(), seed=0, learning_rate=lambda progress: 0.5 * progress, gamma=0.9, visit_decay=0.0, **NO_EXPLORATION
    )
    model.q_table = np.array([[0.0, -50.0]] * 3)  # greedy action 0 without a tie
    recorder = recorded(model)
    model.learn(total_timesteps=4, log_interval=1)
    # step 1 (α = .5):    Q(0,0) = 0 + .5(−1 + .9·0 − 0) = −.5
    # step 2 (α = .375):  Q(1,0) = .375 · 10 = 3.75
    # step 3 (α = .25):   Q(0,0) = −.5 + .25(−1 + .9·3.75 + .5) = .21875
    # step 4 (α = .125):  Q(1,0) = 3.75 + .125(10 − 3.75) = 4.53125
    np.testing.assert_array_equal(model.q_table[:, 0], [0.21875, 4.53125, 0.0])
    assert [d["train/learning_rate"] for d in recorder.dumps] == [0.25, 0.0]  # after steps 2 and 4 of 4
    assert model.logger.name_to_value["train/learning_rate"] == 0.0  # kept after learn(), as SB3's algorithms do
    assert model.logger.name_to_value["train/n_updates"] == 4
    sb3 = QLearning(Chain(), learning_rate=LinearSchedule(0.5, 0.0, 1.0), gamma=0.9, visit_decay=0.0, **NO_EXPLORATION)
    sb3.q_table = np.array([[0.0, -50.0]] * 3)
    sb3.learn(total_timesteps=4)
    np.testing.assert_array_equal(sb3.q_table, model.q_table)  # SB3's own schedule object, the same α


def test_a_float_learning_rate_is_constant_and_logged() -> None:
    model = QLearning(Chain(), seed=0, learning_rate=0.25, gamma=0.9, visit_decay=0.0, **NO_EXPLORATION)
    model.q_table = np.array([[0.0, -50.0]] * 3)
    recorder = recorded(model)
    model.learn(total_timesteps=4, log_interval=1)
    # Q(0,0) = −.25, Q(1,0) = 2.5, Q(0,0) = −.25 + .25(−1 + 2.25 + .25) = .125, Q(1,0) = 2.5 + .25·7.5 = 4.375
    np.testing.assert_array_equal(model.q_table[:, 0], [0.125, 4.375, 0.0])
    assert [d["train/learning_rate"] for d in recorder.dumps] == [0.25, 0.25]
    # SB3's name_to_value is a defaultdict(float): a key never recorded reads 0.0, so check a non-zero α
    assert model.logger.name_to_value["train/learning_rate"] == 0.25  # kept after learn()


# ----------------------------------------------------------------------------------------- defaults
def test_the_documented_defaults() -> None:
    """README "Hyperparameters": γ .99, α .5, ω .8, ε 1.0 → .05 over 10 %, q_init 0, ordinary ε-greedy."""
    model = QLearning(Chain())
    assert (model.gamma, model.learning_rate, model.visit_decay) == (0.99, 0.5, 0.8)
    eps = (model.exploration_initial_eps, model.exploration_final_eps, model.exploration_fraction)
    assert eps == (1.0, 0.05, 0.1) and model.exploration_rate == 1.0
    assert model.exploration_schedule(1.0) == 1.0 and model.exploration_schedule(0.9) == pytest.approx(0.05)
    assert model.exploration_schedule(0.95) == pytest.approx(0.525) and model.exploration_schedule(0.5) == 0.05
    assert model.exploration_delta is None and model.explorer.delta is None
    assert model.q_table.min() == model.q_table.max() == 0.0
    assert model.first_update == "step" and model.demo_epochs == 1 and model.demo_replay_order == "chronological"
    assert model.policy.tie_break == "first" and model.policy.tie_tolerance == 0.0
    learn = inspect.signature(TabularAlgorithm.learn).parameters
    assert learn["log_interval"].default == 100 and learn["total_timesteps"].default == 100_000


def test_a_callback_that_stops_learn_still_ends_the_training_and_returns_the_model() -> None:
    """learn() without total_timesteps plans its default 100_000 steps as it runs (not only as its signature
    reads: mutmut's trampolines show the unmutated signature), and a stop from the callback leaves the loop
    through the usual ending: the last logs, on_training_end, the model returned."""
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAtOnce(BaseCallback):
        ended = False

        def _on_step(self) -> bool:
            return False

        def _on_training_end(self) -> None:
            self.ended = True

    model, stop = QLearning(Chain(), seed=0), StopAtOnce()
    assert model.learn(callback=stop) is model
    assert model._total_timesteps == 100_000 and model.num_timesteps == 1 and stop.ended
    assert model.logger.name_to_value["train/n_updates"] == model._n_updates


def test_visit_decay_default_divides_alpha_by_visits_to_the_08() -> None:
    # α = .5 / (1 + n)^.8: the third update of Q(1,0) (n = 2) uses .5 / 3^.8
    model = QLearning(Chain(), gamma=0.9, **NO_EXPLORATION)
    model.q_table = np.array([[0.0, -50.0]] * 3)
    model.learn(total_timesteps=6)
    q = 0.0
    for n in range(3):
        q += 0.5 / (1 + n) ** 0.8 * (10.0 - q)
    assert model.q_table[1, 0] == pytest.approx(q, rel=1e-12)


def test_log_interval_default_dumps_every_100_episodes_and_at_the_end() -> None:
    model = QLearning(Chain(), seed=0)
    recorder = recorded(model)
    model.learn(total_timesteps=500)  # 250 episodes of 2 steps, log_interval left at its default
    assert [d["time/episodes"] for d in recorder.dumps] == [100, 200, 250]
    assert [d["time/total_timesteps"] for d in recorder.dumps] == [200, 400, 500]
    assert model.ep_info_buffer.maxlen == 100 and len(model.ep_info_buffer) == 100  # SB3's stats_window_size


def test_sb3_s_log_every_n_timesteps_callback_dumps_through_dump_logs() -> None:
    from stable_baselines3.common.callbacks import LogEveryNTimesteps

    model = QLearning(Chain(), seed=0)
    recorder = recorded(model)
    model.learn(total_timesteps=12, callback=LogEveryNTimesteps(n_steps=5), log_interval=0)  # no episode dumps
    assert [d["time/total_timesteps"] for d in recorder.dumps] == [5, 10, 12]  # the callback's two, then the end


# ----------------------------------------------------------------------------------------- the preset
def toml_hyperparameters(algo: str) -> dict:
    """The preset file's values for ``algo``, read here with tomllib (not through the package)."""
    data = tomllib.loads(PRESET_FILE.read_text())
    assert ROBOT in data["env_ids"]
    common = {k: v for k, v in data["hyperparameters"].items() if not isinstance(v, dict) or k == "policy_kwargs"}
    return {**common, **data["hyperparameters"].get(algo, {})}


def assert_has_preset_values(model: TabularAlgorithm, expected: dict) -> None:
    assert expected, "the preset file lists no hyperparameters"
    for key, value in expected.items():
        if key == "policy_kwargs":
            for name, kwarg in value.items():
                assert model.policy_kwargs[name] == kwarg, name
                assert getattr(model.policy, name) == kwarg, name
        else:
            assert getattr(model, key) == value, key
    # and they act: the table's start, the schedules, the explorer's windows
    assert model.q_table.min() == model.q_table.max() == expected["q_init"]
    assert model.lr_schedule(1.0) == model.lr_schedule(0.0) == expected["learning_rate"]
    names = ("exploration_initial_eps", "exploration_final_eps", "exploration_fraction")
    start, end, fraction = (expected[name] for name in names)
    assert model.exploration_rate == start and model.exploration_schedule(0.0) == end
    assert model.exploration_schedule(1.0 - fraction / 2) == pytest.approx((start + end) / 2)
    assert model.explorer.delta == expected["exploration_delta"]


@pytest.mark.parametrize("algo", list(ALGOS))
def test_the_python_constructor_loads_the_preset_file(algo: str) -> None:
    expected = toml_hyperparameters(algo)
    env = gym.make(ROBOT)
    assert_has_preset_values(ALGOS[algo](env), expected)
    if algo == "qhat":
        assert expected["q_init"] == 1000.0  # its own section wins over the common -100
    explicit = ALGOS[algo](env, learning_rate=0.2, q_init=-5.0, policy_kwargs=dict(tie_tolerance=0.5))
    assert explicit.learning_rate == 0.2 and explicit.q_table.max() == -5.0  # an explicit argument wins
    assert explicit.policy.tie_tolerance == 0.5 and explicit.policy.tie_break == "most_visited"  # ... and they merge
    assert explicit.exploration_delta == expected["exploration_delta"]
    paper = ALGOS[algo](env, policy_kwargs=dict(tie_break="first"))  # the caller's policy keyword beats the preset's
    assert paper.policy.tie_break == "first" and paper.policy_kwargs["tie_break"] == "first"
    assert paper.policy.grid.n_states == 120  # the env's grid is still merged in
    env.close()


def test_an_env_without_a_preset_gets_the_defaults() -> None:
    model = PWCQLB(gym.make("FrozenLake-v1"))
    assert (model.learning_rate, model.exploration_initial_eps, model.exploration_delta) == (0.5, 1.0, None)
    assert model.policy.tie_break == "first" and model.q_table.max() == 0.0


class Stop(Exception):
    """Raised instead of training: the CLI built its model."""


def test_the_cli_loads_the_preset_file(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from dataclasses import replace

    from sb3_pwcq.cli import main
    from sb3_pwcq.learners import LEARNERS

    built: list[TabularAlgorithm] = []

    class Captured(LEARNERS["pwcqlb"].algorithm_class()):
        def learn(self, *args, **kwargs):  # the run's model, before any step
            built.append(self)
            raise Stop("learn() reached")

    monkeypatch.setitem(LEARNERS, "pwcqlb", replace(LEARNERS["pwcqlb"], class_path=Captured))
    argv = [
        "train",
        "--algo",
        "pwcqlb",
        "--env",
        ROBOT,
        "--demo-episodes",
        "0",
        "--episodes",
        "1",
        "--exploit-every",
        "1",
        "--no-progress",
        "--out",
        str(tmp_path / "out"),
    ]
    with pytest.raises(Stop, match="learn"):
        main(argv)
    (model,) = built
    assert_has_preset_values(model, toml_hyperparameters("pwcqlb"))
    built.clear()
    with pytest.raises(Stop, match="learn"):
        main([*argv, "--set", "exploration_final_eps=0.1", "--out", str(tmp_path / "other")])
    expected = {**toml_hyperparameters("pwcqlb"), "exploration_final_eps": 0.1}  # --set overrides one key
    assert_has_preset_values(built[0], expected)


# ----------------------------------------------------------------------------------------- the shared buffer
def test_the_table_is_a_torch_buffer_shared_with_the_numpy_view() -> None:
    model = QLearning(Chain(), seed=0)
    buffer, view = model.policy.q_table, model.q_table
    assert np.shares_memory(view, buffer.numpy())
    assert np.shares_memory(model.policy.visits, model.policy.visit_counts.numpy())
    buffer[1, 0] = 7.0  # a write through torch ...
    assert view[1, 0] == 7.0 and model.policy.q_values[1, 0] == 7.0  # ... is seen by numpy
    model.policy.write(2, 1, -3.0)  # a write through numpy ...
    assert buffer[2, 1].item() == -3.0  # ... is seen by torch
    model.policy.refresh_cache()
    model.learn(total_timesteps=20)
    np.testing.assert_array_equal(buffer.numpy(), model.q_table)  # the learner writes into the buffer
    np.testing.assert_array_equal(model.policy.visit_counts.numpy(), model.policy.visits)
    assert model.policy.visit_counts.sum().item() == 20
    np.testing.assert_array_equal(model.get_parameters()["policy"]["q_table"].numpy(), model.q_table)
    pointer = buffer.data_ptr()
    model.q_table = np.full((3, 2), 4.0)  # replacing the table keeps the same memory
    assert model.policy.q_table.data_ptr() == pointer and (buffer.numpy() == 4.0).all()
    assert model.policy.q_table.device.type == "cpu"


def test_after_load_the_view_shares_the_loaded_buffer(tmp_path: Path) -> None:
    model = QLearning(Chain(), seed=0).learn(total_timesteps=20)
    model.save(tmp_path / "m")
    loaded = QLearning.load(tmp_path / "m", env=Chain())
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    assert np.shares_memory(loaded.q_table, loaded.policy.q_table.numpy())
    loaded.policy.q_table[0, 0] = 123.0
    assert loaded.q_table[0, 0] == 123.0


# ----------------------------------------------------------------------------------------- pretrain(n_epochs)
def test_pretrain_n_epochs_by_hand_on_a_pwc_learner() -> None:
    """``pretrain(demos, n_epochs=2)`` makes two passes whatever the model's ``demo_epochs``."""
    from tests.test_two_phase import HAND, START, hand_recording

    model = PWCQ(Chain(), seed=0, demo_epochs=3, **HAND)
    model.q_table = START
    recorder = recorded(model)
    model.pretrain(hand_recording(), n_epochs=2)
    # pass 1 as test_pwc_replay_switch_inside_a_cell_by_hand: [[3.5, 1.5], [0, 5]]. Pass 2:
    # (s0, a0) switched to a1: U = −1 + .5·Q(s0, a1) = −.25 → Q(0,0) = 3.5 + .5(−.25 − 3.5) = 1.625
    # (s0, a1) → s1: U = −1 + .5·max Q(s1,·) = 1.5 → Q(0,1) = 1.5 ; (s1, a1) terminal: Q(1,1) = 5 + .5·5 = 7.5
    np.testing.assert_array_equal(model.q_table, [[1.625, 1.5], [0.0, 7.5], [0.0, 0.0]])
    dump = recorder.dumps[-1]
    assert (dump["pretrain/transitions"], dump["pretrain/episodes"], dump["pretrain/n_updates"]) == (6, 2, 6)
    assert model.policy.visits.sum() == 6 and model.num_timesteps == 0
    with pytest.raises(ValueError, match=r"n_epochs=0 must be an int ≥ 1"):
        model.pretrain(hand_recording(), n_epochs=0)


def test_pretrain_statistics_are_the_recording_s_alone_after_an_interrupted_learn() -> None:
    from tests.test_two_phase import HAND, START, hand_recording
    from tests.toy_envs import Faulty

    model = PWCQ(Faulty(fail_at=50), seed=0, **HAND)  # Faulty has Chain's spaces
    with pytest.raises(RuntimeError, match="sensor cable unplugged"):
        model.learn(total_timesteps=1000)  # the on-line updates before the crash were never dumped
    model.q_table = START
    recorder = recorded(model)
    model.pretrain(hand_recording())
    # |U − Q| of the three segments (test_pwc_replay_switch_inside_a_cell_by_hand): |1 − 6|, |−1 − 4|, |10 − 0|
    dump = recorder.dumps[-1]
    assert dump["pretrain/td_error"] == pytest.approx(20 / 3) and dump["pretrain/hold_steps_mean"] == 1.0


# ----------------------------------------------------------------------------------------- load drops a held action
def record_segments(model: TabularAlgorithm) -> list[tuple[int, int, int]]:
    """(start cell, next cell, steps held) of every on-line segment the model closes."""
    seen: list[tuple[int, int, int]] = []
    close = model._close_segment

    def recording(next_cell: int, terminated: bool, env_index: int = 0, **kwargs) -> None:
        seen.append((model.collector.start[env_index], next_cell, model.collector.steps[env_index]))
        close(next_cell, terminated, env_index, **kwargs)

    model._close_segment = recording
    return seen


def test_loading_a_model_drops_a_held_action_and_resets_the_env(tmp_path: Path) -> None:
    kwargs = dict(policy_kwargs=EVERY_3, seed=5, exploration_initial_eps=0.5, exploration_final_eps=0.5)
    model = PWCQ(Ramp(), **kwargs)
    model.learn(total_timesteps=50)  # 4 episodes of 12 steps, then 2 steps into a held action
    assert model.collector.held[0] >= 0 and model.collector.steps[0] == 2
    model.save(tmp_path / "held")
    env = Ramp()
    loaded = PWCQ.load(tmp_path / "held", env=env)
    assert loaded.collector.held == [-1] and loaded.collector.steps == [0]
    segments = record_segments(loaded)
    visits = int(loaded.policy.visits.sum())
    loaded.learn(total_timesteps=12, reset_num_timesteps=False)
    # from the reset env: four fresh segments of 3 steps, none carrying the 2 steps held at save time
    assert segments == [(0, 1, 3), (1, 2, 3), (2, 3, 3), (3, 0, 3)]
    assert len(env.actions) == 12 and loaded.policy.visits.sum() == visits + 4
    # without the save/load, the held action goes on: one more step closes it in the env's own episode
    continued = record_segments(model)
    model.learn(total_timesteps=1, reset_num_timesteps=False)
    assert continued == [(0, 1, 3)]


def test_learn_with_reset_num_timesteps_drops_the_held_actions_with_the_env() -> None:
    model = PWCQ(Ramp(), policy_kwargs=EVERY_3, seed=5, exploration_initial_eps=0.5, exploration_final_eps=0.5)
    model.learn(total_timesteps=50)
    assert model.collector.steps[0] == 2  # 2 steps into a held action
    segments = record_segments(model)
    model.learn(total_timesteps=12)  # reset_num_timesteps=True: a new env episode, so new held actions
    assert segments == [(0, 1, 3), (1, 2, 3), (2, 3, 3), (3, 0, 3)]
