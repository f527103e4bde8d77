"""Tests of the continuous-command robot ids (a ``Box`` velocity command) and of the :class:`PolarFeatures` wrapper."""

from __future__ import annotations

import itertools
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import sb3_pwcq_envs
from sb3_pwcq import PWCQ, PWCQLB, QLB, QHat, QLearning
from sb3_pwcq.cli import envs_with_demonstrator
from sb3_pwcq.demonstrations import collect_demonstrations
from sb3_pwcq.grid import UnsupportedSpaceError
from sb3_pwcq.presets import load_preset
from sb3_pwcq.wrappers import PolarFeatures
from sb3_pwcq_envs import CONTINUOUS_IDS, CONTINUOUS_SIBLINGS, ExpertController, SuboptimalController
from sb3_pwcq_envs import constants as C
from sb3_pwcq_envs.actions import (
    action_to_box,
    box_to_command,
    clip_box,
    command_to_action,
    command_to_box,
    validate_box,
)
from sb3_pwcq_envs.go_to_ball import OmniRobotGoToBallEnv
from sb3_pwcq_envs.robot import OmniRobot

PAIRS = list(CONTINUOUS_SIBLINGS.items())
STATIONARY = [env_id for env_id in CONTINUOUS_IDS if "NonStationary" not in env_id]
BEHIND = {"ball_position": (-400.0, 0.0)}  # the ball behind the robot: nothing is touched driving ahead
#: How far the continuous robot may drift from its discrete sibling on equivalent commands. The two compute the same
#: wheel speeds but not with the same last bit (the discrete env looks them up in a table built by one BLAS product);
#: pybullet's solver turns a one-ulp difference into nanometres within a few steps
#: (test_one_ulp_moves_the_discrete_robot_by_nanometres) and up to ~1e-5 m over an episode, so 1e-9 is not reachable.
POSE_TOLERANCE_M = 1e-4
OBS_TOLERANCE = 0.05  # cm and deg


def pose(env: gym.Env) -> np.ndarray:
    """The robot's ``(x m, y m, yaw rad)``."""
    return np.array(env.unwrapped.physics.robot_pose())


def drive(env: gym.Env, actions: list, seed: int, options: dict | None = None) -> dict[str, np.ndarray]:
    """Reset with ``seed``, take ``actions`` until the episode ends; what each step returned, and the poses."""
    env.reset(seed=seed, options=options)
    steps: dict[str, list] = {"obs": [], "reward": [], "done": [], "battery": [], "pose": []}
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        for key, value in zip(steps, (obs, reward, (terminated, truncated), info["battery"], pose(env)), strict=True):
            steps[key].append(value)
        if terminated or truncated:
            break
    return {key: np.array(value) for key, value in steps.items()}


def controller_actions(env: gym.Env, controller_class: type, seed: int, options: dict | None = None) -> list:
    """The discrete actions a reference controller takes in one episode on ``env``."""
    controller, actions = controller_class(env), []
    obs, _ = env.reset(seed=seed, options=options)
    while True:
        action, _ = controller.predict(obs)
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            return actions


def assert_same_drive(discrete: dict[str, np.ndarray], continuous: dict[str, np.ndarray]) -> None:
    """Step for step the same rewards and ends, the same battery, and the same path to the solver's precision."""
    np.testing.assert_array_equal(continuous["reward"], discrete["reward"])
    np.testing.assert_array_equal(continuous["done"], discrete["done"])
    np.testing.assert_allclose(continuous["battery"], discrete["battery"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(continuous["pose"], discrete["pose"], rtol=0, atol=POSE_TOLERANCE_M)
    np.testing.assert_allclose(continuous["obs"], discrete["obs"], rtol=0, atol=OBS_TOLERANCE)


# ---------------------------------------------------------------------------- the ids
def test_continuous_ids_are_their_discrete_siblings_with_a_box_action() -> None:
    assert CONTINUOUS_IDS == (
        "OmniRobotKickoffContinuous-v0",
        "OmniRobotKickoffNonStationaryContinuous-v0",
        "OmniRobotGoToBallContinuous-v0",
    )
    for env_id, sibling in PAIRS:
        spec, sibling_spec = gym.spec(env_id), gym.spec(sibling)
        assert spec.kwargs == {**sibling_spec.kwargs, "action_type": "continuous"}
        assert (spec.entry_point, spec.max_episode_steps) == (sibling_spec.entry_point, sibling_spec.max_episode_steps)
        env = gym.make(env_id)
        assert env.action_space == gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        assert env.observation_space == gym.make(sibling).observation_space
        # the grid of the observation stays offered; the discrete actuators' circularity does not apply to a Box
        assert env.unwrapped.pwcq_defaults == {"bins": [C.DISTANCE_BINS_CM, C.ANGLE_BINS_DEG], "max_reward": 10.0}
        env.close()


def test_action_type_is_validated() -> None:
    with pytest.raises(ValueError, match=r"action_type must be 'discrete'.*or 'continuous'.*got 'box'"):
        OmniRobotGoToBallEnv(action_type="box")


@pytest.mark.parametrize("env_id", STATIONARY)
def test_gymnasium_env_checker(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_gymnasium_env_checker_on_the_non_stationary_id() -> None:
    """Its battery is kept across ``reset()`` by design, so gymnasium's checker, which steps twice after the same
    seeded reset, sees a different ``info["battery"]``: it refuses the discrete sibling the same way. With the drain
    off (the wheel fault comes at episode 101, after the checker is done) the id passes."""
    from gymnasium.utils.env_checker import check_env

    env_id = "OmniRobotKickoffNonStationaryContinuous-v0"
    for make_id in (env_id, CONTINUOUS_SIBLINGS[env_id]):
        with pytest.raises(AssertionError, match="Deterministic step info are not equivalent"):
            check_env(gym.make(make_id).unwrapped)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id, battery_drain=0.0, render_mode="rgb_array").unwrapped)


@pytest.mark.parametrize("env_id", CONTINUOUS_IDS)
def test_sb3_env_checker_with_polar_features(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env

    env = PolarFeatures(gym.make(env_id))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, warn=True)
    env.close()


def test_sac_learns_on_a_continuous_id() -> None:
    from stable_baselines3 import SAC

    env = PolarFeatures(gym.make("OmniRobotKickoffContinuous-v0"))
    model = SAC("MlpPolicy", env, learning_starts=32, policy_kwargs={"net_arch": [16, 16]}, seed=0)
    model.learn(64)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action)
    env.close()


# ---------------------------------------------------------------------------- the command reaches the wheels
def test_two_commands_between_the_same_grid_points_drive_differently() -> None:
    """Both commands lie nearest the action (40 %, 0 deg, 0 %); the discrete set would drive them alike."""
    first, second = command_to_box((42.0, 3.0, 1.5)), command_to_box((48.0, -6.0, -2.0))
    for box in (first, second):
        np.testing.assert_array_equal(command_to_action(box_to_command(box)), [2, 0, 4])
    env = gym.make("OmniRobotGoToBallContinuous-v0")
    ends = [drive(env, [box.astype(np.float32)] * 25, seed=4, options=BEHIND)["pose"][-1] for box in (first, second)]
    snapped = drive(gym.make("OmniRobotGoToBall-v0"), [np.array([2, 0, 4])] * 25, seed=4, options=BEHIND)["pose"][-1]
    for a, b in itertools.combinations([*ends, snapped], 2):
        assert np.hypot(*(a - b)[:2]) > 0.02  # m apart after 1 s
    # the faster command went further ahead, the one turning left ended heading left of the other
    assert ends[1][0] > ends[0][0] + 0.05 and ends[0][2] > ends[1][2]
    env.close()


def test_every_discrete_action_has_its_box_command() -> None:
    """``action_to_box`` is the exact inverse of what the env does with a box command: for each of the 1296 actions,
    the wheel speeds it commands are the discrete action's, to the last few bits; every one is within the limits."""
    robot = OmniRobot()
    actions = np.array(list(itertools.product(range(6), range(24), range(9))))
    boxes = action_to_box(actions)
    assert boxes.dtype == np.float64 and boxes.shape == (1296, 3)
    np.testing.assert_allclose(clip_box(boxes), boxes, rtol=0, atol=1e-15)  # the discrete set is inside the disk
    assert np.abs(boxes).max() == 1.0
    wheels = [robot.twist_wheel_command(*robot.box_twist(validate_box(box))) for box in boxes]
    expected = [robot.wheel_command(tuple(action)) for action in actions.tolist()]
    np.testing.assert_allclose(wheels, expected, rtol=0, atol=1e-14)
    moving = actions[:, 0] > 0  # at speed 0 the direction is lost: box_to_command reads it as 0 deg
    np.testing.assert_allclose(
        box_to_command(boxes[moving]), sb3_pwcq_envs.action_to_command(actions[moving]), atol=1e-12
    )


def test_one_ulp_moves_the_discrete_robot_by_nanometres() -> None:
    """Why equivalent commands are compared to POSE_TOLERANCE_M, not 1e-9: the discrete env against itself with every
    wheel command one ulp larger drifts as far (5e-9 m within 5 steps, measured)."""
    exact, nudged = gym.make("OmniRobotGoToBall-v0"), gym.make("OmniRobotGoToBall-v0")
    robot = nudged.unwrapped.robot
    robot._wheel_lists = np.nextafter(np.array(robot._wheel_lists), np.inf).tolist()
    actions = [np.array([3, 2, 5])] * 20
    paths = [drive(env, actions, seed=3, options=BEHIND)["pose"] for env in (exact, nudged)]
    gap = np.abs(paths[0] - paths[1])
    assert 0.0 < gap.max() < POSE_TOLERANCE_M


@pytest.mark.parametrize(("env_id", "sibling"), PAIRS)
def test_box_commands_of_discrete_actions_drive_as_the_discrete_env(env_id: str, sibling: str) -> None:
    discrete, continuous = gym.make(sibling), gym.make(env_id)
    recorder = gym.make(sibling)  # an env of its own: recording must not drain the compared robot's battery
    episodes = [
        (controller_actions(recorder, ExpertController, seed=11), 11, None),
        (controller_actions(recorder, SuboptimalController, seed=12), 12, None),
        (list(np.random.default_rng(0).integers(0, [6, 24, 9], size=(120, 3))), 13, {"ball_within_cm": 150}),
    ]
    for actions, seed, options in episodes:
        assert_same_drive(
            drive(discrete, actions, seed, options), drive(continuous, list(action_to_box(actions)), seed, options)
        )
    discrete.close()
    continuous.close()


def test_a_recording_on_the_discrete_env_converts_for_a_continuous_buffer() -> None:
    recorder = gym.make("OmniRobotKickoff-v0")
    demos = collect_demonstrations(recorder, ExpertController(recorder), n_episodes=1, seed=5)
    env = gym.make("OmniRobotKickoffContinuous-v0")
    boxes = action_to_box(demos.actions)
    assert all(env.action_space.contains(box) for box in boxes.astype(np.float32))  # what an SB3 buffer holds
    replay = drive(env, list(boxes), seed=5)
    np.testing.assert_array_equal(replay["reward"], demos.rewards)
    np.testing.assert_allclose(replay["obs"], demos.next_observations, rtol=0, atol=OBS_TOLERANCE)
    env.close()


# ---------------------------------------------------------------------------- limits
def test_translation_is_clipped_to_the_disk_and_rotation_to_its_range() -> None:
    r = math.sqrt(0.5)
    assert validate_box([0.3, -0.4, 0.5]) == (0.3, -0.4, 0.5)  # inside: as given
    assert validate_box([2.0, 0.0, 0.0]) == (1.0, 0.0, 0.0)
    assert validate_box(np.array([0.0, -3.0, 7.0], np.float32)) == (0.0, -1.0, 1.0)
    assert validate_box([1, 1, -1]) == pytest.approx((r, r, -1.0), abs=1e-15)  # a corner: full speed, not 141 %
    np.testing.assert_allclose(clip_box([[3.0, 4.0, -2.0], [0.6, 0.0, 0.2]]), [[0.6, 0.8, -1.0], [0.6, 0.0, 0.2]])
    np.testing.assert_allclose(box_to_command([1.0, 1.0, 1.0]), [100.0, 45.0, 20.0])
    np.testing.assert_allclose(box_to_command([0.0, -0.5, -0.5]), [50.0, 270.0, -10.0])


def test_the_env_applies_the_clipped_command() -> None:
    env = gym.make("OmniRobotGoToBallContinuous-v0")
    beyond = drive(env, [np.array([2.0, 0.0, -3.0])] * 10, seed=1, options=BEHIND)
    edge = drive(env, [np.array([1.0, 0.0, -1.0])] * 10, seed=1, options=BEHIND)
    for key in beyond:
        np.testing.assert_array_equal(beyond[key], edge[key])
    quiet = OmniRobotGoToBallEnv(action_type="continuous", actuator_noise=0.0)
    drive(quiet, [np.ones(3, np.float32)] * 30, seed=0, options=BEHIND)
    assert math.hypot(quiet.robot.vx, quiet.robot.vy) == pytest.approx(C.MAX_SPEED, rel=1e-6)  # the corner's speed
    assert quiet.robot.omega == pytest.approx(0.2 * C.MAX_ROTATION_SPEED, rel=1e-12)  # the discrete set's top rate
    env.close()
    quiet.close()


@pytest.mark.parametrize(
    "bad", [[np.nan, 0.0, 0.0], [0.0, np.inf, 0.0], [0.5, 0.5], [[0.1, 0.2, 0.3]], ["a", "b", "c"], 0.5]
)
def test_invalid_box_command_raises(bad: object) -> None:
    env = gym.make("OmniRobotGoToBallContinuous-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(bad)
    env.close()


# ---------------------------------------------------------------------------- non-stationarity
def test_battery_and_wheel_fault_act_on_the_continuous_robot_as_on_the_discrete_one() -> None:
    """The non-stationary ids with the fault from the second episode: on equivalent commands the same battery curve,
    the same grips and the same path; and the fault does move the continuous robot."""
    sibling = CONTINUOUS_SIBLINGS["OmniRobotKickoffNonStationaryContinuous-v0"]
    discrete = gym.make(sibling, wheel_fault_after_episodes=1)
    continuous = gym.make("OmniRobotKickoffNonStationaryContinuous-v0", wheel_fault_after_episodes=1)
    healthy = gym.make("OmniRobotKickoffNonStationaryContinuous-v0")
    batteries = []
    for episode, seed in enumerate((21, 22, 23)):
        actions = controller_actions(gym.make(sibling), ExpertController, seed=seed)
        d, c = drive(discrete, actions, seed), drive(continuous, list(action_to_box(actions)), seed)
        assert_same_drive(d, c)
        batteries.append(c["battery"])
        assert continuous.unwrapped.robot.grips == discrete.unwrapped.robot.grips
        faulty = (1.0, 1.0, C.KICKOFF_FAULT_GRIP)
        assert continuous.unwrapped.robot.grips == ((1.0, 1.0, 1.0) if episode == 0 else faulty)
        if episode == 1:
            unfaulty = drive(healthy, list(action_to_box(actions)), seed)["pose"][-1]
            assert np.hypot(*(unfaulty - c["pose"][-1])[:2]) > 0.01
    curve = np.concatenate(batteries)
    assert np.all(np.diff(curve) <= 0) and curve[-1] < 1.0 - 1e-4  # drains, step after step, across the resets


# ---------------------------------------------------------------------------- the tabular learners and the presets
@pytest.mark.parametrize("algorithm", [QLearning, QHat, QLB, PWCQ, PWCQLB])
def test_tabular_learners_refuse_the_box_command(algorithm: type) -> None:
    with pytest.raises(UnsupportedSpaceError, match="needs Discrete, MultiDiscrete or MultiBinary actions"):
        algorithm(gym.make("OmniRobotKickoffContinuous-v0"))


def test_the_continuous_ids_have_no_tabular_preset() -> None:
    """The robot's preset holds the tabular learners' hyperparameters and a discrete demonstrator: neither applies."""
    for env_id in CONTINUOUS_IDS:
        preset = load_preset(env_id)
        assert preset.source is None and preset.demonstration_controller is None
    listed = envs_with_demonstrator()
    assert not set(CONTINUOUS_IDS) & set(listed) and set(CONTINUOUS_SIBLINGS.values()) <= set(listed)


# ---------------------------------------------------------------------------- PolarFeatures
@pytest.mark.parametrize(
    ("raw", "features"),
    [
        ((0.0, 0.0), (-1.0, 1.0, 0.0)),
        ((600.0, 90.0), (1.0, 0.0, 1.0)),
        ((300.0, -180.0), (0.0, -1.0, 0.0)),
        ((150.0, 60.0), (-0.5, 0.5, math.sqrt(3) / 2)),
        ((450.0, -135.0), (0.5, -math.sqrt(0.5), -math.sqrt(0.5))),
    ],
)
def test_polar_features_values(raw: tuple, features: tuple) -> None:
    wrapper = PolarFeatures(gym.make("OmniRobotGoToBall-v0"))
    out = wrapper.observation(np.array(raw, np.float32))
    assert out.dtype == np.float32 and wrapper.observation_space.contains(out)
    np.testing.assert_allclose(out, features, atol=1e-7)


@pytest.mark.parametrize("env_id", ["OmniRobotKickoff-v0", "OmniRobotKickoffContinuous-v0"])
def test_polar_features_on_both_robots(env_id: str) -> None:
    raw_env, env = gym.make(env_id), PolarFeatures(gym.make(env_id))
    assert env.observation_space == gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
    pairs = [(raw_env.reset(seed=0)[0], env.reset(seed=0)[0])]
    raw_env.action_space.seed(0)
    for _ in range(5):
        action = raw_env.action_space.sample()
        pairs.append((raw_env.step(action)[0], env.step(action)[0]))
    for raw, obs in pairs:
        angle = math.radians(float(raw[1]))
        assert env.observation_space.contains(obs)
        np.testing.assert_allclose(obs, [raw[0] / 300.0 - 1.0, math.cos(angle), math.sin(angle)], atol=1e-6)
    raw_env.close()
    env.close()


@pytest.mark.parametrize(
    "space",
    [
        gym.spaces.Discrete(16),
        gym.spaces.Box(-1.0, 1.0, shape=(3,)),
        gym.spaces.Box(np.array([0.0, -math.pi]), np.array([600.0, math.pi]), dtype=np.float64),  # radians
        gym.spaces.Box(np.array([0.0, -180.0]), np.array([np.inf, 180.0]), dtype=np.float64),  # no distance range
    ],
)
def test_polar_features_refuses_other_spaces(space: gym.spaces.Space) -> None:
    class Stub(gym.Env):
        observation_space = space
        action_space = gym.spaces.Discrete(2)

    with pytest.raises(TypeError, match="PolarFeatures needs"):
        PolarFeatures(Stub())
