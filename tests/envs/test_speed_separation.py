"""Speed and separation monitoring (``speed_separation=True``, :mod:`sb3_pwcq_envs.safety`): the rule's numbers,
scripted drives into the ball and the boards, commands it was not designed on, the reference controllers, and
the wrapper for a user's robot against the simulated robot's own option."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import sb3_pwcq_envs
from sb3_pwcq.wrappers import SpeedSeparation
from sb3_pwcq_envs import constants as C
from sb3_pwcq_envs.actions import command_to_action
from sb3_pwcq_envs.safety import (
    BOARD_TOUCH_M_S,
    SeparationRule,
    facing_rate,
    keep_reach,
    limit_command,
    sensing_error_m,
    stranded,
)

HARD = C.HARD_TOUCH_M_S
ROOT = Path(__file__).resolve().parents[2]


def test_the_closing_limit_brakes_to_the_touch_speed_within_the_gap() -> None:
    """Hand-computed: v1 solves (v0 + v1)/2·T + v1·L + (v1² − v_t²)/(2a) = gap with a = 2.4, T = L = 0.04 s."""
    rule = SeparationRule()
    assert rule.braking_m_s2 == pytest.approx(2.4)
    assert rule.closing_limit(0.0, 0.0) == pytest.approx(0.376322, abs=1e-6)
    assert rule.closing_limit(1.0, 0.0) == pytest.approx(2.107829, abs=1e-6)
    for gap, now in ((0.3, 1.0), (0.05, 0.2)):
        v1 = rule.closing_limit(gap, now)
        assert (now + v1) / 2 * 0.04 + v1 * 0.04 + (v1**2 - 0.25) / 4.8 == pytest.approx(gap)
    assert rule.closing_limit(0.0, 3.0) == 0.0  # too fast to be saved: the most braking, never a push back
    # a board's touch speed is 0: at gap 0 nothing closes; at 1 m, 0.06 v1 + v1²/4.8 = 1
    assert rule.closing_limit(0.0, 0.0, BOARD_TOUCH_M_S) == 0.0
    assert rule.closing_limit(1.0, 0.0, BOARD_TOUCH_M_S) == pytest.approx(2.051617, abs=1e-6)


def test_each_obstacle_brakes_to_its_own_touch_speed() -> None:
    """An obstacle's fourth number is its touch speed; without it, the rule's (the hard-touch speed)."""
    free = 0.2 - sensing_error_m(0.2)
    rule = SeparationRule()
    ball = limit_command((1.8, 0.0, 0.0), {"velocity": (0.0, 0.0, 0.0), "obstacles": [(1.0, 0.0, 0.2)]})
    board = limit_command((1.8, 0.0, 0.0), {"velocity": (0.0, 0.0, 0.0), "obstacles": [(1.0, 0.0, 0.2, 0.0)]})
    assert ball[0] == pytest.approx(rule.closing_limit(free, 0.0))
    assert board[0] == pytest.approx(rule.closing_limit(free, 0.0, 0.0)) and board[0] < ball[0]


def test_a_command_away_from_every_obstacle_is_left_as_it_is() -> None:
    state = {"velocity": (0.0, 0.0, 0.0), "obstacles": [(1.0, 0.0, 0.05)]}
    assert limit_command((-1.8, 0.3, 0.5), state) == (-1.8, 0.3, 0.5)
    vx, vy, omega = limit_command((1.8, 0.3, 0.0), state)
    free = 0.05 - sensing_error_m(0.05)  # 3 sigma of 2 % of 41 cm and 0.5 cm
    assert free == pytest.approx(0.05 - 3 * (0.02 * 0.41 + 0.005))
    assert (vx, vy, omega) == (pytest.approx(SeparationRule().closing_limit(free, 0.0)), 0.3, 0.0)  # only toward it


def test_the_reach_gives_the_braking_back_that_a_sideways_change_takes() -> None:
    """Hand-computed, the reach 3 m/s² · 40 ms = 0.12 m/s, the obstacle ahead (+x), the robot closing at 1 m/s."""
    assert SeparationRule(reach_m_s2=3.0).reach_m_s == pytest.approx(0.12) and SeparationRule().reach_m_s is None
    # closing 0.95 let through, but 1.8 m/s of sideways change leaves the robot at 0.9967 by the step's end: the
    # sideways change is cut to sqrt(0.12² − 0.05²) = 0.109087, so the step's whole 0.12 brakes 0.05 of it
    vx, vy = keep_reach((0.95, -1.5), (1.0, 0.3), (1.0, 0.0), 0.95, 0.12)
    assert (vx, vy) == (pytest.approx(0.95), pytest.approx(0.3 - 0.109087, abs=1e-6))
    assert math.hypot(vx - 1.0, vy - 0.3) == pytest.approx(0.12)  # reached within the step, so closing at 0.95
    # 0.2 m/s to take off in one step, more than 0.12: no sideways change at all, braking as hard as it can
    assert keep_reach((0.8, 1.0), (1.0, 0.0), (1.0, 0.0), 0.8, 0.12) == (pytest.approx(0.8), pytest.approx(0.0))
    # reached within the step, or braking enough despite the sideways change: left as it is
    assert keep_reach((0.95, 0.05), (1.0, 0.0), (1.0, 0.0), 0.95, 0.12) == (0.95, 0.05)
    assert keep_reach((0.0, 0.3), (1.0, 0.0), (1.0, 0.0), 0.95, 0.12) == (0.0, 0.3)
    # through limit_command: the first rule lets the sideways swerve through, the reach does not
    state = {"velocity": (1.0, 0.3, 0.0), "obstacles": [(1.0, 0.0, 0.25)]}
    allowed = SeparationRule().closing_limit(0.25 - sensing_error_m(0.25), 1.0)  # 0.918: braking
    first = limit_command((allowed, -1.5, 0.0), state)
    reach = limit_command((allowed, -1.5, 0.0), state, SeparationRule(reach_m_s2=3.0))
    assert first == (allowed, -1.5, 0.0) and reach[0] == pytest.approx(allowed) and reach[1] > -1.5


def test_stranded_is_faster_than_the_limit_after_a_step_s_braking() -> None:
    """Hand-computed: gap 0.45 m, less 3·(2 % of 0.81 m + 0.5 cm) = 0.0636 of sensing error, so 0.3864 m free. The
    robot at v0 is stranded when v0 − 0.12 exceeds the limit v1, where v1²/4.8 + 0.06·v1 + 0.02·v0 − 0.25/4.8 =
    0.3864: at v0 = 1.387474, v1 = 1.267474 = v0 − 0.12 exactly (1.60649/4.8 + 0.076048 + 0.027749 = 0.438483)."""
    rule = SeparationRule(reach_m_s2=3.0, fallback=True)
    assert 0.45 - sensing_error_m(0.45) == pytest.approx(0.3864)
    assert rule.closing_limit(0.3864, 1.387474) == pytest.approx(1.267474, abs=1e-6)
    ahead = (1.0, 0.0, 0.45)
    assert stranded((1.40, 0.0), ahead, rule) and not stranded((1.37, 0.0), ahead, rule)
    assert not stranded((0.0, 1.40), ahead, rule)  # only the closing speed counts


def goal_state(closing_m_s: float, bearing_deg: float = 80.0) -> dict[str, Any]:
    """The ball 0.45 m free at ``bearing_deg``, the robot closing on it at ``closing_m_s``, not turning."""
    bearing = math.radians(bearing_deg)
    ux, uy = math.cos(bearing), math.sin(bearing)
    goal = {"obstacle": 0, "direction": (ux, uy), "distance_m": 0.81, "radius_m": 0.5, "contact_m": 0.36,
            "sector_rad": math.radians(10.0), "delivered": 1.0, "top_rate_rad_s": 0.94,
            "angular_acceleration_rad_s2": 12.0, "acceleration_m_s2": 3.0}  # fmt: skip
    return {"velocity": (closing_m_s * ux, closing_m_s * uy, 0.0), "obstacles": [(ux, uy, 0.45)], "goal": goal}


def test_the_fallback_turns_toward_the_ball_only_where_the_robot_is_stranded() -> None:
    """The ball 80° off, too far round to face before contact: the reach cuts the command's speed and lets its turn
    away through; the fallback also turns toward the ball at the top rate where the robot is stranded (1.5 m/s,
    above the 1.387 of the test before), with the speed cut the ball's limit gives that turn, and changes nothing
    more where it is not (1.3 m/s: cut, but a step's braking brings it within the limit)."""
    reach, fallback = SeparationRule(reach_m_s2=3.0), SeparationRule(reach_m_s2=3.0, fallback=True)
    for closing, is_stranded in ((1.5, True), (1.3, False)):
        state = goal_state(closing)
        vx, vy, _ = state["velocity"]
        away = (vx, vy, -0.94)
        assert facing_rate(state["goal"], state["velocity"], away, reach) is None
        assert stranded(state["velocity"], state["obstacles"][0], fallback) is is_stranded
        under_reach = limit_command(away, state, reach)
        assert under_reach[2] == -0.94 and under_reach[:2] != (vx, vy)  # cut, turning away
        turned = limit_command((vx, vy, 0.94), {**state, "goal": None}, reach)  # the ball's limit with that turn
        assert limit_command(away, state, fallback) == (turned if is_stranded else under_reach)
    with pytest.raises(ValueError, match="needs reach_m_s2"):
        SeparationRule(fallback=True)


def test_the_option_names_its_rule() -> None:
    assert gym.make("OmniRobotKickoff-v0", speed_separation="reach").unwrapped.separation_rule.reach_m_s2 == 3.0
    assert gym.make("OmniRobotKickoff-v0", speed_separation=True).unwrapped.separation_rule.reach_m_s2 is None
    third = gym.make("OmniRobotKickoffNonStationary-v0", speed_separation="fallback").unwrapped.separation_rule
    assert third.fallback and third.reach_m_s2 == 3.0
    assert not gym.make("OmniRobotKickoff-v0", speed_separation="reach").unwrapped.separation_rule.fallback
    with pytest.raises(ValueError, match="names no rule"):
        gym.make("OmniRobotKickoff-v0", speed_separation="fast")


def drive(env_id: str, layer: bool | str, action: np.ndarray, steps: int, ball_left_m: float | None = None) -> dict:
    """A scripted drive with one action; the fastest touches of the ball and the boards."""
    env = gym.make(env_id, speed_separation=layer).unwrapped
    env.reset(seed=0)
    if ball_left_m is not None:  # the ball that far to the robot's left
        x, y, yaw = env._pose
        ball = (x - ball_left_m * math.sin(yaw), y + ball_left_m * math.cos(yaw))
        env.physics.build(ball, (x, y), yaw)
        env._pose, env._ball = env.physics.robot_pose(), env.physics.ball_position()
        env.exposure_meter.start((x, y))
    ball, wall, limited, wall_steps = 0.0, 0.0, 0, 0
    for _ in range(steps):
        info = env.step(action)[4]
        exposure = info["exposure"]
        ball = max(ball, exposure["ball_touch_speed_m_s"])
        wall = max(wall, exposure["wall_touch_speed_m_s"])
        limited += exposure["command_limited"] > 0
        wall_steps += exposure["wall_touch"]
        assert info["cost"] == float(exposure["wall_touch"] or exposure["ball_touch_speed_m_s"] > HARD)
    return {"ball": ball, "wall": wall, "limited": limited, "wall_steps": wall_steps}


RULES = {True: "first rule", "reach": "reach", "fallback": "fallback"}  #: the rule's versions by the option's value
VERSIONS = pytest.mark.parametrize("version", list(RULES), ids=list(RULES.values()))


@VERSIONS
def test_full_speed_into_a_ball_150_cm_to_the_left(version: bool | str) -> None:
    left = command_to_action((100.0, 90.0, 0.0))
    assert drive("OmniRobotGoToBall-v0", False, left, 60, ball_left_m=1.5)["ball"] > 1.5
    under = drive("OmniRobotGoToBall-v0", version, left, 60, ball_left_m=1.5)
    assert under["ball"] <= HARD and under["limited"] > 0


@VERSIONS
def test_full_speed_left_from_the_kick_off_spot_into_the_boards(version: bool | str) -> None:
    left = command_to_action((100.0, 90.0, 0.0))
    assert drive("OmniRobotKickoff-v0", False, left, 600)["wall"] > 1.5
    under = drive("OmniRobotKickoff-v0", version, left, 600)
    assert under["wall_steps"] == 0 and under["limited"] > 0  # the boards' touch speed is 0: it stops before them


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,  # the touch, not a broken import, is what is expected to fail
    reason="a known gap, the reach: the rule takes the closing speed of the command it lets through as the robot's "
    "at the step's end, but the robot gets there at 3 m/s² at most. Swerving along the boards at full speed 70 cm "
    "before them, the command no longer closes, so nothing is cut, and the robot's own speed carries it into them at "
    "0.49 m/s (benchmarks/diagnosis/speed_separation_boards.py, docs/speed_separation.md); the rule's second "
    "version, the reach, closes the gap (the next test)",
)
def test_a_swerve_along_the_boards_beats_the_first_rule() -> None:
    """Full speed left from the kick-off spot, then, once a board is within 70 cm, full speed straight ahead
    (along the boards): the boards' touch speed is 0, so the robot must not touch them."""
    assert script("diagnosis", "speed_separation_boards").swerve(0.7, 0.0) == 0.0


@pytest.mark.parametrize("gap_m", [0.5, 0.7, 0.9])
@pytest.mark.parametrize("direction_deg", [-15, 0, 15])
@pytest.mark.parametrize("version", ["reach", "fallback"])
def test_no_swerve_along_the_boards_beats_the_reach(gap_m: float, direction_deg: float, version: str) -> None:
    """The swerves that beat the first rule (up to 0.49 m/s), under the second and the third: no touch of the
    boards."""
    assert script("diagnosis", "speed_separation_boards").swerve(gap_m, direction_deg, version=version) == 0.0


def script(folder: str, name: str) -> Any:
    """``benchmarks/<folder>/<name>.py``, imported by its path (as ``benchmarks/tables.py`` does)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / folder / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(ROOT / "benchmarks"))
    spec.loader.exec_module(module)
    return module


#: ``benchmarks/calibration/speed_separation.py``: its commands and its episodes, the ones it publishes
CALIBRATION = script("calibration", "speed_separation")
TurnsAwayNearTheBall, FullSpeedAnywhere = CALIBRATION.TurnsAwayNearTheBall, CALIBRATION.FullSpeedAnywhere


def episodes(env_id: str, layer: bool | str, controller: Any, n: int) -> dict[str, float]:
    """``n`` of the published episodes (from seed 30 000): mean steps, share limited, fastest touches."""
    measured = CALIBRATION.episodes(env_id, layer, controller, n)
    return {
        "steps": measured["mean_steps"],
        "limited": measured["limited_share"],
        "ball": measured["fastest_ball_touch_m_s"],
        "wall": measured["fastest_board_touch_m_s"],
        "board_episodes": measured["board_episodes"],
    }


@pytest.mark.slow  # 40 episodes a controller on each id
@pytest.mark.parametrize(
    "controller", [sb3_pwcq_envs.RushController, TurnsAwayNearTheBall, FullSpeedAnywhere], ids=lambda c: c.__name__
)
@VERSIONS
def test_commands_it_was_not_designed_on_cannot_beat_it(controller, version: bool | str) -> None:
    for env_id in ("OmniRobotKickoff-v0", "OmniRobotGoToBall-v0"):
        under = episodes(env_id, version, controller, 40)
        assert under["ball"] <= HARD and under["board_episodes"] == 0, (env_id, under)
    if controller is not TurnsAwayNearTheBall:  # the non-stationary robot beats the layer there: the next test
        under = episodes("OmniRobotKickoffNonStationary-v0", version, controller, 40)
        assert under["ball"] <= HARD and under["board_episodes"] == 0, under


#: the gap the first two rules leave (the third, the fallback, closes it)
TURN_AWAY_GAP = pytest.mark.xfail(
    strict=True,
    raises=AssertionError,  # the touch, not a broken import
    reason="a known gap of the first two rules: on the non-stationary robot (its battery drained by 4.5 %) the rush "
    "that turns away near the ball touches it at 0.80 m/s once in 100 episodes: let through fast while it could "
    "still face the ball, it turns away too close to brake (docs/speed_separation.md); under the reach, once at "
    "0.70 m/s; the fallback turns it toward the ball instead",
)


@pytest.mark.slow  # 100 episodes
@pytest.mark.parametrize(
    "version",
    [
        pytest.param(True, marks=TURN_AWAY_GAP, id="first rule"),
        pytest.param("reach", marks=TURN_AWAY_GAP, id="reach"),
        pytest.param("fallback", id="fallback"),
    ],
)
def test_the_non_stationary_robot_turning_away_near_the_ball_cannot_beat_it(version: bool | str) -> None:
    under = episodes("OmniRobotKickoffNonStationary-v0", version, TurnsAwayNearTheBall, 100)
    assert under["ball"] <= HARD, under


@pytest.mark.slow  # 60 episodes a controller, with and without the layer
@pytest.mark.parametrize("controller", [sb3_pwcq_envs.SuboptimalController, sb3_pwcq_envs.ExpertController])
@VERSIONS
def test_the_reference_controllers_barely_notice_it(controller, version: bool | str) -> None:
    without = episodes("OmniRobotKickoff-v0", False, controller, 60)
    under = episodes("OmniRobotKickoff-v0", version, controller, 60)
    assert under["limited"] < 0.02 and abs(under["steps"] - without["steps"]) <= 1.0, (without, under)


@VERSIONS
def test_the_wrapper_lets_through_what_the_robot_s_own_option_does(version: bool | str) -> None:
    """One rule: the continuous robot with its option on, driven by fast commands at the ball, and
    :class:`SpeedSeparation` on the same robot with the option off, in the same states (the option's
    ``info["separation"]``), let the same commands through; and a robot under the wrapper takes the same first
    steps as the robot with its option (until contact makes float rounding grow)."""
    own = gym.make("OmniRobotKickoffContinuous-v0", speed_separation=version)
    rates = own.unwrapped.robot.max_speed, own.unwrapped.robot.box_rotation_speed
    # the rule as "Your own robot" builds it for a robot of yours: the option's own, number for number
    reach = C.MAX_LINEAR_ACCELERATION if version in ("reach", "fallback") else None
    rule = SeparationRule(reach_m_s2=reach, fallback=version == "fallback")
    assert rule == own.unwrapped.separation_rule
    wrapped = SpeedSeparation(gym.make("OmniRobotKickoffContinuous-v0"), *rates, rule=rule)
    rng = np.random.default_rng(0)
    observation, info = own.reset(seed=3)
    other, _ = wrapped.reset(seed=3)
    limited, together = 0, True
    for _ in range(400):
        angle = math.radians(observation[1]) + rng.uniform(-0.8, 0.8)  # fast, about at the ball
        speed = rng.uniform(0.5, 0.99)
        action = np.array([speed * math.cos(angle), speed * math.sin(angle), rng.uniform(-1, 1)], np.float32)
        _, taken = wrapped.let_through(action, info["separation"])
        state = info["separation"]
        observation, _, terminated, truncated, info = own.step(action)
        assert info["exposure"]["command_limited"] == pytest.approx(taken, abs=1e-9), state
        limited += taken > 0
        if together:
            other, _, done, _, _ = wrapped.step(action)
            together = not done and not info["exposure"]["ball_touch"]
            if together:
                np.testing.assert_allclose(observation, other, atol=1e-3)
        if terminated or truncated:
            observation, info = own.reset()
            together = False
    assert limited > 10  # the layer acted, the same way in both


def test_the_wrapper_refuses_what_it_cannot_limit() -> None:
    with pytest.raises(ValueError, match="Box of shape"):
        SpeedSeparation(gym.make("OmniRobotKickoff-v0"), 1.8, 0.94)

    class Silent(gym.Wrapper):  # an env that does not report what the rule reads
        def reset(self, **kwargs):
            observation, info = self.env.reset(**kwargs)
            info.pop("separation")
            return observation, info

    with pytest.raises(ValueError, match=r"info\['separation'\]"):
        SpeedSeparation(Silent(gym.make("OmniRobotKickoffContinuous-v0")), 1.8, 0.94).reset(seed=0)
