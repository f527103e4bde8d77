"""The kept control period (issue 27): the ``ControlPeriod`` wrapper on a fake clock, its logger callback, and the
learners' ``discount_by="elapsed_time"``, checked against the step count and against targets worked by hand.

No test reads the wall clock: every clock and sleep is a :class:`FakeClock`, which moves only when slept on or
when an env "works", so every time asserted is exact up to float rounding.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_pwcq import PWCQ, QLearning, cli
from sb3_pwcq.callbacks import ControlPeriodLogger
from sb3_pwcq.tabular import TabularAlgorithm
from sb3_pwcq.wrappers import ControlPeriod, PeriodStats
from tests.toy_envs import Ramp

PERIOD = 0.04
EVERY_3 = dict(bins=[[0, 3, 6, 9, 12]])  # Ramp's cell changes every 3 steps
EXACT = dict(learning_rate=1.0, visit_decay=0.0, first_update="replace")  # Q(s, a) becomes its first target
GREEDY = dict(exploration_initial_eps=0.0, exploration_final_eps=0.0)


class FakeClock:
    """A clock in seconds that moves only when slept on (``sleep``) or advanced (an env's work, a reset).

    :param tick: how far each reading moves it (0: readings are free; > 0 lets a spinning wait end)
    :param oversleep: extra seconds added to the sleeps, in order (a late wake-up of the OS)
    """

    def __init__(self, tick: float = 0.0, oversleep: tuple[float, ...] = ()) -> None:
        self.now = 0.0
        self.tick = tick
        self.oversleep = list(oversleep)
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        now = self.now
        self.now += self.tick
        return now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds + (self.oversleep.pop(0) if self.oversleep else 0.0)


class Worker(gym.Env):
    """An env whose steps take ``work`` seconds of the fake clock each (a list: one per step, then 0) and whose
    reset takes ``reset_work``; it records when each of its steps started."""

    observation_space = spaces.Discrete(1)
    action_space = spaces.Discrete(2)

    def __init__(self, clock: FakeClock, work: list[float] | None = None, reset_work: float = 0.0) -> None:
        self.clock, self.work, self.reset_work = clock, list(work or []), reset_work
        self.starts: list[float] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        super().reset(seed=seed)
        self.clock.now += self.reset_work
        return 0, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        self.starts.append(self.clock.now)
        self.clock.now += self.work.pop(0) if self.work else 0.0
        return 0, 0.0, False, False, {}


def paced(env: gym.Env, clock: FakeClock, period_s: float = PERIOD, spin_s: float = 0.0) -> ControlPeriod:
    return ControlPeriod(env, period_s, spin_s=spin_s, clock=clock, sleep=clock.sleep)


def worker(work: list[float] | None = None, reset_work: float = 0.0) -> tuple[ControlPeriod, Worker, FakeClock]:
    clock = FakeClock()
    inner = Worker(clock, work, reset_work)
    return paced(inner, clock), inner, clock


def durations_of(env: gym.Env, n: int) -> list[float]:
    return [env.step(0)[4]["step_duration_s"] for _ in range(n)]


# ----------------------------------------------------------------------------------------------- the schedule
def test_each_step_starts_one_period_after_the_previous_and_reports_it() -> None:
    env, inner, clock = worker(work=[0.01] * 5)
    env.reset(seed=0)
    assert durations_of(env, 5) == pytest.approx([PERIOD] * 5, abs=1e-12)
    assert inner.starts == pytest.approx([PERIOD * k for k in range(1, 6)], abs=1e-12)
    # the first wait is a whole period from the reset; then a period minus the step's own 10 ms of work
    assert clock.sleeps == pytest.approx([PERIOD] + [PERIOD - 0.01] * 4, abs=1e-12)
    assert env.overruns == 0
    assert env.durations.count == 5 and env.durations.mean == pytest.approx(PERIOD, abs=1e-12)
    assert env.durations.std == pytest.approx(0.0, abs=1e-12)


def test_a_late_wake_up_does_not_shift_the_later_steps() -> None:
    """Deadlines advance by the period from the previous deadline, not from when a wait ended: no drift."""
    clock = FakeClock(oversleep=(0.002,))  # the first sleep wakes 2 ms late
    inner = Worker(clock)
    env = paced(inner, clock)
    env.reset()
    assert durations_of(env, 3) == pytest.approx([0.042, 0.038, 0.04], abs=1e-12)
    assert inner.starts == pytest.approx([0.042, 0.08, 0.12], abs=1e-12)
    assert env.overruns == 0
    assert env.durations.max_deviation == pytest.approx(0.002, abs=1e-12)


def test_a_step_slower_than_the_period_is_one_overrun_and_the_schedule_restarts_from_it() -> None:
    env, inner, _ = worker(work=[0.01, 0.06, 0.01, 0.01])
    env.reset()
    env.step(0)
    assert env.overruns == 0
    info = env.step(0)[4]  # starts at 80 ms, returns at 140 ms: past the next deadline, 120 ms
    assert info["step_duration_s"] == pytest.approx(PERIOD, abs=1e-12)
    assert env.overruns == 1, "counted when the slow step returns"
    # the next step is late: it runs at once (140 ms), is not counted again, and the schedule restarts there
    assert durations_of(env, 2) == pytest.approx([0.06, PERIOD], abs=1e-12)
    assert inner.starts == pytest.approx([0.04, 0.08, 0.14, 0.18], abs=1e-12)
    assert env.overruns == 1


def test_work_between_the_steps_that_misses_a_deadline_is_an_overrun_too() -> None:
    """The learner's own time between two steps counts: step() called after its deadline is one overrun."""
    env, inner, clock = worker()
    env.reset()
    env.step(0)  # at 40 ms
    clock.now += 0.05  # the learner thinks for 50 ms: the 80 ms deadline passes
    assert durations_of(env, 2) == pytest.approx([0.05, PERIOD], abs=1e-12)
    assert inner.starts == pytest.approx([0.04, 0.09, 0.13], abs=1e-12)
    assert env.overruns == 1


def test_every_overrun_is_counted_once_even_when_the_episode_ends_on_it() -> None:
    work = [0.06 if k % 10 == 9 else 0.001 for k in range(100)]  # every 10th step takes 60 ms
    env, _, _ = worker(work=work)
    env.reset()
    for k in range(100):
        env.step(0)
        if k % 20 == 9:  # half the slow steps end an episode: the reset must not lose their overrun
            env.reset()
    assert env.overruns == 10


def test_reset_restarts_the_schedule_and_its_own_time_is_not_a_period() -> None:
    env, inner, _ = worker(reset_work=1.5)  # the robot takes 1.5 s to drive back to its start
    env.reset()  # 0 to 1.5 s
    durations_of(env, 2)  # at 1.54 and 1.58 s
    env.reset()  # 1.58 to 3.08 s
    assert durations_of(env, 2) == pytest.approx([PERIOD, PERIOD], abs=1e-12)
    assert inner.starts == pytest.approx([1.54, 1.58, 3.12, 3.16], abs=1e-12)
    assert env.overruns == 0
    assert env.durations.count == 4


def test_the_wait_sleeps_then_spins_the_last_stretch() -> None:
    clock = FakeClock(tick=1e-5)  # every reading of the clock costs 10 µs
    inner = Worker(clock)
    env = paced(inner, clock, spin_s=0.002)
    env.reset()
    env.step(0)
    assert len(clock.sleeps) == 1 and clock.sleeps[0] == pytest.approx(PERIOD - 0.002, abs=1e-4)
    assert PERIOD <= inner.starts[0] <= PERIOD + 5e-5  # spun up to the deadline, not slept past it


def test_step_before_reset_is_refused() -> None:
    env, _, _ = worker()
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.step(0)


@pytest.mark.parametrize("period", [0, 0.0, -0.04, math.nan, math.inf, "0.04", None, True])
def test_an_invalid_period_is_refused(period: Any) -> None:
    with pytest.raises(ValueError, match=r"period_s=.* must be a positive, finite number of seconds"):
        ControlPeriod(Worker(FakeClock()), period)


@pytest.mark.parametrize("spin", [-0.001, math.nan])
def test_an_invalid_spin_is_refused(spin: float) -> None:
    with pytest.raises(ValueError, match="spin_s"):
        ControlPeriod(Worker(FakeClock()), PERIOD, spin_s=spin)


def test_the_spec_records_the_period() -> None:
    env = ControlPeriod(gym.make("CartPole-v1"), 0.02)
    (wrapper,) = env.spec.additional_wrappers[-1:]
    assert wrapper.name == "ControlPeriod" and wrapper.kwargs == {"period_s": 0.02, "spin_s": 0.001}


def test_period_stats_are_numpys_and_merge_as_one() -> None:
    values = np.random.default_rng(0).normal(0.04, 0.003, 1000)
    whole, parts = PeriodStats(0.04), [PeriodStats(0.04) for _ in range(3)]
    for i, value in enumerate(values.tolist()):
        whole.add(value)
        parts[i % 3 if i < 900 else 0].add(value)
    for stats in (whole, PeriodStats.merged([*parts, PeriodStats(0.04)])):
        assert stats.count == 1000
        assert stats.mean == pytest.approx(values.mean(), rel=1e-12)
        assert stats.std == pytest.approx(values.std(), rel=1e-9)
        assert (stats.min, stats.max) == (values.min(), values.max())
        assert stats.max_deviation == pytest.approx(np.abs(values - 0.04).max(), rel=1e-12)
    empty = PeriodStats(0.04)
    assert math.isnan(empty.mean) and math.isnan(empty.std) and math.isnan(empty.max_deviation)


# ------------------------------------------------------------------------------------------------ the logger
class Recorder(KVWriter):
    """A logger output that keeps what each dump wrote."""

    def __init__(self) -> None:
        self.dumps: list[dict] = []

    def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
        self.dumps.append(dict(key_values))


def recording(model: Any) -> Recorder:
    recorder = Recorder()
    model.set_logger(Logger(folder=None, output_formats=[recorder]))
    return recorder


def test_the_logger_records_the_period_jitter_and_overruns_at_episode_ends() -> None:
    clock = FakeClock()
    env = paced(SlowStep(Ramp(), clock, every=12, seconds=0.05), clock)  # the 12th step of each episode is slow
    model = PWCQ(env, policy_kwargs=EVERY_3, seed=0)
    recorder = recording(model)
    model.learn(total_timesteps=36, callback=ControlPeriodLogger(), log_interval=1)
    assert len(recorder.dumps) == 3  # one per 12-step episode
    last = recorder.dumps[-1]
    assert last["time/control_period_mean_s"] == pytest.approx(PERIOD, abs=1e-12)  # the slow step is the last
    assert last["time/control_period_jitter_s"] == pytest.approx(0.0, abs=1e-12)
    assert last["time/control_overruns"] == 3
    assert [d["time/control_overruns"] for d in recorder.dumps] == [1, 2, 3]


def test_the_logger_works_with_sb3s_own_algorithms_and_merges_the_sub_envs() -> None:
    clocks = [FakeClock(), FakeClock()]
    venv = DummyVecEnv([lambda c=c, p=p: paced(Ramp(), c, p) for c, p in zip(clocks, (0.04, 0.08), strict=True)])
    model = PPO("MlpPolicy", venv, n_steps=12, batch_size=24, n_epochs=1, seed=0, device="cpu")
    recorder = recording(model)
    model.learn(total_timesteps=24, callback=ControlPeriodLogger())
    logged = recorder.dumps[-1]
    assert logged["time/control_period_mean_s"] == pytest.approx(0.06, abs=1e-12)  # 12 steps of each
    assert logged["time/control_period_jitter_s"] == pytest.approx(0.02, abs=1e-12)
    assert logged["time/control_period_max_deviation_s"] == pytest.approx(0.0, abs=1e-12)
    assert logged["time/control_overruns"] == 0


def test_the_logger_refuses_an_env_without_the_wrapper() -> None:
    with pytest.raises(ValueError, match=r"ControlPeriodLogger: no env .* ControlPeriod"):
        PWCQ(Ramp(), policy_kwargs=EVERY_3).learn(12, callback=ControlPeriodLogger())


# ---------------------------------------------------------------------------------- discounting by elapsed time
class SlowStep(gym.Wrapper):
    """Every ``every``-th step takes ``seconds`` more of the fake clock (inside ControlPeriod: a slow step)."""

    def __init__(self, env: gym.Env, clock: FakeClock, every: int, seconds: float) -> None:
        super().__init__(env)
        self.clock, self.every, self.seconds, self.count = clock, every, seconds, 0

    def step(self, action: Any) -> Any:
        self.count += 1
        if self.count % self.every == 0:
            self.clock.now += self.seconds
        return self.env.step(action)


class ScriptedDurations(gym.Wrapper):
    """Outside ControlPeriod: replaces each step's ``step_duration_s`` with the next scripted one, so a test can
    give a learner durations no kept schedule produces (shorter than the period)."""

    def __init__(self, env: gym.Env, durations: list[float]) -> None:
        super().__init__(env)
        self.durations = list(durations)

    def step(self, action: Any) -> Any:
        observation, reward, terminated, truncated, info = self.env.step(action)
        info["step_duration_s"] = self.durations.pop(0)
        return observation, reward, terminated, truncated, info


class StepCounter(BaseCallback):
    """A callback that does nothing: with it, learn() takes its general loop (``_collect_step``)."""

    def _on_step(self) -> bool:
        return True


PATHS = {"fast loop": None, "callback loop": StepCounter}


def learned(algo: type[TabularAlgorithm], env: gym.Env, steps: int, path: type | None, **kwargs: Any) -> Any:
    model = algo(env, policy_kwargs=EVERY_3, seed=1, gamma=0.9, **kwargs)
    model.learn(total_timesteps=steps, callback=path() if path else None)
    return model


@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
@pytest.mark.parametrize("algo", [QLearning, PWCQ])
def test_durations_of_exactly_one_period_give_the_step_count_bit_for_bit(algo: type, path: type | None) -> None:
    """0.03125 s is a binary fraction: every time on the fake clock is exact, every duration one period."""
    tables = {}
    for discount_by in ("steps", "elapsed_time"):
        clock = FakeClock()
        model = learned(algo, paced(Ramp(), clock, 0.03125), 240, path, discount_by=discount_by)
        tables[discount_by] = (model.q_table.copy(), model.policy.visits.copy())
    np.testing.assert_array_equal(tables["steps"][0], tables["elapsed_time"][0])
    np.testing.assert_array_equal(tables["steps"][1], tables["elapsed_time"][1])
    assert tables["steps"][0].any()


@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
def test_durations_of_one_period_in_float_rounding_give_the_step_count_to_1e_12(path: type | None) -> None:
    """40 ms on the fake clock: the measured durations differ from the period by float rounding only."""
    tables = {}
    for discount_by in ("steps", "elapsed_time"):
        model = learned(PWCQ, paced(Ramp(), FakeClock(), PERIOD), 240, path, discount_by=discount_by)
        tables[discount_by] = model.q_table.copy()
    np.testing.assert_allclose(tables["elapsed_time"], tables["steps"], rtol=0, atol=1e-12)


def test_two_sub_envs_with_their_own_periods() -> None:
    """Each sub-env's durations are counted in its own ControlPeriod's period."""
    tables = {}
    for discount_by in ("steps", "elapsed_time"):
        venv = DummyVecEnv([lambda p=p: paced(Ramp(), FakeClock(), p) for p in (0.03125, 0.0625)])
        tables[discount_by] = learned(PWCQ, venv, 240, None, discount_by=discount_by).q_table.copy()
    np.testing.assert_array_equal(tables["steps"], tables["elapsed_time"])


@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
def test_the_smdp_target_of_uneven_durations_by_hand(path: type | None) -> None:
    """γ = 0.9, period 40 ms, the held action's three steps last 40, 60 and 20 ms: 1, 1.5 and 0.5 periods.
    Ramp's rewards are 1, 2, 3 and its cell changes after the third step; every value starts at 100. Step i's
    reward is discounted by the periods elapsed before it, the bootstrap by all 3 periods:
    U = 1 + 0.9^1 · 2 + 0.9^(1 + 1.5) · 3 + 0.9^(1 + 1.5 + 0.5) · 100."""
    by_hand = 1.0 + 0.9 * 2.0 + 0.9**2.5 * 3.0 + 0.9**3 * 100.0
    env = ScriptedDurations(paced(Ramp(), FakeClock()), [0.04, 0.06, 0.02])
    model = learned(PWCQ, env, 3, path, discount_by="elapsed_time", q_init=100.0, **EXACT, **GREEDY)
    ((cell, action),) = np.argwhere(model.policy.visits == 1)
    assert cell == 0
    assert model.q_table[0, action] == pytest.approx(by_hand, rel=0, abs=1e-12)
    assert by_hand == pytest.approx(1.0 + 1.8 + 0.81 * math.sqrt(0.9) * 3.0 + 72.9)  # = 78.0053...
    assert by_hand == pytest.approx(78.0053, abs=1e-4)
    by_steps = 1.0 + 0.9 * 2.0 + 0.81 * 3.0 + 0.729 * 100.0  # = 78.13: only the third reward's weight differs
    assert by_steps - by_hand == pytest.approx((0.81 - 0.81 * math.sqrt(0.9)) * 3.0)


@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
def test_the_per_step_target_of_a_long_step_by_hand(path: type | None) -> None:
    """Q-learning, one step of 60 ms = 1.5 periods: U = r + 0.9^1.5 · max Q(s', ·) = 1 + 0.9^1.5 · 100."""
    env = ScriptedDurations(paced(Ramp(), FakeClock()), [0.06])
    model = learned(QLearning, env, 1, path, discount_by="elapsed_time", q_init=100.0, **EXACT, **GREEDY)
    ((cell, action),) = np.argwhere(model.policy.visits == 1)
    assert model.q_table[cell, action] == pytest.approx(1.0 + 0.9**1.5 * 100.0, rel=0, abs=1e-12)


def test_by_steps_the_durations_are_ignored() -> None:
    """The default: the same table whatever the steps lasted, as on the env without the wrapper."""
    uneven = ScriptedDurations(paced(Ramp(), FakeClock()), [0.04, 0.06, 0.02] * 80)
    paced_model = learned(PWCQ, uneven, 240, None)
    bare_model = learned(PWCQ, Ramp(), 240, None)
    assert paced_model.discount_by == "steps"
    np.testing.assert_array_equal(paced_model.q_table, bare_model.q_table)


def test_elapsed_time_needs_the_wrapper_at_construction_and_at_learn() -> None:
    with pytest.raises(ValueError, match=r"discount_by='elapsed_time' .* 1 of 1 envs have none.*ControlPeriod\(env"):
        PWCQ(Ramp(), policy_kwargs=EVERY_3, discount_by="elapsed_time")
    model = PWCQ(paced(Ramp(), FakeClock()), policy_kwargs=EVERY_3, discount_by="elapsed_time")
    model.set_env(Ramp())
    with pytest.raises(ValueError, match="ControlPeriod"):
        model.learn(12)


def test_an_unknown_discount_is_refused_naming_the_choices() -> None:
    with pytest.raises(ValueError, match=r"discount_by='time': choose one of \('steps', 'elapsed_time'\)"):
        PWCQ(Ramp(), policy_kwargs=EVERY_3, discount_by="time")


def test_the_cli_takes_the_option_as_any_other_hyperparameter() -> None:
    cli.check_overrides("pwcqlb", {"discount_by": "elapsed_time"})
    with pytest.raises(cli.UsageError, match="discount_by"):
        cli.check_overrides("pwcqlb", {"discount_by": 1})


def test_the_two_phase_run_logs_the_period_of_an_env_that_keeps_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """``sb3-pwcq train --env my_pkg:MyRobot-v0`` with a ControlPeriod inside the registered env logs its period."""
    import sb3_pwcq.experiment as experiment

    recorded: list[ControlPeriodLogger] = []

    class Spy(ControlPeriodLogger):
        def record(self) -> None:
            recorded.append(self)
            super().record()

    monkeypatch.setattr(experiment, "ControlPeriodLogger", Spy)
    gym.register("PacedLake-v0", entry_point=lambda: ControlPeriod(gym.make("FrozenLake-v1"), period_s=1e-4))
    try:
        config = experiment.TwoPhaseConfig(algo="q", env_id="PacedLake-v0", demo_episodes=0, episodes=3)
        experiment.run_two_phase(config, references={})
    finally:
        del gym.registry["PacedLake-v0"]
    assert recorded
    plain = experiment.TwoPhaseConfig(algo="q", env_id="FrozenLake-v1", demo_episodes=0, episodes=3)
    recorded.clear()
    experiment.run_two_phase(plain, references={})
    assert not recorded  # an env without the wrapper gets no logger (it would refuse one)
