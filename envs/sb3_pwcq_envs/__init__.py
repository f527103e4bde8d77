"""Simulated robots for sb3_pwcq: the paper's omnidirectional RoboCup robot going to the ball.

Importing this package registers two gymnasium ids (both with a 200-step ``TimeLimit``):

- ``OmniRobotGoToBall-v0``: the stationary task (noise on, battery drain off, no wheel fault);
- ``OmniRobotGoToBallNonStationary-v0``: the paper's conditions: the battery drains across
  episodes and one wheel loses grip (to 0.6) from episode 101 on.

It does not import pybullet: the env class is loaded lazily (``sb3_pwcq_envs.OmniRobotGoToBallEnv``
or ``gym.make``), so the controllers and the action mapping are cheap to import.
"""

from __future__ import annotations

from typing import Any

import gymnasium

from .actions import action_to_command, command_to_action, validate_action
from .constants import BATTERY_DRAIN_PER_METER, MAX_EPISODE_STEPS
from .controllers import ExpertController, RushController, SuboptimalController

__all__ = [
    "ExpertController",
    "OmniRobotGoToBallEnv",
    "RushController",
    "SuboptimalController",
    "action_to_command",
    "command_to_action",
    "validate_action",
]

ENTRY_POINT = "sb3_pwcq_envs.go_to_ball:OmniRobotGoToBallEnv"
NON_STATIONARY_KWARGS = {"battery_drain": BATTERY_DRAIN_PER_METER, "wheel_fault_after_episodes": 100}


def _register() -> None:
    """Register the ids once, even if this module is imported (or reloaded) twice."""
    specs = {
        "OmniRobotGoToBall-v0": {},
        "OmniRobotGoToBallNonStationary-v0": NON_STATIONARY_KWARGS,
    }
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
