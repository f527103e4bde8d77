"""PWC-DQN and PWC-QR-DQN (:mod:`sb3_pwcq.deep`) on envs whose segments are known by hand.

``Line``: a position that grows by one per step from 0; the step that reaches ``x`` pays ``x``; terminal at
``length``. Gridded by the edges ``[0, 3, 6, 9, 20]``, the cell changes after 3 steps from 0, 3 and 6, so a
held segment from ``x`` pays ``x+1, x+2, x+3`` and its transition carries ``(x+1) + γ(x+2) + γ²(x+3)`` and ``γ³``.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_pwcq import ExploitationTrials
from sb3_pwcq.deep import (
    PWCDQN,
    SegmentReplayBuffer,
    add_demonstrations,
    convert_demonstrations,
    rescale_bins,
)
from sb3_pwcq.demonstrations import Demonstrations, collect_demonstrations
from sb3_pwcq.wrappers import FlattenMultiDiscreteAction, scale_observation

GAMMA = 0.9
BINS = [[0.0, 3.0, 6.0, 9.0, 20.0]]
#: nothing learns unless a test asks: warm-up (uniform actions) for the whole run
QUIET = {"learning_starts": 10**6, "buffer_size": 1000, "gamma": GAMMA, "train_freq": 1, "seed": 0, "device": "cpu"}


class Line(gym.Env):
    """x = 0, 1, 2, ... (one per step); the step reaching x pays x; terminal at ``length``; records actions."""

    observation_space = spaces.Box(0.0, 20.0, shape=(1,), dtype=np.float32)

    def __init__(self, length: int = 12, n_actions: int = 50) -> None:
        self.length = length
        self.action_space = spaces.Discrete(n_actions)
        self.actions: list[int] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.x = 0
        return np.array([0.0], dtype=np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.actions.append(int(action))
        self.x += 1
        return np.array([float(self.x)], dtype=np.float32), float(self.x), self.x == self.length, False, {}


class Plane(gym.Env):
    """Two actuators (``MultiDiscrete([5, 5])``, the first circular); a bounded 2-D observation that drifts by
    one unit per step; a ``pwcq_defaults`` hook as the robot's."""

    observation_space = spaces.Box(np.array([0.0, -10.0], np.float32), np.array([40.0, 10.0], np.float32))
    action_space = spaces.MultiDiscrete([5, 5])

    def __init__(self) -> None:
        self.pwcq_defaults = {"bins": [[0.0, 4.0, 8.0, 40.0], [-10.0, 0.0, 10.0]], "circular_actions": [True, False]}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def _obs(self) -> np.ndarray:
        return np.array([float(self.t), -1.0], dtype=np.float32)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        return self._obs(), -1.0, self.t == 12, False, {}


def segment_return(start: int, steps: int, gamma: float = GAMMA) -> float:
    """``Σ_{i=1..steps} γ^(i−1) (start + i)``: the return of a segment held from ``x = start`` on a Line."""
    return sum(gamma ** (i - 1) * (start + i) for i in range(1, steps + 1))


def stored(buffer: SegmentReplayBuffer) -> list[tuple[float, float, float, float, float]]:
    """Each stored transition as ``(obs, next obs, return, done, discount)``, in storage order."""
    n = buffer.size()
    return [
        (
            float(buffer.observations[k, 0, 0]),
            float(buffer.next_observations[k, 0, 0]),
            round(float(buffer.rewards[k, 0]), 4),
            float(buffer.dones[k, 0] * (1 - buffer.timeouts[k, 0])),
            round(float(buffer.discounts[k, 0]), 6),
        )
        for k in range(n)
    ]


def changes(actions: list[int]) -> set[int]:
    """Steps (0-based) at which the action differs from the previous step's."""
    return {t for t in range(1, len(actions)) if actions[t] != actions[t - 1]}


def segment(start: int, end: int, done: bool) -> tuple[float, float, float, float, float]:
    n = end - start
    return (float(start), float(end), round(segment_return(start, n), 4), float(done), round(GAMMA**n, 6))


# ----------------------------------------------------------------------------------------------- segments
@pytest.mark.parametrize("length", [12, 9])
def test_buffer_holds_one_transition_per_segment_with_its_return_and_discount(length: int) -> None:
    env = Line(length)
    model = PWCDQN("MlpPolicy", env, bins=BINS, **QUIET)
    model.learn(length)
    # 12: the last segment (9 → 12) ends by termination inside its cell; 9: termination as the cell changes
    expected = [segment(0, 3, False), segment(3, 6, False), segment(6, 9, length == 9)]
    if length == 12:
        expected.append(segment(9, 12, True))
    assert stored(model.replay_buffer) == expected
    # the stored action is the one held, and the action changes only where a segment begins
    assert changes(env.actions) <= {3, 6, 9}
    starts = [0, 3, 6, 9][: len(expected)]
    assert model.replay_buffer.actions[: len(expected), 0, 0].tolist() == [env.actions[t] for t in starts]
    assert model.n_segments == len(expected)


def test_greedy_actions_are_held_inside_a_cell_while_the_network_learns() -> None:
    env = Line(12, n_actions=5)
    model = PWCDQN(
        "MlpPolicy",
        env,
        bins=BINS,
        **{**QUIET, "learning_starts": 0},
        exploration_initial_eps=0.0,
        exploration_final_eps=0.0,
        gradient_steps=1,
        batch_size=2,
        learning_rate=0.05,
    )
    model.learn(36)  # three episodes; the net (and its argmax) changes every step
    for episode in range(3):
        assert changes(env.actions[12 * episode : 12 * (episode + 1)]) <= {3, 6, 9}
    assert model._n_updates == 36 - 2  # no gradient step before the first segment closes (the buffer is empty)


def test_truncation_closes_the_segment_and_bootstraps_termination_does_not() -> None:
    model = PWCDQN("MlpPolicy", gym.wrappers.TimeLimit(Line(12), max_episode_steps=5), bins=BINS, **QUIET)
    model.learn(5)
    # 3 → 5 is cut inside its cell by the time limit: N = 2, done 0 (bootstraps from x = 5, the last observation)
    assert stored(model.replay_buffer) == [segment(0, 3, False), segment(3, 5, False)]
    samples = model.replay_buffer._get_samples(np.array([1]))
    assert samples.dones.item() == 0.0 and samples.discounts.item() == pytest.approx(GAMMA**2)


def test_each_sub_env_holds_its_own_segment() -> None:
    first, second = Line(12), Line(7)
    model = PWCDQN("MlpPolicy", DummyVecEnv([lambda: first, lambda: second]), bins=BINS, **QUIET)
    model.learn(24)  # 12 steps of each
    # second: 0-3, 3-6, 6-7 (terminal), then its next episode 0-3 (3-5 still held)
    assert stored(model.replay_buffer) == [
        segment(0, 3, False),  # step 3: both
        segment(0, 3, False),
        segment(3, 6, False),  # step 6: both
        segment(3, 6, False),
        segment(6, 7, True),  # step 7: second
        segment(6, 9, False),  # step 9: first
        segment(0, 3, False),  # step 10: second, its next episode
        segment(9, 12, True),  # step 12: first
    ]
    assert changes(first.actions) <= {3, 6, 9}
    assert changes(second.actions) <= {3, 6, 7, 10}
    assert model.collector.held[1] >= 0 and model.collector.held[0] < 0  # second's 3 → 5 is still held


def test_the_grid_sees_the_original_observation_under_vec_normalize() -> None:
    env = VecNormalize(DummyVecEnv([lambda: Line(12)]), norm_obs=True, norm_reward=False, gamma=GAMMA)
    model = PWCDQN("MlpPolicy", env, bins=BINS, **QUIET)
    model.learn(12)
    assert [row[:2] for row in stored(model.replay_buffer)] == [(0, 3), (3, 6), (6, 9), (9, 12)]


# ----------------------------------------------------------------------------------------------- the target
def capture_sample(model: Any, monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    samples: list[Any] = []
    sample = model.replay_buffer.sample

    def recording(*args: Any, **kwargs: Any) -> Any:
        samples.append(sample(*args, **kwargs))
        return samples[-1]

    monkeypatch.setattr(model.replay_buffer, "sample", recording)
    return samples


def test_dqn_target_uses_the_segment_discount(monkeypatch: pytest.MonkeyPatch) -> None:
    import stable_baselines3.dqn.dqn as dqn_module

    model = PWCDQN("MlpPolicy", Line(12), bins=BINS, **QUIET)
    model.learn(12)
    samples, targets = capture_sample(model, monkeypatch), []

    def loss(current: th.Tensor, target: th.Tensor) -> th.Tensor:
        targets.append(target)
        return th.nn.functional.smooth_l1_loss(current, target)

    monkeypatch.setattr(dqn_module, "F", SimpleNamespace(smooth_l1_loss=loss))
    model.train(gradient_steps=1, batch_size=16)
    data = samples[0]
    assert np.allclose(data.discounts.numpy(), GAMMA**3)  # not γ: the γ^N of each (3-step) segment
    with th.no_grad():
        next_q = model.q_net_target(data.next_observations).max(dim=1).values.reshape(-1, 1)
    expected = data.rewards + (1 - data.dones) * data.discounts * next_q
    assert th.allclose(targets[0], expected)


def test_qrdqn_target_uses_the_segment_discount(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("sb3_contrib")
    import sb3_contrib.qrdqn.qrdqn as qrdqn_module

    from sb3_pwcq.deep import PWCQRDQN

    model = PWCQRDQN("MlpPolicy", Line(12), bins=BINS, policy_kwargs={"n_quantiles": 5}, **QUIET)
    model.learn(12)
    assert stored(model.replay_buffer)[1] == segment(3, 6, False)
    samples, targets = capture_sample(model, monkeypatch), []
    huber = qrdqn_module.quantile_huber_loss

    def loss(current: th.Tensor, target: th.Tensor, **kwargs: Any) -> th.Tensor:
        targets.append(target)
        return huber(current, target, **kwargs)

    monkeypatch.setattr(qrdqn_module, "quantile_huber_loss", loss)
    model.train(gradient_steps=1, batch_size=16)
    data = samples[0]
    with th.no_grad():
        quantiles = model.quantile_net_target(data.next_observations)
        best = quantiles.mean(dim=1).argmax(dim=1)
        next_quantiles = quantiles.gather(2, best[:, None, None].expand(-1, quantiles.shape[1], 1)).squeeze(2)
    expected = data.rewards + (1 - data.dones) * data.discounts * next_quantiles
    assert th.allclose(targets[0], expected)


# ----------------------------------------------------------------------------------------------- exploration
def test_local_exploration_over_flattened_actuators_and_the_hook() -> None:
    raw = Plane()
    env = FlattenMultiDiscreteAction(raw)
    model = PWCDQN(
        "MlpPolicy",
        env,
        exploration_delta=1,
        exploration_initial_eps=1.0,
        exploration_final_eps=1.0,
        gradient_steps=0,
        **{**QUIET, "learning_starts": 0},
    )
    assert model.actuators_nvec == [5, 5] and model.circular_actions == [True, False]
    assert model.bins == raw.pwcq_defaults["bins"]
    model.learn(48)
    buffer = model.replay_buffer
    n = buffer.size()
    greedy = model.predict(buffer.observations[:n, 0], deterministic=True)[0]
    for start, chosen in zip(greedy.tolist(), buffer.actions[:n, 0, 0].tolist(), strict=True):
        (g0, g1), (c0, c1) = np.unravel_index(start, (5, 5)), np.unravel_index(chosen, (5, 5))
        assert min((c0 - g0) % 5, (g0 - c0) % 5) <= 1  # circular: wraps around
        assert abs(int(c1) - int(g1)) <= 1


def test_hook_bins_in_other_units_are_refused_and_rescale_bins_maps_them() -> None:
    env = FlattenMultiDiscreteAction(scale_observation(Plane()))
    with pytest.raises(ValueError, match="rescale_bins"):
        PWCDQN("MlpPolicy", env, **QUIET)
    bins = rescale_bins(Plane().pwcq_defaults["bins"], Plane.observation_space, env.observation_space)
    assert np.allclose(bins[0], [-1.0, -0.8, -0.6, 1.0]) and np.allclose(bins[1], [-1.0, 0.0, 1.0])
    assert PWCDQN("MlpPolicy", env, bins=bins, **QUIET).grid.shape == (3, 2)


# ----------------------------------------------------------------------------------------------- demonstrations
def line_demonstrations(actions: list[int], length: int = 12) -> Demonstrations:
    """One scripted episode on a Line."""

    class Script:
        def __init__(self) -> None:
            self.t = 0

        def predict(self, observation: Any, **kwargs: Any) -> tuple[int, None]:
            self.t += 1
            return actions[self.t - 1], None

    return collect_demonstrations(Line(length), Script(), 1)


def test_demonstrations_land_in_the_buffer_as_segments_then_supervised_steps() -> None:
    # the demonstrator switches from 1 to 2 at x = 5, inside the cell [3, 6): that closes the segment there
    demos = line_demonstrations([0, 0, 0, 1, 1, 2, 2, 2, 2, 3, 3, 3])
    model = PWCDQN(
        "MlpPolicy", Line(12), bins=BINS, demonstrations=demos, demo_gradient_steps=2, target_update_interval=2, **QUIET
    )
    assert model.replay_buffer.size() == 0  # the first learn() replays
    model.learn(1)
    assert stored(model.replay_buffer)[:5] == [
        segment(0, 3, False),
        segment(3, 5, False),  # switched inside the cell: bootstraps from max Q at x = 5
        segment(5, 6, False),
        segment(6, 9, False),
        segment(9, 12, True),
    ]
    assert model.replay_buffer.actions[:5, 0, 0].tolist() == [0, 1, 2, 2, 3]
    assert model._n_updates == 2 and model._demonstrations_replayed
    # the target network was copied after the 2nd supervised step
    for online, target in zip(model.q_net.parameters(), model.q_net_target.parameters(), strict=True):
        assert th.equal(online, target)
    assert model.n_segments == 0  # on-line segments only
    model.learn(1, reset_num_timesteps=False)
    assert model._n_updates == 2  # not replayed twice


@pytest.mark.parametrize("n_envs", [1, 2])
def test_plain_dqn_gets_the_recording_as_per_step_transitions(n_envs: int) -> None:
    demos = line_demonstrations([0] * 12)
    model = DQN("MlpPolicy", DummyVecEnv([lambda: Line(12)] * n_envs), **QUIET)
    assert isinstance(model.replay_buffer, ReplayBuffer) and not isinstance(model.replay_buffer, SegmentReplayBuffer)
    assert add_demonstrations(model, demos, gradient_steps=3) == 12
    buffer, rows = model.replay_buffer, 12 // n_envs
    assert buffer.pos == rows and model._n_updates == 3
    # column c holds the recording's steps c·rows ... (c + 1)·rows − 1: observations 0..11 in that order
    assert buffer.observations[:rows, :, 0].T.ravel().tolist() == list(range(12))
    assert buffer.rewards[:rows].T.ravel().tolist() == list(range(1, 13))
    assert buffer.dones[rows - 1, n_envs - 1] == 1.0  # the terminal step
    if n_envs == 2:  # the first column's last row is cut (a timeout) so an n-step return never runs past it
        assert buffer.timeouts[rows - 1, 0] == 1.0 and buffer.dones[rows - 1, 0] == 0.0
    assert buffer.sample(4).discounts is None  # a plain buffer: DQN uses γ


def test_recording_in_the_raw_env_format_is_converted_through_the_wrappers() -> None:
    class Expert:
        def predict(self, observation: Any, **kwargs: Any) -> tuple[np.ndarray, None]:
            return np.array([4, 1]), None

    demos = collect_demonstrations(Plane(), Expert(), 1)
    env = FlattenMultiDiscreteAction(scale_observation(Plane()))
    converted = convert_demonstrations(demos, env)
    assert converted.actions.tolist() == [4 * 5 + 1] * 12
    assert np.allclose(converted.observations[:, 0], -1.0 + 2.0 * demos.observations[:, 0] / 40.0)
    bins = rescale_bins(Plane().pwcq_defaults["bins"], Plane.observation_space, env.observation_space)
    model = PWCDQN("MlpPolicy", env, bins=bins, demonstrations=demos, **QUIET)  # the raw recording: converted
    model.learn(1)
    assert model.replay_buffer.actions[0, 0, 0] == 21 and model.replay_buffer.size() == 3  # 0-4, 4-8, 8-12


# ----------------------------------------------------------------------------------------------- SB3 citizenship
def test_save_load_round_trip_with_the_replay_buffer(tmp_path: Path) -> None:
    model = PWCDQN(
        "MlpPolicy",
        Line(12, n_actions=5),
        bins=BINS,
        exploration_delta=1,
        **{**QUIET, "learning_starts": 6, "train_freq": 2},
        batch_size=4,
    )
    model.learn(30)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffer")
    loaded = PWCDQN.load(tmp_path / "model", env=Line(12, n_actions=5), device="cpu")
    loaded.load_replay_buffer(tmp_path / "buffer")
    assert loaded.bins == BINS and loaded.exploration_delta == 1 and loaded.actuators_nvec == [5]
    assert isinstance(loaded.replay_buffer, SegmentReplayBuffer)
    assert stored(loaded.replay_buffer) == stored(model.replay_buffer)
    observations = np.arange(12, dtype=np.float32).reshape(-1, 1)
    assert np.array_equal(
        loaded.predict(observations, deterministic=True)[0], model.predict(observations, deterministic=True)[0]
    )
    loaded.learn(12, reset_num_timesteps=False)
    assert loaded.replay_buffer.size() > model.replay_buffer.size()
    without_env = PWCDQN.load(tmp_path / "model", device="cpu")  # the grid is rebuilt from the saved bins
    assert without_env.grid.shape == (4,)


def test_callbacks_logging_evaluation_and_the_exploitation_protocol(tmp_path: Path) -> None:
    class StopAfter(BaseCallback):
        def _on_step(self) -> bool:
            return self.num_timesteps < 20

    model = PWCDQN("MlpPolicy", Line(12), bins=BINS, **QUIET)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(100, callback=StopAfter(), log_interval=1)
    assert model.num_timesteps == 20
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    assert "train/hold_steps_mean" in header and "rollout/exploration_rate" in header
    protocol = ExploitationTrials(every=1)
    model.learn(36, callback=protocol)
    assert [t.steps for t in protocol.trials] == [12, 12, 12]  # Line ends after 12 steps whatever the actions
    mean, _ = evaluate_policy(model, Line(12), n_eval_episodes=2)
    assert mean == pytest.approx(78.0)  # 1 + ... + 12


def test_tensorboard_gets_hold_steps_mean(tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = PWCDQN("MlpPolicy", Line(12), bins=BINS, tensorboard_log=str(tmp_path), **QUIET)
    model.learn(24, log_interval=1)
    (run,) = (tmp_path).iterdir()
    assert run.name == "PWCDQN_1"
    events = EventAccumulator(str(run))
    events.Reload()
    assert [e.value for e in events.Scalars("train/hold_steps_mean")] == [3.0, 3.0]


def test_refuses_what_would_be_silently_wrong() -> None:
    with pytest.raises(ValueError, match="SegmentReplayBuffer"):
        PWCDQN("MlpPolicy", Line(12), bins=BINS, replay_buffer_class=ReplayBuffer, **QUIET)
    with pytest.raises(ValueError, match="n_steps"):
        PWCDQN("MlpPolicy", Line(12), bins=BINS, n_steps=3, **QUIET)
    with pytest.raises(ValueError, match="grid"):
        PWCDQN("MlpPolicy", Line(12), **QUIET)  # a Box observation needs bins


# ----------------------------------------------------------------------------------------------- packaging
def run_python(code: str, cwd: Path, timeout: float = 120) -> str:
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "ignore"}
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    if done.returncode != 0:
        pytest.fail(f"exited {done.returncode}\n{done.stdout[-3000:]}\n{done.stderr[-5000:]}")
    return done.stdout


def test_import_sb3_pwcq_imports_neither_sb3_contrib_nor_pybullet(tmp_path: Path) -> None:
    out = run_python(
        """
        import sys
        import sb3_pwcq
        print(sorted(m for m in ("sb3_contrib", "pybullet", "sb3_pwcq.deep") if m in sys.modules))
        sb3_pwcq.PWCDQN
        print("sb3_contrib" in sys.modules)
        """,
        tmp_path,
    )
    assert out.split() == ["[]", "False"]


@pytest.mark.skipif(
    any(importlib.util.find_spec(m) is None for m in ("rl_zoo3", "sb3_contrib")), reason="needs the zoo extra"
)
@pytest.mark.slow  # rl-zoo3 trains and enjoys in a subprocess
def test_rl_zoo3_trains_and_enjoys_pwc_dqn_and_pwc_qrdqn(tmp_path: Path) -> None:
    for algo, extra in (("pwc_dqn", ""), ("pwc_qrdqn", ", n_quantiles=5")):
        (tmp_path / f"{algo}.yml").write_text(
            "MountainCar-v0:\n  n_timesteps: 300\n  policy: 'MlpPolicy'\n  learning_starts: 100\n  bins: [4, 4]\n"
            f"  policy_kwargs: 'dict(net_arch=[16]{extra})'\n"
        )
    out = run_python(
        """
        import torch
        from sb3_pwcq import zoo

        torch.set_num_threads(1)
        zoo.register()  # puts these two into rl-zoo3's table
        for algo in ("pwc_dqn", "pwc_qrdqn"):
            zoo.main(["train", "--algo", algo, "--env", "MountainCar-v0", "-conf", f"{algo}.yml", "-f", "logs",
                      "--seed", "0", "--eval-freq", "-1", "-tb", "tb"])
        zoo.main(["enjoy", "--algo", "pwc_dqn", "--env", "MountainCar-v0", "-f", "logs", "-n", "50", "--no-render"])
        from sb3_pwcq.deep import PWCDQN
        model = PWCDQN.load("logs/pwc_dqn/MountainCar-v0_1/MountainCar-v0.zip")
        print("bins", model.bins, model.num_timesteps)
        """,
        tmp_path,
        timeout=240,
    )
    assert "bins [4, 4] 300" in out
    assert any((tmp_path / "tb" / "MountainCar-v0").glob("PWCQRDQN_*"))
