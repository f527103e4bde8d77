"""The "go to ball" task: ball placement, the camera's perception, reward and termination.

Pure Python and numpy (no pybullet). Distances are centre to centre in cm, angles in degrees
relative to the robot's heading, counter-clockwise positive (ball to the robot's left > 0),
wrapped to [-180, 180).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from . import constants as C


def wrap_deg(angle: float) -> float:
    """An angle in degrees wrapped to [-180, 180)."""
    return (angle + 180.0) % 360.0 - 180.0


@dataclass(frozen=True)
class Start:
    """Where a trial starts: the robot's pose and the ball, in field coordinates (m, rad)."""

    robot_xy: tuple[float, float]
    robot_yaw: float
    ball_xy: tuple[float, float]


class GoToBallTask:
    """Where the robot and the ball start, what the camera reports, and when a trial ends.

    :param distance_noise_fraction: std of the perceived distance as a fraction of it.
    :param distance_noise_floor_cm: std of the perceived distance at zero distance (cm).
    :param angle_noise_deg: std of the perceived angle (deg).
    :param ball_bearing_deg: the kick-off start: the ball lies 250 cm from the kick-off spot at this bearing
        (deg, counter-clockwise from the kick-off heading, +x) in every trial. None: at a uniform random
        bearing, a new one every trial (the any-bearing task).
    :param start_position_noise_cm: the resetting procedure's inaccuracy with the kick-off start: the std of
        the robot's start position about the kick-off spot, per axis (cm).
    :param start_heading_noise_deg: ... and of its start heading about the kick-off heading (deg).
    """

    def __init__(
        self,
        distance_noise_fraction: float = C.DISTANCE_NOISE_FRACTION,
        distance_noise_floor_cm: float = C.DISTANCE_NOISE_FLOOR_CM,
        angle_noise_deg: float = C.ANGLE_NOISE_DEG,
        ball_bearing_deg: float | None = None,
        start_position_noise_cm: float = 0.0,
        start_heading_noise_deg: float = 0.0,
    ) -> None:
        if start_position_noise_cm < 0 or start_heading_noise_deg < 0:
            raise ValueError(
                f"start_position_noise_cm={start_position_noise_cm} and start_heading_noise_deg="
                f"{start_heading_noise_deg} are standard deviations: give values >= 0."
            )
        if (start_position_noise_cm or start_heading_noise_deg) and ball_bearing_deg is None:
            raise ValueError(
                "start_position_noise_cm and start_heading_noise_deg model the reset to the kick-off spot: "
                "they need the kick-off start (give ball_bearing_deg)."
            )
        self.distance_noise_fraction = distance_noise_fraction
        self.distance_noise_floor_cm = distance_noise_floor_cm
        self.angle_noise_deg = angle_noise_deg
        self.ball_bearing_deg = ball_bearing_deg
        self.start_position_noise_cm = start_position_noise_cm
        self.start_heading_noise_deg = start_heading_noise_deg
        self._half_x = C.FIELD_LENGTH / 2 + C.FIELD_MARGIN - C.BALL_RADIUS
        self._half_y = C.FIELD_WIDTH / 2 + C.FIELD_MARGIN - C.BALL_RADIUS

    # ------------------------------------------------------------------ reset
    def start(self, rng: np.random.Generator, options: Mapping | None = None) -> Start:
        """A trial's start. With ``ball_position`` or ``ball_within_cm`` in ``options``, or without
        ``ball_bearing_deg``: the robot exactly at the kick-off spot facing +x and the ball by
        :meth:`place_ball`. Otherwise the kick-off start: the ball at its one place, 250 cm from the spot at
        ``ball_bearing_deg``, and the robot where the resetting procedure left it, the spot and heading
        plus Gaussian errors (three draws from ``rng``: x, y, heading).
        """
        options = options or {}
        explicit = options.get("ball_position") is not None or options.get("ball_within_cm") is not None
        if explicit or self.ball_bearing_deg is None:
            return Start((0.0, 0.0), 0.0, self.place_ball(rng, options))
        bearing = math.radians(self.ball_bearing_deg)
        r = C.START_BALL_DISTANCE_CM / 100.0
        nx, ny, nh = rng.standard_normal(3).tolist()
        sigma = self.start_position_noise_cm / 100.0
        robot_xy = (sigma * nx, sigma * ny)
        return Start(
            robot_xy, math.radians(self.start_heading_noise_deg) * nh, (r * math.cos(bearing), r * math.sin(bearing))
        )

    def place_ball(self, rng: np.random.Generator, options: Mapping | None = None) -> tuple[float, float]:
        """Ball start ``(x, y)`` in m, the robot being at the centre.

        Options: ``ball_position=(x_cm, y_cm)`` puts it there; ``ball_within_cm=R`` draws it
        uniformly over the area of the ring between 60 cm and ``R`` cm (the demonstration
        phase's "ball anywhere within 400 cm"); default: 250 cm at a uniform random bearing (the
        any-bearing task's start, harder than the paper's kick-off start: see :meth:`start`).
        """
        options = options or {}
        if options.get("ball_position") is not None:
            x_cm, y_cm = options["ball_position"]
            x, y = float(x_cm) / 100.0, float(y_cm) / 100.0
            if abs(x) > self._half_x or abs(y) > self._half_y:
                raise ValueError(f"ball_position {options['ball_position']} cm is outside the field")
            if math.hypot(x, y) < C.ROBOT_RADIUS + C.BALL_RADIUS:
                raise ValueError(f"ball_position {options['ball_position']} cm overlaps the robot")
            return x, y
        if options.get("ball_within_cm") is not None:
            r_max = float(options["ball_within_cm"])
            if r_max <= C.DEMO_MIN_DISTANCE_CM:
                raise ValueError(f"ball_within_cm must exceed {C.DEMO_MIN_DISTANCE_CM}, got {r_max}")
            # uniform over the ring's area: r^2 uniform between the squared radii
            r = math.sqrt(rng.uniform(C.DEMO_MIN_DISTANCE_CM**2, r_max**2)) / 100.0
        else:
            r = C.START_BALL_DISTANCE_CM / 100.0
        bearing = rng.uniform(-math.pi, math.pi)
        return r * math.cos(bearing), r * math.sin(bearing)

    # ------------------------------------------------------------------ per step
    @staticmethod
    def true_polar(robot: tuple[float, float, float], ball: tuple[float, float]) -> tuple[float, float]:
        """True ``(distance cm, angle deg)`` of the ball from the robot pose ``(x, y, yaw)``."""
        dx, dy = ball[0] - robot[0], ball[1] - robot[1]
        return 100.0 * math.hypot(dx, dy), wrap_deg(math.degrees(math.atan2(dy, dx) - robot[2]))

    def perceive(self, distance_cm: float, angle_deg: float, n_distance: float, n_angle: float) -> np.ndarray:
        """The camera's observation ``[distance cm, angle deg]`` (float32) of the true polar position.

        :param n_distance, n_angle: standard-normal draws (scaled here), from the env's ``np_random``.
        """
        sigma = self.distance_noise_floor_cm + self.distance_noise_fraction * distance_cm
        d = min(max(distance_cm + sigma * n_distance, 0.0), C.CAMERA_RANGE_CM)
        a = (angle_deg + self.angle_noise_deg * n_angle + 180.0) % 360.0 - 180.0
        obs = np.array((d, a), dtype=np.float32)
        if obs[1] >= 180.0:  # float32 rounding of 179.99999 must not leave [-180, 180)
            obs[1] = -180.0
        return obs

    @staticmethod
    def is_success(obs: np.ndarray) -> bool:
        """Success is judged on what the camera sees: distance < 50 cm, angle in [-15, 15)."""
        d, a = obs.tolist()
        return d < C.SUCCESS_DISTANCE_CM and -C.SUCCESS_ANGLE_DEG <= a < C.SUCCESS_ANGLE_DEG

    def reward(self, obs: np.ndarray) -> tuple[float, bool]:
        """``(reward, terminated)``: +10 and done on success, else -1."""
        if self.is_success(obs):
            return C.SUCCESS_REWARD, True
        return C.STEP_REWARD, False
