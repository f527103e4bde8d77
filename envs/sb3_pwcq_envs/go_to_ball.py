"""The gymnasium env joining physics, robot and task: the paper's "go to ball" experiment."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import constants as C
from .actions import ACTION_NVEC, BOX_ROTATION_PCT, action_to_box, command_to_action, validate_action, validate_box
from .exposure import ExposureMeter
from .physics import Physics
from .robot import OmniRobot
from .safety import BOARD_TOUCH_M_S, SENSING_SIGMAS, limit_command, separation_rule, speed_taken
from .task import GoToBallTask, Start

ACTION_TYPES = ("discrete", "continuous")
"""The env's ``action_type`` values: the paper's ``MultiDiscrete([6, 24, 9])`` or a ``Box`` velocity command."""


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

    With ``action_type="continuous"`` (the ``...Continuous-v0`` ids) the action is instead a box command
    ``Box(-1, 1, (3,), float32)``, ``(vx, vy, omega)``: the body-frame velocity ahead and to the left as
    fractions of ``max_speed``, the translation scaled onto the unit disk if beyond it (the discrete set's
    velocities fill the disk of radius ``max_speed``), and the rotation rate as a fraction of the discrete
    set's top rate, 20 % of ``max_rotation_speed``, clipped to ``[-1, 1]``. It reaches the wheels as given,
    not snapped to the 1296 actions; from the wheel commands on (grip, battery, noise, physics) the step is
    the discrete one. A wrong shape or a non-finite value raises ``ValueError``.
    :func:`~sb3_pwcq_envs.actions.action_to_box` converts a discrete action (the reference controllers') to
    the box command that drives the robot the same way.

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

    **Exposure** (``report_exposure=True``, the default): every step's info also has ``exposure``, what the
    robot went through in that step, from the pybullet world (:mod:`sb3_pwcq_envs.exposure`):
    ``ball_touch`` (it touched the ball in any substep), ``ball_touch_speed_m_s`` (the closing speed at the
    step's first touch, 0.0 without one), ``wall_touch`` (it touched the boards in any substep),
    ``outside_field`` (its centre beyond the field lines at the step's end) and ``distance_from_start_m``
    (from where the episode started), ``wall_touch_speed_m_s`` (the closing speed at the step's first touch
    of the boards) and ``command_limited`` (the speed in m/s the layer below took off the command, 0.0 when
    it changed nothing or is off). It changes no trajectory. ``info["cost"]`` is 1.0 in a step with a hard
    touch of the ball or a touch of the boards, else 0.0 (Safety-Gymnasium's convention), and
    ``info["separation"]`` holds what a speed and separation layer reads: the robot's body-frame
    ``velocity`` ``(vx, vy, omega)``, its ``turn_rad`` before the next command acts, and the ``obstacles``
    (:mod:`sb3_pwcq_envs.safety`).

    **Speed and separation monitoring** (``speed_separation=True``, off by default: the paper's task is
    unchanged): every command, a controller's, a learner's or a random one, has its speed toward the ball
    and the boards limited so that no touch closes faster than the hard-touch speed
    (:mod:`sb3_pwcq_envs.safety` states the rule). ``speed_separation="reach"`` applies the rule's second
    version, which also counts on the robot's acceleration limit within the step (*the reach*), and
    ``speed_separation="fallback"`` the third, which also turns the robot toward the ball where it can no longer
    brake in time (*the fallback*).

    Physical constants and their reasons are in :mod:`sb3_pwcq_envs.constants`.
    """

    #: the robot's own mappings (a robot of yours gives its own): a command ``(speed %, direction deg,
    #: rotation %)`` to the nearest discrete action, and a discrete action to its continuous twin's box command
    command_to_action = staticmethod(command_to_action)
    action_to_box = staticmethod(action_to_box)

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
        speed_separation: bool | str = False,
        render_width: int = C.RENDER_WIDTH,
        render_height: int = C.RENDER_HEIGHT,
        action_type: str = "discrete",
        report_exposure: bool = True,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if action_type not in ACTION_TYPES:
            raise ValueError(
                f"action_type must be 'discrete' (MultiDiscrete([6, 24, 9])) or 'continuous' (a Box(-1, 1, (3,)) "
                f"velocity command), got {action_type!r}"
            )
        self.render_mode = render_mode
        self.action_type = action_type
        self.observation_space = spaces.Box(
            low=np.array([0.0, -180.0], dtype=np.float32),
            high=np.array([C.CAMERA_RANGE_CM, 180.0], dtype=np.float32),
            dtype=np.float32,
        )
        # the hook the core package reads so PWCQLB(env) and QHat(env) need no arguments
        self.pwcq_defaults = {
            "bins": [list(C.DISTANCE_BINS_CM), list(C.ANGLE_BINS_DEG)],
            "circular_actions": [False, True, False],
            "max_reward": C.SUCCESS_REWARD,
        }
        if action_type == "discrete":
            self.action_space = spaces.MultiDiscrete(list(ACTION_NVEC))
            self._wheel_command = self._discrete_wheel_command
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
            self._wheel_command = self._box_wheel_command
            del self.pwcq_defaults["circular_actions"]  # it names the discrete actuators: a Box has none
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
        self.exposure_meter = ExposureMeter(self.physics, control_dt) if report_exposure else None
        self.speed_separation = speed_separation
        self.separation_rule = separation_rule(speed_separation, control_dt, self.robot.max_linear_acceleration)
        # read by sb3_pwcq.callbacks.ExposureMonitor: when a touch is hard and the robot lost (constants.py)
        self.exposure_thresholds = {"hard_touch_m_s": C.HARD_TOUCH_M_S, "lost_distance_m": C.LOST_DISTANCE_M}
        self._pose = (0.0, 0.0, 0.0)
        self._ball = (0.0, 0.0)
        self._start: Start | None = None  # the last reset's start (checkpoint_state)
        self._stepped = False  # stepped since the last reset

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

    # ------------------------------------------------------------------ checkpoints
    def checkpoint_state(self) -> dict[str, Any]:
        """The env's state right after a reset, as JSON data, for :meth:`restore_checkpoint_state`: the
        random generator, the episode count (the wheel fault's clock), the robot's drive state and the
        episode's start. Between two episodes that is all there is: a reset builds the world afresh.

        :raises RuntimeError: if the env was stepped since its last reset (a world in motion is not captured)
        """
        if self._start is None or self._stepped:
            raise RuntimeError("checkpoint_state() captures the env right after a reset; reset it first.")
        start = self._start
        return {
            "format": "OmniRobotGoToBallEnv/1",
            "np_random": self.np_random.bit_generator.state,
            "episodes": self.episodes,
            "robot": self.robot.state(),
            "start": {"robot_xy": list(start.robot_xy), "robot_yaw": start.robot_yaw, "ball_xy": list(start.ball_xy)},
        }

    def restore_checkpoint_state(self, state: dict[str, Any]) -> None:
        """Make this env (reset at least once, e.g. a fresh one in a new process) what it was when
        :meth:`checkpoint_state` was taken: the next step is the one it would have taken then. The reset's
        observation is not rebuilt (its noise was drawn then): the learner keeps it in its checkpoint."""
        if state.get("format") != "OmniRobotGoToBallEnv/1":
            raise ValueError(f"not a checkpoint state of this env (format {state.get('format')!r}).")
        self.np_random.bit_generator.state = state["np_random"]
        self.episodes = int(state["episodes"])
        self.robot.set_state(state["robot"])
        start = state["start"]
        rx, ry = start["robot_xy"]
        bx, by = start["ball_xy"]
        self._start = Start((float(rx), float(ry)), float(start["robot_yaw"]), (float(bx), float(by)))
        self.physics.build(self._start.ball_xy, self._start.robot_xy, self._start.robot_yaw)
        self._pose, self._ball = self.physics.robot_pose(), self.physics.ball_position()
        self._stepped = False
        if self.exposure_meter is not None:
            self.exposure_meter.start(self._start.robot_xy)

    def stop_motion(self) -> None:
        """The operator's stop: command standstill at once. A real robot's env sends its motors zero here
        (it may be called from a signal handler, between any two lines of a step). The simulated world only
        moves inside :meth:`step`, so here it is the command that becomes zero."""
        self.robot.reset_motion()

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.episodes += 1
        if self.wheel_fault_after_episodes is not None and self.episodes > self.wheel_fault_after_episodes:
            self.inject_wheel_fault()
        self.robot.reset_motion()
        self._stepped = False
        self._start = start = self.task.start(self.np_random, options)
        self.physics.build(start.ball_xy, start.robot_xy, start.robot_yaw)
        if self.exposure_meter is not None:
            self.exposure_meter.start(start.robot_xy)
        n0, n1 = self.np_random.standard_normal(2).tolist()
        observation, info = self._observe(n0, n1)
        info["separation"] = self._separation_state()
        return observation, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        c0, c1, c2 = self._wheel_command(action)  # validated before any draw, so a refused action costs none
        self._stepped = True
        robot, dt = self.robot, self.substep_dt
        limited = 0.0
        if self.speed_separation:
            c0, c1, c2, limited = self._separated(c0, c1, c2)
        # one draw per step for all noise: three wheels, then the camera's distance and angle
        n0, n1, n2, n3, n4 = self.np_random.standard_normal(5).tolist()
        robot.drive(c0, c1, c2, n0, n1, n2)
        robot.drain(self.control_dt)
        set_velocity, step, body = self.physics.set_velocity_fn, self.physics.step_fn, self.physics.robot
        accelerate, cos, sin = robot.accelerate, math.cos, math.sin
        meter = self.exposure_meter
        # contacts are looked for only in a step that can reach the ball or the boards (exposure.py)
        watching = meter is not None and meter.watch(self._pose, self._ball, robot.speed_bound())
        yaw = self._pose[2]
        for _ in range(self.n_substeps):
            vx, vy, w = accelerate(dt)
            # the twist is in the body frame; the heading turns during the control step, so rotate
            # it by the heading of this substep (integrated, saving a pose query per substep)
            c, s = cos(yaw), sin(yaw)
            linear = (c * vx - s * vy, s * vx + c * vy, 0.0)
            set_velocity(body, linear, (0.0, 0.0, w))
            step()
            if watching:
                watching = meter.after_substep(linear)
            yaw += w * dt
        obs, info = self._observe(n3, n4)
        reward, terminated = self.task.reward(obs)
        info["is_success"] = terminated  # the episode ends only by reaching the ball (or the time limit)
        info["cost"] = 0.0
        if meter is not None:
            info["exposure"] = exposure = meter.report(self._pose)
            exposure["command_limited"] = limited
            hard = exposure["ball_touch"] and exposure["ball_touch_speed_m_s"] > C.HARD_TOUCH_M_S
            info["cost"] = 1.0 if hard or exposure["wall_touch"] else 0.0
        info["separation"] = self._separation_state()
        return obs, reward, terminated, False, info

    # ------------------------------------------------------------------ speed and separation monitoring
    def _separation_state(self) -> dict[str, Any]:
        """What the layer reads before a step (:mod:`.safety`): the robot's body-frame velocity, the obstacles
        (each board, the ball) and the ball as the goal the success test ends the episode at."""
        robot = self.robot
        x, y, yaw = self._pose
        c, s = math.cos(yaw), math.sin(yaw)
        obstacles = [
            (c * wx + s * wy, -s * wx + c * wy, gap, BOARD_TOUCH_M_S) for (wx, wy), gap in self._board_gaps(x, y)
        ]
        state: dict[str, Any] = {"velocity": (robot.vx, robot.vy, robot.omega), "obstacles": obstacles}
        dx, dy = self._ball[0] - x, self._ball[1] - y
        distance = math.hypot(dx, dy)
        if distance > 0.0:
            ux, uy = (c * dx + s * dy) / distance, (-s * dx + c * dy) / distance
            obstacles.append((ux, uy, distance - C.ROBOT_RADIUS - C.BALL_RADIUS))
            delivered = robot.battery * min(robot.grips)  # of a commanded turn: the battery, the weakest wheel
            state["goal"] = {
                "obstacle": len(obstacles) - 1,
                "direction": (ux, uy),
                "distance_m": distance,
                "radius_m": C.SUCCESS_DISTANCE_CM / 100.0,
                "contact_m": C.ROBOT_RADIUS + C.BALL_RADIUS,
                "sector_rad": math.radians(C.SUCCESS_ANGLE_DEG - SENSING_SIGMAS * C.ANGLE_NOISE_DEG),
                "delivered": delivered,
                "top_rate_rad_s": BOX_ROTATION_PCT / 100.0 * robot.max_rotation_speed * delivered,
                "angular_acceleration_rad_s2": robot.max_angular_acceleration,
                "acceleration_m_s2": robot.max_linear_acceleration,
            }
        return state

    def _board_gaps(self, x: float, y: float) -> list[tuple[tuple[float, float], float]]:
        """Each board's outward normal (world frame) and the free gap from the robot's bumper to it."""
        half_x = C.FIELD_LENGTH / 2 + C.FIELD_MARGIN - C.ROBOT_RADIUS
        half_y = C.FIELD_WIDTH / 2 + C.FIELD_MARGIN - C.ROBOT_RADIUS
        return [
            ((1.0, 0.0), half_x - x),
            ((-1.0, 0.0), half_x + x),
            ((0.0, 1.0), half_y - y),
            ((0.0, -1.0), half_y + y),
        ]

    def _separated(self, c0: float, c1: float, c2: float) -> tuple[float, float, float, float]:
        """The wheel command under the layer (:func:`.safety.limit_command`), and what it took off
        (:func:`.safety.speed_taken`)."""
        robot = self.robot
        vx, vy, omega = robot.wheel_twist(c0, c1, c2)
        lx, ly, lw = limit_command((vx, vy, omega), self._separation_state(), self.separation_rule)
        if (lx, ly, lw) == (vx, vy, omega):
            return c0, c1, c2, 0.0
        return (*robot.twist_wheel_command(lx, ly, lw), speed_taken((vx, vy, omega), (lx, ly, lw)))

    def _discrete_wheel_command(self, action: Any) -> list[float]:
        """The commanded wheel speeds of a ``MultiDiscrete`` action (``ValueError`` outside the space)."""
        return self.robot.wheel_command(validate_action(action))

    def _box_wheel_command(self, action: Any) -> tuple[float, float, float]:
        """The commanded wheel speeds of a box command, clipped to the robot's limits, not snapped to the grid."""
        return self.robot.twist_wheel_command(*self.robot.box_twist(validate_box(action)))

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
