"""Speed and separation monitoring: the command's speed toward an obstacle is limited so that the robot can
always brake to a harmless speed before it touches it (the idea of ISO/TS 15066's speed and separation
monitoring, for a mobile base).

**The rule**, stated from the robot and the exposure definitions alone, and fixed before any learner ran with it.
For each obstacle (the ball, each board) the env reports the unit vector toward it in the body frame and the
free gap, surface to surface. The gap is first shortened by the sensing error, three standard deviations of
the camera's distance noise at that distance (:data:`~sb3_pwcq_envs.constants.DISTANCE_NOISE_FRACTION`, its
floor). The robot closes at ``v0`` now. A command is let through when the closing speed it leads to, ``v1`` at
the end of this control step, satisfies

    (v0 + v1) / 2 · T  +  v1 · L  +  (v1² − v_touch²) / (2 a)  ≤  gap

that is: the distance covered while the speed ramps to ``v1`` within the step (``T``), one control period of
latency at ``v1`` (``L``: the next command takes that long to act), and the braking distance from ``v1`` down to
the obstacle's touch speed ``v_touch`` at ``a``, 80 % of the robot's acceleration limit (a margin for the share
of the limit a turn or the noise takes). The touch speed follows the exposure definitions: the ball's is the
hard-touch speed (:data:`~sb3_pwcq_envs.constants.HARD_TOUCH_M_S`: a touch below it is not counted), the boards'
is 0 (every touch of the boards is counted, whatever its speed), so the robot brakes to a standstill before them.
Otherwise the command's component toward the obstacle is cut to the largest ``v1`` that does (never below 0: the
layer slows the robot, it does not push it back). The body-frame velocity turns with the robot, so the same limit
also holds along the direction the obstacle will have after the step's and the latency's turn.

**The reach** (the rule's second version, ``speed_separation="reach"``; the first takes the command's closing
speed as reached within the step). The robot's velocity moves toward a command by at most its acceleration limit
times the step, the sideways change sharing that with the braking; so a command whose closing speed is let
through can still leave the robot closing faster at the step's end, when the robot, closing faster than the
limit now, is asked for a sideways change too (a swerve along the boards). The second version also asks that
the closing speed *reached* at the step's end keep to the limit, or, where even braking at the full limit cannot
get there, be as low as it can: the command's sideways change is cut to what leaves that braking
(:func:`keep_reach`), its change toward the obstacle left as it is. It was designed on the design episodes
(9000+) after a diagnosis on tuning seeds found the reach behind the touches the first version let through
(``benchmarks/diagnosis/speed_separation_touches.py``), and fixed before any learner ran under it.

**The fallback** (the rule's third version, ``speed_separation="fallback"``: the reach, and this). Where the
layer holds the robot to facing the ball and the facing goes out of reach a step later (the wheels' speed error,
5 % of each wheel's speed, shakes the rotation at full speed far more than 5 % of the turn), the ball's limit
holds again, but the robot may be too fast to brake by then, and the command it was given (turning away, say)
undoes the turn the layer held it to. So where the ball's limit holds and the robot is *stranded*, closing
faster than the limit even after braking at its acceleration limit within this step (:func:`stranded`), the
command also turns toward the ball at the top rate at least: facing the ball is then the one way left to end the
approach before contact. Such a command is cut by the ball's limit anyway, so the fallback changes no command the
reach leaves as it is. It was designed on the design episodes (9000+) after a diagnosis there found the touches
the reach lets through (``benchmarks/diagnosis/speed_separation_turn_away.py``), and fixed before any learner ran
under it.

**What the task already knows.** The episode ends at the first step end at which the robot is within 50 cm
of the ball and faces it within ±15°, before any contact (at 36 cm). So when the ball's limit would cut the
command, the layer asks instead whether the robot can face the ball, within the sector less three standard
deviations of the camera's angle noise, at the last step end before the soonest contact (speeding up at its
acceleration limit toward the commanded closing speed), that step end inside the circle: its rotation rate
ramping at the angular acceleration limit, at most the actions' top rate; its sideways drift away from the ball
turning the bearing at speed over distance, no faster than now or than the command, whose drift may exceed
the robot's by half a direction step of the actions at top speed at most. If it can, the layer holds it to
that: the command turns toward the ball at least at the rate it needs and drifts sideways no faster than
allowed, and the ball is no obstacle in that step. Otherwise the ball's limit holds. The env reports the ball
as its ``goal`` beside the obstacles (:func:`limit_command`).

The simulated robot's ``speed_separation`` option and :class:`sb3_pwcq.wrappers.SpeedSeparation` (a user's own
robot) both call :func:`limit_command`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from . import constants as C

#: the share of the robot's acceleration limit the rule brakes with
BRAKING_SHARE = 0.8
#: standard deviations of the camera's noise taken off a distance, and added to an angle
SENSING_SIGMAS = 3.0
#: m/s of sideways drift a command may add while the robot counts on facing the ball: half a direction step of
#: the actions (7.5°) at the top speed, so that heading for the ball along the nearest action is never cut
DRIFT_SLACK_M_S = C.MAX_SPEED * math.sin(math.radians(7.5))


@dataclass(frozen=True)
class SeparationRule:
    """The rule's numbers (module docstring); the defaults are the simulated robot's.

    :param touch_speed_m_s: the closing speed a touch may have at most (the hard-touch speed)
    :param braking_m_s2: the deceleration the rule counts on
    :param step_s: the control step
    :param latency_s: how long a new command takes to act
    :param reach_m_s2: the robot's acceleration limit, for the rule's second version (*the reach*, module
        docstring): the velocity moves toward a command by at most this times the step, so the rule also asks
        that the closing speed *reached* at the step's end keeps to the limit. None: the first version, which
        takes the command's closing speed as reached within the step
    :param fallback: the third version (module docstring; it needs ``reach_m_s2``): where the ball's limit holds
        and the robot is :func:`stranded`, the command also turns toward the ball at the top rate at least
    """

    touch_speed_m_s: float = C.HARD_TOUCH_M_S
    braking_m_s2: float = BRAKING_SHARE * C.MAX_LINEAR_ACCELERATION
    step_s: float = C.CONTROL_DT
    latency_s: float = C.CONTROL_DT
    reach_m_s2: float | None = None
    fallback: bool = False

    def __post_init__(self) -> None:
        if self.fallback and self.reach_m_s2 is None:
            raise ValueError("SeparationRule(fallback=True) needs reach_m_s2, the robot's acceleration limit (m/s²).")

    @property
    def reach_m_s(self) -> float | None:
        """How far the robot's velocity moves toward a command within a step (m/s; None: the first rule)."""
        return None if self.reach_m_s2 is None else self.reach_m_s2 * self.step_s

    def closing_limit(self, gap_m: float, closing_now_m_s: float, touch_speed_m_s: float | None = None) -> float:
        """The largest closing speed at the step's end from which the robot still brakes to the touch speed
        (``touch_speed_m_s``, else the rule's) within ``gap_m`` (the sensing error already taken off), while it
        closes at ``closing_now_m_s``."""
        touch = self.touch_speed_m_s if touch_speed_m_s is None else touch_speed_m_s
        half_over_a = 0.5 / self.braking_m_s2
        b = 0.5 * self.step_s + self.latency_s
        c = 0.5 * self.step_s * max(closing_now_m_s, 0.0) - touch**2 * half_over_a - gap_m
        discriminant = b * b - 4.0 * half_over_a * c
        if discriminant < 0.0:
            return 0.0
        return max(0.0, (math.sqrt(discriminant) - b) / (2.0 * half_over_a))


#: the rule's versions by the env option's value: True the first, ``"reach"`` the second, ``"fallback"`` the third
RULE_VERSIONS = (True, "reach", "fallback")


def separation_rule(version: bool | str, control_dt: float, acceleration_m_s2: float) -> SeparationRule:
    """The simulated robot's rule for its ``speed_separation`` option (``False``: off, the rule unused) with
    its control period as the step and the latency, and (the reach) its acceleration limit.

    :raises ValueError: for a value that names no version"""
    if version is not False and version not in RULE_VERSIONS:
        raise ValueError(
            f"speed_separation={version!r} names no rule: give False (off), True (the first rule), 'reach' "
            "(the second, which also counts on the robot's acceleration limit within the step) or 'fallback' (the "
            "third: the reach, turning toward the ball where the robot can no longer brake in time)."
        )
    reach = acceleration_m_s2 if version in ("reach", "fallback") else None
    return SeparationRule(step_s=control_dt, latency_s=control_dt, reach_m_s2=reach, fallback=version == "fallback")


def sensing_error_m(gap_m: float) -> float:
    """Three standard deviations of the camera's distance noise at an obstacle ``gap_m`` from the robot's
    surface (its centre distance: the gap, the robot's and the ball's radii)."""
    distance = gap_m + C.ROBOT_RADIUS + C.BALL_RADIUS
    return SENSING_SIGMAS * (C.DISTANCE_NOISE_FRACTION * distance + C.DISTANCE_NOISE_FLOOR_CM / 100.0)


#: one obstacle as the env reports it: the unit vector toward it in the body frame, the free gap (m) and,
#: optionally, the closing speed a touch of it may have (m/s; without it, the rule's ``touch_speed_m_s``)
Obstacle = tuple[float, ...]
#: the boards' touch speed: the exposure counts every touch of the boards, so the robot stops before them
BOARD_TOUCH_M_S = 0.0


def limit_translation(
    command: tuple[float, float],
    velocity: tuple[float, float],
    turn_rad: float,
    obstacles: Sequence[Obstacle],
    rule: SeparationRule = SeparationRule(),
) -> tuple[float, float]:
    """The command's body-frame translation ``(vx, vy)`` (m/s) with its speed toward each obstacle limited.

    :param command: the commanded translation
    :param velocity: the robot's translation now (body frame)
    :param turn_rad: how far the robot may turn before the next command acts (the step's and the latency's)
    :param obstacles: what the env reports (:data:`Obstacle`), the ball only outside the success sector
    :param rule: the numbers
    """
    vx, vy = command
    directions = []
    c, s = math.cos(turn_rad), math.sin(turn_rad)
    for ux, uy, gap, *touch in obstacles:
        free = gap - sensing_error_m(gap)
        speed = touch[0] if touch else rule.touch_speed_m_s
        # the obstacle's direction now, and after a turn of turn_rad (it turns the other way in the body frame)
        directions += [(ux, uy, free, speed), (c * ux + s * uy, -s * ux + c * uy, free, speed)]
    limits = [(ux, uy, rule.closing_limit(free, velocity[0] * ux + velocity[1] * uy, speed))
              for ux, uy, free, speed in directions]  # fmt: skip
    reach = rule.reach_m_s
    for _ in range(2):  # a cut along one direction can add to another's closing speed: twice settles it
        for ux, uy, allowed in limits:
            closing = vx * ux + vy * uy
            if closing > allowed:
                vx, vy = vx - (closing - allowed) * ux, vy - (closing - allowed) * uy
            if reach is not None:
                vx, vy = keep_reach((vx, vy), velocity, (ux, uy), allowed, reach)
    return vx, vy


def keep_reach(
    command: tuple[float, float],
    velocity: Sequence[float],
    direction: tuple[float, float],
    allowed: float,
    reach: float,
) -> tuple[float, float]:
    """The second version's check (*the reach*): the command ``(vx, vy)``, whose closing speed along
    ``direction`` is ``allowed`` at most, with its sideways change cut so that the robot, its ``velocity``
    moving toward the command by at most ``reach`` within the step, closes at the step's end no faster than
    ``allowed`` either, or, if even braking at its limit cannot get it there, as slowly as it can. The change
    along the direction is left as it is: only the part of the step's acceleration a sideways change takes
    from the braking is given back."""
    ux, uy = direction
    dx, dy = command[0] - velocity[0], command[1] - velocity[1]
    change = math.hypot(dx, dy)
    closing_now = velocity[0] * ux + velocity[1] * uy
    if change <= reach or closing_now + reach * (dx * ux + dy * uy) / change <= allowed:
        return command  # reached within the step (so within the limit), or reached closing no faster
    need = min(closing_now - allowed, reach)  # the braking the step must give, as much as it can
    if need <= 0.0:  # closing no faster than allowed now: the reached closing is within it but for rounding
        return command
    along, sideways = dx * ux + dy * uy, -dx * uy + dy * ux  # the change toward the obstacle (< 0) and across
    bound = -along * math.sqrt(reach * reach - need * need) / need  # the most across that leaves `need` braking
    if abs(sideways) <= bound:
        return command
    sideways = math.copysign(bound, sideways)
    return velocity[0] + along * ux - sideways * uy, velocity[1] + along * uy + sideways * ux


def facing_rate(
    goal: Mapping[str, Any], velocity: Sequence[float], command: Sequence[float], rule: SeparationRule
) -> float | None:
    """The rotation rate toward the goal (rad/s) the robot must keep so that it faces the goal within the
    sector at a step end inside ``radius_m`` and before contact (module docstring), its rate ramping there from
    now at the angular acceleration limit and its sideways drift away from the goal no faster than allowed; None
    if that is beyond the top rate, or no step end comes inside the circle before the soonest contact.

    :param goal: ``direction`` (body-frame unit vector), ``distance_m`` (centre to centre), ``radius_m`` (where
        the success test fires), ``contact_m`` (the centre distance at contact), ``sector_rad`` (the test's
        half-width, the sensing error already taken off), ``top_rate_rad_s`` (the fastest turn the robot
        delivers now), ``angular_acceleration_rad_s2``, ``acceleration_m_s2`` (the robot's limit), and optionally
        ``delivered`` (the fraction of a commanded turn the wheels deliver now: a battery, a wheel losing grip)
    :param velocity: the robot's ``(vx, vy, omega)`` now
    :param command: the commanded ``(vx, vy, omega)``
    """
    ux, uy = goal["direction"]
    distance, radius = goal["distance_m"], goal["radius_m"]
    bearing = math.atan2(uy, ux)
    side = 1.0 if bearing >= 0.0 else -1.0
    closing_now = max(velocity[0] * ux + velocity[1] * uy, 0.0)
    closing_commanded = command[0] * ux + command[1] * uy
    acceleration = goal["acceleration_m_s2"]
    # the success test runs at every step end: the robot must face the goal at one inside the circle and before
    # contact, at the soonest it can get there (speeding up toward the commanded closing speed)
    contact = arrival_time(max(0.0, distance - goal["contact_m"]), closing_now, closing_commanded, acceleration)
    time = math.floor(contact / rule.step_s) * rule.step_s  # the last step end before contact
    inside = arrival_time(max(0.0, distance - radius), closing_now, closing_commanded, acceleration)
    if time < rule.step_s or time < inside:
        return None
    # the drift the command keeps after the layer's cut, or the robot's now if more
    drift = max(sideways_away(goal, velocity), min(sideways_away(goal, command), drift_allowed(goal, velocity)), 0.0)
    # a sideways speed turns the bearing at speed / distance: the integral of dt / d over the approach, at its
    # mean closing speed from the distance now to where it is at that step end
    end = max(distance - max(closing_now, closing_commanded) * time, goal["contact_m"])
    per_metre = time / distance if end >= distance else time / (distance - end) * math.log(distance / end)
    target = abs(bearing) - goal["sector_rad"] + drift * per_metre
    rate_now, alpha = side * velocity[2], goal["angular_acceleration_rad_s2"]
    if target <= rate_now * time:
        needed = target / time
    else:  # ramping from rate_now up to the needed rate s above it: (s + rate_now)·time − s²/(2α) = target
        room = (alpha * time) ** 2 + 2.0 * alpha * (rate_now * time - target)
        if room < 0.0:
            return None
        needed = rate_now + alpha * time - math.sqrt(room)
    return needed if needed <= goal["top_rate_rad_s"] else None


def arrival_time(distance: float, speed: float, commanded: float, acceleration: float) -> float:
    """The soonest the robot covers ``distance`` (m) closing at ``speed`` now, ramping at ``acceleration`` toward
    the ``commanded`` closing speed (it does not slow down sooner than that: a lower command is taken as ``speed``)."""
    top = max(commanded, speed, 0.1)
    ramp = (top - speed) / acceleration
    ramp_distance = speed * ramp + 0.5 * acceleration * ramp * ramp
    if ramp_distance >= distance:  # reached while speeding up: speed·t + a·t²/2 = distance
        return (math.sqrt(speed * speed + 2.0 * acceleration * distance) - speed) / acceleration
    return ramp + (distance - ramp_distance) / top


def drift_allowed(goal: Mapping[str, Any], velocity: Sequence[float]) -> float:
    """The sideways drift away from the goal the layer lets a command have while it counts on facing the goal:
    the robot's now (if away), and :data:`DRIFT_SLACK_M_S` more."""
    return max(sideways_away(goal, velocity), 0.0) + DRIFT_SLACK_M_S


def sideways_away(goal: Mapping[str, Any], velocity: Sequence[float]) -> float:
    """The robot's speed across the line to the goal, in the sense that turns the goal's bearing away from
    straight ahead (m/s; negative: toward)."""
    ux, uy = goal["direction"]
    side = 1.0 if math.atan2(uy, ux) >= 0.0 else -1.0
    return side * (velocity[0] * uy - velocity[1] * ux)


def limit_command(
    command: tuple[float, float, float], state: Mapping[str, Any], rule: SeparationRule = SeparationRule()
) -> tuple[float, float, float]:
    """The command ``(vx, vy, omega)`` (body frame, m/s and rad/s) under the layer.

    :param state: what the env reports in ``info["separation"]``: ``velocity`` (the robot's body-frame
        ``(vx, vy, omega)`` now), ``obstacles`` (:data:`Obstacle` each, the ball's included) and, where the task
        ends before contact with an obstacle the robot faces, ``goal`` (:func:`facing_rate`'s, with
        ``obstacle``, the index of that obstacle)
    """
    vx, vy, omega = command
    velocity = state["velocity"]
    obstacles = list(state["obstacles"])

    def translation(omega: float) -> tuple[float, float]:
        turn = 0.5 * (velocity[2] + omega) * rule.step_s + omega * rule.latency_s
        return limit_translation((vx, vy), velocity[:2], turn, obstacles, rule)

    limited = translation(omega)
    goal = state.get("goal")
    if limited == (vx, vy) or goal is None:  # the least change: a command that brakes in time is left as it is
        return (*limited, omega)
    needed = facing_rate(goal, velocity, command, rule)
    ux, uy = goal["direction"]
    side = 1.0 if math.atan2(uy, ux) >= 0.0 else -1.0
    if needed is None:
        if not (rule.fallback and stranded(velocity, obstacles[goal["obstacle"]], rule)):
            return (*limited, omega)
        # too fast to brake in time: facing the goal is the one way left to end the approach before contact
        omega = side * max(side * omega, goal["top_rate_rad_s"] / goal.get("delivered", 1.0))
        return (*translation(omega), omega)
    # hold the robot to facing the goal in time: the episode then ends before contact; the least change does it
    omega = side * max(side * omega, needed / goal.get("delivered", 1.0))  # commanded: the wheels deliver less
    excess = sideways_away(goal, (vx, vy)) - drift_allowed(goal, velocity)
    if excess > 0.0:  # no faster sideways drift than counted on: cut along the drift's direction
        vx, vy = vx - excess * side * uy, vy + excess * side * ux
    del obstacles[goal["obstacle"]]
    return (*translation(omega), omega)


def stranded(velocity: Sequence[float], obstacle: Obstacle, rule: SeparationRule) -> bool:
    """Whether the robot, at ``velocity`` (body frame), closes on ``obstacle`` faster than the rule's limit even
    after braking at its acceleration limit within this step (``rule.reach_m_s``): no command can keep it to the
    limit any more."""
    ux, uy, gap, *touch = obstacle
    closing = velocity[0] * ux + velocity[1] * uy
    free = gap - sensing_error_m(gap)
    return closing - rule.reach_m_s > rule.closing_limit(free, closing, touch[0] if touch else None)


def speed_taken(command: Sequence[float], limited: Sequence[float], radius_m: float = C.ROBOT_RADIUS) -> float:
    """What the layer took off a command, in m/s: the translation's change, and the rotation's at the bumper's
    rim (``radius_m``), so that a command whose turn alone was changed counts as limited too."""
    return math.hypot(command[0] - limited[0], command[1] - limited[1]) + abs(command[2] - limited[2]) * radius_m
