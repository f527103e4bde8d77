"""``sb3-pwcq``: train (the two-phase experiment), evaluate, show and reproduce.

    sb3-pwcq train --algo pwcqlb --env OmniRobotGoToBall-v0 --demo-episodes 60 --episodes 150 \\
                   --exploit-every 5 --seed 0 --out results/pwcqlb-s0
    sb3-pwcq evaluate results/pwcqlb-s0/model.zip --episodes 20
    sb3-pwcq show results/pwcqlb-s0/model.zip [--video]
    sb3-pwcq reproduce [--backend ray] [--seeds 0 1 2 3 4] ...
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

console = Console()


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` with a JSON value (``0.2``, ``[1, 2, 1]``, ``null``); a bare word stays a string."""
    key, separator, value = text.partition("=")
    if not separator or not key:
        raise argparse.ArgumentTypeError(f"--set expects key=value, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-pwcq", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)

    train = commands.add_parser("train", help="demonstrations, supervised phase, on-line learning with trials")
    train.add_argument("--algo", default="pwcqlb", choices=["q", "qhat", "qlb", "pwcq", "pwcqlb"])
    train.add_argument("--env", default="OmniRobotGoToBall-v0", help="registered gymnasium id")
    train.add_argument("--demo-episodes", type=int, default=60, help="demonstration episodes (0: none)")
    train.add_argument("--demos", type=Path, help="reuse a recording (.npz) instead of recording one")
    train.add_argument("--episodes", type=int, default=150, help="on-line learning episodes")
    train.add_argument("--exploit-every", type=int, default=5, help="learning episodes between exploitation trials")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--out", type=Path, required=True, help="output folder")
    train.add_argument(
        "--set",
        dest="overrides",
        type=parse_override,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a preset hyperparameter (JSON value), e.g. --set learning_rate=0.2; repeatable",
    )
    train.add_argument("--env-kwargs", type=json.loads, default={}, help="JSON, e.g. '{\"is_slippery\": false}'")
    train.add_argument("--no-progress", action="store_true", help="no progress bar")

    evaluate = commands.add_parser("evaluate", help="greedy episodes of a saved model")
    evaluate.add_argument("model", type=Path)
    evaluate.add_argument("--episodes", type=int, default=20)
    evaluate.add_argument("--env", help="env id (default: the one the model was trained on)")
    evaluate.add_argument("--seed", type=int, default=0)
    evaluate.add_argument("--env-kwargs", type=json.loads, default={}, help="JSON, as given to train")

    show = commands.add_parser("show", help="policy map and Q-value pictures of a saved model")
    show.add_argument("model", type=Path)
    show.add_argument("--out", type=Path, help="output folder (default: the model's)")
    show.add_argument("--video", action="store_true", help="also a short greedy rollout as a GIF")
    show.add_argument("--env", help="env id for the rollout (default: the one the model was trained on)")
    reproduce = commands.add_parser(
        "reproduce", add_help=False, help="the Figure 2 grid (sb3-pwcq reproduce --help for its options)"
    )
    reproduce.add_argument("arguments", nargs=argparse.REMAINDER)
    return parser


def train(args: argparse.Namespace) -> None:
    from sb3_pwcq.demonstrations import Demonstrations
    from sb3_pwcq.experiment import TwoPhaseConfig, run_two_phase, write_outputs

    config = TwoPhaseConfig(
        algo=args.algo,
        env_id=args.env,
        seed=args.seed,
        demo_episodes=args.demo_episodes,
        episodes=args.episodes,
        exploit_every=args.exploit_every,
        hyperparameters=dict(args.overrides),
        env_kwargs=args.env_kwargs,
        tensorboard_log=str(args.out / "tensorboard"),
    )
    demonstrations = Demonstrations.load(args.demos) if args.demos else None
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        disable=args.no_progress,
    ) as progress:
        task = progress.add_task(f"{args.algo} learning episodes", total=args.episodes)
        result = run_two_phase(
            config, demonstrations, on_episode=lambda episodes: progress.update(task, completed=episodes)
        )
    paths = write_outputs(result, args.out)
    console.print(summary_table(result))
    console.print(f"wrote {', '.join(str(p) for p in paths.values())} and {args.out / 'tensorboard'}")


def summary_table(result: Any) -> Table:
    """First, middle and last ten exploitation trials, with the reference controllers."""
    steps = [t.steps for t in result.trials]
    middle = max(0, len(steps) // 2 - 5)
    table = Table(title=f"{type(result.model).__name__} on {result.config.env_id}, seed {result.config.seed}")
    for column in ("", "trials", "mean steps", "success"):
        table.add_column(column, justify="right")
    for label, part in (
        ("first 10", slice(0, 10)),
        ("middle 10", slice(middle, middle + 10)),
        ("last 10", slice(-10, None)),
    ):
        chosen = result.trials[part]
        if chosen:
            rate = sum(t.success for t in chosen) / len(chosen)
            table.add_row(label, str(len(chosen)), f"{statistics.mean(t.steps for t in chosen):.1f}", f"{rate:.0%}")
    for name, mean in result.reference_steps.items():
        table.add_row(f"{name} controller", "", f"{mean:.1f}", "")
    table.caption = (
        f"{len(steps)} trials · {result.total_env_steps} env steps "
        f"(demonstrations + learning + trials) · {result.wall_seconds:.1f} s"
    )
    return table


def evaluate(args: argparse.Namespace) -> None:
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_pwcq.algorithms import load_model
    from sb3_pwcq.protocol import greedy_episode

    model = load_model(args.model)
    env_id = args.env or model.env_id
    if env_id is None:
        raise SystemExit("The model does not know its env; pass --env.")
    venv = make_vec_env(lambda: gym.make(env_id, **args.env_kwargs), n_envs=1, seed=args.seed)
    observation, lengths, returns, successes = venv.reset(), [], [], 0
    for _ in range(args.episodes):
        steps, episode_return, success, observation = greedy_episode(model, venv, observation)
        lengths.append(steps)
        returns.append(episode_return)
        successes += success
    table = Table(title=f"{model.algorithm_name} on {env_id}: {args.episodes} greedy episodes")
    for column in ("mean steps", "std", "mean return", "success"):
        table.add_column(column, justify="right")
    spread = statistics.pstdev(lengths)
    table.add_row(
        f"{statistics.mean(lengths):.1f}",
        f"{spread:.1f}",
        f"{statistics.mean(returns):.1f}",
        f"{successes / args.episodes:.0%}",
    )
    console.print(table)


def show(args: argparse.Namespace) -> None:
    from sb3_pwcq.pictures import show as write_pictures

    paths = write_pictures(str(args.model), out_dir=args.out and str(args.out), video=args.video, env_id=args.env)
    console.print("wrote " + ", ".join(str(p) for p in paths))


def reproduce(args: argparse.Namespace) -> None:
    from sb3_pwcq.reproduce import main as reproduce_main

    reproduce_main(args.arguments)


def main(argv: Sequence[str] | None = None) -> None:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if args.command == "reproduce":  # its options belong to sb3_pwcq.reproduce's own parser
        args.arguments = [*unknown, *args.arguments]
    elif unknown:
        parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    {"train": train, "evaluate": evaluate, "show": show, "reproduce": reproduce}[args.command](args)


if __name__ == "__main__":
    main()
