"""What does each learning option buy? The two-phase protocol, once per setting and seed, side by side.

Each setting is a name and a JSON object of overrides on top of the env's preset (the paper-exact
algorithm is the empty object). Every run is the unchanged protocol: 60 sub-optimal demonstrations (one
recording per seed, shared by every setting), 150 learning episodes, a greedy exploitation trial every 5.
The table reports per setting, over its runs (one per seed), with 95 % stratified bootstrap CIs
(``sb3_pwcq.stats``, rliable): the IQM and the mean of each run's last-10 mean steps, the exploitation
trials after trial 10 that hit 200 steps and their rate, the gap closed between the sub-optimal and the
expert controllers, and the probability that the setting does better than the first one, for steps and for
timeouts (decided only when its CI excludes 0.5). Each seed's last-10 mean is listed too.

Tune on seeds the docs do not report (the default 100–109); report on 0–19.

    python benchmarks/options/option_sweep.py --settings benchmarks/settings/learning_level.json \\
        --curves docs/results/data/learning-level.json  # the docs' table
    python benchmarks/options/option_sweep.py --from-curves CURVES.json --against NAME  # re-table saved runs
    python benchmarks/options/option_sweep.py --setting paper='{}' \\
        --setting reverse10='{"demo_replay_order": "reverse", "demo_epochs": 10}' [--algo pwcqlb] \\
        [--env OmniRobotGoToBall-v0] [--seeds 100 ... 109] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sb3_pwcq import stats
from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations, reference_steps, run_two_phase
from sb3_pwcq.scaleout import process_pool

TUNING_SEEDS = range(100, 110)  #: never among the reported seeds 0-19


def parse_setting(text: str) -> tuple[str, dict]:
    name, _, overrides = text.partition("=")
    return name, json.loads(overrides or "{}")


def record(env_id: str, seed: int) -> Demonstrations:
    return record_demonstrations(TwoPhaseConfig(env_id=env_id, seed=seed))


def one_run(algo: str, env_id: str, seed: int, overrides: dict, demos: Demonstrations, references: dict) -> list:
    config = TwoPhaseConfig(algo=algo, env_id=env_id, seed=seed, hyperparameters=overrides)
    return [t.steps for t in run_two_phase(config, demos, references).trials]


def table_markdown(
    title: str, names: list[str], seeds: list[int], results: dict, references: dict, against: str | None = None
) -> str:
    """The markdown table: per setting, its summary with CIs, P(better than ``against``, by default the first
    setting), each seed's last-10 mean.

    :param results: ``{(setting name, seed): exploitation-trial steps}``
    """
    against = against or names[0]
    sub, expert = references["sub_optimal"], references["expert"]
    lines = [f"**{title}**, seeds {seeds}; sub-optimal {sub:.1f}, expert {expert:.1f}", ""]
    scores = {name: stats.RunScores.from_curves([results[(name, seed)] for seed in seeds]) for name in names}
    header = [*stats.SUMMARY_COLUMNS, f"P(better than {against}): steps", "P(…): 200-step rate", "per seed"]
    lines += ["| setting | " + " | ".join(header) + " |", "|---|" + "---:|" * (len(header) - 1) + "---|"]
    for name in names:
        p = stats.improvement(scores[name], scores[against]) if name != against else None
        per_seed = " ".join(f"{value:.0f}" for value in scores[name].last_steps)
        cells = [
            *stats.summary_cells(stats.summarize(scores[name], references)),
            *(stats.improvement_cells(p) if p else ["—", "—"]),
            per_seed,
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def print_table(*args, **kwargs) -> None:
    """:func:`table_markdown`, printed."""
    print(table_markdown(*args, **kwargs))


def save_curves(path: Path, title: str, settings: dict, references: dict, results: dict, seeds: list[int]) -> None:
    """Every run's exploitation-trial steps as JSON: what :func:`curves_table` re-tables without a run."""
    curves = {name: {seed: results[(name, seed)] for seed in seeds} for name in settings}
    saved = {"title": title, "settings": settings, "references": references, "curves": curves}
    Path(path).write_text(json.dumps(saved))


def curves_table(path: Path, against: str | None = None) -> str:
    """The table of a :func:`save_curves` file (``--from-curves``): formatting only, no run."""
    saved = json.loads(Path(path).read_text())
    results = {(n, int(seed)): curve for n, by_seed in saved["curves"].items() for seed, curve in by_seed.items()}
    seeds = sorted({seed for _, seed in results})
    return table_markdown(saved["title"], list(saved["curves"]), seeds, results, saved["references"], against)


# the docs' tables (``benchmarks/tables.py``), from the curves files committed in docs/results/data/
def learning_level_table(data: Path) -> str:
    return curves_table(data / "learning-level.json")


def safe_improvement_table(data: Path) -> str:
    return curves_table(data / "safe-improvement.json", against="preset")


def fallback_80_table(data: Path) -> str:
    return curves_table(data / "fallback-80.json", against="preset")


def kickoff_preset_table(data: Path) -> str:
    return curves_table(data / "kickoff-preset.json")


def kickoff_reverse_replay_table(data: Path) -> str:
    return curves_table(data / "kickoff-reverse-replay.json")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--setting", type=parse_setting, action="append", default=[], metavar="NAME=JSON")
    parser.add_argument("--settings", type=Path, help="a JSON file of {name: overrides}, before any --setting")
    parser.add_argument("--algo", default="pwcqlb")
    parser.add_argument("--env", default="OmniRobotGoToBall-v0")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(TUNING_SEEDS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--curves", help="also write every run's exploitation-trial steps to this JSON file")
    parser.add_argument("--from-curves", type=Path, help="no runs: the table of a --curves file written before")
    parser.add_argument("--against", help="the setting the others are compared with (default: the first)")
    args = parser.parse_args()
    if args.from_curves:
        print(curves_table(args.from_curves, args.against))
        return
    if args.settings:
        args.setting = [*json.loads(args.settings.read_text()).items(), *args.setting]
    if not args.setting:
        parser.error("give --settings FILE or at least one --setting NAME=JSON")

    with process_pool(args.workers) as pool:
        references = pool.submit(reference_steps, args.env)
        demos = dict(zip(args.seeds, pool.map(record, [args.env] * len(args.seeds), args.seeds), strict=True))
        references = references.result()
        jobs = [(name, seed) for name, _ in args.setting for seed in args.seeds]
        settings = dict(args.setting)
        curves = pool.map(
            one_run,
            *zip(*[(args.algo, args.env, s, settings[n], demos[s], references) for n, s in jobs], strict=True),
        )
        results = dict(zip(jobs, curves, strict=True))

    title = f"{args.algo} on {args.env}"
    print_table(title, list(settings), args.seeds, results, references, args.against)
    print("\nsettings: " + json.dumps(settings))
    if args.curves:
        save_curves(args.curves, title, settings, references, results, args.seeds)


if __name__ == "__main__":  # the process pool spawns workers that import this file
    main()
