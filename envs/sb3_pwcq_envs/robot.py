"""The omnidirectional robot's drive: three-omniwheel kinematics, wheel grip, battery, noise.

Pure Python and numpy (no pybullet): it turns a command into the body twist the base actually
moves with, and the physics layer applies that twist every substep. A command is a discrete action
(its wheel speeds looked up in :func:`wheel_command_table`) or a box command of the continuous ids
(:meth:`OmniRobot.box_twist`, then the inverse kinematics); from the commanded wheel speeds on, grip,
battery, noise and acceleration are one code path (:meth:`OmniRobot.drive`).

Conventions: the body frame has x ahead, y to the robot's left, z up; a twist is
``(vx, vy, omega)`` in m/s and rad/s, counter-clockwise positive. Wheel ``i`` sits at angle
``alpha_i`` around the centre, at distance ``L``, and rolls along ``(-sin alpha_i, cos alpha_i)``,
so its rim speed is ``-sin(alpha_i) vx + cos(alpha_i) vy + L omega`` (inverse kinematics); the
forward kinematics inverts that 3 x 3 matrix.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import constants as C
from .actions import ACTION_NVEC, BOX_ROTATION_PCT, DIRECTION_VALUES, ROTATION_VALUES, SPEED_VALUES


def kinematics_matrix(
    wheel_angles_deg: tuple[float, ...] = C.WHEEL_ANGLES_DEG, wheel_distance: float = C.WHEEL_DISTANCE
) -> np.ndarray:
    """The 3 x 3 inverse-kinematics matrix: wheel rim speeds = M @ (vx, vy, omega)."""
    a = np.radians(np.asarray(wheel_angles_deg, dtype=np.float64))
    return np.stack([-np.sin(a), np.cos(a), np.full_like(a, wheel_distance)], axis=1)


IK_MATRIX = kinematics_matrix()
"""Wheel speeds (m/s) from a body twist, for the default wheel layout."""
FK_MATRIX = np.linalg.inv(IK_MATRIX)
"""Body twist from wheel speeds (m/s), for the default wheel layout."""


def inverse_kinematics(twist: np.ndarray) -> np.ndarray:
    """Wheel rim speeds (m/s) that produce the body twist ``(vx, vy, omega)``."""
    return IK_MATRIX @ np.asarray(twist, dtype=np.float64)


def forward_kinematics(wheel_speeds: np.ndarray) -> np.ndarray:
    """Body twist ``(vx, vy, omega)`` produced by the three wheel rim speeds (m/s)."""
    return FK_MATRIX @ np.asarray(wheel_speeds, dtype=np.float64)


def command_twist(
    speed_pct: float,
    direction_deg: float,
    rotation_pct: float,
    max_speed: float = C.MAX_SPEED,
    max_rotation_speed: float = C.MAX_ROTATION_SPEED,
) -> np.ndarray:
    """Body twist of a continuous command ``(speed %, direction deg, rotation %)``."""
    v = speed_pct / 100.0 * max_speed
    d = math.radians(direction_deg)
    return np.array([v * math.cos(d), v * math.sin(d), rotation_pct / 100.0 * max_rotation_speed])


def wheel_command_table(max_speed: float, max_rotation_speed: float) -> np.ndarray:
    """Commanded wheel speeds for every action, shape (6, 24, 9, 3): a lookup, not per-step trig."""
    s = SPEED_VALUES[:, None, None] / 100.0 * max_speed
    d = np.radians(DIRECTION_VALUES)[None, :, None]
    w = np.broadcast_to(ROTATION_VALUES[None, None, :] / 100.0 * max_rotation_speed, ACTION_NVEC)
    twist = np.stack(np.broadcast_arrays(s * np.cos(d), s * np.sin(d), w), axis=-1)
    return twist @ IK_MATRIX.T


class OmniRobot:
    """Drive state of one robot: wheel grips, battery, actuator noise and the current twist.

    :param max_speed: m/s at 100 % speed.
    :param max_rotation_speed: rad/s at 100 % rotation.
    :param actuator_noise: std of each wheel's relative speed error per control step.
    :param battery_drain: battery fraction lost per metre of summed wheel travel (0 = off).
    :param battery_min: floor of the battery factor.
    """

    def __init__(
        self,
        max_speed: float = C.MAX_SPEED,
        max_rotation_speed: float = C.MAX_ROTATION_SPEED,
        actuator_noise: float = C.ACTUATOR_NOISE,
        battery_drain: float = 0.0,
        battery_min: float = C.BATTERY_MIN,
        max_linear_acceleration: float = C.MAX_LINEAR_ACCELERATION,
        max_angular_acceleration: float = C.MAX_ANGULAR_ACCELERATION,
    ) -> None:
        self.max_speed = max_speed
        self.max_rotation_speed = max_rotation_speed
        self.actuator_noise = actuator_noise
        self.battery_drain = battery_drain
        self.battery_min = battery_min
        self.max_linear_acceleration = max_linear_acceleration
        self.max_angular_acceleration = max_angular_acceleration
        #: rad/s at a box command's omega = 1: the discrete set's top rotation rate
        self.box_rotation_speed = BOX_ROTATION_PCT / 100.0 * max_rotation_speed
        self._wheel_lists = wheel_command_table(max_speed, max_rotation_speed).tolist()
        self._fk = FK_MATRIX.tolist()
        self._ik = IK_MATRIX.tolist()
        self._grips = (1.0, 1.0, 1.0)
        self.work = 0.0  # m of summed wheel travel since the last recharge
        self.battery = 1.0
        self.reset_motion()

    # ------------------------------------------------------------------ state across episodes
    def reset_motion(self) -> None:
        """Standstill (start of an episode); grips and battery are kept."""
        self.vx = self.vy = self.omega = 0.0
        self.target = (0.0, 0.0, 0.0)

    def recharge(self) -> None:
        """Full battery again."""
        self.work = 0.0
        self.battery = 1.0

    def state(self) -> dict[str, Any]:
        """What changes while the robot drives (motion, grips, battery), as JSON data (:meth:`set_state`)."""
        return {
            "motion": [self.vx, self.vy, self.omega],
            "target": list(self.target),
            "grips": list(self._grips),
            "work": self.work,
            "battery": self.battery,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Put the robot back into a :meth:`state`."""
        self.vx, self.vy, self.omega = (float(v) for v in state["motion"])
        t0, t1, t2 = (float(v) for v in state["target"])
        self.target = (t0, t1, t2)
        g0, g1, g2 = (float(g) for g in state["grips"])
        self._grips = (g0, g1, g2)
        self.work, self.battery = float(state["work"]), float(state["battery"])

    @property
    def grips(self) -> tuple[float, float, float]:
        """Grip of each wheel: the fraction of its commanded rim speed it delivers."""
        return self._grips

    def set_grip(self, wheel: int, grip: float) -> None:
        """Grip of one wheel, 0..1."""
        if not 0.0 <= grip <= 1.0:
            raise ValueError(f"grip must be in [0, 1], got {grip}")
        grips = list(self._grips)
        grips[wheel] = float(grip)
        self._grips = (grips[0], grips[1], grips[2])

    # ------------------------------------------------------------------ commands
    def wheel_command(self, action: tuple[int, int, int]) -> list[float]:
        """Commanded wheel rim speeds (m/s) of an action index: a lookup in :func:`wheel_command_table`."""
        return self._wheel_lists[action[0]][action[1]][action[2]]

    def box_twist(self, box: tuple[float, float, float]) -> tuple[float, float, float]:
        """Body twist ``(vx, vy, omega)`` of a box command already clipped (:func:`~.actions.validate_box`).

        :param box: ``(vx, vy)`` as fractions of ``max_speed``, ``omega`` of :attr:`box_rotation_speed`.
        """
        return box[0] * self.max_speed, box[1] * self.max_speed, box[2] * self.box_rotation_speed

    def twist_wheel_command(self, vx: float, vy: float, omega: float) -> tuple[float, float, float]:
        """Commanded wheel rim speeds (m/s) of a body twist: the inverse kinematics, on plain floats."""
        i = self._ik
        return (
            i[0][0] * vx + i[0][1] * vy + i[0][2] * omega,
            i[1][0] * vx + i[1][1] * vy + i[1][2] * omega,
            i[2][0] * vx + i[2][1] * vy + i[2][2] * omega,
        )

    def wheel_twist(self, c0: float, c1: float, c2: float) -> tuple[float, float, float]:
        """The body twist ``(vx, vy, omega)`` commanded wheel rim speeds ask for: the forward kinematics."""
        f = self._fk
        return (
            f[0][0] * c0 + f[0][1] * c1 + f[0][2] * c2,
            f[1][0] * c0 + f[1][1] * c1 + f[1][2] * c2,
            f[2][0] * c0 + f[2][1] * c1 + f[2][2] * c2,
        )

    # ------------------------------------------------------------------ per control step
    def command(self, action: tuple[int, int, int], n0: float, n1: float, n2: float) -> tuple[float, float, float]:
        """Set the target twist of one control step from an action index (:meth:`drive` of its wheel command)."""
        c0, c1, c2 = self._wheel_lists[action[0]][action[1]][action[2]]
        return self.drive(c0, c1, c2, n0, n1, n2)

    def command_velocity(
        self, vx: float, vy: float, omega: float, n0: float, n1: float, n2: float
    ) -> tuple[float, float, float]:
        """Set the target twist of one control step from a commanded body twist (:meth:`drive` of its wheels)."""
        c0, c1, c2 = self.twist_wheel_command(vx, vy, omega)
        return self.drive(c0, c1, c2, n0, n1, n2)

    def drive(self, c0: float, c1: float, c2: float, n0: float, n1: float, n2: float) -> tuple[float, float, float]:
        """Set the target twist of one control step from the commanded wheel rim speeds (m/s).

        Each wheel delivers ``grip_i * battery * (1 + noise_i)`` of its command; the forward
        kinematics of the delivered speeds is the twist the base heads for. Plain floats, not
        numpy: on three numbers numpy's per-call overhead would dominate the step.

        :param c0, c1, c2: commanded rim speed of each wheel.
        :param n0, n1, n2: standard-normal draws for the three wheels (scaled by ``actuator_noise``).
        """
        g0, g1, g2 = self._grips
        k, sigma = self.battery, self.actuator_noise
        w0 = c0 * g0 * k * (1.0 + sigma * n0)
        w1 = c1 * g1 * k * (1.0 + sigma * n1)
        w2 = c2 * g2 * k * (1.0 + sigma * n2)
        self.target = self.wheel_twist(w0, w1, w2)
        return self.target

    def drain(self, dt: float) -> None:
        """Spend battery on the work of one control step (wheel travel of the target twist)."""
        if self.battery_drain <= 0.0:
            return
        vx, vy, w = self.target
        travel = sum(abs(row[0] * vx + row[1] * vy + row[2] * w) for row in self._ik)
        self.work += travel * dt
        self.battery = max(self.battery_min, 1.0 - self.battery_drain * self.work)

    def speed_bound(self) -> float:
        """The fastest the base can translate until the target changes (m/s): :meth:`accelerate` moves the
        twist in a straight line toward the target, so its speed stays below the larger of the two ends."""
        tx, ty, _ = self.target
        return max(math.hypot(self.vx, self.vy), math.hypot(tx, ty))

    def accelerate(self, dt: float) -> tuple[float, float, float]:
        """Move the current twist toward the target within the acceleration limits over ``dt``."""
        tx, ty, tw = self.target
        if tx == self.vx and ty == self.vy and tw == self.omega:  # cruising: the common case
            return tx, ty, tw
        dx, dy, dw = tx - self.vx, ty - self.vy, tw - self.omega
        dv_max = self.max_linear_acceleration * dt
        dv2 = dx * dx + dy * dy
        if dv2 > dv_max * dv_max:
            k = dv_max / math.sqrt(dv2)
            self.vx += dx * k
            self.vy += dy * k
        else:
            self.vx, self.vy = tx, ty
        dw_max = self.max_angular_acceleration * dt
        self.omega = tw if abs(dw) <= dw_max else self.omega + math.copysign(dw_max, dw)
        return self.vx, self.vy, self.omega
