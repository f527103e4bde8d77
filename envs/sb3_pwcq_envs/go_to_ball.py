"""The gymnasium env joining physics, robot and task: the paper's "go to ball" experiment."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import constants as C
from .actions import ACTION_NVEC, validate_action
from .physics import Physics
from .robot import OmniRobot
from .task import GoToBallTask


class OmniRobotGoToBallEnv(gym.Env):
    """A three-omniwheel RoboCup MSL robot must reach the ball and face it.

    **Observation** ``Box([0, -180], [600, 180], float32)``: the ball as the omnidirectional
    camera perceives it, ``[distance cm (centre to centre, 600 beyond the camera's range),
    angle deg relative to the heading, counter-clockwise positive, in [-180, 180)]``, with
    noise growing with distance.

    **Action** ``MultiDiscrete([6, 24, 9])``: speed 0, 20, ..., 100 % of ``max_speed``; direction
    of translation 0, 15, ..., 345 deg relative to the heading (counter-clockwise); rotation
    -20, -15, ..., 20 % of ``max_rotation_speed`` (counter-clockwise positive). An action outside
    the space raises ``ValueError``. See :mod:`sb3_pwcq_envs.actions` for the mapping to and from
    continuous commands.

    **Reward** -1 per step; +10 and ``terminated`` when the perceived distance is < 50 cm and the
    perceived angle is in [-15, 15). Registered ids add a 200-step ``TimeLimit``. Every step's info
    has ``is_success`` (the gymnasium/SB3 convention): True on that terminating step, else False.

    **Reset** robot at rest. ``options``: ``ball_position=(x_cm, y_cm)`` places the ball (field
    coordinates, centre = origin); ``ball_within_cm=R`` draws it uniformly over the ring area between
    60 and ``R`` cm; with either, the robot is at the centre facing +x. Without options, the trial's
    start: with ``ball_bearing_deg=None`` (the any-bearing ids) the robot at the centre facing +x and
    the ball 250 cm away at a uniform random bearing; with a bearing (the kick-off ids, the paper's
    start) the ball 250 cm from the centre at that bearing in every trial, and the robot at the centre
    facing +x up to the resetting procedure's inaccuracy, Gaussian errors of std
    ``start_position_noise_cm`` per axis and ``start_heading_noise_deg``.
    Each reset rebuilds the world (``resetSimulation``), so the same seed on a fresh instance gives
    bit-identical trajectories. All randomness comes from ``self.np_random``.

    **Non-stationarity** (state that ``reset()`` keeps):

    - ``battery_drain`` (1/m of wheel travel, default 0 = off): every wheel delivers
      ``battery`` of its command, with ``battery = max(battery_min, 1 - battery_drain * work)``;
      ``recharge()`` restores it.
    - ``wheel_fault_after_episodes`` (default ``None`` = never): from that episode on, wheel
      ``fault_wheel`` keeps only ``fault_grip`` of its speed; ``inject_wheel_fault()`` does it at
      once, ``repair_wheels()`` undoes it.
    - ``actuator_noise``, ``distance_noise_fraction``, ``angle_noise_deg``: noise levels (0 = off).

    Physical constants and their reasons are in :mod:`sb3_pwcq_envs.constants`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1.0 / C.CONTROL_DT)}

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        control_dt: float = C.CONTROL_DT,
        physics_hz: int = C.PHYSICS_HZ,
        max_speed: float = C.MAX_SPEED,
        max_rotation_speed: float = C.MAX_ROTATION_SPEED,
        actuator_noise: float = C.ACTUATOR_NOISE,
        distance_noise_fraction: float = C.DISTANCE_NOISE_FRACTION,
        angle_noise_deg: float = C.ANGLE_NOISE_DEG,
        ball_bearing_deg: float | None = None,
        start_position_noise_cm: float = 0.0,
        start_heading_noise_deg: float = 0.0,
        battery_drain: float = 0.0,
        battery_min: float = C.BATTERY_MIN,
        wheel_fault_after_episodes: int | None = None,
        fault_wheel: int = C.FAULT_WHEEL,
        fault_grip: float = C.FAULT_GRIP,
        render_width: int = C.RENDER_WIDTH,
        render_height: int = C.RENDER_HEIGHT,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space = spaces.Box(
            low=np.array([0.0, -180.0], dtype=np.float32),
            high=np.array([C.CAMERA_RANGE_CM, 180.0], dtype=np.float32),
            dtype=np.float32,
        )
        self.action_space = spaces.MultiDiscrete(list(ACTION_NVEC))
        # the hook the core package reads so PWCQLB(env) and QHat(env) need no arguments
        self.pwcq_defaults = {
            "bins": [list(C.DISTANCE_BINS_CM), list(C.ANGLE_BINS_DEG)],
            "circular_actions": [False, True, False],
            "max_reward": C.SUCCESS_REWARD,
        }
        self.control_dt = control_dt
        self.n_substeps = max(1, round(control_dt * physics_hz))
        self.substep_dt = control_dt / self.n_substeps
        self.robot = OmniRobot(max_speed, max_rotation_speed, actuator_noise, battery_drain, battery_min)
        self.task = GoToBallTask(
            distance_noise_fraction,
            angle_noise_deg=angle_noise_deg,
            ball_bearing_deg=ball_bearing_deg,
            start_position_noise_cm=start_position_noise_cm,
            start_heading_noise_deg=start_heading_noise_deg,
        )
        self.wheel_fault_after_episodes = wheel_fault_after_episodes
        self.fault_wheel = fault_wheel
        self.fault_grip = fault_grip
        self.render_size = (render_width, render_height)
        self.episodes = 0  # episodes started on this instance (the wheel fault counts them)
        self.physics = Physics(round(1.0 / self.substep_dt), visuals=render_mode is not None)
        self.physics.timestep = self.substep_dt  # exact, even if control_dt * physics_hz is not whole
        self._pose = (0.0, 0.0, 0.0)
        self._ball = (0.0, 0.0)

    # ------------------------------------------------------------------ non-stationarity
    @property
    def battery(self) -> float:
        """Current battery factor (1 = full), the fraction of its command every wheel delivers."""
        return self.robot.battery

    def recharge(self) -> None:
        """Recharge the battery to full."""
        self.robot.recharge()

    def inject_wheel_fault(self, wheel: int | None = None, grip: float | None = None) -> None:
        """Make one wheel lose grip now (defaults: ``fault_wheel`` and ``fault_grip``)."""
        self.robot.set_grip(self.fault_wheel if wheel is None else wheel, self.fault_grip if grip is None else grip)

    def repair_wheels(self) -> None:
        """Full grip on every wheel again."""
        for wheel in range(3):
            self.robot.set_grip(wheel, 1.0)

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.episodes += 1
        if self.wheel_fault_after_episodes is not None and self.episodes > self.wheel_fault_after_episodes:
            self.inject_wheel_fault()
        self.robot.reset_motion()
        start = self.task.start(self.np_random, options)
        self.physics.build(start.ball_xy, start.robot_xy, start.robot_yaw)
        n0, n1 = self.np_random.standard_normal(2).tolist()
        return self._observe(n0, n1)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        act = validate_action(action)
        robot, dt = self.robot, self.substep_dt
        # one draw per step for all noise: three wheels, then the camera's distance and angle
        n0, n1, n2, n3, n4 = self.np_random.standard_normal(5).tolist()
        robot.command(act, n0, n1, n2)
        robot.drain(self.control_dt)
        set_velocity, step, body = self.physics.set_velocity_fn, self.physics.step_fn, self.physics.robot
        accelerate, cos, sin = robot.accelerate, math.cos, math.sin
        yaw = self._pose[2]
        for _ in range(self.n_substeps):
            vx, vy, w = accelerate(dt)
            # the twist is in the body frame; the heading turns during the control step, so rotate
            # it by the heading of this substep (integrated, saving a pose query per substep)
            c, s = cos(yaw), sin(yaw)
            set_velocity(body, (c * vx - s * vy, s * vx + c * vy, 0.0), (0.0, 0.0, w))
            step()
            yaw += w * dt
        obs, info = self._observe(n3, n4)
        reward, terminated = self.task.reward(obs)
        info["is_success"] = terminated  # the episode ends only by reaching the ball (or the time limit)
        return obs, reward, terminated, False, info

    def _observe(self, n_distance: float, n_angle: float) -> tuple[np.ndarray, dict[str, Any]]:
        self._pose = pose = self.physics.robot_pose()
        self._ball = ball = self.physics.ball_position()
        distance, angle = self.task.true_polar(pose, ball)
        obs = self.task.perceive(distance, angle, n_distance, n_angle)
        info = {"distance_cm": distance, "angle_deg": angle, "battery": self.robot.battery}
        return obs, info

    def render(self) -> np.ndarray | None:
        """An RGB frame (``render_height`` x ``render_width`` x 3) from the tiny renderer."""
        if self.render_mode != "rgb_array":
            return None
        x, y, _ = self._pose
        bx, by = self._ball
        width, height = self.render_size
        return self.physics.render(width, height, ((x + bx) / 2, (y + by) / 2))

    def close(self) -> None:
        """Release the pybullet client."""
        self.physics.close()
        super().close()
