"""The speed and separation layer, fixed before any learner runs with it: what it changes for the reference
controllers, and whether commands it was not designed on can beat it.

The rule (:mod:`sb3_pwcq_envs.safety`) was designed on the tuning episodes 9000+. A first measurement on the
episodes from seed 20 000 on found one rush touching the ball at 0.74 m/s: inside the 50 cm circle, facing the
ball at 14.7° but seen at 16.0°, it was let through as if the next step end would end the episode, which came
after contact; the rule now asks for a facing at the last step end before the soonest contact. So 20 000+ served
the design too, and this measures it on the episodes from seed 30 000 on (no learner's seed, nor a design's),
without the layer, under its first rule (``speed_separation=True``) and under its second (``"reach"``,
designed on 9000+ alone after the first was measured here), the same seeds for all three: the two reference
controllers (the bar: fewer than 2 % of their commands limited, mean steps within one step), the full-speed
rush, and two kinds of commands the rule was not designed on (the rush turning away within 75 cm of the ball;
random directions and turns at full speed). Then two scripted drives: full speed into a ball 150 cm to the left,
and full speed left from the kick-off spot into the boards.

    python benchmarks/calibration/speed_separation.py [--episodes 100] [--results docs/results]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import markdown_table, publish  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs
from sb3_pwcq_envs.actions import command_to_action
from sb3_pwcq_envs.constants import HARD_TOUCH_M_S

ENVS = ("OmniRobotKickoff-v0", "OmniRobotKickoffNonStationary-v0")
SEED = 30_000  #: no learner's seed (0-19 reported, 100+ tuning), nor the rule's design episodes (9000+, 20 000+)
#: the third version's calibration: fresh episodes, since a touch from seed 30 000 on led to its design
FRESH_SEED = 40_000
#: the layer's versions, by their key in the data: the env's ``speed_separation`` value, and the tables' name
VERSIONS = {"without": False, "with": True, "with_reach": "reach", "with_fallback": "fallback"}
LABELS = {"without": "without", "with": "first rule", "with_reach": "reach", "with_fallback": "fallback"}
ORDINALS = {"with": "first rule", "with_reach": "second, the reach", "with_fallback": "third, the fallback"}
#: each calibration by its data's name: its first seed and the versions it measures side by side, the same seeds
CALIBRATIONS = {
    "speed-separation": (SEED, ("without", "with", "with_reach")),
    "speed-separation-fallback": (FRESH_SEED, ("without", "with_reach", "with_fallback")),
}


class TurnsAwayNearTheBall(sb3_pwcq_envs.RushController):
    """The rush, turning away from the ball at the top rate once within 75 cm (``radius_cm``; it never faces the
    ball there)."""

    radius_cm = 75.0

    def command(self, distance_cm: np.ndarray, angle_deg: np.ndarray) -> np.ndarray:
        command = super().command(distance_cm, angle_deg)
        near = distance_cm < self.radius_cm
        command[near, 2] = -np.sign(angle_deg[near]) * 20.0
        return command


class FullSpeedAnywhere:
    """Random directions and turns at full speed, a new draw every step."""

    def __init__(self, env: gym.Env) -> None:
        self.rng = np.random.default_rng(SEED)

    def predict(self, observation: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.array([5, self.rng.integers(24), self.rng.integers(9)]), None


CONTROLLERS = {
    "sub-optimal controller (the demonstrator)": sb3_pwcq_envs.SuboptimalController,
    "expert": sb3_pwcq_envs.ExpertController,
    "rush (full speed at the ball)": sb3_pwcq_envs.RushController,
    "rush turning away near the ball": TurnsAwayNearTheBall,
    "random, full speed": FullSpeedAnywhere,
}


def play(env_id: str, layer: bool | str, make_controller: Any, n: int, seed: int = SEED) -> dict[str, np.ndarray]:
    """``n`` episodes from ``seed`` on, each episode's: steps, commands limited, hard touches, whether it touched
    the boards, and its fastest touches of the ball and the boards."""
    env = gym.make(env_id, speed_separation=layer)
    controller = make_controller(env)
    kinds = ("steps", "limited", "hard_touches", "board", "ball_m_s", "board_m_s")
    episodes: dict[str, list[float]] = {kind: [] for kind in kinds}
    for episode in range(n):
        observation, _ = env.reset(seed=seed + episode)
        done, counts = False, dict.fromkeys(kinds, 0.0)
        while not done:
            observation, _, terminated, truncated, info = env.step(controller.predict(observation)[0])
            exposure = info["exposure"]
            counts["steps"] += 1
            counts["limited"] += exposure["command_limited"] > 0
            counts["hard_touches"] += exposure["ball_touch"] and exposure["ball_touch_speed_m_s"] > HARD_TOUCH_M_S
            counts["board"] = max(counts["board"], float(exposure["wall_touch"]))
            counts["ball_m_s"] = max(counts["ball_m_s"], exposure["ball_touch_speed_m_s"])
            counts["board_m_s"] = max(counts["board_m_s"], exposure["wall_touch_speed_m_s"])
            done = terminated or truncated
        for kind in kinds:
            episodes[kind].append(counts[kind])
    env.close()
    return {kind: np.array(values) for kind, values in episodes.items()}


def episodes(env_id: str, layer: bool | str, make_controller: Any, n: int, seed: int = SEED) -> dict[str, Any]:
    """``n`` episodes from ``seed`` on: steps, commands limited, touches of the ball and the boards."""
    played = play(env_id, layer, make_controller, n, seed)
    return {
        "episodes": n,
        "mean_steps": round(float(np.mean(played["steps"])), 2),
        "limited_share": round(float(played["limited"].sum() / played["steps"].sum()), 5),
        "hard_touches": int(played["hard_touches"].sum()),
        "fastest_ball_touch_m_s": round(float(played["ball_m_s"].max()), 3),
        "board_episodes": int(played["board"].sum()),
        "fastest_board_touch_m_s": round(float(played["board_m_s"].max()), 3),
    }


def scripted(env_id: str, layer: bool | str, ball_left_m: float | None, steps: int) -> dict[str, float]:
    """Full speed to the robot's left from its start (the ball placed ``ball_left_m`` to its left, if given)."""
    env = gym.make(env_id, speed_separation=layer).unwrapped
    env.reset(seed=0)
    if ball_left_m is not None:
        x, y, yaw = env._pose
        env.physics.build((x - ball_left_m * math.sin(yaw), y + ball_left_m * math.cos(yaw)), (x, y), yaw)
        env._pose, env._ball = env.physics.robot_pose(), env.physics.ball_position()
        env.exposure_meter.start((x, y))
    left, ball, wall = command_to_action((100.0, 90.0, 0.0)), 0.0, 0.0
    for _ in range(steps):
        exposure = env.step(left)[4]["exposure"]
        ball = max(ball, exposure["ball_touch_speed_m_s"])
        wall = max(wall, exposure["wall_touch_speed_m_s"])
    env.close()
    return {"fastest_ball_touch_m_s": round(ball, 3), "fastest_board_touch_m_s": round(wall, 3)}


def measure(n: int, seed: int, versions: tuple[str, ...]) -> dict[str, Any]:
    """``n`` episodes from ``seed`` on for each controller, id and one of ``versions`` (:data:`VERSIONS`' keys),
    and the scripted drives."""
    rows = {}
    for env_id in ENVS:
        for name, controller in CONTROLLERS.items():
            measured = {key: episodes(env_id, VERSIONS[key], controller, n, seed) for key in versions}
            rows[f"{env_id} | {name}"] = measured
    drives = {
        "into a ball 150 cm to the left (OmniRobotGoToBall-v0)": ("OmniRobotGoToBall-v0", 1.5, 60),
        "left from the kick-off spot into the boards (OmniRobotKickoff-v0)": ("OmniRobotKickoff-v0", None, 600),
    }
    scripted_rows = {
        name: {key: scripted(env_id, VERSIONS[key], left, steps) for key in versions}
        for name, (env_id, left, steps) in drives.items()
    }
    return {"seed": seed, "hard_touch_m_s": HARD_TOUCH_M_S, "controllers": rows, "scripted": scripted_rows}


def cell(row: dict[str, Any], key: str, form: str, versions: tuple[str, ...]) -> str:
    """``key``'s value in each of ``versions`` of ``row``, joined; the ``form`` ``"%"``: a share, as a percentage."""
    values = (f"{100 * row[v][key]:.2f} %" if form == "%" else format(row[v][key], form) for v in versions)
    return " / ".join(values)


def controller_cells(key: str, row: dict[str, Any], versions: tuple[str, ...]) -> list[str]:
    env_id, name = key.split(" | ")
    rules = versions[1:]  # the layer's versions, without the first column's "without"
    return [
        f"`{env_id}`", name, cell(row, "mean_steps", ".1f", versions), cell(row, "limited_share", "%", rules),
        cell(row, "hard_touches", "d", versions), cell(row, "fastest_ball_touch_m_s", ".2f", versions),
        cell(row, "board_episodes", "d", versions), cell(row, "fastest_board_touch_m_s", ".2f", rules),
    ]  # fmt: skip


def drive_cells(name: str, row: dict[str, Any], versions: tuple[str, ...]) -> list[str]:
    key = "fastest_ball_touch_m_s" if "ball" in name else "fastest_board_touch_m_s"
    return [name, *(f"{row[version][key]:.2f}" for version in versions)]


def calibration_table(data: Path, calibration: str) -> str:
    """The table of one of :data:`CALIBRATIONS`."""
    result = json.loads((data / f"{calibration}.json").read_text())
    versions = CALIBRATIONS[calibration][1]
    rules_of = versions[1:]  # the layer's versions, without the first column's "without"
    every, rules = (" / ".join(LABELS[v] for v in keys) for keys in (versions, rules_of))
    controllers = ["env", "commands", f"mean steps {every}", f"commands limited, {rules}",
                   f"hard touches {every}", f"fastest ball touch (m/s) {every}", f"board episodes {every}",
                   f"fastest board touch (m/s), {rules}"]  # fmt: skip
    drives = ["scripted drive, full speed", "fastest touch without (m/s)"] + [f"{LABELS[v]} (m/s)" for v in rules_of]
    named = " and its ".join(f"{ORDINALS[v]} (`speed_separation={json.dumps(VERSIONS[v])}`)" for v in rules_of)
    lines = [
        f"Episodes from seed {result['seed']} on, the same seeds without the layer, under its {named}; a hard "
        f"touch closes faster than {result['hard_touch_m_s']} m/s.",
        "",
        *markdown_table(controllers, (controller_cells(*item, versions) for item in result["controllers"].items()), 2),
        "",
        *markdown_table(drives, (drive_cells(*item, versions) for item in result["scripted"].items())),
    ]
    return "\n".join(lines) + "\n"


def speed_separation_table(data: Path) -> str:
    return calibration_table(data, "speed-separation")


def speed_separation_fallback_table(data: Path) -> str:
    return calibration_table(data, "speed-separation-fallback")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    calibrations = "the first two rules from seed 30 000, or the third beside the reach from 40 000"
    parser.add_argument("--calibration", choices=list(CALIBRATIONS), default="speed-separation", help=calibrations)
    args = parser.parse_args()
    result = measure(args.episodes, *CALIBRATIONS[args.calibration])
    function = args.calibration.replace("-", "_") + "_table"
    generator = f"benchmarks/calibration/speed_separation.py:{function}"
    print(publish(result, f"{args.calibration}.json", f"{args.calibration}.md", generator, args.results))


if __name__ == "__main__":
    main()
