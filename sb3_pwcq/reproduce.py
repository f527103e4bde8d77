"""Reproduce the paper's Figure 2 on the simulated robot: ``sb3-pwcq reproduce`` (= ``benchmarks/figure2.py``).

Reads top to bottom: the grid; one demonstration recording per env and seed (60 sub-optimal trials,
reused by every algorithm, as the paper did); every run (150 learning trials, an exploitation trial every
5) on a process pool or Ray; then the per-run CSVs, the aggregate CSV, the tables and the figures.

Table columns, per algorithm and env (pooled over seeds):
- last 10: mean ± std steps of the last 10 exploitation trials;
- 200-step trials after episode 50: exploitation trials that hit the time limit after learning episode 50;
- gap closed: ``(sub − learned) / (sub − expert)`` with ``learned`` = the last-10 mean and ``sub``,
  ``expert`` the reference controllers' mean steps (1 = as good as the expert, 0 = no better than the
  demonstrator, < 0 = worse);
- first trial within 1.2× expert: median over seeds of the first exploitation trial that took at most
  1.2 × the expert's mean steps (— if no seed got there);
- wall: mean seconds per run (each run on one core).
"""

from __future__ import annotations

import argparse
import csv
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations, reference_steps, run_two_phase
from sb3_pwcq.protocol import ExploitationTrial
from sb3_pwcq.scaleout import BACKENDS, Grid

ENVS = ("OmniRobotGoToBall-v0", "OmniRobotGoToBallNonStationary-v0")
ALGOS = ("q", "qhat", "qlb", "pwcq", "pwcqlb")
LABELS = {"q": "Q-learning", "qhat": "Q̂ (Heger)", "qlb": "Q_LB", "pwcq": "PWC-Q", "pwcqlb": "PWC-Q_LB"}
#: ablations the paper lacks, on the stationary env: name → (algo, overrides of TwoPhaseConfig)
ABLATIONS: dict[str, tuple[str, dict[str, Any]]] = {
    "pwcqlb-ordinary-eps": ("pwcqlb", {"hyperparameters": {"exploration_delta": None}}),
    "pwcqlb-no-demos": ("pwcqlb", {"demo_episodes": 0}),
}
TIME_LIMIT = 200
LATE_EPISODE = 50  # "hit 200 steps after trial 50": after learning episode 50


# ----------------------------------------------------------------------------- the jobs (run in workers)
def prepare_job(job: dict[str, Any]) -> dict[str, float] | str:
    """The first stage: one env's reference controllers' mean steps, or one env × seed's recording."""
    if job["kind"] == "references":
        return reference_steps(job["env"], n_episodes=job["episodes"])
    config = TwoPhaseConfig(env_id=job["env"], seed=job["seed"], demo_episodes=job["demo_episodes"])
    demos = record_demonstrations(config)
    return str(demos.save(job["path"])) if demos is not None else ""


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """One run of the two-phase experiment; returns plain data (the same whichever backend ran it)."""
    demos = Demonstrations.load(job["demos"]) if job["demos"] else None
    result = run_two_phase(TwoPhaseConfig(**job["config"]), demos, job["references"])
    return {
        "name": job["name"],
        "env": job["config"]["env_id"],
        "seed": job["config"]["seed"],
        "trials": [trial.as_row() for trial in result.trials],
        "demo_steps": len(demos) if demos is not None else 0,
        "total_env_steps": result.total_env_steps,
        "wall_seconds": result.wall_seconds,
    }


#: seconds per run, measured (the Figure 2 grid on the stationary env, 2 workers); the non-stationary env's
#: runs take ~1.1x, a run without demonstrations ~1.1x (31.5 s against 28.6 s). Only the order in which runs
#: are submitted depends on these.
RUN_SECONDS = {"q": 12.6, "qhat": 15.1, "qlb": 11.5, "pwcq": 10.9, "pwcqlb": 10.2}


def expected_seconds(job: dict[str, Any]) -> float:
    """A run's expected length, to submit the longest first: then the pool does not end on one long run
    while the other workers idle."""
    config = job["config"]
    seconds = RUN_SECONDS.get(config["algo"], max(RUN_SECONDS.values()))
    if "NonStationary" in config["env_id"]:
        seconds *= 1.1
    return seconds * 1.1 if config["demo_episodes"] == 0 else seconds


def build_jobs(args: argparse.Namespace, demo_paths: dict[tuple[str, int], str], references: dict) -> list[dict]:
    common = {"demo_episodes": args.demo_episodes, "episodes": args.episodes, "exploit_every": args.exploit_every}
    runs = [(algo, algo, env, {}) for env in args.envs for algo in args.algos]
    if args.ablations:
        runs += [(name, algo, args.envs[0], extra) for name, (algo, extra) in ABLATIONS.items()]
    jobs = []
    for name, algo, env, extra in runs:
        for seed in args.seeds:
            config = {**common, "algo": algo, "env_id": env, "seed": seed, **extra}
            demos = demo_paths[(env, seed)] if config["demo_episodes"] else ""
            jobs.append({"name": name, "config": config, "demos": demos, "references": references[env]})
    return jobs


# ----------------------------------------------------------------------------- outputs
def run_file_name(run: dict[str, Any]) -> str:
    return f"{run['name']}-{run['env']}-s{run['seed']}.csv"


def write_run_csvs(runs: Sequence[dict[str, Any]], out: Path) -> None:
    fields = list(ExploitationTrial.__dataclass_fields__)
    with (out / "aggregate.csv").open("w", newline="") as aggregate:
        all_rows = csv.DictWriter(aggregate, fieldnames=["name", "env", "seed", "demo_steps", *fields])
        all_rows.writeheader()
        for run in runs:
            with (out / "runs" / run_file_name(run)).open("w", newline="") as handle:
                one = csv.DictWriter(handle, fieldnames=fields)
                one.writeheader()
                one.writerows(run["trials"])
            ids = {"name": run["name"], "env": run["env"], "seed": run["seed"], "demo_steps": run["demo_steps"]}
            all_rows.writerows({**ids, **row} for row in run["trials"])


def summarize(runs: Sequence[dict[str, Any]], references: dict[str, float]) -> dict[str, str]:
    """One table row (formatted cells) for the runs of one algorithm on one env."""
    last = [row["steps"] for run in runs for row in run["trials"][-10:]]
    late_hits = sum(
        row["steps"] >= TIME_LIMIT for run in runs for row in run["trials"] if row["learning_episodes"] > LATE_EPISODE
    )
    late_total = sum(row["learning_episodes"] > LATE_EPISODE for run in runs for row in run["trials"])
    sub, expert = references.get("sub_optimal"), references.get("expert")
    learned = statistics.mean(last)
    gap = f"{(sub - learned) / (sub - expert):.2f}" if sub and expert else "—"
    firsts = [
        next((row["index"] for row in run["trials"] if expert and row["steps"] <= 1.2 * expert), None) for run in runs
    ]
    reached = [f for f in firsts if f is not None]
    first = f"{statistics.median(reached):.0f} ({len(reached)}/{len(runs)} seeds)" if reached else "—"
    spread = statistics.pstdev(last) if len(last) > 1 else 0.0
    return {
        "last 10 (mean ± std)": f"{learned:.1f} ± {spread:.1f}",
        f"200-step trials after ep. {LATE_EPISODE}": f"{late_hits} / {late_total}",
        "gap closed": gap,
        "first trial ≤ 1.2× expert": first,
        "wall s/run": f"{statistics.mean(run['wall_seconds'] for run in runs):.1f}",
    }


def markdown_table(runs: Sequence[dict[str, Any]], names: Sequence[str], envs: Sequence[str], references) -> str:
    lines = []
    for env in envs:
        rows = [(n, summarize([r for r in runs if r["name"] == n and r["env"] == env], references[env])) for n in names]
        rows = [(n, cells) for n, cells in rows if cells]
        seeds = sorted({r["seed"] for r in runs if r["env"] == env})
        refs = ", ".join(f"{k} {v:.1f}" for k, v in references[env].items())
        lines += [f"**{env}** — seeds {seeds}; reference controllers: {refs}", ""]
        header = list(rows[0][1])
        lines += ["| algorithm | " + " | ".join(header) + " |", "|---|" + "---:|" * len(header)]
        lines += [f"| {LABELS.get(n, n)} | " + " | ".join(cells.values()) + " |" for n, cells in rows]
        lines.append("")
    return "\n".join(lines)


def plot_figure2(runs: Sequence[dict[str, Any]], algos: Sequence[str], envs: Sequence[str], references, path: Path):
    """One panel per algorithm (rows: envs): every seed a thin line, the mean a thick one, reference lines."""
    from sb3_pwcq.plots import draw_references, plt

    fig, axes = plt.subplots(
        len(envs),
        len(algos),
        figsize=(3.2 * len(algos), 2.8 * len(envs)),
        sharey=True,
        squeeze=False,
        constrained_layout=True,
    )
    for row, env in enumerate(envs):
        for col, algo in enumerate(algos):
            ax, mine = axes[row][col], [r for r in runs if r["name"] == algo and r["env"] == env]
            curves = [[t["steps"] for t in run["trials"]] for run in mine]
            for curve in curves:
                ax.plot(range(1, len(curve) + 1), curve, color="tab:blue", alpha=0.3, linewidth=0.8)
            if curves:
                length = min(map(len, curves))
                mean = np.mean([c[:length] for c in curves], axis=0)
                ax.plot(range(1, length + 1), mean, color="tab:blue", linewidth=2, label="mean of seeds")
            draw_references(ax, references[env], TIME_LIMIT)
            ax.set_title(f"{LABELS.get(algo, algo)}" + (f"\n{env}" if col == 0 else ""), fontsize=9)
            ax.set_xlabel("exploitation trial", fontsize=8)
            if col == 0:
                ax.set_ylabel("steps")
    axes[0][-1].legend(fontsize=6, loc="upper right")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fault_learning_episode(fault_after: int, every: int) -> int:
    """The first learning episode that runs with the wheel fault, counting the env's resets as
    ``run_two_phase`` makes them: one seeding reset, learn()'s reset, then one per episode and per trial."""
    resets, learning_episode = 2, 1
    while resets <= fault_after:
        resets += 1 + (learning_episode % every == 0)  # the episode's auto-reset, and the trial's
        learning_episode += 1
    return learning_episode


def plot_fault(runs: Sequence[dict[str, Any]], env: str, every: int, path: Path, references) -> bool:
    """Exploitation steps around the wheel fault: PWC-Q_LB against Q-learning on the non-stationary env."""
    from sb3_pwcq.plots import draw_references, plt

    fault_after = gym.spec(env).kwargs.get("wheel_fault_after_episodes")
    if fault_after is None:
        return False
    fault = fault_learning_episode(fault_after, every)
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for algo, color in (("q", "tab:purple"), ("pwcqlb", "tab:blue")):
        mine = [r for r in runs if r["name"] == algo and r["env"] == env]
        if not mine:
            continue
        episodes = [t["learning_episodes"] for t in mine[0]["trials"]]
        for run in mine:
            ax.plot(episodes, [t["steps"] for t in run["trials"]], color=color, alpha=0.25, linewidth=0.8)
        mean = np.mean([[t["steps"] for t in run["trials"]] for run in mine], axis=0)
        ax.plot(episodes, mean, color=color, linewidth=2, label=f"{LABELS[algo]} (mean of {len(mine)} seeds)")
    ax.axvline(fault, color="black", linestyle="-.", linewidth=1, label=f"wheel loses grip (ep. {fault})")
    draw_references(ax, references, TIME_LIMIT)
    ax.set(xlabel="learning episodes", ylabel="exploitation-trial steps", title=f"Wheel fault on {env}")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


# ----------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-pwcq reproduce", description=__doc__.splitlines()[0])
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--envs", nargs="+", default=list(ENVS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--demo-episodes", type=int, default=60)
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--exploit-every", type=int, default=5)
    parser.add_argument("--reference-episodes", type=int, default=20, help="episodes per reference controller")
    parser.add_argument("--no-ablations", dest="ablations", action="store_false", help="skip the ablation runs")
    parser.add_argument("--backend", default="local", choices=BACKENDS)
    parser.add_argument("--address", help="Ray cluster address (with --backend ray)")
    parser.add_argument("--workers", type=int, help="parallel workers (default: all cores)")
    parser.add_argument("--out", type=Path, default=Path("results/figure2"))
    parser.add_argument("--no-progress", action="store_true")
    return parser


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    args = build_parser().parse_args(argv)
    start = time.perf_counter()
    (args.out / "runs").mkdir(parents=True, exist_ok=True)
    (args.out / "demos").mkdir(exist_ok=True)
    grid_options = {
        "backend": args.backend,
        "workers": args.workers,
        "address": args.address,
        "show_progress": not args.no_progress,
    }

    # 1. the reference controllers' mean steps, and one recording per env and seed
    demo_paths = {
        (env, seed): str(args.out / "demos" / f"{env}-s{seed}.npz") for env in args.envs for seed in args.seeds
    }
    prepare: dict[tuple, dict[str, Any]] = {
        ("references", env): {"kind": "references", "env": env, "episodes": args.reference_episodes}
        for env in args.envs
    }
    if args.demo_episodes:
        for (env, seed), path in demo_paths.items():
            prepare[("demos", env, seed)] = {
                "kind": "demos",
                "env": env,
                "seed": seed,
                "demo_episodes": args.demo_episodes,
                "path": path,
            }
    with Grid(**grid_options) as grid:
        prepared = dict(zip(prepare, grid.map(prepare_job, list(prepare.values()), "references, demos"), strict=True))
        references = {env: prepared[("references", env)] for env in args.envs}

        # 2. every run of the grid, longest first (and then put back in job order)
        jobs = build_jobs(args, demo_paths, references)
        order = sorted(range(len(jobs)), key=lambda i: expected_seconds(jobs[i]), reverse=True)
        finished = dict(zip(order, grid.map(run_job, [jobs[i] for i in order], "runs"), strict=True))
    runs = [finished[i] for i in range(len(jobs))]
    wall = time.perf_counter() - start

    # 3. outputs
    write_run_csvs(runs, args.out)
    names = list(args.algos)
    table = markdown_table(runs, names, args.envs, references)
    ablation_names = [n for n in ("pwcqlb", *ABLATIONS, "pwcq", "qhat") if any(r["name"] == n for r in runs)]
    ablations = markdown_table(runs, ablation_names, args.envs[:1], references) if args.ablations else ""
    plot_figure2(runs, args.algos, args.envs, references, args.out / "figure2.png")
    fault_plotted = len(args.envs) > 1 and plot_fault(
        runs, args.envs[1], args.exploit_every, args.out / "wheel_fault.png", references[args.envs[1]]
    )
    summary = f"{len(runs)} runs, {sum(r['total_env_steps'] for r in runs)} env steps, wall {wall:.0f} s " + (
        f"({args.backend} backend, {args.workers or 'all'} workers)"
    )
    text = f"# Figure 2 reproduction\n\n{summary}\n\n{table}\n"
    if ablations:
        text += f"\n## Ablations\n\n{ablations}\n"
    (args.out / "table.md").write_text(text)
    print(text)
    return {"runs": runs, "wall_seconds": wall, "fault_plot": fault_plotted, "references": references}


if __name__ == "__main__":
    main()
