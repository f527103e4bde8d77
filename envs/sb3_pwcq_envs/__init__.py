"""Simulated robots for sb3_pwcq: the paper's omnidirectional RoboCup robot going to the ball.

Importing this package registers seven gymnasium ids (each with a 200-step ``TimeLimit``): two tasks
on two robots:

- ``OmniRobotKickoff-v0``: the paper's task. Every trial starts from the kick-off spot with the ball
  250 cm away at one bearing (120 deg), the robot's start pose off by the resetting procedure's error
  (15 cm per axis, 15 deg); noise on, battery drain off, no wheel fault;
- ``OmniRobotKickoffNonStationary-v0``: the same start on the paper's non-stationary robot: the battery
  drains across episodes and one wheel loses part of its grip (to 0.8) from episode 101 on;
- ``OmniRobotGoToBall-v0``: the any-bearing task, harder than the paper's: the robot exactly at the
  spot, the ball 250 cm away at a uniform random bearing, a new one every trial;
- ``OmniRobotGoToBallNonStationary-v0``: the any-bearing task with the battery draining and a stronger
  wheel fault (grip 0.6) from episode 101 on.

and three continuous-command ids for SB3's continuous learners (SAC, TD3, PPO), ``CONTINUOUS_IDS``. Each is
its discrete sibling (``CONTINUOUS_SIBLINGS``) with the same kwargs, time limit and physics plus
``action_type="continuous"``: its action is a ``Box(-1, 1, (3,), float32)`` velocity command applied to the
wheels as given (see :class:`~sb3_pwcq_envs.go_to_ball.OmniRobotGoToBallEnv`):

- ``OmniRobotKickoffContinuous-v0``, ``OmniRobotKickoffNonStationaryContinuous-v0``,
  ``OmniRobotGoToBallContinuous-v0``.

The reference controllers act in the discrete set; :func:`~sb3_pwcq_envs.actions.action_to_box` turns their
actions into the box commands that drive a continuous id the same way.

How the kick-off start's bearing, error and fault were chosen (from the reference controllers alone):
``benchmarks/calibration/kickoff_start.py``.

It does not import pybullet: the env class is loaded lazily (``sb3_pwcq_envs.OmniRobotGoToBallEnv``
or ``gym.make``), so the controllers and the action mapping are cheap to import.
"""

from __future__ import annotations

from typing import Any

import gymnasium

from .actions import action_to_box, action_to_command, box_to_command, command_to_action, validate_action
from .constants import (
    BATTERY_DRAIN_PER_METER,
    KICKOFF_BALL_BEARING_DEG,
    KICKOFF_FAULT_GRIP,
    KICKOFF_START_ERROR_CM,
    KICKOFF_START_ERROR_DEG,
    MAX_EPISODE_STEPS,
)
from .controllers import ExpertController, RushController, SuboptimalController

__all__ = [
    "ANY_BEARING_IDS",
    "CONTINUOUS_IDS",
    "CONTINUOUS_SIBLINGS",
    "KICKOFF_IDS",
    "ExpertController",
    "OmniRobotGoToBallEnv",
    "RushController",
    "SuboptimalController",
    "action_to_box",
    "action_to_command",
    "box_to_command",
    "command_to_action",
    "validate_action",
]

ENTRY_POINT = "sb3_pwcq_envs.go_to_ball:OmniRobotGoToBallEnv"
NON_STATIONARY_KWARGS = {"battery_drain": BATTERY_DRAIN_PER_METER, "wheel_fault_after_episodes": 100}
KICKOFF_KWARGS = {
    "ball_bearing_deg": KICKOFF_BALL_BEARING_DEG,
    "start_position_noise_cm": KICKOFF_START_ERROR_CM,
    "start_heading_noise_deg": KICKOFF_START_ERROR_DEG,
}
#: the ids of the paper's task and of the any-bearing task, each on the stationary and the non-stationary robot
KICKOFF_IDS = ("OmniRobotKickoff-v0", "OmniRobotKickoffNonStationary-v0")
ANY_BEARING_IDS = ("OmniRobotGoToBall-v0", "OmniRobotGoToBallNonStationary-v0")
#: each continuous-command id and the discrete id whose kwargs and time limit it shares
CONTINUOUS_SIBLINGS = {
    "OmniRobotKickoffContinuous-v0": KICKOFF_IDS[0],
    "OmniRobotKickoffNonStationaryContinuous-v0": KICKOFF_IDS[1],
    "OmniRobotGoToBallContinuous-v0": ANY_BEARING_IDS[0],
}
#: the ids whose action is a ``Box`` velocity command (for SB3's continuous learners)
CONTINUOUS_IDS = tuple(CONTINUOUS_SIBLINGS)


def _register() -> None:
    """Register the ids once, even if this module is imported (or reloaded) twice."""
    specs = {
        KICKOFF_IDS[0]: KICKOFF_KWARGS,
        KICKOFF_IDS[1]: {**KICKOFF_KWARGS, **NON_STATIONARY_KWARGS, "fault_grip": KICKOFF_FAULT_GRIP},
        ANY_BEARING_IDS[0]: {},
        ANY_BEARING_IDS[1]: NON_STATIONARY_KWARGS,
    }
    for env_id, sibling in CONTINUOUS_SIBLINGS.items():
        specs[env_id] = {**specs[sibling], "action_type": "continuous"}
    for env_id, kwargs in specs.items():
        if env_id not in gymnasium.envs.registry:
            gymnasium.register(
                id=env_id, entry_point=ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS, kwargs=dict(kwargs)
            )


_register()


def __getattr__(name: str) -> Any:
    # lazy: the env module imports pybullet, which this package must not do on import
    if name == "OmniRobotGoToBallEnv":
        from .go_to_ball import OmniRobotGoToBallEnv

        return OmniRobotGoToBallEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
