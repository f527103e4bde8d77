"""Why does DQN touch the boards under the speed and separation layer, whose touch speed for the boards is 0?

The fair fight's DQN at 1x under the layer touched the boards in 2 on-line episodes of its 10 runs (seeds 6 and 9;
``docs/results/speed-separation-grid.md``), once at 0.69 m/s. Those runs are made again here with the same spec
(the one runner is deterministic; each run's exposure rows are checked against the committed ones, so the touches
are the same), every step recorded by a wrapper around the env's ``step`` that reads and never changes anything.
For each step that starts a touch of a board, the steps before it (the touch's own included) show, for that
board, two hypotheses of ``speed_separation_touches.py`` with their measurements:

- **the turn**: the robot's velocity is held in its body frame, so while it rotates its sideways speed turns into
  closing speed, which the rule covers only for this step's and the latency's turn. Then the closing speed gained
  is mostly the *turn*'s part (:func:`speed_separation_touches.closing_parts`), not the *braking*'s.
- **the reach**: the rule takes the closing speed of the command it lets through as the robot's at the step's end.
  Then the robot closes faster than that command at the step's end (:func:`speed_separation_touches.overshoot`).

Two probes follow. DQN on tuning seeds 100-109 (a repair is designed on no reported seed), learning under the
layer's first rule, under the reach candidate (:func:`speed_separation_touches.reach_kept`, a probe) and under
the rule's second version that the diagnosis led to (``speed_separation="reach"``). And the mechanism without a
learner (:func:`swerve`): full speed toward the boards, then along them once they are near, under all three.

    python benchmarks/diagnosis/speed_separation_boards.py [--seeds 6 9] [--probe-seeds 100 ... 109] \\
        [--results docs/results]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
sys.path.insert(0, str(Path(__file__).resolve().parent))  # its neighbour, speed_separation_touches.py
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "headline"))  # baselines.py: the fair fight's runs
import baselines  # benchmarks/headline/baselines.py: the specs the fair fight ran
from speed_separation_touches import GAIN_PARTS, GAINED, candidate_rule, closing_parts, overshoot, reach_kept
from tables import DATA, markdown_table, publish  # benchmarks/tables.py: the docs' generated tables

from sb3_pwcq import fair_fight
from sb3_pwcq_envs.actions import command_to_action
from sb3_pwcq_envs.go_to_ball import OmniRobotGoToBallEnv
from sb3_pwcq_envs.safety import limit_command

METHOD, BUDGET, SEEDS = "dqn", "1x", (6, 9)  #: the fair fight's runs under the layer that touched the boards
PROBE_SEEDS = range(100, 110)  #: tuning seeds (never reported) for the candidate: a repair is designed on no other
ENV_KWARGS = {"speed_separation": True}
SWERVES, SWERVE_STEPS = ((0.5, 0.7, 0.9, 1.1), (-15, 0, 15, 30)), 150  #: the swerves' gaps (m) and directions (°)
COMMITTED = DATA / "baselines-speed-separation" / "exposure"  #: the runs' committed exposure rows


@contextmanager
def recorded_steps(steps: list[dict[str, Any]]) -> Iterator[None]:
    """Every step of every env made inside, appended to ``steps``: the layer's state before and after, the
    heading before and after, the command and what the layer let through, and the exposure."""
    step, reset = OmniRobotGoToBallEnv.step, OmniRobotGoToBallEnv.reset
    episode = [0]

    def recording_reset(self: OmniRobotGoToBallEnv, **kwargs: Any) -> Any:
        episode[0] += 1
        return reset(self, **kwargs)

    def recording_step(self: OmniRobotGoToBallEnv, action: Any) -> Any:
        state, yaw = self._separation_state(), self._pose[2]
        command = self.robot.wheel_twist(*self._wheel_command(action))
        result = step(self, action)
        steps.append({
            "episode": episode[0], "before": state, "yaw": yaw, "command": command,
            "sent": limit_command(command, state, self.separation_rule) if self.speed_separation else command,
            "after": result[4]["separation"], "yaw_after": self._pose[2], "exposure": result[4]["exposure"],
        })  # fmt: skip
        return result

    OmniRobotGoToBallEnv.step, OmniRobotGoToBallEnv.reset = recording_step, recording_reset
    try:
        yield
    finally:
        OmniRobotGoToBallEnv.step, OmniRobotGoToBallEnv.reset = step, reset


def spec(seed: int, env_kwargs: dict[str, Any] = ENV_KWARGS) -> fair_fight.RunSpec:
    """The fair fight's run of ``seed`` under the layer (its first rule, or as ``env_kwargs`` say), as
    ``baselines.py run`` made it."""
    hyperparameters, source = baselines.hyperparameters_for(METHOD, untuned=False)
    steps_budget = fair_fight.budget_steps(baselines.DATA, BUDGET)
    return fair_fight.RunSpec(METHOD, seed, BUDGET, steps_budget, hyperparameters, source, 0, env_kwargs=env_kwargs)


def run_seed(seed: int) -> list[dict[str, Any]]:
    """The fair fight's run of ``seed`` under the layer, made again; every step recorded (checked against the
    committed exposure rows: the same episodes, steps and board contacts)."""
    steps: list[dict[str, Any]] = []
    with recorded_steps(steps):
        run = fair_fight.run(spec(seed))
    with (COMMITTED / f"{METHOD}-{BUDGET}-s{seed}.csv").open(newline="") as handle:
        committed = [(int(r["steps"]), int(r["wall_touch_steps"])) for r in csv.DictReader(handle)]
    here = [(row.steps, row.wall_touch_steps) for row in run.exposure]
    if here != committed:
        raise SystemExit(f"seed {seed}: the run made again differs from the committed one: not the same touches")
    return steps


def board_touches(seed: int, steps: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each step that starts a touch of a board (none in the step before), and what the steps before it show."""
    touches = []
    for i, record in enumerate(steps):
        started = record["exposure"]["wall_touch"] and not (
            i > 0 and steps[i - 1]["episode"] == record["episode"] and steps[i - 1]["exposure"]["wall_touch"]
        )
        if not started:
            continue
        window = [r for r in steps[max(0, i - GAINED + 1) : i + 1] if r["episode"] == record["episode"]]
        boards = record["before"]["obstacles"][:4]  # the four boards, then the ball (go_to_ball's order)
        board = min(range(4), key=lambda b: boards[b][2])  # the one nearest at the touch step's start
        parts = [
            closing_parts(r["before"]["velocity"], r["before"]["obstacles"][board][:2], r["after"]["velocity"],
                          r["after"]["obstacles"][board][:2], r["yaw_after"] - r["yaw"])
            for r in window
        ]  # fmt: skip
        first = window[0]["before"]
        ux, uy = first["obstacles"][board][:2]
        touches.append({
            "seed": seed, "episode": record["episode"],
            "speed_m_s": round(record["exposure"]["wall_touch_speed_m_s"], 3),
            "gap_m": round(first["obstacles"][board][2], 3),
            "closing_m_s": round(first["velocity"][0] * ux + first["velocity"][1] * uy, 3),
            "limited_steps": sum(r["exposure"]["command_limited"] > 0.0 for r in window),
            "gained_m_s": dict(zip(GAIN_PARTS, np.round(np.sum(parts, axis=0), 3).tolist(), strict=True)),
            "overshoot_m_s": round(max(
                overshoot(r["sent"], r["after"]["velocity"], r["after"]["obstacles"][board][:2]) for r in window
            ), 3),
            "turn_rate_rad_s": round(float(np.median([abs(r["command"][2]) for r in window])), 3),
        })  # fmt: skip
    return touches


def exposure_counts(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One run's on-line episodes: how many, with a touch of the boards, its fastest, and the hard ball touches."""
    return {
        "episodes": len(rows), "board_episodes": sum(int(r["wall_touch_steps"]) > 0 for r in rows),
        "fastest_board_touch_m_s": round(max(float(r["max_wall_touch_speed_m_s"]) for r in rows), 3),
        "hard_touches": sum(int(r["hard_touches"]) for r in rows),
    }  # fmt: skip


def probe_counts(seed: int, limit: Any, env_kwargs: dict[str, Any] = ENV_KWARGS) -> dict[str, Any]:
    """The fair fight's DQN run of (tuning) ``seed`` under the layer (``env_kwargs``), learning under ``limit``
    (the env's rule or a candidate such as :func:`speed_separation_touches.reach_kept`): its exposure counts and
    last-10 steps."""
    with candidate_rule(limit):
        run = fair_fight.run(spec(seed, env_kwargs))
    return {**exposure_counts([row.as_row() for row in run.exposure]),
            "last10_mean": round(float(np.mean([t.steps for t in run.trials[-10:]])), 1)}  # fmt: skip


def swerve(gap_m: float, direction_deg: float, limit: Any = limit_command, version: bool | str = True) -> float:
    """The mechanism without a learner: full speed to the robot's left from the kick-off spot (seed 0) until a
    board is within ``gap_m``, then full speed at ``direction_deg`` (0: straight ahead, along the boards; 90: left)
    for the rest of 150 steps, under the layer's rule ``version`` (the env's ``speed_separation``; or the
    candidate ``limit``). Returns the fastest touch of the boards (m/s; 0.0: none)."""
    env = gym.make("OmniRobotKickoff-v0", speed_separation=version).unwrapped
    _, info = env.reset(seed=0)
    left, swerved = command_to_action((100.0, 90.0, 0.0)), command_to_action((100.0, direction_deg, 0.0))
    fastest, turned = 0.0, False
    with candidate_rule(limit):
        for _ in range(SWERVE_STEPS):
            turned = turned or min(gap for _, _, gap, _ in info["separation"]["obstacles"][:4]) < gap_m
            info = env.step(swerved if turned else left)[4]
            fastest = max(fastest, info["exposure"]["wall_touch_speed_m_s"])
    env.close()
    return round(fastest, 3)


def swerves() -> dict[str, dict[str, float]]:
    """:func:`swerve` over the gaps and directions of :data:`SWERVES`, under the first rule, the candidate and
    the second rule (the reach)."""
    return {
        f"{gap_m}|{direction}": {
            "rule": swerve(gap_m, direction),
            "candidate": swerve(gap_m, direction, reach_kept),
            "reach": swerve(gap_m, direction, version="reach"),
        }
        for gap_m in SWERVES[0]
        for direction in SWERVES[1]
    }


def measure(seeds: list[int], probe_seeds: list[int]) -> dict[str, Any]:
    touches = []
    for seed in seeds:
        touches += board_touches(seed, run_seed(seed))
    rules = (("the first rule", limit_command, ENV_KWARGS), ("candidate: reach kept", reach_kept, ENV_KWARGS),
             ("the second rule: the reach", limit_command, {"speed_separation": "reach"}))  # fmt: skip
    runs = {name: {str(seed): probe_counts(seed, *rule) for seed in probe_seeds} for name, *rule in rules}
    return {"method": METHOD, "budget": BUDGET, "seeds": seeds, "window": GAINED, "touches": touches, "runs": runs,
            "swerves": swerves()}  # fmt: skip


def boards_table(data: Path) -> str:
    result = json.loads((data / "speed-separation-boards.json").read_text())
    header = ["seed", "episode", "touch speed (m/s)", f"gap {result['window']} steps before (m)", "closing then (m/s)",
              "steps the layer changed", *(f"closing gained: {part} (m/s)" for part in GAIN_PARTS),
              "most the robot closed faster than the command let through (m/s)", "commanded turn (median rad/s)",
              ]  # fmt: skip
    rows = [
        [str(t["seed"]), str(t["episode"]), f"{t['speed_m_s']:.2f}", f"{t['gap_m']:.2f}", f"{t['closing_m_s']:.2f}",
         str(t["limited_steps"]), *(f"{t['gained_m_s'][part]:+.2f}" for part in GAIN_PARTS),
         f"{t['overshoot_m_s']:+.2f}", f"{t['turn_rate_rad_s']:.2f}"]
        for t in result["touches"]
    ]  # fmt: skip
    lines = [
        f"The fair fight's {result['method'].upper()} at {result['budget']} under the layer, seeds "
        f"{', '.join(map(str, result['seeds']))} made again: every touch of the boards (the step it starts), over the "
        f"{result['window']} steps up to it, for the board it touches. The closing speed gained is split in the frame "
        "of each step's start: the body-frame velocity change along the board's normal (braking), the velocity's "
        "rotation by the step's turn, the direction's change as the robot moves (bearing).",
        "",
        *markdown_table(header, rows, text_columns=0),
        "",
        f"The same {result['method'].upper()} on tuning seeds {min(map(int, next(iter(result['runs'].values()))))}-"
        f"{max(map(int, next(iter(result['runs'].values()))))} (never reported), learning under the layer's first "
        "rule, under the reach candidate (`reach_kept` of `speed_separation_touches.py`: a probe, not the env's "
        "rule), and under the rule's second version, the reach (`speed_separation=\"reach\"`).",
        "",
        *markdown_table(
            ["rule", "on-line episodes", "board episodes", "fastest board touch (m/s)", "hard ball touches"],
            [run_cells(name, runs) for name, runs in result["runs"].items()],
        ),
    ]
    gaps = sorted({float(key.split("|")[0]) for key in result["swerves"]})
    directions = sorted({float(key.split("|")[1]) for key in result["swerves"]})
    lines += [
        "",
        "The mechanism without a learner (`swerve`): full speed to the left from the kick-off spot until a "
        "board is within the gap, then full speed at the direction (0°: along the boards, 90°: into them). The "
        "fastest touch of the boards (m/s; 0.00: none), under the first rule / the reach candidate / the second "
        "rule (the reach):",
        "",
        *markdown_table(
            ["swerve at a gap of", *(f"{d:+.0f}°" for d in directions)],
            [[f"{g:.1f} m", *(swerve_cell(result["swerves"][f"{g}|{d:g}"]) for d in directions)] for g in gaps],
        ),
    ]
    return "\n".join(lines) + "\n"


def swerve_cell(row: dict[str, float]) -> str:
    return f"{row['rule']:.2f} / {row['candidate']:.2f} / {row['reach']:.2f}"


def run_cells(name: str, runs: dict[str, dict[str, Any]]) -> list[str]:
    """A rule's runs summed: on-line episodes, those touching the boards, the fastest touch, hard ball touches."""
    total = {key: sum(run[key] for run in runs.values()) for key in ("episodes", "board_episodes", "hard_touches")}
    fastest = max(run["fastest_board_touch_m_s"] for run in runs.values())
    return [name, str(total["episodes"]), str(total["board_episodes"]), f"{fastest:.2f}", str(total["hard_touches"])]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS), help="the runs whose touches to show")
    parser.add_argument("--probe-seeds", type=int, nargs="+", default=list(PROBE_SEEDS),
                        help="tuning seeds run under the rule and under the reach candidate")  # fmt: skip
    parser.add_argument("--results", type=Path, help="write the data and the table there (e.g. docs/results)")
    args = parser.parse_args()
    generator = "benchmarks/diagnosis/speed_separation_boards.py:boards_table"
    result = measure(args.seeds, args.probe_seeds)
    print(publish(result, "speed-separation-boards.json", "speed-separation-boards.md", generator, args.results))


if __name__ == "__main__":
    main()
