"""Why do PWC-Q_LB's late greedy trials hit the 200-step limit? Four measurements that could refute a story.

Each run is the unchanged protocol (60 sub-optimal demonstrations, 150 learning episodes, a greedy trial every
5) on a tuning seed; the protocol's own trials are traced (the model's ``predict`` is wrapped; nothing the
trial does changes), and so is the greedy policy between them.

1. **How the late timeouts fail** (trials after 10), from each traced trial: where the ball started
   (ahead: |angle| < 45°, side, behind: ≥ 135°), and a kind, first that applies: a *stall* (its last 50 steps in one
   cell), a *two-cell cycle* (two cells), *circling at the ball* (its last 50 steps within 50 cm), a
   *wander without evidence* (half its steps or more in cells whose best value is still the −100 start:
   the table holds nothing there), *other*. And how far the demonstrations' values reach back from the
   goal: per distance ring, the share of demonstrated cells whose best value rose above the start in
   pretraining.
2. **Policy churn**: per trial, the share of the cells it crossed whose greedy action changed since the
   previous trial (five learning episodes earlier); P(a timeout's path churned more than a finished trial's),
   with its CI (rliable).
3. **The winner's curse**: per trial, the share of its steps whose action rests on at most 2 updates;
   P(a timeout's is higher than a finished trial's). And over the final tables, the updates behind each
   visited cell's greedy action.
4. **Aliasing, not noise** (no learning; a fresh env): for the cells the late timeouts crossed most, the
   demonstrator's action there, held until the cell changes from 30 entries: (noise) the robot's noise on,
   always entering at the cell's centre; (aliasing) every noise source off, entering anywhere in the cell.
   How many distinct next cells, and the spread of the steps held. If aliasing's spread is the larger, what
   the cell hides (where the robot is in it) decides a held action's outcome more than the noise does.

    python benchmarks/diagnosis/diagnose_timeouts.py [--seeds 100 ... 109] [--setting NAME=JSON ...] [--workers 2] \
        [--json docs/results/data/diagnose-timeouts.json]
"""

from __future__ import annotations

import argparse
import collections
import json
import statistics
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from options.option_sweep import TUNING_SEEDS, parse_setting, print_table

from sb3_pwcq import stats
from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations, reference_steps, run_two_phase
from sb3_pwcq.protocol import ExploitationTrials
from sb3_pwcq.reproduce import START_SECTORS, start_sector
from sb3_pwcq.scaleout import process_pool

ENV = "OmniRobotGoToBall-v0"
TIME_LIMIT = 200
EARLY_TRIALS = 10
TAIL = 50  #: the last steps of a timeout that say how it fails
RARE = 2  #: an action updated at most this often is "rarely tried"
ENTRIES = 30  #: held-action outcomes per cell and condition (4)
N_ANGLES = 24  #: the robot's angle sectors (for the table's (ring, sector))
NOISE_OFF = {"actuator_noise": 0.0, "distance_noise_fraction": 0.0, "angle_noise_deg": 0.0}


# ----------------------------------------------------------------------------- 1-3: the protocol, traced
class TracedTrials(ExploitationTrials):
    """The protocol; each trial's cells, actions, start observation, and what the table says along its path."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.traces: list[dict[str, Any]] = []
        self.previous_greedy: np.ndarray | None = None
        self.reach: dict[int, float] = {}

    def _on_training_start(self) -> None:  # after the supervised phase
        self.reach = demonstration_reach(self.model.policy)

    def _run_trial(self, observation: np.ndarray) -> None:
        policy = self.model.policy
        greedy_now = policy.greedy_indices(np.arange(policy.grid.n_states))
        path: list[tuple[int, int]] = []
        start = np.asarray(observation[0], dtype=float).tolist()
        original = self.model.predict

        def traced(obs: np.ndarray, *args: Any, **kwargs: Any) -> Any:
            action, state = original(obs, *args, **kwargs)
            path.append((policy.grid.cell(obs[0]), int(policy.codec.to_index(np.asarray(action))[0])))
            return action, state

        self.model.predict = traced  # an instance attribute: the trial's greedy_episode calls this one
        try:
            super()._run_trial(observation)
        finally:
            del self.model.predict
        crossed = sorted({cell for cell, _ in path})
        changed = (
            0.0
            if self.previous_greedy is None
            else float(np.mean(greedy_now[crossed] != self.previous_greedy[crossed]))
        )
        self.previous_greedy = greedy_now
        self.traces.append(describe_trial(policy, self.trials[-1], start, path, changed))


def demonstration_reach(policy: Any) -> dict[int, float]:
    """Per distance ring, the share of demonstrated cells whose best value rose above the start value."""
    n_angles = len(policy.grid.edges[1]) - 1
    demonstrated = np.flatnonzero(np.asarray(policy.demonstrated) >= 0)
    informed = np.asarray(policy.row_max)[demonstrated] > policy.start_value + 1e-9
    rings = demonstrated // n_angles
    return {int(ring): float(informed[rings == ring].mean()) for ring in np.unique(rings)}


def describe_trial(policy: Any, trial: Any, start: list[float], path: list[tuple[int, int]], churn: float) -> dict:
    n_angles = len(policy.grid.edges[1]) - 1
    uninformed = [policy.row_max[cell] <= policy.start_value + 1e-9 for cell, _ in path]
    rare = [policy.visits[cell, action] <= RARE for cell, action in path]
    record = {
        "index": trial.index,
        "steps": trial.steps,
        "start": start,
        "ball behind": abs(start[1]) > 90,
        "churn": churn,
        "uninformed share": float(np.mean(uninformed)),
        "rare share": float(np.mean(rare)),
        "kind": failure_kind(path, n_angles, float(np.mean(uninformed))) if trial.steps >= TIME_LIMIT else "",
        "tail cells": collections.Counter(cell for cell, _ in path[-TAIL:]).most_common(3),
    }
    if trial.steps >= TIME_LIMIT:
        cell, action = collections.Counter(path[-TAIL:]).most_common(1)[0][0]
        record["tail action"] = {
            "ring, sector": (cell // n_angles, cell % n_angles),
            "speed, direction, rotation": policy.codec.actuator_table[action].tolist(),
            "value": round(float(policy.q_values[cell, action]), 3),
            "updates": int(policy.visits[cell, action]),
            "demonstrated here": int(policy.demo_action_counts[cell, action]),
        }
    return record


def failure_kind(path: list[tuple[int, int]], n_angles: int, uninformed_share: float) -> str:
    tail = {cell for cell, _ in path[-TAIL:]}
    if len(tail) == 1:
        return "stall"
    if len(tail) == 2:
        return "two-cell cycle"
    if all(cell // n_angles == 0 for cell in tail):
        return "circling at the ball"
    if uninformed_share >= 0.5:
        return "wander without evidence"
    return "other"


def final_greedy_support(policy: Any, traces: list[dict]) -> list[int]:
    """(3) The updates behind the greedy action of each cell the last 10 trials crossed."""
    cells = sorted({cell for t in traces[-10:] for cell, _ in t["tail cells"]})
    greedy = policy.greedy_indices(np.array(cells, dtype=np.int64))
    return [int(policy.visits[c, a]) for c, a in zip(cells, greedy.tolist(), strict=True)]


def traced_run(name: str, overrides: dict, seed: int, references: dict) -> dict[str, Any]:
    config = TwoPhaseConfig(env_id=ENV, seed=seed, hyperparameters=overrides)
    result = run_two_phase(config, record_demonstrations(config), references, protocol_class=TracedTrials)
    traces = result.protocol.traces
    return {
        "setting": name,
        "seed": seed,
        "steps": [t.steps for t in result.trials],
        "traces": traces,
        "reach": result.protocol.reach,
        "final greedy updates": final_greedy_support(result.model.policy, traces),
        "demonstrated": {int(c): int(a) for c, a in enumerate(result.model.policy.demonstrated) if a >= 0},
    }


# ----------------------------------------------------------------------------- 4: aliasing against noise
def hold_outcome(env: gym.Env, grid: Any, codec: Any, action: int, ball_cm: tuple[float, float], seed: int):
    """Put the ball at ``ball_cm`` (the robot at the centre, at rest), hold ``action`` until the cell changes;
    (the cell reached, or −1 if it never changed or the episode ended; steps held)."""
    observation, _ = env.reset(seed=seed, options={"ball_position": ball_cm})
    cell, env_action = grid.cell(observation), codec.to_env(np.array([action]))[0]
    for steps in range(1, TIME_LIMIT + 1):
        observation, _, terminated, truncated, _ = env.step(env_action)
        if grid.cell(observation) != cell:
            return grid.cell(observation), steps
        if terminated or truncated:
            break
    return -1, steps


def ball_position(distance_cm: float, angle_deg: float) -> tuple[float, float]:
    """The ball's field position for a (distance, bearing) from the robot at the centre facing +x."""
    return distance_cm * np.cos(np.radians(angle_deg)), distance_cm * np.sin(np.radians(angle_deg))


def aliasing(cell: int, action: int, seed: int) -> dict[str, Any]:
    """(4) The held action's outcomes from the cell's centre with the noise on, and from anywhere in the cell
    with every noise source off."""
    from sb3_pwcq.grid import ActionCodec, StateGrid

    outcomes = {}
    for condition, kwargs in (("noise, centre entry", {}), ("no noise, entry anywhere", NOISE_OFF)):
        env = gym.make(ENV, **kwargs)
        grid = StateGrid(env.observation_space, env.unwrapped.pwcq_defaults["bins"])
        codec = ActionCodec(env.action_space)
        ring, sector = divmod(cell, len(grid.edges[1]) - 1)
        d_low, d_high = grid.edges[0][ring], grid.edges[0][ring + 1]
        a_low, a_high = grid.edges[1][sector], grid.edges[1][sector + 1]
        rng = np.random.default_rng(seed)
        results = []
        for entry in range(ENTRIES):
            if kwargs:  # uniform over the cell's area (well inside its edges: the first step must stay in it)
                distance = np.sqrt(rng.uniform((d_low + 3) ** 2, (d_high - 3) ** 2))
                angle = rng.uniform(a_low + 0.5, a_high - 0.5)
            else:
                distance, angle = (d_low + d_high) / 2, (a_low + a_high) / 2
            results.append(hold_outcome(env, grid, codec, action, ball_position(distance, angle), seed + entry))
        env.close()
        reached = collections.Counter(reached for reached, _ in results)
        held = [steps for _, steps in results]
        outcomes[condition] = {
            "next cells": len(reached),
            "most common share": reached.most_common(1)[0][1] / ENTRIES,
            "steps held (median, IQR)": (
                statistics.median(held),
                float(np.subtract(*np.percentile(held, [75, 25]))),
            ),
        }
    return {"cell": cell, "action": action, **outcomes}


# ----------------------------------------------------------------------------- the report
def late(run: dict) -> list[dict]:
    return [t for t in run["traces"] if t["index"] > EARLY_TRIALS]


def compare(timeouts: list[float], finished: list[float]) -> str:
    if len(timeouts) < 2 or len(finished) < 2:
        return "too few to compare"
    p = stats.probability_of_improvement(np.array(timeouts), np.array(finished))
    return f"P(a timeout's is higher) {p.format(2)} ({stats.verdict(p)} than a finished trial's)"


def report(settings: list[tuple[str, dict]], runs: list[dict], aliasing_rows: list[dict], references: dict) -> None:
    print(diagnosis_markdown(runs))
    if aliasing_rows:
        print("4. aliasing against noise: the demonstrator's action held from the cells the timeouts crossed most")
        print("| cell (ring, sector) | action | condition | next cells | most common share | steps held median (IQR) |")
        print("|---|---|---|---:|---:|---|")
        for row in aliasing_rows:
            for condition in ("noise, centre entry", "no noise, entry anywhere"):
                o = row[condition]
                median, iqr = o["steps held (median, IQR)"]
                print(
                    f"| {divmod(row['cell'], 24)} | {row['action']} | {condition} | {o['next cells']} | "
                    f"{o['most common share']:.0%} | {median:.0f} ({iqr:.0f}) |"
                )
        print()
    curves = {(run["setting"], run["seed"]): run["steps"] for run in runs}
    print_table(
        f"the protocol on {ENV}", [name for name, _ in settings], sorted({r["seed"] for r in runs}), curves, references
    )


KINDS = ("two-cell cycle", "stall", "wander without evidence", "circling at the ball", "other")


def mean_of(pick: list[dict], key: str, percent: bool) -> str:
    mean = statistics.mean(t[key] for t in pick)
    return f"{mean:.0%}" if percent else f"{mean:.2f}"


def versus(timeouts: list[dict], finished: list[dict], key: str, percent: bool) -> str:
    """``key``'s mean over the timeouts / over the finished trials; P(a timeout's is higher) with its CI."""
    if len(timeouts) < 2:
        return "—"
    p = stats.probability_of_improvement(np.array([t[key] for t in timeouts]), np.array([t[key] for t in finished]))
    return f"{mean_of(timeouts, key, percent)} / {mean_of(finished, key, percent)}; {p.format(2)}"


def diagnosis_column(mine: list[dict]) -> list[str]:
    """One setting's measurements 1–3, in the order of :data:`DIAGNOSIS_ROWS`."""
    trials = [t for run in mine for t in late(run)]
    timeouts = [t for t in trials if t["steps"] >= TIME_LIMIT]
    finished = [t for t in trials if t["steps"] < TIME_LIMIT]
    kinds = collections.Counter(t["kind"] for t in timeouts)
    wanderers = [t["uninformed share"] for t in timeouts if t["kind"] == "wander without evidence"]
    reach = collections.defaultdict(list)
    for run in mine:
        for ring, share in run["reach"].items():
            reach[int(ring)].append(share)
    support = np.array([n for run in mine for n in run["final greedy updates"]])
    sectors = [collections.Counter(start_sector(t["start"][1]) for t in pick) for pick in (timeouts, trials)]
    by_start = " / ".join(
        f"{sectors[0][sector]} of {sectors[1][sector]} ({sectors[0][sector] / max(sectors[1][sector], 1):.0%})"
        for sector in START_SECTORS
    )
    return [
        f"{len(timeouts)} of {len(trials)}",
        " / ".join(str(kinds.get(kind, 0)) for kind in KINDS),
        by_start,
        f"{statistics.mean(wanderers):.0%}" if wanderers else "—",
        ", ".join(f"{statistics.mean(v):.0%}" for _, v in sorted(reach.items())),
        versus(timeouts, finished, "churn", percent=False),
        versus(timeouts, finished, "rare share", percent=True),
        f"median {statistics.median(support):.0f}, ≤ {RARE} in {np.mean(support <= RARE):.0%}",
    ]


DIAGNOSIS_ROWS = (
    f"late trials at {TIME_LIMIT}",
    "how they fail (last 50 steps): " + " / ".join(KINDS),
    "where the ball started (the absolute angle of the trial's first observation): late trials at "
    f"{TIME_LIMIT} of the late trials from there, " + " / ".join(START_SECTORS),
    "steps of a timeout in cells whose every value is still −100 (the wanderers)",
    "demonstrated cells lifted above −100 by pretraining, by ring 0–4 (< 50, 50–100, 100–200, 200–350, 350–600 cm)",
    "churn: share of a trial's cells whose greedy action changed since the last trial, timeouts / finished; "
    "P(a timeout's is higher)",
    f"winner's curse: share of a trial's steps on actions updated ≤ {RARE} times, timeouts / finished; "
    "P(a timeout's is higher)",
    "final tables: updates behind the greedy action of the cells the last trials cross",
)


def diagnosis_table(data: Path) -> str:
    """The docs' table (``benchmarks/tables.py``) of measurements 1–3 per setting, from the committed
    ``--json`` traces (``data/diagnose-timeouts.json``); (4) is printed by the command itself."""
    return diagnosis_markdown(json.loads((data / "diagnose-timeouts.json").read_text()))


def diagnosis_markdown(runs: list[dict]) -> str:
    """Measurements 1–3: a row per measurement, a column per setting (in the order the runs name them)."""
    names = list(dict.fromkeys(run["setting"] for run in runs))
    columns = {name: diagnosis_column([run for run in runs if run["setting"] == name]) for name in names}
    lines = [f"Seeds {sorted({run['seed'] for run in runs})}.", ""]
    lines += ["| measurement | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    lines += [f"| {row} | " + " | ".join(columns[n][i] for n in names) + " |" for i, row in enumerate(DIAGNOSIS_ROWS)]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(TUNING_SEEDS))
    parser.add_argument("--setting", type=parse_setting, action="append", metavar="NAME=JSON")
    parser.add_argument("--aliasing-cells", type=int, default=4, help="cells for (4): the timeouts' most crossed")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", help="also write every run's traces to this file")
    args = parser.parse_args()
    settings = args.setting or [("preset", {})]
    with process_pool(args.workers) as pool:
        references = reference_steps(ENV)
        jobs = [(name, overrides, seed, references) for name, overrides in settings for seed in args.seeds]
        runs = list(pool.map(traced_run, *zip(*jobs, strict=True)))
        # (4): the cells the first setting's late timeouts spent their last steps in most, with the action the
        # demonstrator took there most often (in that run's recording)
        crossed = collections.Counter()
        demonstrated = {}
        for run in (r for r in runs if r["setting"] == settings[0][0]):
            for trace in (t for t in late(run) if t["steps"] >= TIME_LIMIT):
                for cell, count in trace["tail cells"]:
                    if cell in run["demonstrated"]:
                        crossed[cell] += count
                        demonstrated.setdefault(cell, run["demonstrated"][cell])
        cells = [cell for cell, _ in crossed.most_common(args.aliasing_cells)]
        aliasing_rows = list(pool.map(aliasing, cells, [demonstrated[c] for c in cells], [0] * len(cells)))
    report(settings, runs, aliasing_rows, references)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(runs, handle)


if __name__ == "__main__":  # the process pool spawns workers that import this file
    main()
