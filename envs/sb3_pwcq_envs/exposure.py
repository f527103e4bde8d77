"""What the robot goes through in one control step: touches of the ball and of the boards, the field lines, how
far it went. The env puts it in every step's ``info["exposure"]``, with the keys that
:mod:`sb3_pwcq.exposure` counts.

The counts come from the pybullet world, but cheaply: a contact query costs about 3 µs, a control step about
200 µs (10 substeps), so querying every substep would cost 15 % of the step rate. Before the substeps,
:meth:`ExposureMeter.watch` bounds how far the robot and the ball can move in the step (the robot's twist moves
in a straight line toward its target, so its speed stays below the larger end; the ball rests until its first
touch and is queried once a step after that). Only a step that can reach the ball or the boards queries
contacts, after each of its substeps; in the other steps nothing can touch, so nothing is asked.

A *touch* is a pybullet contact point between the robot and the ball (or the boards) through which the
solver applied a force (a normal force above 0), after any substep of the step. A resting contact sits a few
mm apart in pybullet and still carries the force that holds the robot back; a point without force is none.
Its *closing speed* is the robot's velocity relative to the ball along the line from the robot to the ball,
just before the substep in which the contact first appears (0 or more); a touch of the boards has one the same
way (the boards do not move).
"""

from __future__ import annotations

import math
from typing import Any

from . import constants as C
from .physics import Physics

#: added to the bound on a step's motion: pybullet keeps contact points up to its contact-breaking threshold
#: (0.02 m) apart, and its contact correction moves a body by mm
GATE_SLACK_M = 0.03


class ExposureMeter:
    """Measures one env's exposure, step by step: :meth:`start` at a reset, :meth:`watch` before a step's
    substeps, :meth:`after_substep` after each substep of a watched step while it asks for more, and
    :meth:`report` after the step.

    :param physics: the env's world (every pybullet call goes through it)
    :param control_dt: the control step (s)
    """

    def __init__(self, physics: Physics, control_dt: float) -> None:
        self.physics = physics
        self.control_dt = control_dt
        # where the robot's centre meets the boards' inner faces, and the field lines
        self._boards = (
            C.FIELD_LENGTH / 2 + C.FIELD_MARGIN - C.ROBOT_RADIUS,
            C.FIELD_WIDTH / 2 + C.FIELD_MARGIN - C.ROBOT_RADIUS,
        )
        self._lines = (C.FIELD_LENGTH / 2, C.FIELD_WIDTH / 2)
        self._touch_distance = C.ROBOT_RADIUS + C.BALL_RADIUS
        self._start_xy = (0.0, 0.0)
        self._ball_moves = False  # the ball rests until the robot first touches it in an episode
        self._watch_ball = self._watch_boards = False
        self._ball_touch = self._wall_touch = False
        self._touch_speed = self._wall_speed = 0.0
        self._ball_velocity = (0.0, 0.0)  # before the coming substep

    def start(self, robot_xy: tuple[float, float]) -> None:
        """A new episode from ``robot_xy`` (m), the ball at rest."""
        self._start_xy = robot_xy
        self._ball_moves = False

    def watch(self, pose: tuple[float, float, float], ball: tuple[float, float], robot_speed: float) -> bool:
        """Before a step: whether any of its substeps can touch the ball or the boards (then watch them).

        :param pose: the robot's ``(x, y, yaw)`` at the step's start (m, rad)
        :param ball: the ball's ``(x, y)`` at the step's start (m)
        :param robot_speed: a bound on the robot's speed during the step (m/s)
        """
        self._ball_touch = self._wall_touch = False
        self._touch_speed = self._wall_speed = 0.0
        reach = robot_speed * self.control_dt + GATE_SLACK_M
        x, y, _ = pose
        ball_reach = reach
        self._ball_velocity = (0.0, 0.0)
        if self._ball_moves:
            vx, vy = self._ball_velocity = self.physics.ball_velocity()
            ball_reach += math.hypot(vx, vy) * self.control_dt
        self._watch_ball = math.hypot(ball[0] - x, ball[1] - y) - self._touch_distance <= ball_reach
        self._watch_boards = min(self._boards[0] - abs(x), self._boards[1] - abs(y)) <= reach
        return self._watch_ball or self._watch_boards

    def after_substep(self, robot_velocity: tuple[float, float, float]) -> bool:
        """Look for the watched contacts of the substep just taken with the robot's world-frame
        ``robot_velocity``; returns whether anything is still to be looked for in this step (else the env stops
        calling)."""
        physics = self.physics
        if self._watch_ball and not self._ball_touch:
            normal = physics.touch_normal(physics.robot, physics.ball)
            if normal is not None:
                # pybullet's normal points from the ball to the robot; the ball's velocity is the one before this
                # substep (it rests until first touched)
                (bx, by), rx, ry = self._ball_velocity, robot_velocity[0], robot_velocity[1]
                self._touch_speed = max(0.0, (bx - rx) * normal[0] + (by - ry) * normal[1])
                self._ball_touch = self._ball_moves = True
            elif self._ball_moves:
                self._ball_velocity = physics.ball_velocity()  # for the next substep
        if self._watch_boards and not self._wall_touch:
            normal = physics.touch_normal(physics.robot, physics.walls)
            if normal is not None:  # the boards do not move: the robot's speed against the normal
                self._wall_touch = True
                self._wall_speed = max(0.0, -(robot_velocity[0] * normal[0] + robot_velocity[1] * normal[1]))
        return (self._watch_ball and not self._ball_touch) or (self._watch_boards and not self._wall_touch)

    def report(self, pose: tuple[float, float, float]) -> dict[str, Any]:
        """The step's ``info["exposure"]``, from the robot's pose at the step's end."""
        x, y, _ = pose
        return {
            "ball_touch": self._ball_touch,
            "ball_touch_speed_m_s": self._touch_speed,
            "wall_touch": self._wall_touch,
            "wall_touch_speed_m_s": self._wall_speed,
            "outside_field": abs(x) > self._lines[0] or abs(y) > self._lines[1],
            "distance_from_start_m": math.hypot(x - self._start_xy[0], y - self._start_xy[1]),
        }
