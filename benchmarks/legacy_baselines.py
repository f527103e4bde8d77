"""The first baseline harness (DQN, PPO, A2C on the any-bearing robot with rl-zoo3's LunarLander hyperparameters),
kept because ``deep_pwc.py robot`` (PWC-DQN against DQN) and ``diagnose_baselines.py`` run through it; the
baselines the docs report now come from ``benchmarks/baselines.py`` (issue 26: tuned, on the kick-off task, with
intervals). What follows is this harness's own description.

SB3's deep baselines (DQN, PPO, A2C) on the go-to-ball robot, under the paper's exploitation protocol.

Question: with the same env steps as a tabular PWC-Q_LB run (demonstrations included), and with 10× that,
how good are the greedy exploitation trials of a deep RL baseline? Every run trains on one env (one robot),
with an :class:`~sb3_pwcq.protocol.ExploitationTrials` callback running a greedy episode every 5 learning
episodes, exactly as the tabular runs do.

- DQN sees the 1296 actions flattened to ``Discrete(1296)`` (SB3's DQN supports only ``Discrete``);
- PPO and A2C use the native ``MultiDiscrete([6, 24, 9])`` (one categorical head per actuator);
- all three see the continuous observation rescaled to [-1, 1] (an affine map, nothing else);
- ``dqn-demos`` is DQN whose replay buffer starts with the tabular runs' recording (60 sub-optimal episodes,
  the same seed), so the learners are also compared on the same data; the recording's steps count in its
  budget, as they do for the tabular runs.

Budgets: ``1x`` = the tabular run's total env steps (mean ``total_env_steps`` of ``--tabular-results``, else
37,000, a PWCQLB run's measured total), ``10x`` = ``--budget-multiplier`` times that. A run learns for the
budget minus its recording's steps (``dqn-demos``; none for the others): the exploitation trials come on top,
as they do for the tabular runs' ``learning_timesteps`` (but the tabular budget counts its trials, so the
baselines get slightly more steps).

    python benchmarks/legacy_baselines.py                       # 4 methods x 2 budgets x 5 seeds, 2 workers
    python benchmarks/legacy_baselines.py --which 1x --methods dqn-demos --seeds 0 1 2
    python benchmarks/legacy_baselines.py --which 1x --seeds 0 1 2 3 4
    python benchmarks/legacy_baselines.py --report-only         # rebuild table and plot from the CSVs in --out
    python benchmarks/legacy_baselines.py --tabular-results results/tabular   # budget from, and overlay of, PWCQLB

Outputs in ``--out``: ``{method}-{budget}-s{seed}.csv`` (one row per trial, ExploitationTrial's fields),
``runs.json`` (per-run metadata: budget, wall time), ``baselines.csv`` (every trial of every run),
``baselines.md`` (the table) and ``baselines.png`` (exploitation steps against env steps).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import LinearSchedule

import sb3_pwcq_envs  # noqa: F401  (registers the robot's env ids)
from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.experiment import (
    TwoPhaseConfig,
    read_trials_csv,
    record_demonstrations,
    reference_steps,
    write_trials_csv,
)
from sb3_pwcq.plots import draw_references
from sb3_pwcq.protocol import ExploitationTrial, ExploitationTrials
from sb3_pwcq.scaleout import Grid
from sb3_pwcq.wrappers import FlattenMultiDiscreteAction, scale_observation

DEFAULT_ENV = "OmniRobotGoToBall-v0"
DEFAULT_BUDGET = 37_000  # total env steps of a tabular PWCQLB run (60 demo + 150 learning episodes + trials)
TIME_LIMIT = 200  # the robot env's TimeLimit: a trial of 200 steps failed
EXPERT_FACTOR = 1.2  # "close to the expert": within 1.2x its mean steps
LAST_TRIALS = 10


# ----------------------------------------------------------------------------------------------- hyperparameters
# rl-zoo3 (DLR-RM/rl-baselines3-zoo) has no entry for this env; its tuned entries for LunarLander-v2 (a small
# discrete-action task with 200-1000-step episodes, dense step costs and a terminal bonus) are the closest.
# Deviations, each for a stated reason: n_envs = 1 everywhere (the protocol has one robot, and the trials need
# the one training env), and DQN's net_arch.
HYPERPARAMETERS: dict[str, dict[str, Any]] = {
    # rl-zoo3 hyperparams/dqn.yml, LunarLander-v2 ("Tuned"), n_timesteps 1e5:
    "dqn": {
        "learning_rate": 6.3e-4,
        "batch_size": 128,
        "buffer_size": 50_000,
        "learning_starts": 0,
        "gamma": 0.99,
        "target_update_interval": 250,
        "train_freq": 4,
        "gradient_steps": -1,  # as many gradient steps as env steps collected
        "exploration_fraction": 0.12,
        "exploration_final_eps": 0.1,
        # the zoo uses net_arch=[256, 256]; with 1296 Q-outputs one gradient step of that net takes ~12 ms on
        # this 2-core CPU (~4x the [64, 64] net's ~3.4 ms), which would make a 10x run take hours. SB3's default
        # [64, 64] keeps the zoo's replay ratio (one gradient step per env step) affordable.
        "policy_kwargs": {"net_arch": [64, 64]},
    },
    # rl-zoo3 hyperparams/ppo.yml, LunarLander-v2 (n_envs 16 there; 1 here, so 1024 steps per rollout):
    "ppo": {
        "n_steps": 1024,
        "batch_size": 64,
        "gae_lambda": 0.98,
        "gamma": 0.999,
        "n_epochs": 4,
        "ent_coef": 0.01,
    },
    # rl-zoo3 hyperparams/a2c.yml, LunarLander-v2 (n_envs 8 there; 1 here):
    "a2c": {
        "gamma": 0.995,
        "n_steps": 5,
        "learning_rate": LinearSchedule(0.00083, 0.0, 1.0),  # rl-zoo3 lin_0.00083: linear to 0
        "ent_coef": 0.00001,
    },
}
#: DQN with the tabular runs' recording in its replay buffer (the same 60 sub-optimal episodes, the same seed):
#: the learners compared on the same data, not only the whole recipes. The recording's steps count in the
#: budget, as they do for the tabular runs; the buffer (50k) holds them for the whole 1x run.
DEMO_VARIANTS = {"dqn-demos": "dqn"}  #: method -> the method it is, with demonstrations
METHODS = (*HYPERPARAMETERS, *DEMO_VARIANTS)
DEMO_EPISODES = 60  # as the Figure 2 runs


# ----------------------------------------------------------------------------------------------- one run
def make_env(method: str, env_id: str) -> gym.Env:
    """The robot env as ``method`` sees it: observations in [-1, 1], flattened actions for DQN."""
    env = scale_observation(gym.make(env_id))
    return FlattenMultiDiscreteAction(env) if DEMO_VARIANTS.get(method, method) == "dqn" else env


def as_dqn_sees(env: gym.Env, demos: Demonstrations) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The recording's observations, next observations and actions as ``env`` (``make_env``'s for DQN)
    shows them: observations rescaled, actions flattened."""
    rescale, flatten = env.get_wrapper_attr("observation"), env.get_wrapper_attr("to_flat")
    observations = np.array([rescale(o) for o in demos.observations])
    next_observations = np.array([rescale(o) for o in demos.next_observations])
    return observations, next_observations, np.array([flatten(a) for a in demos.actions])


def seed_replay_buffer(model: OffPolicyAlgorithm, env: gym.Env, demos: Demonstrations) -> None:
    """Every recorded transition into ``model``'s replay buffer, as ``env`` shows them to it (``as_dqn_sees``);
    a time-limit end is stored as a timeout, as SB3 does."""
    observations, next_observations, actions = as_dqn_sees(env, demos)
    dones = demos.terminated | demos.truncated
    for i in range(len(demos)):
        model.replay_buffer.add(
            observations[i : i + 1],
            next_observations[i : i + 1],
            actions[i : i + 1],
            demos.rewards[i : i + 1],
            dones[i : i + 1],
            [{"TimeLimit.truncated": bool(demos.truncated[i] and not demos.terminated[i])}],
        )


def run_baseline(
    method: str,
    env_id: str,
    seed: int,
    budget: int,
    out_dir: Path | None = None,
    budget_name: str | None = None,
    demo_episodes: int = DEMO_EPISODES,
) -> tuple[list[ExploitationTrial], int]:
    """Train ``method`` for ``budget`` env steps with an exploitation trial every 5 learning episodes.

    :param out_dir: if given, the trials are written to ``out_dir / f"{method}-{budget_name}-s{seed}.csv"``
    :param budget_name: the file name's budget label (default: the budget itself)
    :param demo_episodes: episodes of the recording a ``DEMO_VARIANTS`` method starts from
    :return: the exploitation trials, in order (``learning_timesteps`` = env steps learned before each), and
        the recording's steps (0 without one; they count in the budget)
    """
    # imported here so a worker process pays for torch only when it runs something
    import torch
    from stable_baselines3 import A2C, DQN, PPO

    torch.set_num_threads(1)  # the machine is shared: one core per worker
    base = DEMO_VARIANTS.get(method, method)
    algorithm = {"dqn": DQN, "ppo": PPO, "a2c": A2C}[base]
    env = make_env(method, env_id)
    env.reset(seed=seed)  # seeds the env's random stream, as run_two_phase does for the tabular runs
    model = algorithm("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **HYPERPARAMETERS[base])
    demo_steps = 0
    if method in DEMO_VARIANTS:
        demos = record_demonstrations(TwoPhaseConfig(env_id=env_id, seed=seed, demo_episodes=demo_episodes))
        if demos is not None:
            seed_replay_buffer(model, env, demos)
            demo_steps = len(demos)
        if budget <= demo_steps:
            raise ValueError(f"budget {budget} <= the recording's {demo_steps} steps: raise it or record fewer.")
    protocol = ExploitationTrials(every=5)
    model.learn(total_timesteps=budget - demo_steps, callback=protocol)
    env.close()
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_trials_csv(protocol.trials, out_dir / f"{method}-{budget_name or budget}-s{seed}.csv")
    return protocol.trials, demo_steps


@dataclass(frozen=True)
class RunSpec:
    """One run of the grid."""

    method: str
    env_id: str
    seed: int
    budget: int
    budget_name: str  #: "1x" or "10x" (or whatever multiplier)
    demo_episodes: int = DEMO_EPISODES  #: for a DEMO_VARIANTS method

    @property
    def name(self) -> str:
        return f"{self.method}-{self.budget_name}-s{self.seed}"


def run_file(spec: RunSpec, out_dir: Path) -> dict[str, Any]:
    """Run one spec in a worker, write its CSV, return its metadata (for ``runs.json``)."""
    start = time.perf_counter()
    trials, demo_steps = run_baseline(
        spec.method, spec.env_id, spec.seed, spec.budget, out_dir, spec.budget_name, spec.demo_episodes
    )
    wall = time.perf_counter() - start
    return {
        "name": spec.name,
        "method": spec.method,
        "env_id": spec.env_id,
        "seed": spec.seed,
        "budget": spec.budget,
        "budget_name": spec.budget_name,
        "wall_seconds": wall,
        "trials": len(trials),
        "demo_steps": demo_steps,
        "learning_steps": trials[-1].learning_timesteps if trials else 0,
        "trial_steps": sum(t.steps for t in trials),
    }


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """A :class:`~sb3_pwcq.scaleout.Grid` job: ``{"spec": RunSpec, "out_dir": Path}``."""
    return run_file(job["spec"], job["out_dir"])


def run_grid(specs: list[RunSpec], out_dir: Path, workers: int) -> None:
    """Run every spec on a local process pool, merging each finished run into ``runs.json`` as it completes."""
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()

    def save(_: int, meta: dict[str, Any]) -> None:
        runs = load_runs(out_dir)
        runs[meta["name"]] = meta
        (out_dir / "runs.json").write_text(json.dumps(runs, indent=1, sort_keys=True))
        print(
            f"[{time.perf_counter() - start:7.0f} s] {meta['name']}: {meta['trials']} trials, "
            f"{meta['wall_seconds']:.0f} s",
            flush=True,
        )

    with Grid("local", workers, show_progress=False) as grid:
        grid.map(run_job, [{"spec": spec, "out_dir": out_dir} for spec in specs], on_result=save)
    print(f"grid of {len(specs)} runs: {time.perf_counter() - start:.0f} s wall with {workers} workers")


def load_runs(out_dir: Path) -> dict[str, dict[str, Any]]:
    path = out_dir / "runs.json"
    return json.loads(path.read_text()) if path.exists() else {}


# ----------------------------------------------------------------------------------------------- tabular results
@dataclass
class TabularRuns:
    """PWCQLB's results for the budget and the overlay: per seed, the trials and the demonstration steps."""

    trials: dict[int, list[ExploitationTrial]]
    demo_steps: dict[int, int]
    total_env_steps: list[int]
    wall_seconds: list[float]


def load_tabular(path: Path, env_id: str, algo: str, demo_steps: int | None) -> TabularRuns:
    """Read tabular results: a JSON/CSV summary with ``total_env_steps`` (and optionally ``demo_steps``,
    ``wall_seconds``, ``seed``), or a folder holding such a summary and/or ``{algo}-{env}-s{seed}.csv`` trials.
    """
    summaries: list[dict[str, Any]] = []
    trial_files: list[Path] = []
    files = sorted(path.iterdir()) if path.is_dir() else [path]
    pattern = re.compile(rf"^{re.escape(algo)}-{re.escape(env_id)}-s(\d+)\.csv$")
    for file in files:
        if pattern.match(file.name):
            trial_files.append(file)
        elif file.suffix == ".json":
            data = json.loads(file.read_text())
            rows = data if isinstance(data, list) else list(data.values()) if "total_env_steps" not in data else [data]
            summaries += [r for r in rows if isinstance(r, dict) and "total_env_steps" in r]
        elif file.suffix == ".csv":
            with file.open(newline="") as handle:
                summaries += [r for r in csv.DictReader(handle) if r.get("total_env_steps")]
    # a summary of several algorithms: keep this algorithm's rows (and env's, if the summary says)
    summaries = [r for r in summaries if r.get("algo", algo) == algo and r.get("env_id", env_id) == env_id]
    demo = {int(r["seed"]): int(float(r["demo_steps"])) for r in summaries if "seed" in r and r.get("demo_steps")}
    trials = {}
    for file in trial_files:
        seed = int(pattern.match(file.name).group(1))
        trials[seed] = read_trials_csv(file)
        if demo_steps is not None:
            demo[seed] = demo_steps
    return TabularRuns(
        trials=trials,
        demo_steps=demo,
        total_env_steps=[int(float(r["total_env_steps"])) for r in summaries],
        wall_seconds=[float(r["wall_seconds"]) for r in summaries if r.get("wall_seconds")],
    )


# ----------------------------------------------------------------------------------------------- table
def summarise(runs: list[tuple[list[ExploitationTrial], np.ndarray, float | None]], expert: float) -> dict[str, str]:
    """One table row from per-seed ``(trials, env steps at each trial, wall seconds)``.

    Last-10 statistics pool the last 10 trials of every seed, so the ± shows trial-to-trial spread too (the
    paper's point is the alternation of good and bad trials, which a mean over seeds would hide).
    """
    last = [t for trials, _, _ in runs for t in trials[-LAST_TRIALS:]]
    last_steps = np.array([t.steps for t in last], dtype=float)
    hits = sum(t.steps >= TIME_LIMIT for trials, _, _ in runs for t in trials)
    n_trials = sum(len(trials) for trials, _, _ in runs)
    firsts = []
    for trials, x, _ in runs:
        close = [i for i, t in enumerate(trials) if t.steps <= EXPERT_FACTOR * expert]
        if close:
            firsts.append((trials[close[0]].index, x[close[0]]))
    walls = [w for _, _, w in runs if w is not None]
    if firsts:
        first = (
            f"trial {np.median([f[0] for f in firsts]):.0f} / {np.median([f[1] for f in firsts]) / 1000:.1f}k steps "
            f"({len(firsts)}/{len(runs)} seeds)"
        )
    else:
        first = f"never (0/{len(runs)} seeds)"
    return {
        "seeds": str(len(runs)),
        "trials/run": f"{n_trials / len(runs):.0f}",
        "last-10 steps": f"{last_steps.mean():.1f} ± {last_steps.std():.1f}" if len(last) else "–",
        "last-10 success": f"{np.mean([t.success for t in last]):.0%}" if len(last) else "–",
        "200-step trials": f"{hits} / {n_trials}",
        f"first ≤ {EXPERT_FACTOR}× expert (median)": first,
        "wall s/run": f"{np.mean(walls):.0f} ± {np.std(walls):.0f}" if walls else "–",
    }


def markdown_table(rows: list[dict[str, str]]) -> str:
    header = list(rows[0])
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row[h] for h in header) + " |" for row in rows]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------- plot
def binned_mean(xs: list[np.ndarray], ys: list[np.ndarray], x_max: float, bins: int = 25) -> tuple[np.ndarray, ...]:
    """Mean of every seed's trials falling in each of ``bins`` equal env-step bins (empty bins dropped)."""
    x, y = np.concatenate(xs), np.concatenate(ys)
    edges = np.linspace(0, x_max, bins + 1)
    which = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
    centres, means = [], []
    for b in range(bins):
        if np.any(which == b):
            centres.append(0.5 * (edges[b] + edges[b + 1]))
            means.append(y[which == b].mean())
    return np.array(centres), np.array(means)


def plot(
    curves: dict[str, dict[str, list[tuple[np.ndarray, np.ndarray]]]],
    budgets: dict[str, int],
    references: dict[str, float],
    path: Path,
    env_id: str,
) -> Path:
    """One panel per budget; in each, every method's binned mean (bold) and seeds (thin) on one axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted((b for b in budgets if any(b in per_budget for per_budget in curves.values())), key=budgets.get)
    fig, axes = plt.subplots(1, len(names), figsize=(6.5 * len(names), 4.5), squeeze=False)
    colours = {m: f"C{i}" for i, m in enumerate(curves)}
    for ax, budget_name in zip(axes[0], names, strict=True):
        x_max = budgets[budget_name]
        panel = {m: per_budget.get(budget_name) or per_budget.get("*") for m, per_budget in curves.items()}
        panel = {m: runs for m, runs in panel.items() if runs}
        # a tabular run can exceed the mean budget (the "*" curves are drawn on every panel)
        x_right = max([x_max] + [float(x.max(initial=0)) for runs in panel.values() for x, _ in runs])
        for method, runs in panel.items():
            for x, y in runs:
                ax.plot(x, y, color=colours[method], alpha=0.15, linewidth=0.7)
            cx, cy = binned_mean([x for x, _ in runs], [y for _, y in runs], x_right)
            ax.plot(cx, cy, color=colours[method], linewidth=2, label=f"{method} ({len(runs)} seeds)")
        draw_references(ax, references, TIME_LIMIT)
        ax.set_xlim(0, x_right)
        ax.set_ylim(0, TIME_LIMIT * 1.05)
        ax.set_xlabel("env steps (demonstrations, if any, + learning)")
        ax.set_ylabel("exploitation trial steps")
        ax.set_title(f"{env_id}, budget {budget_name} = {x_max:,} steps")
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------------------------- report
def report(out_dir: Path, env_id: str, tabular: TabularRuns | None, budgets: dict[str, int]) -> str:
    """Write ``baselines.csv``, ``baselines.md`` and ``baselines.png`` from the runs in ``out_dir``."""
    runs = [r for r in load_runs(out_dir).values() if r["env_id"] == env_id]
    references = reference_steps(env_id)
    expert = references["expert"]
    for r in runs:  # budgets of runs made by earlier invocations count too
        budgets.setdefault(r["budget_name"], r["budget"])

    fields = ["method", "budget_name", "budget", "seed", "wall_seconds", *ExploitationTrial.__dataclass_fields__]
    rows, curves, grouped = [], {}, {}
    for r in sorted(runs, key=lambda r: (r["method"], r["budget"], r["seed"])):
        trials = read_trials_csv(out_dir / f"{r['name']}.csv")
        x = np.array([r.get("demo_steps", 0) + t.learning_timesteps for t in trials], dtype=float)
        y = np.array([t.steps for t in trials], dtype=float)
        curves.setdefault(r["method"], {}).setdefault(r["budget_name"], []).append((x, y))
        grouped.setdefault((r["method"], r["budget_name"]), []).append((trials, x, r["wall_seconds"]))
        rows += [{**{k: r[k] for k in fields[:5]}, **t.as_row()} for t in trials]
    with (out_dir / "baselines.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)

    table = []
    if tabular is not None and tabular.trials:
        tab_runs = []
        for seed, trials in sorted(tabular.trials.items()):
            x = np.array([tabular.demo_steps.get(seed, 0) + t.learning_timesteps for t in trials], dtype=float)
            tab_runs.append((trials, x, None))
            y = np.array([t.steps for t in trials], dtype=float)
            curves.setdefault("pwcqlb (tabular)", {}).setdefault("*", []).append((x, y))
        row = summarise(tab_runs, expert)
        if tabular.wall_seconds:
            row["wall s/run"] = f"{np.mean(tabular.wall_seconds):.0f} ± {np.std(tabular.wall_seconds):.0f}"
        steps = f"{np.mean(tabular.total_env_steps):,.0f}" if tabular.total_env_steps else "–"
        table.append({"method": "PWCQLB (tabular)", "budget": f"own ({steps} total)", **row})
    for (method, budget_name), group in sorted(grouped.items(), key=lambda kv: (budgets[kv[0][1]], kv[0][0])):
        label = f"{budget_name} ({budgets[budget_name]:,})"
        table.append({"method": method.upper(), "budget": label, **summarise(group, expert)})
    text = (
        f"Deep baselines on `{env_id}` under the exploitation protocol (a greedy trial every 5 learning episodes). "
        f"Reference controllers' mean steps: "
        + ", ".join(f"{k} {v:.1f}" for k, v in references.items())
        + f"; the expert bar is {EXPERT_FACTOR}× expert = {EXPERT_FACTOR * expert:.1f} steps. "
        f"Last-10 columns pool the last {LAST_TRIALS} trials of every seed (mean ± std over those trials).\n\n"
        + markdown_table(table)
        + "\n"
    )
    (out_dir / "baselines.md").write_text(text)
    plot(curves, budgets, references, out_dir / "baselines.png", env_id)
    return text


# ----------------------------------------------------------------------------------------------- main
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env-id", default=DEFAULT_ENV)
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--budget", type=int, default=None, help="1x budget (default: tabular results, else 37000)")
    parser.add_argument("--budget-multiplier", type=int, default=10)
    parser.add_argument("--which", choices=["both", "1x", "multiplied"], default="both", help="budgets to run")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--demo-episodes", type=int, default=DEMO_EPISODES, help="recording of the *-demos methods (in the budget)"
    )
    parser.add_argument("--out", type=Path, default=Path("results/baselines"))
    parser.add_argument("--tabular-results", type=Path, default=None, help="summary JSON/CSV or folder of runs")
    parser.add_argument("--tabular-algo", default="pwcqlb")
    parser.add_argument("--tabular-demo-steps", type=int, default=None, help="demonstration steps per tabular run")
    parser.add_argument("--report-only", action="store_true", help="only rebuild baselines.{csv,md,png}")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    tabular = None
    if args.tabular_results is not None:
        tabular = load_tabular(args.tabular_results, args.env_id, args.tabular_algo, args.tabular_demo_steps)
    budget = args.budget
    if budget is None:  # the tabular runs' mean total env steps, demonstrations and trials included
        measured = tabular is not None and tabular.total_env_steps
        budget = round(float(np.mean(tabular.total_env_steps))) if measured else DEFAULT_BUDGET
    budgets = {"1x": budget, f"{args.budget_multiplier}x": budget * args.budget_multiplier}
    chosen = {"both": list(budgets), "1x": ["1x"], "multiplied": [f"{args.budget_multiplier}x"]}[args.which]
    longest_recording = args.demo_episodes * TIME_LIMIT
    if set(args.methods) & set(DEMO_VARIANTS) and min(budgets[name] for name in chosen) <= longest_recording:
        raise SystemExit(
            f"A budget of {min(budgets[n] for n in chosen)} steps may not outlast {args.demo_episodes} recorded "
            f"episodes (up to {longest_recording} steps): raise --budget or lower --demo-episodes."
        )
    if not args.report_only:
        # longest runs first, so the pool does not end on one long run with the other worker idle
        specs = [
            RunSpec(method, args.env_id, seed, budgets[name], name, args.demo_episodes)
            for name in reversed(chosen)
            for method in sorted(args.methods, key=lambda m: DEMO_VARIANTS.get(m, m) != "dqn")
            for seed in args.seeds
        ]
        print(f"{len(specs)} runs, budgets {budgets}, {args.workers} workers, os.nice={os.nice(0)}", flush=True)
        run_grid(specs, args.out, args.workers)
    print(report(args.out, args.env_id, tabular, {k: budgets[k] for k in chosen}))


if __name__ == "__main__":
    main()
