"""Why does PWC-Q_LB stall near its teacher? One measurement per hypothesis, for each setting.

For each setting (overrides of the robot preset; ``paper`` is the preset itself) and seed: record the 60
sub-optimal demonstrations, pretrain, measure; learn 150 episodes under the protocol, measure again.

- (0) the flat floor: the share of tried pairs at the −100 start (≤ −99.5), the cells whose *best* tried
  action is there, and what the greedy policy of the pretrained table alone does (20 trials);
- (a) how the failures fail: 20 greedy trials of the final table; each 200-step trial whose last 50 steps
  stay in two cells of one distance ring is a *two-cell cycle*;
- (b) step sizes: in the cells the final greedy trials visit, the visits of the greedy action and the α
  its next update would get (``learning_rate / (1 + n)^ω``);
- (c) local moves: how often one explorative draw changes exactly one actuator by one index from a
  demonstrated action (speed up one step; rotation one step faster toward the ball), by sampling the
  explorer (no training needed);
- (d) the values along each cycle: the greedy action's value and visits in its two cells;
- (e) the failures *during* the run: whenever a protocol trial hits 200 steps, 10 traced greedy trials of
  the table as it is then, each timeout classified: a two-cell cycle, a stall (one cell for the last 50
  steps: the held action never leaves it), or other.

At the end, the protocol's outcome per setting with 95 % CIs and P(better than the first setting)
(``option_sweep.py``'s table).

With ``--results docs/results`` it also writes every report (and the seeds and settings) to
``docs/results/data/diagnose-level.json`` and the measurement table, one column per setting, to
``docs/results/diagnose-level.md`` (:func:`measurement_table`; ``python benchmarks/tables.py`` remakes it).

    python benchmarks/diagnosis/diagnose_level.py [--seeds 100 ... 109] [--setting NAME=JSON ...] [--workers 2] \\
        [--results docs/results]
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
from options.option_sweep import TUNING_SEEDS, print_table  # the table with intervals
from tables import write_table  # benchmarks/tables.py: the docs' generated tables

from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations, reference_steps
from sb3_pwcq.learners import learner_class
from sb3_pwcq.presets import load_preset
from sb3_pwcq.protocol import ExploitationTrials
from sb3_pwcq.scaleout import process_pool

ENV = "OmniRobotGoToBall-v0"
GENERATOR = "benchmarks/diagnosis/diagnose_level.py"  #: this script, as the docs' tables name it
FLOOR = -99.5
TRIALS = 20
TRIAL_SEED = 1000  # the greedy trials' env seeds: 1000, 1001, ...
DATA_FILE = "diagnose-level.json"  # in the results' data folder


def parse_setting(text: str) -> tuple[str, dict]:
    name, _, overrides = text.partition("=")
    return name, json.loads(overrides or "{}")


def floor_stats(model: Any) -> dict[str, float]:
    """(0) How much of what was tried sits at the −100 start, and the best tried value of the visited cells."""
    q, visits = np.asarray(model.q_table), model.policy.visits
    tried = visits > 0
    best_tried = np.where(tried, q, -np.inf).max(axis=1)
    visited = tried.any(axis=1)
    return {
        "tried pairs at floor": float((q[tried] <= FLOOR).mean()),
        "cells with best tried at floor": int(((best_tried <= FLOOR) & visited).sum()),
        "visited cells": int(visited.sum()),
        "best tried value (median of visited cells)": float(np.median(best_tried[visited])),
    }


def greedy_trials(model: Any, n_trials: int = TRIALS) -> list[tuple[int, list[tuple[int, int]]]]:
    """Greedy trials from the any-bearing start: (steps, [(cell, action) per step])."""
    env = gym.make(ENV)
    trials = []
    for trial in range(n_trials):
        observation, _ = env.reset(seed=TRIAL_SEED + trial)
        path, done = [], False
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            path.append((model.policy.grid.cell(observation), int(model.policy.codec.to_index(action[None])[0])))
            observation, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
        trials.append((len(path), path))
    env.close()
    return trials


def cycle_cells(path: list[tuple[int, int]], n_angles: int) -> tuple[int, int] | None:
    """(a) The two cells of one distance ring a timed-out trial's last 50 steps stay in, if it does."""
    tail = collections.Counter(cell for cell, _ in path[-50:])
    if len(tail) != 2:  # one cell is a stall, more is not a two-cell cycle
        return None
    cells = sorted(tail)
    rings = {cell // n_angles for cell in cells}
    return (cells[0], cells[-1]) if len(rings) == 1 else None


def failure_kind(path: list[tuple[int, int]], n_angles: int) -> str:
    """(a, e) How a timed-out greedy trial fails, from the cells of its last 50 steps."""
    tail = {cell for cell, _ in path[-50:]}
    if len(tail) == 1:
        return "stall"
    return "two-cell cycle" if cycle_cells(path, n_angles) else "other"


class TracingTrials(ExploitationTrials):
    """The protocol; when a trial hits the time limit, traced greedy trials of the table as it is then."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.failures: collections.Counter = collections.Counter()
        self.examples: list[list] = []  # (d): per failing trial, the cells, greedy actions, values, visits

    def _run_trial(self, observation: np.ndarray) -> None:
        super()._run_trial(observation)
        if self.trials[-1].steps >= 200 and self.trials[-1].index > 10:
            n_angles = len(self.model.policy.grid.edges[1]) - 1
            for steps, path in greedy_trials(self.model, 10):
                self.failures[failure_kind(path, n_angles) if steps >= 200 else "reached"] += 1
                if steps >= 200 and len(self.examples) < 3:
                    self.examples.append(describe_tail(self.model, path))


def describe_tail(model: Any, path: list[tuple[int, int]]) -> list[dict[str, Any]]:
    """(d) Each cell of a failing trial's last 50 steps: (ring, sector), the greedy action as (speed,
    direction, rotation) indices, its value and visits, and how many of the 50 steps were spent there."""
    policy, n_angles = model.policy, len(model.policy.grid.edges[1]) - 1
    counts = collections.Counter(cell for cell, _ in path[-50:])
    rows = []
    for cell, steps in counts.most_common(3):
        action = [a for c, a in path[-50:] if c == cell][-1]
        rows.append(
            {
                "ring, sector": (cell // n_angles, cell % n_angles),
                "action": tuple(policy.codec.actuator_table[action].tolist()),
                "value": round(float(policy.q_values[cell, action]), 2),
                "visits": int(policy.visits[cell, action]),
                "steps": steps,
            }
        )
    return rows


def step_size_stats(model: Any, trials: list) -> dict[str, float]:
    """(b) Visits and next α of the greedy action in the cells the greedy trials visit."""
    cells = sorted({cell for _, path in trials for cell, _ in path})
    visits = [int(model.policy.visits[c, model.policy.row_greedy[c]]) for c in cells]
    alphas = [model.learning_rate / (1 + n) ** model.visit_decay for n in visits]
    return {
        "greedy visits (median)": statistics.median(visits),
        "greedy α (median)": statistics.median(alphas),
        "greedy actions tried ≤ 2 times": sum(n <= 2 for n in visits) / len(visits),
    }


def local_move_rates(model: Any, demos: Any, draws: int = 20_000) -> dict[str, float]:
    """(c) Share of explorative draws that are one speed step up (or one rotation step toward the ball),
    everything else unchanged, from the recording's most frequent action."""
    codec, rng = model.policy.codec, np.random.default_rng(0)
    demonstrated = collections.Counter(codec.to_index(demos.actions).tolist()).most_common(1)[0][0]
    speed, heading, rotation = codec.actuator_table[demonstrated].tolist()
    faster_turn = rotation + (1 if rotation > codec.nvec[2] // 2 else -1)
    moves = collections.Counter()
    for _ in range(draws):
        drawn = tuple(codec.actuator_table[model.explorer.explore(demonstrated, rng)].tolist())
        moves["speed +1 only"] += drawn == (speed + 1, heading, rotation)
        moves["rotation +1 toward ball only"] += drawn == (speed, heading, faster_turn)
    return {name: count / draws for name, count in moves.items()}


def diagnose(name: str, overrides: dict, seed: int) -> dict[str, Any]:
    config = TwoPhaseConfig(seed=seed)
    demos = record_demonstrations(config)
    env = gym.make(ENV)
    env.reset(seed=seed)
    model = learner_class("pwcqlb")(env, seed=seed, **{**load_preset(ENV).hyperparameters_for("pwcqlb"), **overrides})
    model.pretrain(demos)
    after_pretrain = {
        **floor_stats(model),
        "pretrained greedy steps": statistics.mean(s for s, _ in greedy_trials(model)),
    }
    protocol = TracingTrials(5, 150)
    model.learn(total_timesteps=150 * 200, callback=protocol, log_interval=0)
    trials = greedy_trials(model)
    n_angles = len(env.unwrapped.pwcq_defaults["bins"][1]) - 1
    timeouts = [path for steps, path in trials if steps >= 200]
    cycles = [c for c in (cycle_cells(path, n_angles) for path in timeouts) if c is not None]
    kinds = collections.Counter(failure_kind(path, n_angles) for path in timeouts)
    cycle_values = [
        [(round(model.policy.row_max[c], 2), int(model.policy.visits[c, model.policy.row_greedy[c]])) for c in pair]
        for pair in cycles
    ]
    return {
        "setting": name,
        "seed": seed,
        "after pretraining": after_pretrain,
        "after learning": floor_stats(model),
        "final greedy steps": statistics.mean(s for s, _ in trials),
        "timeouts": len(timeouts),
        "two-cell cycles": len(cycles),
        "final timeouts by kind": dict(kinds),
        "mid-run traced trials after a protocol timeout": dict(protocol.failures),
        "mid-run failing trials, their last cells": protocol.examples,
        "protocol timeouts after trial 10": sum(t.steps >= 200 for t in protocol.trials[10:]),
        "cycle cells (value, visits of greedy)": cycle_values,
        "step sizes": step_size_stats(model, trials),
        "local moves per explorative draw": local_move_rates(model, demos),
        "protocol last-10": statistics.mean(t.steps for t in protocol.trials[-10:]),
        "protocol steps": [t.steps for t in protocol.trials],
    }


def _percent(share: float) -> str:
    return f"{100 * share:.{1 if share < 0.1 else 0}f} %"


def _number(value: float) -> str:
    return f"{value:.1f}".replace("-", "−")


def _measurements(mine: list[dict[str, Any]]) -> list[str]:
    """One setting's column: the value of each row of :data:`ROWS`, from its per-seed reports."""
    pretrained = [r["after pretraining"] for r in mine]
    timeouts, cycles = sum(r["timeouts"] for r in mine), sum(r["two-cell cycles"] for r in mine)
    stalls = sum(r["final timeouts by kind"].get("stall", 0) for r in mine)
    midrun = sum(
        (collections.Counter(r["mid-run traced trials after a protocol timeout"]) for r in mine),
        start=collections.Counter(),
    )
    traced = sum(midrun.values())
    late = sum(r["protocol timeouts after trial 10"] for r in mine)
    alphas = [r["step sizes"]["greedy α (median)"] for r in mine]
    alpha = f"{min(alphas):.2g}" if min(alphas) == max(alphas) else f"{min(alphas):.2g}–{max(alphas):.2g}"
    moves = [r["local moves per explorative draw"] for r in mine]
    return [
        f"{_percent(statistics.mean(p['tried pairs at floor'] for p in pretrained))}; "
        f"{_number(statistics.mean(p['best tried value (median of visited cells)'] for p in pretrained))}",
        _number(statistics.mean(p["pretrained greedy steps"] for p in pretrained)),
        f"{timeouts} / {TRIALS * len(mine)}, {cycles} ({stalls} stalls)",
        f"{late}; cycle {midrun['two-cell cycle']}, stall {midrun['stall']}, other {midrun['other']} of {traced}",
        alpha,
        " / ".join(
            _percent(statistics.mean(m.get(move, 0.0) for m in moves))
            for move in ("speed +1 only", "rotation +1 toward ball only")
        ),
        f"{midrun['stall']} of {traced}",
    ]


ROWS = [  # (hypothesis, what is measured); the values are :func:`_measurements`
    (
        "(0) the supervised phase leaves a flat table at −100",
        "tried pairs at ≤ −99.5 after pretraining; median best tried value of the visited cells (mean of the seeds)",
    ),
    ("", f"the pretrained table's greedy policy alone: mean steps of {TRIALS} trials per seed"),
    (
        "(a) the failures are two-cell limit cycles",
        f"final tables, {TRIALS} greedy trials per seed: timeouts, of them two-cell cycles (and stalls)",
    ),
    (
        "",
        "mid-run: protocol trials after the 10th at 200 steps; the 10 greedy trials traced after each, "
        "by kind (two-cell cycle, stall, other) of all traced",
    ),
    (
        "(b) the decaying α freezes the demonstrated pairs",
        "the greedy action's α in the visited cells (median; its range over the seeds)",
    ),
    (
        "(c) one-step improvements are drawn too rarely",
        "share of explorative draws that are “one speed step up, nothing else” / “one rotation step faster, "
        "nothing else” (mean of the seeds)",
    ),
    (
        "(d) the time-limit bootstrap",
        "stalls (a held action that never leaves its cell) among the mid-run traced trials",
    ),
]


def measurement_table(data: Path) -> str:
    """The diagnosis table from ``data/diagnose-level.json``: one row per measurement, one column per setting."""
    saved = json.loads((data / DATA_FILE).read_text(encoding="utf-8"))
    names, seeds = list(saved["settings"]), saved["seeds"]
    columns = [_measurements([r for r in saved["reports"] if r["setting"] == name]) for name in names]
    lines = [
        f"PWC-Q_LB on {saved['env']}, seeds {', '.join(map(str, seeds))}; each setting is the robot preset with "
        f"its overrides (`{DATA_FILE}`).",
        "",
        "| hypothesis | measurement | " + " | ".join(names) + " |",
        "|---|---|" + "---:|" * len(names),
    ]
    for i, (hypothesis, measurement) in enumerate(ROWS):
        lines.append(f"| {hypothesis} | {measurement} | " + " | ".join(column[i] for column in columns) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(TUNING_SEEDS))
    parser.add_argument("--setting", type=parse_setting, action="append", metavar="NAME=JSON")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--results", type=Path, metavar="DIR", help=f"write DIR/data/{DATA_FILE} and the table DIR/diagnose-level.md"
    )
    args = parser.parse_args()
    settings = args.setting or [("paper", {})]
    jobs = [(name, overrides, seed) for name, overrides in settings for seed in args.seeds]
    with process_pool(args.workers) as pool:
        references = pool.submit(reference_steps, ENV)
        reports = list(pool.map(diagnose, *zip(*jobs, strict=True)))
        references = references.result()
    for report in reports:
        print(json.dumps(report, ensure_ascii=False))
    print()
    for name, _ in settings:
        mine = [r for r in reports if r["setting"] == name]
        timeouts, cycles = sum(r["timeouts"] for r in mine), sum(r["two-cell cycles"] for r in mine)
        floor = statistics.mean(r["after pretraining"]["tried pairs at floor"] for r in mine)
        best = statistics.mean(r["after pretraining"]["best tried value (median of visited cells)"] for r in mine)
        print(
            f"{name}: tried pairs at −100 after pretraining {floor:.0%} (median best tried value {best:.1f}); "
            f"pretrained greedy {statistics.mean(r['after pretraining']['pretrained greedy steps'] for r in mine):.1f}"
            f" steps; final greedy {statistics.mean(r['final greedy steps'] for r in mine):.1f} steps; "
            f"timeouts {timeouts}/{TRIALS * len(mine)}, of them two-cell cycles {cycles}, stalls "
            f"{sum(r['final timeouts by kind'].get('stall', 0) for r in mine)}"
        )
        midrun = sum(
            (collections.Counter(r["mid-run traced trials after a protocol timeout"]) for r in mine),
            start=collections.Counter(),
        )
        late = sum(r["protocol timeouts after trial 10"] for r in mine)
        print(f"  protocol trials at 200 after trial 10: {late}; traced trials of those tables: {dict(midrun)}")
    print()
    curves = {(r["setting"], r["seed"]): r["protocol steps"] for r in reports}
    print_table(f"the protocol's trials on {ENV}", [name for name, _ in settings], args.seeds, curves, references)
    if args.results:
        saved = {"env": ENV, "seeds": args.seeds, "settings": dict(settings), "reports": reports}
        (args.results / "data").mkdir(parents=True, exist_ok=True)
        (args.results / "data" / DATA_FILE).write_text(
            json.dumps(saved, ensure_ascii=False, indent=1) + "\n", encoding="utf-8"
        )
        print(
            f"wrote {write_table('diagnose-level.md', f'{GENERATOR}:measurement_table', args.results)}"
        )


if __name__ == "__main__":
    main()
