"""Hand-coded reference controllers with Stable-Baselines3's ``predict()`` interface.

They see only the observation (perceived ball distance in cm and angle in deg), compute a
continuous command ``(speed %, direction deg, rotation %)`` and map it to the nearest discrete
action, as the paper does with its fuzzy controller. Pure numpy: no pybullet here.

- :class:`SuboptimalController`: the stand-in for the paper's low-speed fuzzy controller.
- :class:`ExpertController`: the best hand-coded policy here, using the holonomic drive.
- :class:`RushController`: full speed at the ball while turning to face it; fast, but it sometimes
  arrives sideways and knocks the ball away (the paper's high-speed failure).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import constants as C
from .actions import command_to_action

MAX_ROTATION_PCT = 20.0
"""% of top rotation speed: the largest rotation the action set offers."""


def _turn_pct(angle_deg: np.ndarray, gain: float, limit: float) -> np.ndarray:
    """Rotation % that turns toward the ball, proportional then saturated."""
    return np.clip(gain * angle_deg, -limit, limit)


def _env_attr(env: Any, name: str) -> Any:
    """An attribute of the (unwrapped) env, of a vectorized env's first env, or ``None``."""
    if env is None:
        return None
    if hasattr(env, "get_attr"):  # SB3 VecEnv
        try:
            return env.get_attr(name, indices=[0])[0]
        except AttributeError:
            return None
    return getattr(getattr(env, "unwrapped", env), name, None)


class _Controller:
    """Common ``predict()`` for a stateless controller of the observation.

    :param env: the env it drives (a gymnasium env, wrapped or not, or an SB3 VecEnv), or ``None``.
        Only :class:`ExpertController` reads it, for the robot's speeds; the others ignore it.
    """

    def __init__(self, env: Any = None) -> None:
        self.env = env

    def command(self, distance_cm: np.ndarray, angle_deg: np.ndarray) -> np.ndarray:
        """Continuous commands, shape (n, 3), for n observations."""
        raise NotImplementedError

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """SB3-style: actions for one observation of shape (2,) or a batch of shape (n, 2)."""
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs.reshape(-1, 2)
        actions = command_to_action(self.command(batch[:, 0], batch[:, 1]))
        return (actions[0] if single else actions), None


class SuboptimalController(_Controller):
    """Slow and safe: 20 % speed toward the ball, turning to face it at up to 10 % rotation.

    Low speeds only, like the paper's fuzzy controller used for the demonstrations: the ball is
    never bumped hard, so it always succeeds, in about three times the expert's steps.
    """

    speed_pct = 20.0
    rotation_limit_pct = 10.0

    def command(self, distance_cm: np.ndarray, angle_deg: np.ndarray) -> np.ndarray:
        speed = np.full_like(distance_cm, self.speed_pct)
        rotation = _turn_pct(angle_deg, 1.0, self.rotation_limit_pct)
        return np.stack([speed, angle_deg, rotation], axis=1)


class RushController(_Controller):
    """Full speed straight at the ball while turning to face it at the top rotation rate."""

    def command(self, distance_cm: np.ndarray, angle_deg: np.ndarray) -> np.ndarray:
        speed = np.full_like(distance_cm, 100.0)
        rotation = _turn_pct(angle_deg, 2.0, MAX_ROTATION_PCT)
        return np.stack([speed, angle_deg, rotation], axis=1)


class ExpertController(_Controller):
    """Translate toward the ball while turning to face it, timing the arrival with the turn.

    It drives at full speed unless it would reach the 50 cm circle before it faces the ball; then
    it slows so that the turn (at the top 20 % rotation rate) finishes first, and near the ball it
    never drives faster than it can stop before touching it. Near the ball it also keeps a little
    speed in reserve against perception noise (risk aversion, as the paper's learned policy).
    """

    facing_deg = 10.0
    """deg. Facing well enough to drive in: inside the success sector with margin for noise."""
    near_cm = 100.0
    """cm. Within this distance the speed is capped at ``near_speed_pct``."""
    near_speed_pct = 80.0

    def __init__(
        self,
        env: Any = None,
        max_speed: float | None = None,
        max_rotation_speed: float | None = None,
        max_acceleration: float | None = None,
        control_dt: float | None = None,
    ) -> None:
        super().__init__(env)
        robot = _env_attr(env, "robot")
        max_speed = max_speed or getattr(robot, "max_speed", C.MAX_SPEED)
        max_rotation_speed = max_rotation_speed or getattr(robot, "max_rotation_speed", C.MAX_ROTATION_SPEED)
        max_acceleration = max_acceleration or getattr(robot, "max_linear_acceleration", C.MAX_LINEAR_ACCELERATION)
        control_dt = control_dt or _env_attr(env, "control_dt") or C.CONTROL_DT
        self.control_dt = control_dt
        self.speed_cm_per_step = 100.0 * max_speed * control_dt
        self.turn_deg_per_step = np.degrees(max_rotation_speed) * MAX_ROTATION_PCT / 100.0 * control_dt
        self.brake_cm = 100.0 * max_acceleration  # cm/s^2

    def command(self, distance_cm: np.ndarray, angle_deg: np.ndarray) -> np.ndarray:
        turn_steps = np.maximum(np.abs(angle_deg) - self.facing_deg, 0.0) / self.turn_deg_per_step
        # speed that reaches the success circle just as the turn completes
        gap = np.maximum(distance_cm - 45.0, 0.0)
        timed = 100.0 * gap / np.maximum(turn_steps, 1e-9) / self.speed_cm_per_step
        # speed from which it can still stop before touching the ball (36 cm centre to centre)
        stoppable = (
            100.0
            * np.sqrt(2.0 * self.brake_cm * np.maximum(distance_cm - 40.0, 0.0))
            / (self.speed_cm_per_step / self.control_dt)
        )
        facing = np.abs(angle_deg) < self.facing_deg
        speed = np.where(facing, 100.0, np.minimum(100.0, np.maximum(timed, 0.0)))
        speed = np.where(facing, speed, np.minimum(speed, np.maximum(stoppable, 0.0)))
        speed = np.where(distance_cm < self.near_cm, np.minimum(speed, self.near_speed_pct), speed)
        rotation = _turn_pct(angle_deg, 2.0, MAX_ROTATION_PCT)
        return np.stack([speed, angle_deg, rotation], axis=1)
