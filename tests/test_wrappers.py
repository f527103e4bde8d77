"""The wrappers that let SB3's deep baselines run on the robot, and a smoke run of ``benchmarks/baselines.py``."""

from __future__ import annotations

import csv
import importlib.util
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

import sb3_pwcq_envs
from sb3_pwcq.protocol import ExploitationTrial
from sb3_pwcq.wrappers import FlattenMultiDiscreteAction, scale_observation

NVEC = sb3_pwcq_envs.actions.ACTION_NVEC  # (6, 24, 9)
BASELINES = Path(__file__).resolve().parents[1] / "benchmarks" / "baselines.py"


class RecordingEnv(gym.Env):
    """A one-step env with the robot's action space that records exactly what it was given."""

    def __init__(self, action_space: spaces.Space | None = None) -> None:
        self.action_space = action_space if action_space is not None else spaces.MultiDiscrete(list(NVEC))
        self.observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)
        self.received: list[Any] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.received.append(action)
        return np.zeros(1, np.float32), 0.0, False, False, {}


def test_flattening_round_trips_all_1296_actions() -> None:
    inner = RecordingEnv()
    env = FlattenMultiDiscreteAction(inner)
    assert env.action_space == spaces.Discrete(1296)
    env.reset(seed=0)
    for index in range(env.action_space.n):
        multi = env.to_multi(index)
        assert inner.action_space.contains(multi)
        assert env.to_flat(multi) == index
        # C order, as numpy ravels
        assert index == np.ravel_multi_index(tuple(multi), NVEC)
        env.step(np.int64(index))  # SB3's DQN passes numpy integers
        assert np.array_equal(inner.received[-1], multi)
        assert inner.received[-1].dtype == inner.action_space.dtype
    # every multi action reached the env exactly once
    assert len({tuple(a) for a in inner.received}) == 1296


def test_flattening_last_index_varies_fastest() -> None:
    env = FlattenMultiDiscreteAction(RecordingEnv())
    assert env.to_multi(0).tolist() == [0, 0, 0]
    assert env.to_multi(1).tolist() == [0, 0, 1]
    assert env.to_multi(9).tolist() == [0, 1, 0]
    assert env.to_multi(1295).tolist() == [5, 23, 8]


@pytest.mark.parametrize("bad", [-1, 1296, 10_000])
def test_flattening_rejects_out_of_range_indices(bad: int) -> None:
    env = FlattenMultiDiscreteAction(RecordingEnv())
    with pytest.raises(ValueError):
        env.to_multi(bad)
    with pytest.raises(ValueError):
        env.to_flat([6, 0, 0])


@pytest.mark.parametrize("space", [spaces.Discrete(4), spaces.Box(-1.0, 1.0, (3,)), spaces.MultiBinary(3)])
def test_flattening_rejects_other_spaces_with_a_type_error(space: spaces.Space) -> None:
    with pytest.raises(TypeError, match="MultiDiscrete"):
        FlattenMultiDiscreteAction(RecordingEnv(space))


@pytest.mark.parametrize("space", [spaces.MultiDiscrete([[2, 3], [4, 5]]), spaces.MultiDiscrete([3, 4], start=[1, 0])])
def test_flattening_rejects_unsupported_multidiscrete(space: spaces.Space) -> None:
    with pytest.raises(ValueError):
        FlattenMultiDiscreteAction(RecordingEnv(space))


def test_scale_observation_only_rescales_to_unit_box() -> None:
    env = scale_observation(gym.make("OmniRobotGoToBall-v0"))
    try:
        assert env.observation_space == spaces.Box(-1.0, 1.0, (2,), np.float32)
        raw = env.unwrapped.observation_space
        # the map is affine: the bounds go to -1 and 1, the middle to 0
        np.testing.assert_allclose(env.observation(raw.low), [-1.0, -1.0], atol=1e-6)
        np.testing.assert_allclose(env.observation(raw.high), [1.0, 1.0], atol=1e-6)
        np.testing.assert_allclose(env.observation((raw.low + raw.high) / 2), [0.0, 0.0], atol=1e-6)
        unbounded = RecordingEnv()
        unbounded.observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
        with pytest.raises(TypeError, match="bounded Box"):
            scale_observation(unbounded)
    finally:
        env.close()


def test_wrapped_robot_env_passes_gymnasium_env_checker() -> None:
    env = FlattenMultiDiscreteAction(scale_observation(gym.make("OmniRobotGoToBall-v0")))
    try:
        with pytest.warns(UserWarning, match="different from the unwrapped"):  # the checker's note on wrappers
            check_env(env, skip_render_check=True)
        assert env.action_space == spaces.Discrete(1296)
    finally:
        env.close()


def load_baselines() -> Any:
    """``benchmarks/`` is not a package: import the script from its folder, which also goes on ``sys.path`` so
    the process pool's spawned workers can import it by the same name."""
    if str(BASELINES.parent) not in sys.path:
        sys.path.insert(0, str(BASELINES.parent))
    return importlib.import_module("baselines")


def test_baselines_smoke_writes_csvs(tmp_path: Path) -> None:
    """A tiny budget, one seed, DQN + PPO + A2C through the pool: per-run CSVs, aggregate, table and plot."""
    baselines = load_baselines()
    # called alone (no pool): 400 steps are only a few learning episodes, so maybe no trial yet
    trials, demo_steps = baselines.run_baseline("a2c", "OmniRobotGoToBall-v0", 0, 400, tmp_path / "alone", "tiny")
    assert demo_steps == 0 and (trials == [] or all(isinstance(t, ExploitationTrial) for t in trials))
    assert (tmp_path / "alone" / "a2c-tiny-s0.csv").read_text().startswith("index,learning_episodes,steps")

    out = tmp_path / "grid"
    tiny = ["--budget", "600", "--which", "1x", "--seeds", "0", "--workers", "2", "--demo-episodes", "2"]
    baselines.main([*tiny, "--out", str(out)])
    fields = list(ExploitationTrial.__dataclass_fields__)
    for method in ("dqn", "ppo", "a2c", "dqn-demos"):
        with (out / f"{method}-1x-s0.csv").open(newline="") as handle:
            reader = csv.DictReader(handle)
            rows = list(reader)
            assert reader.fieldnames == fields
        # 600 steps are at least 3 learning episodes of at most 200 steps; PPO's rollout is 1024 steps
        assert all(int(r["learning_timesteps"]) <= 1024 for r in rows)
    with (out / "baselines.csv").open(newline="") as handle:
        assert {r["method"] for r in csv.DictReader(handle)} <= {"dqn", "ppo", "a2c", "dqn-demos"}
    table = (out / "baselines.md").read_text()
    for method in ("DQN", "PPO", "A2C", "DQN-DEMOS"):
        assert f"| {method} | 1x (600) |" in table
    assert (out / "baselines.png").stat().st_size > 0


def test_demonstrations_enter_dqn_replay_buffer_as_dqn_sees_them() -> None:
    """Each recorded step lands in the buffer once: observation rescaled, action flattened, ends kept."""
    from stable_baselines3 import DQN

    from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations

    baselines = load_baselines()
    demos = record_demonstrations(TwoPhaseConfig(env_id="OmniRobotGoToBall-v0", seed=1, demo_episodes=2))
    env = baselines.make_env("dqn-demos", "OmniRobotGoToBall-v0")
    model = DQN("MlpPolicy", env, buffer_size=1000, learning_starts=0, seed=0, device="cpu")
    baselines.seed_replay_buffer(model, env, demos)
    buffer, n = model.replay_buffer, len(demos)
    assert buffer.pos == n
    low, high = env.unwrapped.observation_space.low, env.unwrapped.observation_space.high
    expected = 2 * (demos.observations - low) / (high - low) - 1
    np.testing.assert_allclose(buffer.observations[:n, 0], expected, rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(buffer.next_observations[:n, 0]) <= 1 + 1e-6)
    flat = buffer.actions[:n, 0, 0].astype(int)
    np.testing.assert_array_equal(np.stack(np.unravel_index(flat, NVEC), axis=1), demos.actions)
    np.testing.assert_array_equal(buffer.rewards[:n, 0], demos.rewards)
    np.testing.assert_array_equal(buffer.dones[:n, 0].astype(bool), demos.terminated | demos.truncated)
    np.testing.assert_array_equal(buffer.timeouts[:n, 0].astype(bool), demos.truncated & ~demos.terminated)
    env.close()
