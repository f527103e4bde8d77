"""Tests of the action mapping and the reference controllers (pybullet-free modules)."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest

import sb3_pwcq_envs
from sb3_pwcq_envs import (
    ExpertController,
    RushController,
    SuboptimalController,
    action_to_command,
    command_to_action,
)


def test_round_trip_every_action() -> None:
    actions = np.array(list(itertools.product(range(6), range(24), range(9))))
    np.testing.assert_array_equal(command_to_action(action_to_command(actions)), actions)
    for a in actions[::97]:
        np.testing.assert_array_equal(command_to_action(action_to_command(a)), a)


@pytest.mark.parametrize(
    ("command", "action"),
    [
        ((37.0, 353.0, 13.0), (2, 0, 7)),  # direction wraps: 353 -> 360 = 0
        ((100.0, -20.0, -20.0), (5, 23, 0)),  # -20 deg = 340 deg -> index 23 (345)
        ((250.0, 7.0, 99.0), (5, 0, 8)),  # speed and rotation clipped
        ((-5.0, 180.0, 0.0), (0, 12, 4)),
    ],
)
def test_nearest_action(command: tuple, action: tuple) -> None:
    np.testing.assert_array_equal(command_to_action(command), action)


def test_command_values() -> None:
    np.testing.assert_array_equal(action_to_command([5, 23, 8]), [100.0, 345.0, 20.0])
    np.testing.assert_array_equal(action_to_command([0, 0, 0]), [0.0, 0.0, -20.0])


@pytest.mark.parametrize("cls", [SuboptimalController, ExpertController, RushController])
def test_controllers_predict_single_and_batch(cls) -> None:
    controller = cls(None)
    space = gym.spaces.MultiDiscrete([6, 24, 9])
    action, state = controller.predict(np.array([250.0, 90.0], np.float32))
    assert state is None and action.shape == (3,) and space.contains(action)
    batch = np.array([[250.0, 90.0], [40.0, -5.0], [600.0, -179.0]], np.float32)
    actions, _ = controller.predict(batch, state=None, episode_start=np.ones(3, bool), deterministic=True)
    assert actions.shape == (3, 3) and all(space.contains(a) for a in actions)
    np.testing.assert_array_equal(actions[0], action)


def test_controllers_turn_toward_the_ball() -> None:
    for cls in (SuboptimalController, ExpertController, RushController):
        left, _ = cls().predict(np.array([200.0, 60.0]))
        right, _ = cls().predict(np.array([200.0, -60.0]))
        assert left[2] > 4 > right[2]  # counter-clockwise toward a ball on the left
        assert left[1] == 4 and right[1] == 20  # translate toward it: 60 deg and 300 deg


def test_controllers_with_evaluate_policy() -> None:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make("OmniRobotGoToBall-v0"))
    env.reset(seed=0)
    expert_reward, _ = evaluate_policy(ExpertController(env), env, n_eval_episodes=3)
    slow_reward, _ = evaluate_policy(SuboptimalController(env), env, n_eval_episodes=2)
    assert expert_reward > -100 and slow_reward > -200  # both reach the ball within the limit
    assert expert_reward > slow_reward
    env.close()


def test_package_exports() -> None:
    assert sb3_pwcq_envs.OmniRobotGoToBallEnv.__name__ == "OmniRobotGoToBallEnv"
    with pytest.raises(AttributeError, match="has no attribute 'NoSuchThing'"):
        _ = sb3_pwcq_envs.NoSuchThing
