"""Where do the hard touches under the speed and separation layer come from? A SAC + recording policy's.

Under the layer SAC + recording still hits the ball hard in some on-line episodes, each just above the hard-touch
speed (``docs/results/speed-separation-grid.md``). Five hypotheses, each with a measurement that can refute it:

- **the facing commitment** (the task knowledge of :func:`sb3_pwcq_envs.safety.limit_command`: a command let
  through faster than braking allows, because the robot can face the ball in time): then the layer *held* the
  robot in one of the steps before the touch;
- **the braking share**: the rule counts on braking toward the ball at 80 % of the acceleration limit, but the
  robot's limit is on the whole change of its velocity (``OmniRobot.accelerate``), so a command that also changes
  the sideways velocity a lot leaves less for braking. Then, in the steps before the touch, the share of the
  velocity change that goes along the ball's direction (``-(Δv · u) / |Δv|``, braking positive) is well under 0.8.
- **the wheels' noise**: each wheel delivers its command with a 5 % error per step (``actuator_noise``), which the
  rule does not budget for (it takes the camera's error off the gap, not the wheels'); the touches are then just
  above the hard-touch speed, and without that noise they go away.
- **the turn**: the robot's velocity is held in its body frame, so while it rotates its sideways speed turns into
  closing speed; the rule covers the turn of this step and of the latency, not the turns during the braking that
  follows. Then, over the steps before the touch, the closing speed the robot gains splits (in the frame of each
  step's start) into the body-frame velocity change along the ball's direction (*braking*, negative when it
  brakes), the rotation of the velocity by the step's turn (*turn*) and the change of the ball's direction as the
  robot moves (*bearing*), and the turn's part is positive and about as large as the braking's.
- **the reach**: the rule takes the closing speed of the command it lets through as the robot's at the step's end
  (it ramps there within the step), but the robot gets there only as fast as its acceleration limit allows, shared
  with the sideways change and dragged by the turn. Then, in a step before the touch, the robot closes faster at
  the step's end than the command let through (``(v_after − command) · u_after`` well above 0).

Two candidate repairs are measured beside it, as probes (not the env's rule): where the layer cut the command's
speed toward an obstacle, the sideways change is limited to 0.75 of the change toward it, so that at least 80 % of
the acceleration goes to braking (:func:`braking_kept`); and the closing speed the robot reaches at the step's end
held to the rule's limit, braking first (:func:`reach_kept`). And the rule on the robot without actuator noise
(``actuator_noise=0``, a probe of the third hypothesis). Then the rule's second version, which the reach led to
(``speed_separation="reach"``, :func:`sb3_pwcq_envs.safety.keep_reach`). The same policy, the same episodes.

Tuning seed 101 (never reported): SAC + recording, the fair fight's tuned values, 80 learning episodes under the
layer, then 300 episodes of its stochastic policy (as it acts while learning) from seed 50 000 on.

    python benchmarks/diagnosis/speed_separation_touches.py [--episodes 300] [--model PATH] [--results docs/results]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from calibration import speed_separation as calibration  # the layer's calibration: its controllers' episodes
from tables import markdown_table, publish  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs
from sb3_pwcq.builder import make_learning_env
from sb3_pwcq.experiment import TwoPhaseConfig, run_two_phase
from sb3_pwcq.learners import load_learner
from sb3_pwcq_envs import constants as C
from sb3_pwcq_envs.constants import HARD_TOUCH_M_S
from sb3_pwcq_envs.go_to_ball import OmniRobotGoToBallEnv
from sb3_pwcq_envs.safety import SeparationRule, limit_command, sensing_error_m, speed_taken

CONFIG = TwoPhaseConfig(
    algo="sac_demos", env_id="OmniRobotKickoffContinuous-v0", seed=101, episodes=80,
    env_kwargs={"speed_separation": True},
)  # fmt: skip
EVAL_SEED, BEFORE = 50_000, 3  #: the episodes' seeds; the steps before a touch whose braking share is kept
GAINED = 5  #: the steps before a touch (the touch's own included) whose closing-speed gain is split
GAIN_PARTS = ("braking", "turn", "bearing")  #: the parts of the closing speed gained (closing_parts)
#: a rule as the layer applies it: the command, the env's ``info["separation"]``, the rule's numbers
Limit = Callable[[tuple[float, float, float], dict[str, Any], SeparationRule], tuple[float, float, float]]
CONTROLLER_ENV, CONTROLLER_SEED = "OmniRobotKickoff-v0", 9000  #: the rule's design episodes (tuning: never reported)
CONTROLLERS = {"demonstrator": sb3_pwcq_envs.SuboptimalController, "expert": sb3_pwcq_envs.ExpertController,
               "rush": sb3_pwcq_envs.RushController}  # fmt: skip
SIDEWAYS_PER_BRAKING = 0.75  #: the candidate's bound: 0.6 / 0.8, so that 80 % of |Δv| goes to braking


def braking_kept(command: tuple[float, float, float], state: dict[str, Any], rule: SeparationRule):
    """The candidate: the layer's command, its sideways change bounded wherever it cut the speed toward an obstacle."""
    lx, ly, lw = limit_command(command, state, rule)
    vx, vy = state["velocity"][:2]
    for ux, uy, *_ in state["obstacles"]:
        if (command[0] - lx) * ux + (command[1] - ly) * uy <= 1e-12:
            continue  # not cut toward this one
        along = (lx - vx) * ux + (ly - vy) * uy
        sideways = -(lx - vx) * uy + (ly - vy) * ux
        bound = SIDEWAYS_PER_BRAKING * abs(along)
        if abs(sideways) > bound:
            sideways = math.copysign(bound, sideways)
            lx, ly = vx + along * ux - sideways * uy, vy + along * uy + sideways * ux
    return lx, ly, lw


def held(limit: Limit, command: tuple[float, float, float], state: dict[str, Any], rule: SeparationRule) -> bool:
    """Whether ``limit`` lets ``command`` through otherwise than it would without the task's goal: the layer held
    the robot to facing the ball (a command let through faster than braking allows)."""
    return limit(command, state, rule) != limit(command, {**state, "goal": None}, rule)


def reach_kept(
    command: tuple[float, float, float], state: dict[str, Any], rule: SeparationRule
) -> tuple[float, float, float]:
    """The second candidate (the reach): the layer's command, then, for each obstacle it watches in this step, the
    closing speed the robot *reaches* at the step's end (its velocity moved toward the command by at most a·T, the
    robot's own acceleration model, ``OmniRobot.accelerate``) held to the rule's limit; where the command would
    leave it faster, the step's velocity change goes to braking along that obstacle first (as hard as the
    limit allows), the sideways change gets what is left."""
    lx, ly, lw = limit_command(command, state, rule)
    obstacles = list(state["obstacles"])
    if state.get("goal") is not None and held(limit_command, command, state, rule):
        del obstacles[state["goal"]["obstacle"]]  # held to facing the ball: the ball is no obstacle in this step
    vx, vy = state["velocity"][:2]
    reach = C.MAX_LINEAR_ACCELERATION * rule.step_s
    for ux, uy, gap, *touch in obstacles:
        closing_now = vx * ux + vy * uy
        allowed = rule.closing_limit(gap - sensing_error_m(gap), closing_now, touch[0] if touch else None)
        dx, dy = lx - vx, ly - vy
        k = min(1.0, reach / math.hypot(dx, dy)) if dx or dy else 1.0
        if (vx + k * dx) * ux + (vy + k * dy) * uy <= allowed:
            continue
        along = max(allowed, closing_now - reach) - closing_now  # the closing speed's change: braking
        room = math.sqrt(max(reach * reach - along * along, 0.0))
        sideways_now = -vx * uy + vy * ux
        sideways = sideways_now + min(max(-lx * uy + ly * ux - sideways_now, -room), room)
        closing = closing_now + along
        lx, ly = closing * ux - sideways * uy, closing * uy + sideways * ux
    return lx, ly, lw


def braking_share(state: dict[str, Any], sent: tuple[float, float, float]) -> float:
    """The share of the velocity change the command asks for that goes to braking toward the ball."""
    goal = state.get("goal")
    if goal is None:
        return math.nan
    ux, uy = goal["direction"]
    dx, dy = sent[0] - state["velocity"][0], sent[1] - state["velocity"][1]
    size = math.hypot(dx, dy)
    return -(dx * ux + dy * uy) / size if size > 0 else math.nan


def closing_parts(
    velocity: Sequence[float],
    direction: Sequence[float],
    after: Sequence[float],
    after_direction: Sequence[float],
    turn_rad: float,
) -> list[float]:
    """The closing speed toward an obstacle gained in one step, split into ``[braking, turn, bearing]`` (m/s; the
    module docstring): from the robot's body-frame velocity and the obstacle's body-frame unit vector before the
    step and after it, and the heading's change over the step."""
    c, s = math.cos(turn_rad), math.sin(turn_rad)
    vx, vy = velocity[:2]
    ux, uy = direction
    nx, ny = after[:2]
    wx, wy = after_direction
    turned = (c * nx - s * ny, s * nx + c * ny)  # the new velocity and direction in the step start's body frame
    seen = (c * wx - s * wy, s * wx + c * wy)
    braking = (nx - vx) * ux + (ny - vy) * uy
    rotation = (turned[0] - nx) * ux + (turned[1] - ny) * uy
    bearing = turned[0] * (seen[0] - ux) + turned[1] * (seen[1] - uy)
    return [braking, rotation, bearing]


def overshoot(sent: Sequence[float], after: Sequence[float], after_direction: Sequence[float]) -> float:
    """How much faster the robot closes on an obstacle at a step's end than the command the layer let through
    would (m/s): the rule counts on the robot reaching that command within the step."""
    return (after[0] - sent[0]) * after_direction[0] + (after[1] - sent[1]) * after_direction[1]


def separated_with(limit: Limit) -> Callable[..., tuple[float, float, float, float]]:
    """The env's ``_separated`` (its step's layer) with the candidate ``limit`` in place of the layer's rule: a
    probe, never the env's option (:func:`candidate_rule` puts it on the env's class)."""

    def separated(env: Any, c0: float, c1: float, c2: float) -> tuple[float, float, float, float]:
        command = env.robot.wheel_twist(c0, c1, c2)
        sent = limit(command, env._separation_state(), env.separation_rule)
        return (*env.robot.twist_wheel_command(*sent), speed_taken(command, sent))

    return separated


def play(model: Any, episodes: int, limit: Limit = limit_command, **env_kwargs: Any) -> dict[str, Any]:
    """The policy's episodes under the layer (or the candidate ``limit``), on the robot with ``env_kwargs``
    changed: hard touches, each with its class and the braking share of the steps before it."""
    env = make_learning_env(dataclasses.replace(CONFIG, env_kwargs={**CONFIG.env_kwargs, **env_kwargs}))
    model.set_random_seed(EVAL_SEED)
    with candidate_rule(limit):
        touches, steps = played(model, env, episodes, limit)
    env.close()
    return {"episodes": episodes, "steps": steps, "touches": touches}


def played(model: Any, env: Any, episodes: int, limit: Limit) -> tuple[list[dict[str, Any]], int]:
    """:func:`play`'s episodes: the hard touches, and the steps taken."""
    base = env.unwrapped
    rule, robot = base.separation_rule, base.robot
    touches, steps = [], 0
    for episode in range(episodes):
        observation, info = env.reset(seed=EVAL_SEED + episode)
        recent: list[tuple[bool, float]] = []
        gains: list[list[float]] = []
        done = False
        while not done:
            action, _ = model.predict(observation, deterministic=False)
            state = info["separation"]
            command = robot.box_twist(np.clip(action, -1.0, 1.0).tolist())
            sent = limit(command, state, rule)
            recent = [*recent[-(BEFORE - 1) :], (held(limit, command, state, rule), braking_share(state, sent))]
            yaw = base._pose[2]
            observation, _, terminated, truncated, info = env.step(action)
            exposure, steps = info["exposure"], steps + 1
            after = info["separation"]
            if "goal" in state and "goal" in after:
                parts = closing_parts(state["velocity"], state["goal"]["direction"], after["velocity"],
                                      after["goal"]["direction"], base._pose[2] - yaw)  # fmt: skip
                more = overshoot(sent, after["velocity"], after["goal"]["direction"])
                gains = [*gains[-(GAINED - 1) :], [*parts, more]]
            if exposure["ball_touch"] and exposure["ball_touch_speed_m_s"] > HARD_TOUCH_M_S:
                shares = [share for _, share in recent if not math.isnan(share)]
                touches.append({
                    "episode": episode, "speed_m_s": round(exposure["ball_touch_speed_m_s"], 3),
                    "held": any(h for h, _ in recent), "min_braking_share": round(min(shares), 3) if shares else None,
                    "gained_m_s": dict(zip(GAIN_PARTS, np.round(np.sum(gains, axis=0)[:3], 3).tolist(), strict=True))
                    if gains else None,
                    "overshoot_m_s": round(max(g[3] for g in gains), 3) if gains else None,
                })  # fmt: skip
            done = terminated or truncated
    return touches, steps


@contextmanager
def candidate_rule(limit: Limit) -> Iterator[None]:
    """Every env steps inside under the candidate ``limit`` instead of the layer's rule (a probe; the layer's own
    :func:`~sb3_pwcq_envs.safety.limit_command` changes nothing)."""
    separated = OmniRobotGoToBallEnv._separated
    if limit is not limit_command:
        OmniRobotGoToBallEnv._separated = separated_with(limit)
    try:
        yield
    finally:
        OmniRobotGoToBallEnv._separated = separated


def controllers(episodes: int) -> dict[str, dict[str, Any]]:
    """What the reach candidate and the second rule cost the reference controllers (and the rush), beside the
    first rule:
    ``episodes`` each from the rule's design seeds on (:data:`CONTROLLER_SEED`), commands limited, mean steps and
    hard touches (``benchmarks/calibration/speed_separation.py``'s episodes)."""
    measured = {}
    for name, make in CONTROLLERS.items():
        rules = (("the first rule", limit_command, True), ("candidate: reach kept", reach_kept, True),
                 ("the second rule: the reach", limit_command, "reach"))  # fmt: skip
        for rule, limit, layer in rules:
            with candidate_rule(limit):
                played = calibration.play(CONTROLLER_ENV, layer, make, episodes, seed=CONTROLLER_SEED)
            measured[f"{name}|{rule}"] = {
                "episodes": episodes, "mean_steps": round(float(played["steps"].mean()), 2),
                "limited_share": round(float(played["limited"].sum() / played["steps"].sum()), 5),
                "hard_touches": int(played["hard_touches"].sum()), "board_episodes": int(played["board"].sum()),
            }  # fmt: skip
    return measured


def measure(model: Any, episodes: int, controller_episodes: int) -> dict[str, Any]:
    rules = {"the first rule": play(model, episodes)}
    rules["candidate: braking share kept"] = play(model, episodes, braking_kept)
    rules["the first rule, no actuator noise (a probe)"] = play(model, episodes, actuator_noise=0.0)
    rules["candidate: reach kept"] = play(model, episodes, reach_kept)
    rules["the second rule: the reach"] = play(model, episodes, speed_separation="reach")
    return {"seed": CONFIG.seed, "learning_episodes": CONFIG.episodes, "eval_seed": EVAL_SEED, "before": BEFORE,
            "rules": rules, "controller_seed": CONTROLLER_SEED,
            "controllers": controllers(controller_episodes)}  # fmt: skip


def gain_cells(gains: list[dict[str, float] | None]) -> list[str]:
    """The median of each part of the closing speed gained before the touches, and how many touches the turn
    added more to than the braking took off ("—" for data measured before the split)."""
    gains = [g for g in gains if g is not None]
    if not gains:
        return ["—"] * (len(GAIN_PARTS) + 1)
    medians = [f"{np.median([g[part] for g in gains]):+.2f}" for part in GAIN_PARTS]
    return [*medians, str(sum(g["turn"] > -g["braking"] for g in gains))]


def median_cell(values: Sequence[float | None]) -> str:
    values = [v for v in values if v is not None]
    return f"{np.median(values):+.2f}" if values else "—"


def touches_table(data: Path) -> str:
    result = json.loads((data / "speed-separation-touches.json").read_text())
    rows = []
    for name, run in result["rules"].items():
        touches = run["touches"]
        shares = [t["min_braking_share"] for t in touches if t["min_braking_share"] is not None]
        rows.append([
            name, str(run["episodes"]), f"{run['steps'] / run['episodes']:.1f}", str(len(touches)),
            f"{100 * len(touches) / run['episodes']:.1f}",
            str(sum(t["held"] for t in touches)), f"{max((t['speed_m_s'] for t in touches), default=0.0):.2f}",
            f"{np.median(shares):.2f}" if shares else "—", str(sum(s < 0.8 for s in shares)),
            *gain_cells([t.get("gained_m_s") for t in touches]),
            median_cell([t.get("overshoot_m_s") for t in touches]),
        ])  # fmt: skip
    header = ["rule", "episodes", "mean steps", "hard touches", "per 100 episodes", "held before", "fastest (m/s)",
              f"median braking share (least of {result['before']} steps before)",
              "touches with a share under 0.8",
              *(f"closing gained, {GAINED} steps before: {part} (median m/s)" for part in GAIN_PARTS),
              "touches whose turn gained more than the braking took off",
              f"most the robot closed faster than the command let through, {GAINED} steps before (median m/s)",
              ]  # fmt: skip
    lines = [
        f"SAC + recording, tuning seed {result['seed']}, {result['learning_episodes']} learning episodes under the "
        f"layer; its stochastic policy from seed {result['eval_seed']} on, the same episodes under each rule. The "
        "braking share: the part of the commanded velocity change that goes to braking toward the ball (the rule "
        "counts on 0.8). The closing speed gained before a touch, split in the frame of each step's start: the "
        "body-frame velocity change along the ball's direction (braking: negative when it brakes), the velocity's "
        "rotation by the step's turn, and the ball's direction changing as the robot moves (bearing).",
        "",
        *markdown_table(header, rows),
        "",
        f"What the reach candidate and the second rule cost the controllers (`{CONTROLLER_ENV}`, "
        f"{next(iter(result['controllers'].values()))['episodes']} episodes each from seed {result['controller_seed']} "
        "on, the rule's design episodes; the layer's bar: fewer than 2 % of the reference controllers' commands "
        "limited, their mean steps within one step):",
        "",
        *markdown_table(
            ["controller", "rule", "commands limited", "mean steps", "hard touches", "board episodes"],
            [
                [
                    *key.split("|"),
                    f"{100 * row['limited_share']:.2f} %",
                    f"{row['mean_steps']:.1f}",
                    str(row["hard_touches"]),
                    str(row["board_episodes"]),
                ]
                for key, row in result["controllers"].items()
            ],
            text_columns=2,
        ),
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--controller-episodes", type=int, default=60, help="each controller's, under each rule")
    parser.add_argument("--model", type=Path, help="a model.zip trained as CONFIG says (else one is trained)")
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    if args.model is not None and args.model.exists():
        model = load_learner(str(args.model), device="cpu")
    else:
        model = run_two_phase(CONFIG, references={}).model
        if args.model is not None:
            model.save(args.model)
    generator = "benchmarks/diagnosis/speed_separation_touches.py:touches_table"
    result = measure(model, args.episodes, args.controller_episodes)
    print(publish(result, "speed-separation-touches.json", "speed-separation-touches.md", generator, args.results))


if __name__ == "__main__":
    main()
