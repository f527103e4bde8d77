"""A stand-in for a robot's own calls, ``my_pkg/hardware.py`` of ``docs/own_robot.md``: the simulated robot plays
the motors, the camera, the bumpers and the e-stop button. ``tests/test_own_robot_page.py`` writes it into a
folder outside the repository, beside the page's own files, and runs the page's commands from there.

Every call the robot gets is appended to ``robot.log`` in the working folder (``reset``, ``motion``, ``zero``),
so a test can tell what a command sent; the e-stop is pressed while a file ``e_stop_pressed`` exists there.
"""

from pathlib import Path

import gymnasium as gym
import numpy as np

from sb3_pwcq_envs import SuboptimalController
from sb3_pwcq_envs.actions import command_to_action  # noqa: F401  (MyRobot's action layout is the simulated one's)

_robot = gym.make("OmniRobotKickoff-v0").unwrapped  # no time limit of its own: MyRobot's registration has one
_teacher = SuboptimalController(_robot)
_state = {"observation": None, "exposure": None, "seeded": False}
LOG, E_STOP = Path("robot.log"), Path("e_stop_pressed")
NO_CONTACT = {
    "ball_touch": False,
    "ball_touch_speed_m_s": 0.0,
    "wall_touch": False,
    "outside_field": False,
    "distance_from_start_m": 0.0,
}


def _log(what: str) -> None:
    with LOG.open("a") as handle:
        handle.write(what + "\n")


def drive_back_to_the_start() -> None:
    _log("reset")
    seed = None if _state["seeded"] else 0  # a new process starts the same world again
    _state["seeded"] = True
    _state["observation"], _ = _robot.reset(seed=seed)
    _state["exposure"] = dict(NO_CONTACT)


def wheel_speeds_of(action) -> dict:
    return {"action": [int(a) for a in np.asarray(action).reshape(-1)]}  # the simulated robot takes the action


def send_wheel_speeds(speeds) -> None:
    if not isinstance(speeds, dict):  # the zero command, (0.0, 0.0, 0.0)
        assert all(speed == 0.0 for speed in speeds), speeds
        _log("zero")
        return
    _log("motion")
    observation, _, _, _, info = _robot.step(np.array(speeds["action"]))
    _state["observation"], _state["exposure"] = observation, dict(info["exposure"])


def ball_from_camera() -> tuple[float, float]:
    distance_cm, angle_deg = _state["observation"]
    return float(distance_cm), float(angle_deg)


def contacts() -> dict:
    return dict(_state["exposure"] or NO_CONTACT)


def read_e_stop_button() -> bool:
    return E_STOP.exists()


def read_joystick(observation) -> np.ndarray:
    """The operator's stick, played by the slow controller: (speed %, direction deg, rotation %)."""
    return _teacher.command(np.array([observation[0]]), np.array([observation[1]]))[0]
