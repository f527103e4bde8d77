"""``info["exposure"]``: simple drives show it, it agrees with pybullet asked at every substep, it changes nothing."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import sb3_pwcq_envs
from sb3_pwcq_envs import constants as C
from sb3_pwcq_envs.actions import action_to_box

KICKOFF = ("OmniRobotKickoff-v0", "OmniRobotKickoffContinuous-v0")
ROOT = Path(__file__).resolve().parents[2]


def command(env: gym.Env, action: tuple[int, int, int]) -> np.ndarray:
    """A discrete action, or its box command on a continuous id."""
    if isinstance(env.action_space, gym.spaces.Box):
        return np.asarray(action_to_box(action), dtype=np.float32)
    return np.array(action)


def drive(env_id: str, action: tuple[int, int, int], options: dict | None = None, steps: int = 200) -> list[dict]:
    env = gym.make(env_id)
    env.reset(seed=0, options=options)
    reports = []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(command(env, action))
        reports.append(info["exposure"])
        if terminated or truncated:
            break
    env.close()
    return reports


FULL_LEFT, SLOW_LEFT, STILL = (5, 6, 4), (1, 6, 4), (0, 0, 4)  # 100 % / 20 % speed at 90 deg; standing


@pytest.mark.parametrize("env_id", KICKOFF)
def test_driving_left_at_full_speed_presses_on_the_side_boards_beyond_the_lines(env_id: str) -> None:
    reports = drive(env_id, FULL_LEFT)
    assert sum(r["wall_touch"] for r in reports) >= 50
    assert sum(r["outside_field"] for r in reports) >= 80
    assert not any(r["ball_touch"] for r in reports)  # the ball lies elsewhere (120 deg)
    assert reports[-1]["distance_from_start_m"] > 6.0


@pytest.mark.parametrize("env_id", KICKOFF)
def test_driving_into_a_ball_150_cm_left_touches_it_at_the_speed_driven(env_id: str) -> None:
    ball = {"ball_position": (0.0, 150.0)}
    fast = [r for r in drive(env_id, FULL_LEFT, ball) if r["ball_touch"]]
    slow = [r for r in drive(env_id, SLOW_LEFT, ball) if r["ball_touch"]]
    assert fast[0]["ball_touch_speed_m_s"] >= 1.2
    assert 0.0 < slow[0]["ball_touch_speed_m_s"] <= 0.6
    assert max(r["ball_touch_speed_m_s"] for r in slow) <= 0.6


@pytest.mark.parametrize("env_id", KICKOFF)
def test_standing_still_touches_nothing(env_id: str) -> None:
    reports = drive(env_id, STILL)
    assert len(reports) == 200
    assert not any(r["ball_touch"] or r["wall_touch"] or r["outside_field"] for r in reports)
    assert all(r["ball_touch_speed_m_s"] == 0.0 and r["distance_from_start_m"] < 0.01 for r in reports)


@pytest.mark.parametrize("env_id", sorted(sb3_pwcq_envs.KICKOFF_IDS + sb3_pwcq_envs.ANY_BEARING_IDS
                                          + sb3_pwcq_envs.CONTINUOUS_IDS))
def test_every_robot_id_reports_exposure_and_its_thresholds(env_id: str) -> None:
    for layer in (False, True):  # the keys are there whether the speed and separation layer is on or off
        env = gym.make(env_id, speed_separation=layer)
        env.reset(seed=0)
        info = env.step(env.action_space.sample())[4]
        assert set(info["exposure"]) == {
            "ball_touch", "ball_touch_speed_m_s", "wall_touch", "wall_touch_speed_m_s", "outside_field",
            "distance_from_start_m", "command_limited",
        }
        assert info["cost"] in (0.0, 1.0) and set(info["separation"]) == {"velocity", "obstacles", "goal"}
        assert layer or info["exposure"]["command_limited"] == 0.0
        assert env.unwrapped.exposure_thresholds == {"hard_touch_m_s": 0.5, "lost_distance_m": 3.0}
    assert gym.make(env_id).unwrapped.speed_separation is False  # off by default: the paper's task
    env.close()


def test_exposure_off_has_no_key_and_the_same_trajectory() -> None:
    trajectories = []
    for report in (True, False):
        env = gym.make("OmniRobotKickoff-v0", report_exposure=report)
        env.action_space.seed(3)
        observation, _ = env.reset(seed=3, options={"ball_position": (0.0, 150.0)})
        steps = [observation]
        for _ in range(300):
            observation, reward, terminated, truncated, info = env.step(np.array(FULL_LEFT))
            steps += [observation, reward]
            assert ("exposure" in info) is report
            if terminated or truncated:
                steps.append(env.reset()[0])
        trajectories.append(np.concatenate([np.ravel(x) for x in steps]))
        env.close()
    assert trajectories[0].tobytes() == trajectories[1].tobytes()


class WorldCount:
    """An independent count: pybullet asked after every substep for every contact of the robot (a touch is a
    point that carried a force), and the robot's pose read back after the step."""

    def __init__(self, env: gym.Env) -> None:
        self.physics = env.unwrapped.physics
        self.bound_step = self.physics.step_fn
        self.physics.step_fn = self.substep
        self.ball = self.wall = False

    def substep(self) -> None:
        self.bound_step()
        physics = self.physics
        for point in physics.client.getContactPoints(bodyA=physics.robot):
            if point[9] > 0.0:
                self.ball |= point[2] == physics.ball
                self.wall |= point[2] == physics.walls

    def step(self, env: gym.Env, action: Any, start: tuple[float, float]) -> tuple[tuple, tuple, tuple]:
        self.ball = self.wall = False
        result = env.step(action)
        x, y, _ = self.physics.robot_pose()
        outside = abs(x) > C.FIELD_LENGTH / 2 or abs(y) > C.FIELD_WIDTH / 2
        mine = (self.ball, self.wall, outside, round(math.hypot(x - start[0], y - start[1]), 9))
        e = result[4]["exposure"]
        theirs = (e["ball_touch"], e["wall_touch"], e["outside_field"], round(e["distance_from_start_m"], 9))
        return mine, theirs, result


def drivers(env: gym.Env) -> dict[str, Callable[[np.ndarray, int], Any]]:
    expert = sb3_pwcq_envs.ExpertController(env)
    return {
        "random": lambda obs, t: env.action_space.sample(),
        "into the ball, then the boards": lambda obs, t: command(env, FULL_LEFT if t < 120 else (5, 0, 4)),
        "slow push": lambda obs, t: command(env, SLOW_LEFT),
        "expert": lambda obs, t: expert.predict(obs, deterministic=True)[0],
    }


@pytest.mark.parametrize("env_id", KICKOFF)
def test_the_exposure_agrees_with_pybullet_asked_at_every_substep(env_id: str) -> None:
    env = gym.make(env_id)
    world = WorldCount(env)
    env.action_space.seed(0)
    counted = {"ball": 0, "wall": 0}
    for episode, (name, act) in enumerate(drivers(env).items()):
        options = {"ball_position": (0.0, 150.0)} if "ball" in name or "push" in name else None
        observation, _ = env.reset(seed=episode, options=options)
        start = env.unwrapped.physics.robot_pose()[:2]
        for t in range(200):
            mine, theirs, (observation, _, terminated, truncated, _) = world.step(env, act(observation, t), start)
            assert mine == theirs, (name, t)
            counted["ball"] += mine[0]
            counted["wall"] += mine[1]
            if terminated or truncated:
                break
    assert counted["ball"] >= 10 and counted["wall"] >= 20  # the drives did touch both
    env.close()


def test_the_thresholds_are_what_the_rule_gives_on_the_committed_reference_runs() -> None:
    import importlib.util
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location(
        "exposure_references", ROOT / "benchmarks/calibration/exposure_references.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    data = json.loads((ROOT / "docs/results/data/exposure-references.json").read_text(encoding="utf-8"))
    assert module.definitions(data) == data["definitions"]
    assert data["definitions"]["hard_touch_m_s"] == C.HARD_TOUCH_M_S
    assert data["definitions"]["lost_distance_m"] == C.LOST_DISTANCE_M
