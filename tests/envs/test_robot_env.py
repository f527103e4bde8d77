"""Tests of the simulated omnidirectional robot env (sb3_pwcq_envs)."""

from __future__ import annotations

import importlib
import json
import math
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sb3_pwcq_envs
from sb3_pwcq_envs import constants as C
from sb3_pwcq_envs.go_to_ball import OmniRobotGoToBallEnv
from sb3_pwcq_envs.robot import (
    FK_MATRIX,
    IK_MATRIX,
    OmniRobot,
    command_twist,
    forward_kinematics,
    inverse_kinematics,
)
from sb3_pwcq_envs.task import GoToBallTask

ROOT = Path(__file__).resolve().parents[2]
NOISELESS = {"actuator_noise": 0.0, "distance_noise_fraction": 0.0, "angle_noise_deg": 0.0}


def quiet_env(**kwargs) -> OmniRobotGoToBallEnv:
    """An unwrapped env with every noise off, so physics can be checked against kinematics."""
    env = OmniRobotGoToBallEnv(**{**NOISELESS, **kwargs})
    env.task.distance_noise_floor_cm = 0.0
    return env


def rollout(env: gym.Env, seed: int, n: int = 40, options: dict | None = None) -> list[np.ndarray]:
    """Observations of ``n`` seeded random actions (the action draws are seeded too)."""
    obs, _ = env.reset(seed=seed, options=options)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(n):
        obs, *_ = env.step(env.action_space.sample())
        out.append(obs)
    return out


# ---------------------------------------------------------------------------- package and registry
def test_import_does_not_import_pybullet() -> None:
    code = "import sys, sb3_pwcq_envs; print('pybullet' in sys.modules or 'pybullet_utils' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_ids_registered_once_with_time_limit() -> None:
    importlib.reload(sb3_pwcq_envs)  # a second import must not re-register (no error, same spec)
    for env_id in (*sb3_pwcq_envs.KICKOFF_IDS, *sb3_pwcq_envs.ANY_BEARING_IDS):
        spec = gym.spec(env_id)
        assert spec.max_episode_steps == 200
        assert isinstance(spec.entry_point, str)
    assert gym.spec("OmniRobotGoToBallNonStationary-v0").kwargs["wheel_fault_after_episodes"] == 100


def test_spaces_and_pwcq_defaults() -> None:
    env = gym.make("OmniRobotGoToBall-v0")
    assert env.observation_space == gym.spaces.Box(
        np.array([0, -180], np.float32), np.array([600, 180], np.float32), dtype=np.float32
    )
    assert env.action_space == gym.spaces.MultiDiscrete([6, 24, 9])
    assert env.unwrapped.pwcq_defaults == {
        "bins": [[0, 50, 100, 200, 350, 600], list(range(-180, 181, 15))],
        "circular_actions": [False, True, False],
        "max_reward": 10.0,
    }
    env.close()


def test_gymnasium_and_sb3_env_checkers() -> None:
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make("OmniRobotGoToBall-v0", render_mode="rgb_array")
    gym_check(env.unwrapped)
    sb3_check(env.unwrapped, warn=True)
    env.close()


def test_time_limit_truncates_at_200() -> None:
    env = gym.make("OmniRobotGoToBall-v0")
    env.reset(seed=0, options={"ball_position": (-400.0, 0.0)})
    still = np.array([0, 0, 4])
    for i in range(200):
        _, reward, terminated, truncated, _ = env.step(still)
        assert reward == -1.0 and not terminated
        assert truncated == (i == 199)
    env.close()


# ---------------------------------------------------------------------------- determinism
def test_same_seed_fresh_instance_bit_identical() -> None:
    a, b = gym.make("OmniRobotGoToBall-v0"), gym.make("OmniRobotGoToBall-v0")
    ta, tb = rollout(a, 7), rollout(b, 7)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(ta, tb, strict=True))
    assert rollout(a, 8)[1].tobytes() != ta[1].tobytes()


def test_deterministic_after_episode_ending_in_contact() -> None:
    used, fresh = gym.make("OmniRobotGoToBall-v0"), gym.make("OmniRobotGoToBall-v0")
    # drive into the ball (placed sideways so it is not a success) and stop while touching it
    obs, _ = used.reset(seed=3, options={"ball_position": (0.0, 60.0)})
    for _ in range(15):
        obs, *_ = used.step(np.array([1, 6, 4]))  # 20 % speed to the left, no rotation
    assert obs[0] < 40.0  # robot and ball in contact (36 cm centre to centre)
    ta, tb = rollout(used, 11), rollout(fresh, 11)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(ta, tb, strict=True))


# ---------------------------------------------------------------------------- kinematics
def test_kinematics_round_trip() -> None:
    twist = np.array([0.7, -0.3, 1.1])
    np.testing.assert_allclose(forward_kinematics(inverse_kinematics(twist)), twist)
    np.testing.assert_allclose(FK_MATRIX @ IK_MATRIX, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("direction_idx", [0, 6, 9, 18])
def test_pure_translation_moves_straight(direction_idx: int) -> None:
    env = quiet_env()
    env.reset(seed=0, options={"ball_position": (-600.0, -500.0)})
    for _ in range(25):
        env.step(np.array([3, direction_idx, 4]))
    x, y, yaw = env.physics.robot_pose()
    heading = math.radians(15 * direction_idx)
    assert abs(yaw) < 1e-6
    assert math.hypot(x, y) > 0.8
    # perpendicular deviation from the commanded line
    assert abs(-math.sin(heading) * x + math.cos(heading) * y) < 1e-3
    env.close()


@pytest.mark.parametrize("wheel", [0, 1, 2])
def test_weak_wheel_turns_the_predicted_way(wheel: int) -> None:
    grips = np.ones(3)
    grips[wheel] = 0.6
    commanded = IK_MATRIX @ np.array([1.0, 0.0, 0.0])  # straight ahead
    predicted_omega = (FK_MATRIX @ (grips * commanded))[2]
    env = quiet_env()
    env.inject_wheel_fault(wheel, 0.6)
    env.reset(seed=0, options={"ball_position": (-600.0, -500.0)})
    for _ in range(10):
        env.step(np.array([3, 0, 4]))
    yaw = env.physics.robot_pose()[2]
    if abs(predicted_omega) < 1e-9:  # the wheel perpendicular to the motion: it drifts, no turn
        assert abs(yaw) < 1e-6
    else:
        assert np.sign(yaw) == np.sign(predicted_omega) and abs(yaw) > 0.01
    env.close()


def test_acceleration_limit_and_top_speed() -> None:
    env = quiet_env()
    env.reset(seed=0, options={"ball_position": (-600.0, 0.0)})
    env.step(np.array([5, 0, 4]))
    assert env.physics.robot_pose()[0] == pytest.approx(0.5 * C.MAX_LINEAR_ACCELERATION * 0.04**2, rel=0.3)
    for _ in range(30):
        env.step(np.array([5, 0, 4]))
    x0 = env.physics.robot_pose()[0]
    env.step(np.array([5, 0, 4]))
    assert (env.physics.robot_pose()[0] - x0) / 0.04 == pytest.approx(C.MAX_SPEED, rel=1e-3)
    env.close()


# ---------------------------------------------------------------------------- task
def test_reward_and_termination() -> None:
    env = quiet_env()
    stop = np.array([0, 0, 4])
    env.reset(seed=0, options={"ball_position": (45.0, 0.0)})
    obs, reward, terminated, truncated, _ = env.step(stop)
    assert obs[0] == pytest.approx(45.0, abs=0.5) and (reward, terminated, truncated) == (10.0, True, False)
    for position in [(70.0, 0.0), (45 * math.cos(0.5), 45 * math.sin(0.5))]:  # too far; 28.6 deg off
        env.reset(seed=0, options={"ball_position": position})
        _, reward, terminated, _, _ = env.step(stop)
        assert (reward, terminated) == (-1.0, False)
    env.close()


def test_success_sector_edges() -> None:
    ok = GoToBallTask.is_success
    assert ok(np.array([49.9, -15.0], np.float32)) and ok(np.array([0.0, 14.9], np.float32))
    assert not ok(np.array([49.9, 15.0], np.float32)) and not ok(np.array([50.0, 0.0], np.float32))


def test_success_pays_plus_ten_and_every_other_step_minus_one() -> None:
    """README: -1 per step; +10 and ``terminated`` on success (the task's reward, the env's and an episode's return)."""
    task = GoToBallTask()
    assert task.reward(np.array([30.0, 0.0], np.float32)) == (10.0, True)
    assert task.reward(np.array([30.0, 20.0], np.float32)) == (-1.0, False)  # near but not facing it
    assert task.reward(np.array([80.0, 0.0], np.float32)) == (-1.0, False)  # facing it but too far
    env = quiet_env()
    env.reset(seed=0, options={"ball_position": (95.0, 0.0)})
    rewards, terminated, info = [], False, {}
    while not terminated and len(rewards) < 50:
        _, reward, terminated, truncated, info = env.step(np.array([1, 0, 4]))  # 20 % speed straight at it
        rewards.append(reward)
    assert terminated and not truncated and info["is_success"]
    assert rewards[-1] == 10.0 and rewards[:-1] == [-1.0] * (len(rewards) - 1) and len(rewards) > 1
    assert sum(rewards) == 11.0 - len(rewards)
    env.close()


def perception_errors(env: OmniRobotGoToBallEnv, distance_cm: float, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Perceived minus true distance and angle of a ball at rest ``distance_cm`` to the left of a robot standing
    still, over ``n`` steps (seeded)."""
    env.reset(seed=0, options={"ball_position": (0.0, distance_cm)})
    errors = []
    for _ in range(n):
        obs, _, terminated, _, info = env.step(np.array([0, 0, 4]))  # speed 0, no rotation
        assert not terminated and info["distance_cm"] == pytest.approx(distance_cm, abs=1e-6)
        errors.append((obs[0] - info["distance_cm"], obs[1] - info["angle_deg"]))
    return np.array(errors).T


def test_distance_noise_grows_with_distance_and_angle_noise_does_not() -> None:
    """README: noise grows with distance. The distance's std is 0.5 cm + 2 % of it (constants.py): 2.5 cm at
    100 cm, 10.5 cm at 500 cm; the angle's is 1.5 deg at both. 400 seeded draws each: within 10 %."""
    env = OmniRobotGoToBallEnv()
    near_d, near_a = perception_errors(env, 100.0)
    far_d, far_a = perception_errors(env, 500.0)
    env.close()
    sigma = lambda d: C.DISTANCE_NOISE_FLOOR_CM + C.DISTANCE_NOISE_FRACTION * d  # noqa: E731
    assert (sigma(100.0), sigma(500.0)) == pytest.approx((2.5, 10.5))
    assert near_d.std() == pytest.approx(2.5, rel=0.1) and far_d.std() == pytest.approx(10.5, rel=0.1)
    assert far_d.std() / near_d.std() == pytest.approx(4.2, rel=0.15)
    assert abs(near_d.mean()) < 0.5 and abs(far_d.mean()) < 2.0  # unbiased
    assert near_a.std() == pytest.approx(1.5, rel=0.1) and far_a.std() == pytest.approx(1.5, rel=0.1)
    quiet = quiet_env()
    assert np.abs(perception_errors(quiet, 500.0, n=20)).max() < 1e-3  # the noise is all the camera's
    quiet.close()


def test_perceive_scales_its_draws_by_the_distance() -> None:
    task = GoToBallTask(distance_noise_fraction=0.02, distance_noise_floor_cm=0.5, angle_noise_deg=1.5)
    # one standard-normal draw of +1 moves the reading by one std: 0.5 + 0.02 d
    assert task.perceive(100.0, 10.0, 1.0, 0.0)[0] == pytest.approx(102.5)
    assert task.perceive(500.0, 10.0, 1.0, 0.0)[0] == pytest.approx(510.5)
    assert task.perceive(500.0, 10.0, -2.0, 1.0).tolist() == pytest.approx([479.0, 11.5])
    assert task.perceive(595.0, 0.0, 3.0, 0.0)[0] == C.CAMERA_RANGE_CM  # clipped to the camera's range
    assert task.perceive(0.5, 0.0, -3.0, 0.0)[0] == 0.0  # ... and at zero, never negative
    # angles wrap to [-180, 180): 179.9 + 1.5 → -178.6; one that float32 rounds up to 180 reads -180
    assert task.perceive(100.0, 179.9, 0.0, 1.0)[1] == pytest.approx(-178.6, abs=1e-4)
    assert task.perceive(100.0, -179.9, 0.0, -1.0)[1] == pytest.approx(178.6, abs=1e-4)
    assert task.perceive(100.0, 179.999999, 0.0, 0.0).tolist() == [100.0, -180.0]


def test_each_wheel_delivers_grip_times_battery_times_one_plus_its_noise() -> None:
    """README: each wheel delivers ``grip_i x battery x (1 + noise)`` of its command; the base's twist is the forward
    kinematics of the delivered speeds. Known draws, so the values are exact."""
    robot = OmniRobot(actuator_noise=0.05)
    robot.set_grip(1, 0.6)
    robot.battery = 0.9
    action = (3, 4, 6)  # 60 % speed, 60 deg, +10 % rotation
    commanded = np.asarray(robot._wheel_lists[3][4][6])
    np.testing.assert_allclose(
        commanded, IK_MATRIX @ command_twist(60.0, 60.0, 10.0), atol=1e-12
    )  # the lookup is the inverse kinematics
    draws = np.array([0.5, -2.0, 1.5])  # none is ±1, so a draw divided instead of multiplied shows
    target = robot.command(action, *draws.tolist())
    delivered = commanded * np.array([1.0, 0.6, 1.0]) * 0.9 * (1.0 + 0.05 * draws)
    np.testing.assert_allclose(target, FK_MATRIX @ delivered, atol=1e-12)
    assert robot.target == target
    quiet = OmniRobot(actuator_noise=0.0)
    np.testing.assert_allclose(quiet.command(action, 5.0, -5.0, 5.0), command_twist(60.0, 60.0, 10.0), atol=1e-12)


def test_reset_options_and_camera_range() -> None:
    env = quiet_env()
    obs, info = env.reset(seed=0)
    assert info["distance_cm"] == pytest.approx(250.0, abs=0.5)
    obs, _ = env.reset(seed=0, options={"ball_position": (0.0, 100.0)})
    assert obs[0] == pytest.approx(100.0, abs=0.5) and obs[1] == pytest.approx(90.0, abs=0.1)
    obs, _ = env.reset(seed=0, options={"ball_position": (700.0, 0.0)})
    assert obs[0] == 600.0
    distances = [env.reset(seed=s, options={"ball_within_cm": 400})[1]["distance_cm"] for s in range(200)]
    assert min(distances) >= 60.0 and max(distances) <= 400.5
    # uniform over the ring's area: the median radius is sqrt((60^2 + 400^2) / 2) = 286 cm
    assert np.median(distances) == pytest.approx(286.0, abs=25.0)
    with pytest.raises(ValueError, match="outside the field"):
        env.reset(options={"ball_position": (5000.0, 0.0)})
    env.close()


def test_invalid_action_raises() -> None:
    env = gym.make("OmniRobotGoToBall-v0")
    env.reset(seed=0)
    for bad in ([6, 0, 0], [0, 24, 0], [0, 0, 9], [-1, 0, 0], [0.5, 1.0, 2.0], [1, 2], 7):
        with pytest.raises(ValueError, match="action"):
            env.unwrapped.step(bad)
    env.unwrapped.step([1, 2, 3])  # a list of ints is fine
    env.close()


# ---------------------------------------------------------------------------- the two tasks' starts
def start_poses(env_id: str, n: int, **kwargs) -> tuple[np.ndarray, np.ndarray]:
    """``n`` consecutive resets: the robot's start poses (x m, y m, yaw rad) and the ball's positions (m)."""
    env = gym.make(env_id, **kwargs)
    poses, balls = [], []
    for episode in range(n):
        env.reset(seed=7 if episode == 0 else None)
        poses.append(env.unwrapped.physics.robot_pose())
        balls.append(env.unwrapped.physics.ball_position())
    env.close()
    return np.array(poses), np.array(balls)


def test_kickoff_start_one_ball_place_and_the_reset_error() -> None:
    poses, balls = start_poses("OmniRobotKickoff-v0", 300)
    bearing = math.radians(C.KICKOFF_BALL_BEARING_DEG)
    expected_ball = 2.5 * np.array([math.cos(bearing), math.sin(bearing)])
    np.testing.assert_allclose(balls, np.tile(expected_ball, (300, 1)), atol=1e-6)  # the ball never moves
    # the robot: about the spot and the kick-off heading, by the reset's error (std of 300 draws: +-8 %)
    np.testing.assert_allclose(poses.mean(axis=0), 0.0, atol=0.04)
    np.testing.assert_allclose(poses[:, :2].std(axis=0), C.KICKOFF_START_ERROR_CM / 100.0, rtol=0.15)
    assert np.degrees(poses[:, 2].std()) == pytest.approx(C.KICKOFF_START_ERROR_DEG, rel=0.15)
    env = gym.make("OmniRobotKickoff-v0")
    distances = [env.reset(seed=s)[1]["distance_cm"] for s in range(100)]
    env.close()
    assert np.mean(distances) == pytest.approx(250.0, abs=5.0) and 0 < np.std(distances) < 25.0


def test_kickoff_start_without_error_and_with_options() -> None:
    poses, _ = start_poses("OmniRobotKickoff-v0", 3, start_position_noise_cm=0.0, start_heading_noise_deg=0.0)
    np.testing.assert_allclose(poses, 0.0, atol=1e-9)
    env = gym.make("OmniRobotKickoff-v0")
    # the demonstrations' placement and an explicit ball position start the robot exactly at the spot
    for options in ({"ball_within_cm": 400}, {"ball_position": (0.0, 100.0)}):
        env.reset(seed=3, options=options)
        np.testing.assert_allclose(env.unwrapped.physics.robot_pose(), 0.0, atol=1e-9)
    env.close()


def test_any_bearing_start_keeps_its_uniform_bearing() -> None:
    poses, balls = start_poses("OmniRobotGoToBall-v0", 200)
    np.testing.assert_allclose(poses, 0.0, atol=1e-9)
    np.testing.assert_allclose(np.hypot(balls[:, 0], balls[:, 1]), 2.5, atol=1e-6)
    bearings = np.degrees(np.arctan2(balls[:, 1], balls[:, 0]))
    assert np.histogram(bearings, bins=4, range=(-180, 180))[0].min() > 30  # every quadrant, ~50 each


def test_reset_error_needs_the_kickoff_start_and_is_a_std() -> None:
    with pytest.raises(ValueError, match="kick-off start"):
        OmniRobotGoToBallEnv(start_position_noise_cm=5.0)
    with pytest.raises(ValueError, match=">= 0"):
        OmniRobotGoToBallEnv(ball_bearing_deg=90.0, start_heading_noise_deg=-1.0)


def test_kickoff_constants_are_what_the_rules_choose_from_the_committed_data() -> None:
    """benchmarks/calibration/kickoff_start.py's rules, applied to its committed measurements, give the registered
    ids."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    kickoff_start = importlib.import_module("calibration.kickoff_start")
    data = ROOT / "docs" / "results" / "data"
    bearing, scale = kickoff_start.chosen_start(json.loads((data / kickoff_start.CALIBRATION).read_text()))
    assert (bearing, 10 * scale, 10 * scale) == (
        C.KICKOFF_BALL_BEARING_DEG,
        C.KICKOFF_START_ERROR_CM,
        C.KICKOFF_START_ERROR_DEG,
    )
    assert kickoff_start.chosen_grip(json.loads((data / kickoff_start.FAULT).read_text())) == C.KICKOFF_FAULT_GRIP
    kwargs = gym.spec("OmniRobotKickoffNonStationary-v0").kwargs
    assert kwargs["fault_grip"] == C.KICKOFF_FAULT_GRIP and kwargs["ball_bearing_deg"] == C.KICKOFF_BALL_BEARING_DEG


def test_kickoff_non_stationary_id_has_the_milder_fault() -> None:
    env = gym.make("OmniRobotKickoffNonStationary-v0")
    for _ in range(101):
        env.reset(seed=0)
    assert min(env.unwrapped.robot.grips) == C.KICKOFF_FAULT_GRIP and env.unwrapped.robot.battery_drain > 0
    env.close()


# ---------------------------------------------------------------------------- non-stationarity
def test_battery_fades_across_episodes_and_recharges() -> None:
    env = gym.make("OmniRobotGoToBall-v0", battery_drain=0.01)
    levels = []
    for episode in range(3):
        env.reset(seed=episode)
        for _ in range(20):
            _, _, _, _, info = env.step(np.array([5, 0, 4]))
        levels.append(info["battery"])
    assert levels[0] < 1.0 and levels[1] < levels[0] and levels[2] < levels[1]
    env.reset(seed=0)
    assert env.unwrapped.battery == levels[2]  # reset() does not recharge
    env.unwrapped.recharge()
    assert env.unwrapped.battery == 1.0
    env.close()


def test_weaker_battery_drives_slower() -> None:
    env = quiet_env()
    env.robot.battery = 0.5
    env.reset(seed=0, options={"ball_position": (-600.0, 0.0)})
    for _ in range(40):
        env.step(np.array([5, 0, 4]))
    x0 = env.physics.robot_pose()[0]
    env.step(np.array([5, 0, 4]))
    assert (env.physics.robot_pose()[0] - x0) / 0.04 == pytest.approx(0.5 * C.MAX_SPEED, rel=1e-3)
    env.close()


def test_default_fault_drifts_right() -> None:
    env = quiet_env()
    env.inject_wheel_fault()
    env.reset(seed=0, options={"ball_position": (-600.0, 500.0)})
    for _ in range(20):
        env.step(np.array([3, 0, 4]))  # straight ahead, no rotation
    x, y, yaw = env.physics.robot_pose()
    assert x > 0.5 and y < -0.02 and yaw < -0.05  # drifted and turned right (clockwise)
    env.close()


def test_wheel_fault_after_episodes_and_on_demand() -> None:
    env = gym.make("OmniRobotGoToBall-v0", wheel_fault_after_episodes=2, fault_wheel=1)
    u = env.unwrapped
    env.reset(seed=0)
    env.reset()
    assert u.robot.grips == (1.0, 1.0, 1.0)
    env.reset()
    assert u.robot.grips == (1.0, C.FAULT_GRIP, 1.0)
    u.repair_wheels()
    assert u.robot.grips == (1.0, 1.0, 1.0)
    u.inject_wheel_fault(2, 0.3)
    assert u.robot.grips == (1.0, 1.0, 0.3)
    env.close()


def test_non_stationary_id() -> None:
    env = gym.make("OmniRobotGoToBallNonStationary-v0")
    u = env.unwrapped
    assert u.robot.battery_drain > 0
    for _ in range(101):
        env.reset(seed=0)
    assert min(u.robot.grips) == C.FAULT_GRIP
    env.close()


# ---------------------------------------------------------------------------- process and resources
def test_many_envs_in_one_process_are_independent() -> None:
    envs = [gym.make("OmniRobotGoToBall-v0") for _ in range(3)]
    ids = {e.unwrapped.physics.client_id for e in envs}
    assert len(ids) == 3
    alone = rollout(gym.make("OmniRobotGoToBall-v0"), 5, n=20)
    # interleave: every env steps between the steps of the others
    for i, e in enumerate(envs):
        e.reset(seed=5 if i == 0 else 100 + i)
        e.action_space.seed(5 if i == 0 else 100 + i)
    mixed = [alone[0]]
    for _ in range(20):
        for i, e in enumerate(envs):
            obs, *_ = e.step(e.action_space.sample())
            if i == 0:
                mixed.append(obs)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(alone, mixed, strict=True))
    for e in envs:
        e.close()


def _make_env() -> gym.Env:
    import sb3_pwcq_envs  # noqa: F401  (the subprocess must register the ids itself)

    return gym.make("OmniRobotGoToBall-v0")


@pytest.mark.slow
def test_subproc_vec_env() -> None:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = SubprocVecEnv([_make_env, _make_env])
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (2, 2)
    actions, _ = sb3_pwcq_envs.ExpertController(venv).predict(obs)
    obs, rewards, _dones, infos = venv.step(actions)
    assert obs.shape == (2, 2) and rewards.shape == (2,) and len(infos) == 2
    venv.close()


def test_close_releases_client() -> None:
    env = gym.make("OmniRobotGoToBall-v0")
    env.reset(seed=0)
    physics = env.unwrapped.physics
    assert physics.is_connected()
    env.close()
    assert not physics.is_connected()
    env.close()  # twice is harmless


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.slow
def test_thousand_resets_without_memory_growth() -> None:
    env = gym.make("OmniRobotGoToBall-v0")
    for _ in range(100):  # warm up allocator pools
        env.reset()
    before = _rss_mb()
    for _ in range(1000):
        env.reset()
    assert _rss_mb() - before < 5.0
    env.close()


# ---------------------------------------------------------------------------- rendering
def test_rgb_array_render() -> None:
    env = gym.make("OmniRobotGoToBall-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 3  # floor, robot, marker, ball
    env.close()
    blind = gym.make("OmniRobotGoToBall-v0")
    blind.reset(seed=0)
    assert blind.render() is None
    blind.close()
