"""The wrappers that let SB3's deep baselines run on the robot (``tests/test_baselines.py`` tests the harness the
docs report, ``tests/test_deep_learners.py`` the deep learners through ``sb3-pwcq train``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

import sb3_pwcq_envs
from sb3_pwcq.wrappers import FlattenMultiDiscreteAction, scale_observation

NVEC = sb3_pwcq_envs.actions.ACTION_NVEC  # (6, 24, 9)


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
    with pytest.raises(ValueError, match=rf"action index {bad} is outside Discrete\(1296\)"):
        env.to_multi(bad)
    with pytest.raises(ValueError, match="invalid entry in coordinates array"):  # numpy's ravel_multi_index
        env.to_flat([6, 0, 0])


@pytest.mark.parametrize("space", [spaces.Discrete(4), spaces.Box(-1.0, 1.0, (3,)), spaces.MultiBinary(3)])
def test_flattening_rejects_other_spaces_with_a_type_error(space: spaces.Space) -> None:
    with pytest.raises(TypeError, match="MultiDiscrete"):
        FlattenMultiDiscreteAction(RecordingEnv(space))


@pytest.mark.parametrize("space", [spaces.MultiDiscrete([[2, 3], [4, 5]]), spaces.MultiDiscrete([3, 4], start=[1, 0])])
def test_flattening_rejects_unsupported_multidiscrete(space: spaces.Space) -> None:
    with pytest.raises(ValueError, match=r"Only a one-dimensional nvec|non-zero start"):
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
