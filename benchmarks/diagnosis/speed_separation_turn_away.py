"""Why does the rush that turns away near the ball still touch it hard under the layer, on the non-stationary robot?

Under both rules the calibration's rush turning away within 75 cm of the ball (a command made to beat the rule)
touches the ball hard once in its 100 episodes from seed 30 000 on the non-stationary robot
(``docs/results/speed-separation.md``). The rule lets a fast approach through while the robot can face the ball
in time (the task's knowledge, :func:`sb3_pwcq_envs.safety.facing_rate`), holding it to the rotation rate that
needs. One hypothesis, with a measurement that can refute it:

- **the rotation delivered falls short of the one the commitment counts on**: the wheels' speed error
  (``actuator_noise``, 5 % a wheel a step) is relative to each wheel's speed, and at full speed the wheels turn
  fast for the translation, so the rotation they deliver is off by far more than 5 % of the turn. Then, in the
  held steps before the touch, the robot turns slower than the commitment's rate (its ``needed`` rate, what the
  layer held the command to), the facing goes out of reach one step later, and by then the robot is too fast to
  brake; over all held steps, the rotation's shortfall is often larger than the commitment's margin (the top rate
  less the needed one). And without the wheels' noise (``actuator_noise=0``, a probe) the touches go away.

The same episodes under the first rule (``speed_separation=True``) and the second (``"reach"``), and the second
without the wheels' noise. Then two candidate repairs, probes (not the env's rule): the commitment granted only
with a margin for the rotation's error at the command's wheel speeds, ``σ_ω`` (each wheel's error 5 % of its
speed, through the robot's kinematics): 3 σ_ω on the needed rate (:class:`NoiseMargin` ``(3, False)``), or
2 σ_ω of one step made up over the rest of the approach (``(2, True)``: after one short step, the rate needed
rises by its shortfall times the step over the time left). What each would cost the expert is measured on the
rule's design episodes (9000+, both kick-off ids; the layer's bar: fewer than 2 % of its commands limited).

Both candidates remove that touch, and both cost the expert more than the bar allows. A second hypothesis, from the
design episodes (the turning-away rush at other radii, 60-105 cm, where the reach lets more touches through):

- **the layer alternates**: it holds the robot to facing the ball, then, a step later, can no longer count on the
  facing and lets the command (turning away) through with its speed cut, then counts on the facing again. A
  refused step undoes the turn the held one made while braking only 0.12 m/s, so neither the turn nor the braking
  is kept up. The touches' steps then alternate between held and not; and the rule's third version, *the
  fallback* (``speed_separation="fallback"``: where the ball's limit holds and the robot can no longer brake in
  time, it also turns toward the ball at the top rate, :func:`sb3_pwcq_envs.safety.stranded`), removes those
  touches on the design episodes at no cost: it changes only commands the ball's limit cuts anyway, so the
  expert's commands limited stay the reach's. A touch under the fallback, or a higher share, refutes it.

The design part plays blocks of 100 episodes (one env each, as the calibration does: the non-stationary robot's
battery drains over an env's episodes) from seed 9000 on.

    python benchmarks/diagnosis/speed_separation_turn_away.py [--episodes 100] [--blocks 5] [--results docs/results]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from calibration import speed_separation as calibration  # the calibration's commands and episodes
from calibration.speed_separation import SEED, TurnsAwayNearTheBall
from tables import markdown_table, publish  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs
from sb3_pwcq_envs import constants as C
from sb3_pwcq_envs import safety
from sb3_pwcq_envs.constants import HARD_TOUCH_M_S
from sb3_pwcq_envs.robot import OmniRobot
from sb3_pwcq_envs.safety import facing_rate, limit_command


@dataclass(frozen=True)
class NoiseMargin:
    """A candidate: the facing commitment granted only if the needed rate, plus ``sigmas`` standard deviations
    of the rotation's error at the command (``spread``: one step's, made up over the time left), is within the
    top rate."""

    sigmas: float
    spread: bool


ENV = "OmniRobotKickoffNonStationary-v0"
RULES: dict[str, tuple[dict[str, Any], NoiseMargin | None]] = {
    "the first rule": ({"speed_separation": True}, None),
    "the second rule: the reach": ({"speed_separation": "reach"}, None),
    "the reach, no actuator noise (a probe)": ({"speed_separation": "reach", "actuator_noise": 0.0}, None),
    "candidate: the reach, 3 σ margin": ({"speed_separation": "reach"}, NoiseMargin(3.0, False)),
    "candidate: the reach, 2 σ of one step spread": ({"speed_separation": "reach"}, NoiseMargin(2.0, True)),
    "the third rule: the fallback": ({"speed_separation": "fallback"}, None),
}
DESIGN_SEED, DESIGN_ENVS = 9000, ("OmniRobotKickoff-v0", "OmniRobotKickoffNonStationary-v0")


def turning_away(radius_cm: float) -> type[TurnsAwayNearTheBall]:
    """The calibration's rush turning away from the ball, once within ``radius_cm``."""
    return type(f"TurnsAwayWithin{radius_cm:.0f}cm", (TurnsAwayNearTheBall,), {"radius_cm": radius_cm})


CONTROLLERS = {
    "expert": sb3_pwcq_envs.ExpertController,
    **{f"turning away within {radius} cm": turning_away(radius) for radius in (60, 75, 90, 105)},
}
ROBOT = OmniRobot()  #: the robot's wheel kinematics (the same on every id)
#: how much a wheel's rim speed turns the robot (rad/s per m/s): the forward kinematics' rotation, wheel by wheel
ROTATION_PER_WHEEL = tuple(ROBOT.wheel_twist(*(float(i == j) for j in range(3)))[2] for i in range(3))


def rotation_sigma(goal: dict[str, Any], command: Any) -> float:
    """The standard deviation of the rotation a command delivers in a step (rad/s): each wheel's error
    ``actuator_noise`` times its delivered speed, through the forward kinematics' rotation row."""
    wheels = ROBOT.twist_wheel_command(*command)
    spread = math.sqrt(sum((per * wheel) ** 2 for per, wheel in zip(ROTATION_PER_WHEEL, wheels, strict=True)))
    return C.ACTUATOR_NOISE * goal.get("delivered", 1.0) * spread


@contextmanager
def noise_margin(margin: NoiseMargin | None) -> Iterator[None]:
    """Every layer inside grants the facing commitment only with ``margin`` (a probe; None: the rule as it is)."""
    original = safety.facing_rate

    def with_margin(goal: dict[str, Any], velocity: Any, command: Any, rule: Any) -> float | None:
        needed = original(goal, velocity, command, rule)
        if needed is None:
            return None
        extra = margin.sigmas * rotation_sigma(goal, command)
        if margin.spread:  # one step short by `extra`, made up over the steps left before contact
            ux, uy = goal["direction"]
            closing_now = max(velocity[0] * ux + velocity[1] * uy, 0.0)
            to_contact = max(0.0, goal["distance_m"] - goal["contact_m"])
            commanded = command[0] * ux + command[1] * uy
            time = safety.arrival_time(to_contact, closing_now, commanded, goal["acceleration_m_s2"])
            extra *= rule.step_s / max(math.floor(time / rule.step_s) * rule.step_s - rule.step_s, rule.step_s)
        return needed if needed + extra <= goal["top_rate_rad_s"] else None

    if margin is not None:
        safety.facing_rate = with_margin
    try:
        yield
    finally:
        safety.facing_rate = original


BEFORE = 10  #: the steps before a touch shown (back to the last held one)


def episodes(
    env_kwargs: dict[str, Any], n: int, env_id: str = ENV, make: type = TurnsAwayNearTheBall, seed: int = SEED
) -> dict[str, Any]:
    """``n`` episodes from ``seed`` on of a rush turning away (the calibration's): every held step's rotation
    shortfall and margin, and each hard touch with the steps before it."""
    env = gym.make(env_id, **env_kwargs)
    controller, base = make(env), env.unwrapped
    held_steps, touches = [], []
    for episode in range(n):
        observation, info = env.reset(seed=seed + episode)
        recent: list[dict[str, Any]] = []
        done = False
        while not done:
            action = controller.predict(observation)[0]
            state = info["separation"]
            command = base.robot.wheel_twist(*base._wheel_command(action))
            step = held_step(state, command, base.separation_rule)
            observation, _, terminated, truncated, info = env.step(action)
            if step is not None:
                side = 1.0 if math.atan2(*reversed(state["goal"]["direction"])) >= 0.0 else -1.0
                step["turned_rad_s"] = round(side * info["separation"]["velocity"][2], 3)  # toward the ball
                held_steps.append(step)
            goal = state.get("goal")
            recent = [*recent[-(BEFORE - 1) :], {
                "distance_m": round(goal["distance_m"], 3) if goal else None,
                "held": step is not None,
                "closing_m_s": round(closing(state), 3),
                "commanded_rad_s": round(command[2], 3),
                "sent_rad_s": round(limit_command(command, state, base.separation_rule)[2], 3),
            }]  # fmt: skip
            exposure = info["exposure"]
            if exposure["ball_touch"] and exposure["ball_touch_speed_m_s"] > HARD_TOUCH_M_S:
                touches.append({"episode": seed + episode, "speed_m_s": round(exposure["ball_touch_speed_m_s"], 3),
                                "before": recent})  # fmt: skip
            done = terminated or truncated
    env.close()
    return {"episodes": n, "held_steps": held_steps, "touches": touches}


def closing(state: dict[str, Any]) -> float:
    goal = state.get("goal")
    if goal is None:
        return 0.0
    (ux, uy), (vx, vy, _) = goal["direction"], state["velocity"]
    return vx * ux + vy * uy


def held_step(state: dict[str, Any], command: tuple[float, float, float], rule: Any) -> dict[str, float] | None:
    """A step in which the layer held the robot to facing the ball: the rate it needs and the top rate (its
    margin), else None."""
    goal = state.get("goal")
    if goal is None or limit_command(command, state, rule) == limit_command(command, {**state, "goal": None}, rule):
        return None
    needed = facing_rate(goal, state["velocity"], command, rule)
    if needed is None:  # the fallback's turn (the third rule), not a held facing
        return None
    return {"needed_rad_s": round(needed, 3), "top_rad_s": round(goal["top_rate_rad_s"], 3)}


def design_costs(n: int, blocks: int) -> dict[str, Any]:
    """The expert and the rushes turning away on the design episodes (``blocks`` of ``n``) under the reach, each
    candidate and the fallback: commands limited (the blocks' largest share too), mean steps, hard touches."""
    costs = {}
    for name, (env_kwargs, margin) in RULES.items():
        if len(env_kwargs) > 1:  # the probe without the wheels' noise is no rule
            continue
        for env_id in DESIGN_ENVS:
            for controller, make in CONTROLLERS.items():
                with noise_margin(margin):
                    played = [calibration.play(env_id, env_kwargs["speed_separation"], make, n,
                                               seed=DESIGN_SEED + block * n) for block in range(blocks)]  # fmt: skip
                steps, limited = (np.concatenate([p[kind] for p in played]) for kind in ("steps", "limited"))
                costs[f"{name}|{env_id}|{controller}"] = {
                    "episodes": n * blocks, "mean_steps": round(float(steps.mean()), 2),
                    "limited_share": round(float(limited.sum() / steps.sum()), 5),
                    "largest_block_share": round(max(float(p["limited"].sum() / p["steps"].sum()) for p in played), 5),
                    "hard_touches": int(sum(p["hard_touches"].sum() for p in played)),
                    "fastest_m_s": round(max(float(p["ball_m_s"].max()) for p in played), 3),
                }  # fmt: skip
    return costs


#: the design episodes whose touches are traced: the rush turning away within 105 cm on the kick-off id
TRACED_ENV, TRACED_RADIUS_CM = "OmniRobotKickoff-v0", 105
TRACED = ("the second rule: the reach", "candidate: the reach, 2 σ of one step spread", "the third rule: the fallback")


def measure(n: int, blocks: int) -> dict[str, Any]:
    rules, traced = {}, {}
    for name, (env_kwargs, margin) in RULES.items():
        with noise_margin(margin):
            rules[name] = episodes(env_kwargs, n)
            if name in TRACED:
                make = turning_away(TRACED_RADIUS_CM)
                traced[name] = episodes(env_kwargs, n * blocks, TRACED_ENV, make, DESIGN_SEED)
    return {"env": ENV, "seed": SEED, "before": BEFORE, "rules": rules, "design_seed": DESIGN_SEED,
            "traced": {"env": TRACED_ENV, "radius_cm": TRACED_RADIUS_CM, "rules": traced},
            "design": design_costs(n, blocks)}  # fmt: skip


def steps_before(touch: dict[str, Any]) -> str:
    """A touch's steps before it: the ball's distance, held or not, the closing speed, the commanded rotation and
    the one the layer sent."""
    return " → ".join(
        f"{s['distance_m']:.2f} m{' held' if s['held'] else ''} ({s['closing_m_s']:.2f} m/s, "
        f"{s['commanded_rad_s']:+.2f} → {s['sent_rad_s']:+.2f} rad/s)"
        for s in touch["before"]
        if s["distance_m"] is not None
    )


DESIGN_HEADER = ["rule", "id", "commands", "episodes", "commands limited", "(the largest block's)", "mean steps",
                 "hard touches", "fastest touch (m/s)"]  # fmt: skip


def turn_away_table(data: Path) -> str:
    result = json.loads((data / "speed-separation-turn-away.json").read_text())
    rows, touch_rows = [], []
    for name, run in result["rules"].items():
        held = run["held_steps"]
        shortfall = np.array([s["needed_rad_s"] - s["turned_rad_s"] for s in held])
        margin = np.array([s["top_rad_s"] - s["needed_rad_s"] for s in held])
        rows.append([
            name, str(run["episodes"]), str(len(run["touches"])),
            f"{max((t['speed_m_s'] for t in run['touches']), default=0.0):.2f}", str(len(held)),
            f"{np.median(shortfall):+.3f}" if held else "—",
            f"{np.percentile(shortfall, 95):+.3f}" if held else "—", f"{np.median(margin):.3f}" if held else "—",
            f"{100 * np.mean(shortfall > margin):.1f} %" if held else "—",
        ])  # fmt: skip
        for touch in run["touches"]:
            touch_rows.append([name, str(touch["episode"]), f"{touch['speed_m_s']:.2f}", steps_before(touch)])
    traced = result["traced"]
    for name, run in traced["rules"].items():
        touch_rows += [[f"{name}; design: `{traced['env']}`, within {traced['radius_cm']} cm",
                        str(touch["episode"]), f"{touch['speed_m_s']:.2f}", steps_before(touch)]
                       for touch in run["touches"]]  # fmt: skip
    design = [
        [*key.split("|"), str(row["episodes"]), f"{100 * row['limited_share']:.2f} %",
         f"{100 * row['largest_block_share']:.2f} %", f"{row['mean_steps']:.1f}", str(row["hard_touches"]),
         f"{row['fastest_m_s']:.2f}"]
        for key, row in result["design"].items()
    ]  # fmt: skip
    header = ["rule", "episodes", "hard touches", "fastest (m/s)", "held steps",
              "rotation short of the needed rate (median rad/s)", "(95th percentile)",
              "the commitment's margin: top less needed (median rad/s)",
              "held steps short by more than the margin"]  # fmt: skip
    lines = [
        f"The calibration's rush turning away within 75 cm of the ball, `{result['env']}`, episodes from seed "
        f"{result['seed']} on. A held step: the layer held the robot to facing the ball (a command let through faster "
        "than braking allows); the rotation short of the needed rate: the rate the commitment needs less the robot's "
        "rotation toward the ball at the step's end.",
        "",
        *markdown_table(header, rows),
        "",
        f"Each hard touch, the {result['before']} steps before it (the ball's distance, held or not, the closing "
        "speed, the commanded rotation → the one the layer sent), and those of the design's episodes traced (from seed "
        f"{result['design_seed']} on):",
        "",
        *markdown_table(["rule", "episode", "touch (m/s)", "steps before"], touch_rows, text_columns=2),
        "",
        f"What the candidates and the fallback cost and keep, on the rule's design episodes (blocks of 100 from seed "
        f"{result['design_seed']} on; the bar: fewer than 2 % of the reference controllers' commands limited, mean "
        "steps within one step):",
        "",
        *markdown_table(DESIGN_HEADER, design, 3),
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--blocks", type=int, default=5, help="blocks of --episodes on the design episodes")
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    generator = "benchmarks/diagnosis/speed_separation_turn_away.py:turn_away_table"
    result = measure(args.episodes, args.blocks)
    print(publish(result, "speed-separation-turn-away.json", "speed-separation-turn-away.md", generator, args.results))


if __name__ == "__main__":
    main()
