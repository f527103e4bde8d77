"""PWC-DQN against DQN on MountainCar-v0, and their throughput.

The robot under the paper's protocol is no longer here: PWC-DQN is one of the fair fight's learners
(``pwc_dqn`` of :data:`sb3_pwcq.learners.LEARNERS`), run through the one runner by ``sb3-pwcq train --algo pwc_dqn``
and ``benchmarks/headline/baselines.py run --methods pwc_dqn``. This script's ``robot`` command ran on the first harness
(``benchmarks/legacy_baselines.py``), retired in issue 35; its recorded table (``docs/results/pwc-dqn-robot.md``)
stays as it was measured.

``classic``
    An env from outside this project where holding an action should help: ``MountainCar-v0`` (the car must
    rock back and forth; a one-step dithering policy builds no momentum). DQN and PWC-DQN with rl-zoo3's tuned
    DQN hyperparameters for the env (read from the installed ``rl_zoo3/hyperparams/dqn.yml``), at equal env
    steps (``--timesteps``; rl-zoo3 trains for its ``n_timesteps``, 120k for MountainCar), the grid ``--bins``
    (MountainCar default ``[8, 8]``: 8 uniform cells per dimension, chosen before any run, not tuned; the middle
    velocity edge is 0, so a held action also ends when the car turns). Every ``--eval-every`` steps
    ``--eval-episodes`` greedy episodes on a separate env; at the end 20. Writes
    ``{env}-{method}-s{seed}.json`` and ``deep_pwc_{env}.{md,png}``.

``throughput``
    Env steps per second of DQN and PWC-DQN, alternated in one process (``--repeats`` pairs of ``--timesteps``
    each), with rl-zoo3's MountainCar hyperparameters (``train``) and with no gradient step (``collect``:
    only acting and storing, where the bookkeeping's cost is not hidden by the gradient steps).

    python benchmarks/options/deep_pwc.py classic --env-id MountainCar-v0 --timesteps 40000 --seeds 0 1 2
    python benchmarks/options/deep_pwc.py throughput --repeats 2 --timesteps 5000
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import sb3_pwcq_envs  # noqa: F401  (registers the robot's env ids)
from sb3_pwcq.extras import require_extra

CLASSIC_METHODS = ("dqn", "pwc-dqn")
DEFAULT_BINS: dict[str, list[Any]] = {"MountainCar-v0": [8, 8]}
FINAL_EPISODES = 20


def _torch_one_thread() -> None:
    import torch

    torch.set_num_threads(1)  # the machine is shared


# ----------------------------------------------------------------------------------------------- MountainCar
def zoo_hyperparameters(env_id: str) -> dict[str, Any]:
    """rl-zoo3's tuned DQN entry for ``env_id`` from the installed ``rl_zoo3/hyperparams/dqn.yml`` (without
    ``n_timesteps`` and ``policy``; ``policy_kwargs`` evaluated as rl-zoo3 does)."""
    import rl_zoo3
    import yaml

    path = Path(rl_zoo3.__file__).parent / "hyperparams" / "dqn.yml"
    entry = dict(yaml.safe_load(path.read_text())[env_id])
    entry.pop("n_timesteps", None)
    entry.pop("policy", None)
    if isinstance(entry.get("policy_kwargs"), str):
        entry["policy_kwargs"] = eval(entry["policy_kwargs"], {"__builtins__": {}, "dict": dict})  # rl-zoo3's format
    return entry


def greedy_episodes(model: Any, env: gym.Env, n: int, seed: int) -> tuple[list[float], list[bool]]:
    """``n`` greedy episodes: their returns, and whether each terminated (reached the goal) before the limit."""
    returns, successes = [], []
    for episode in range(n):
        observation, _ = env.reset(seed=seed + episode)
        total, done, terminated = 0.0, False, False
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, reward, terminated, truncated, _ = env.step(int(action))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
        successes.append(bool(terminated))
    return returns, successes


def run_classic(
    method: str, env_id: str, seed: int, timesteps: int, eval_every: int, eval_episodes: int, bins: Any
) -> dict[str, Any]:
    """One run: the learning curve (greedy evaluations) and the final evaluation; its env steps per second
    exclude the evaluations."""
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_pwcq.deep import PWCDQN

    _torch_one_thread()
    hyperparameters = zoo_hyperparameters(env_id)
    env, eval_env = gym.make(env_id), gym.make(env_id)
    env.reset(seed=seed)
    if method == "pwc-dqn":
        model = PWCDQN("MlpPolicy", env, bins=bins, seed=seed, device="cpu", **hyperparameters)
    else:
        model = DQN("MlpPolicy", env, seed=seed, device="cpu", **hyperparameters)
    curve: list[dict[str, float]] = []
    eval_seconds = [0.0]

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every == 0:
                start = time.perf_counter()
                returns, successes = greedy_episodes(self.model, eval_env, eval_episodes, 10_000 + seed * 1000)
                curve.append(
                    {
                        "timesteps": self.num_timesteps,
                        "return": float(np.mean(returns)),
                        "success": float(np.mean(successes)),
                    }
                )
                eval_seconds[0] += time.perf_counter() - start
            return True

    start = time.perf_counter()
    model.learn(timesteps, callback=Evaluate())
    learn_seconds = time.perf_counter() - start - eval_seconds[0]
    returns, successes = greedy_episodes(model, eval_env, FINAL_EPISODES, 20_000 + seed * 1000)
    segments = getattr(model, "n_segments", None)
    return {
        "method": method,
        "env_id": env_id,
        "seed": seed,
        "timesteps": model.num_timesteps,
        "hyperparameters": {k: v for k, v in hyperparameters.items()},
        "bins": bins if method == "pwc-dqn" else None,
        "curve": curve,
        "final_returns": returns,
        "final_successes": successes,
        "learn_seconds": learn_seconds,
        "env_steps_per_second": model.num_timesteps / learn_seconds,
        "gradient_steps": model._n_updates,
        "segments": segments,
        "hold_steps_mean": model.num_timesteps / segments if segments else None,
    }


def classic_report(out_dir: Path, env_id: str) -> str:
    """``deep_pwc_{env}.md`` (the table) and ``.png`` (greedy return against env steps) from the run files."""
    runs = [json.loads(p.read_text()) for p in sorted(out_dir.glob(f"{env_id}-*-s*.json"))]
    if not runs:
        raise SystemExit(f"No runs of {env_id} in {out_dir}.")
    methods = [m for m in CLASSIC_METHODS if any(r["method"] == m for r in runs)]
    lines = [
        "| method | seeds | env steps | final greedy return (mean ± std over seeds) | final success | "
        "seeds with a successful evaluation | first successful evaluation (median) | mean return over the curve | "
        "env steps/s | hold steps mean |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    fps = {}
    for method in methods:
        group = [r for r in runs if r["method"] == method]
        finals = [float(np.mean(r["final_returns"])) for r in group]
        success = np.mean([s for r in group for s in r["final_successes"]])
        firsts = [next((c["timesteps"] for c in r["curve"] if c["success"] > 0), None) for r in group]
        reached = [f for f in firsts if f is not None]
        first = f"{np.median(reached) / 1000:.0f}k" if reached else "never"
        area = np.mean([np.mean([c["return"] for c in r["curve"]]) for r in group])
        fps[method] = [r["env_steps_per_second"] for r in group]
        holds = [r["hold_steps_mean"] for r in group if r.get("hold_steps_mean")]
        lines.append(
            f"| {method.upper()} | {len(group)} ({', '.join(str(r['seed']) for r in group)}) | "
            f"{group[0]['timesteps']:,} | {np.mean(finals):.1f} ± {np.std(finals):.1f} | {success:.0%} | "
            f"{len(reached)}/{len(group)} | {first} | {area:.1f} | {np.mean(fps[method]):.0f} | "
            + (f"{np.mean(holds):.2f}" if holds else "–")
            + " |"
        )
    text = (
        f"DQN and PWC-DQN on `{env_id}` with rl-zoo3's tuned DQN hyperparameters "
        f"({json.dumps(runs[0]['hyperparameters'])}), equal env steps; PWC-DQN's grid bins = "
        f"{next((r['bins'] for r in runs if r['bins']), None)}. Greedy evaluations: every "
        f"{runs[0]['curve'][0]['timesteps'] if runs[0]['curve'] else '–'} steps, final {FINAL_EPISODES} episodes; "
        "success = the episode terminated (goal) before the time limit.\n\n" + "\n".join(lines) + "\n"
    )
    if {"dqn", "pwc-dqn"} <= set(fps):
        pairs = [
            p["env_steps_per_second"] / d["env_steps_per_second"]
            for d in runs
            if d["method"] == "dqn"
            for p in runs
            if p["method"] == "pwc-dqn" and p["seed"] == d["seed"]
        ]
        text += f"\nThroughput PWC-DQN / DQN (same process, per seed): {', '.join(f'{x:.2f}' for x in pairs)}.\n"
    (out_dir / f"deep_pwc_{env_id}.md").write_text(text)
    classic_plot(runs, methods, out_dir / f"deep_pwc_{env_id}.png", env_id)
    return text


def classic_plot(runs: list[dict[str, Any]], methods: list[str], path: Path, env_id: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    for k, method in enumerate(methods):
        group = [r for r in runs if r["method"] == method]
        for r in group:
            ax.plot([c["timesteps"] for c in r["curve"]], [c["return"] for c in r["curve"]], color=f"C{k}", alpha=0.25)
        x = [c["timesteps"] for c in group[0]["curve"]]
        y = np.mean([[c["return"] for c in r["curve"]] for r in group], axis=0)
        ax.plot(x, y, color=f"C{k}", linewidth=2, label=f"{method.upper()} ({len(group)} seeds)")
    ax.set(xlabel="env steps", ylabel="greedy return (mean of the evaluation episodes)", title=env_id)
    ax.legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def classic_main(args: argparse.Namespace) -> None:
    bins = json.loads(args.bins) if args.bins else DEFAULT_BINS.get(args.env_id)
    if bins is None:
        raise SystemExit(f"--bins is needed for {args.env_id} (a JSON list, one entry per observation dimension).")
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        for seed in args.seeds:  # the methods alternate, so both see the same machine load
            for method in args.methods:
                meta = run_classic(method, args.env_id, seed, args.timesteps, args.eval_every, args.eval_episodes, bins)
                (args.out / f"{args.env_id}-{method}-s{seed}.json").write_text(json.dumps(meta, indent=1))
                print(
                    f"{args.env_id} {method} s{seed}: final {np.mean(meta['final_returns']):.1f}, "
                    f"{meta['env_steps_per_second']:.0f} steps/s",
                    flush=True,
                )
    print(classic_report(args.out, args.env_id))


# ----------------------------------------------------------------------------------------------- throughput
def throughput_main(args: argparse.Namespace) -> None:
    """DQN and PWC-DQN alternated in this process; median env steps/s of each and their ratio."""
    from stable_baselines3 import DQN

    from sb3_pwcq.deep import PWCDQN

    _torch_one_thread()
    hyperparameters = zoo_hyperparameters(args.env_id)
    bins = json.loads(args.bins) if args.bins else DEFAULT_BINS[args.env_id]
    modes = {"train": {}, "collect": {"gradient_steps": 0, "learning_starts": 0}}
    lines = ["| mode | DQN steps/s | PWC-DQN steps/s | ratio |", "|---|---|---|---|"]
    for mode, change in modes.items():
        rates: dict[str, list[float]] = {"dqn": [], "pwc-dqn": []}
        for repeat in range(args.repeats):
            for method in ("dqn", "pwc-dqn"):
                extra = {"bins": bins} if method == "pwc-dqn" else {}
                cls = PWCDQN if method == "pwc-dqn" else DQN
                model = cls(
                    "MlpPolicy",
                    gym.make(args.env_id),
                    seed=repeat,
                    device="cpu",
                    **{**hyperparameters, **change},
                    **extra,
                )
                start = time.perf_counter()
                model.learn(args.timesteps)
                rates[method].append(args.timesteps / (time.perf_counter() - start))
        dqn, pwc = float(np.median(rates["dqn"])), float(np.median(rates["pwc-dqn"]))
        lines.append(f"| {mode} | {dqn:.0f} | {pwc:.0f} | {pwc / dqn:.2f} |")
        print(mode, {k: [round(v) for v in vs] for k, vs in rates.items()}, flush=True)
    text = (
        f"Env steps per second on `{args.env_id}` (rl-zoo3's DQN hyperparameters; `collect`: no gradient step), "
        f"median of {args.repeats} alternated runs of {args.timesteps:,} steps each, one torch thread:\n\n"
        + "\n".join(lines)
        + "\n"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "deep_pwc_throughput.md").write_text(text)
    print(text)


# ----------------------------------------------------------------------------------------------- main
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    classic = commands.add_parser("classic", help="DQN vs PWC-DQN on a classic-control env")
    classic.add_argument("--env-id", default="MountainCar-v0")
    classic.add_argument("--methods", nargs="+", choices=CLASSIC_METHODS, default=list(CLASSIC_METHODS))
    classic.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    classic.add_argument("--timesteps", type=int, default=120_000, help="env steps per run (rl-zoo3: 120k)")
    classic.add_argument("--eval-every", type=int, default=5000)
    classic.add_argument("--eval-episodes", type=int, default=10)
    classic.add_argument("--bins", default=None, help='JSON, e.g. "[8, 8]" (default for MountainCar-v0)')
    classic.add_argument("--out", type=Path, default=Path("results/deep_pwc/classic"))
    classic.add_argument("--report-only", action="store_true")
    speed = commands.add_parser("throughput", help="env steps per second, DQN and PWC-DQN alternated")
    speed.add_argument("--env-id", default="MountainCar-v0")
    speed.add_argument("--repeats", type=int, default=3)
    speed.add_argument("--timesteps", type=int, default=5000)
    speed.add_argument("--bins", default=None)
    speed.add_argument("--out", type=Path, default=Path("results/deep_pwc"))
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    if args.command in ("classic", "throughput"):  # rl-zoo3's tuned DQN entries
        require_extra("zoo", f"benchmarks/options/deep_pwc.py {args.command}", command=True)
    {"classic": classic_main, "throughput": throughput_main}[args.command](args)


if __name__ == "__main__":
    main()
