"""PWC-DQN against DQN: on the robot under the paper's protocol, on MountainCar-v0, and their throughput.

``robot``
    ``OmniRobotGoToBall-v0`` exactly as :mod:`baselines` runs DQN (observation rescaled to [−1, 1], the 1296
    actions flattened, rl-zoo3's LunarLander DQN hyperparameters with ``net_arch=[64, 64]``, one env, an
    exploitation trial every 5 learning episodes, budget 1× = 37,645 env steps, 10× = ten times that). Methods:
    ``dqn``, ``dqn-demos`` (the 60-episode recording of the tabular runs of that seed in the replay buffer, its
    steps counted in the budget), ``pwc-dqn`` (the same DQN, each action held until the robot's own grid cell —
    the preset's 5 × 24 distance/angle grid, mapped onto the rescaled observation — changes), ``pwc-dqn-demos``
    (the recording cut into segments in its buffer). ``--demo-gradient-steps N`` adds N supervised gradient
    steps on the recording before learning, for both ``*-demos`` methods. ``--local`` gives the PWC methods
    the preset's local ε-greedy (δ = [2, 1, 2] over the three actuators) instead of DQN's uniform ε-greedy.
    Writes ``{method}-{budget}-s{seed}.csv`` and ``runs.json`` as :mod:`baselines` does, and the table and plot
    with :func:`baselines.report` (``deep_pwc_robot.{md,png,csv}``), PWC-Q_LB from ``--tabular-results``.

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

    python benchmarks/deep_pwc.py robot --which 1x --seeds 0 --methods pwc-dqn pwc-dqn-demos
    python benchmarks/deep_pwc.py robot --report-only --tabular-results results/figure2/runs --tabular-demo-steps 9213
    python benchmarks/deep_pwc.py classic --env-id MountainCar-v0 --timesteps 40000 --seeds 0 1 2
    python benchmarks/deep_pwc.py throughput --repeats 2 --timesteps 5000
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import legacy_baselines as baselines  # benchmarks/legacy_baselines.py (the script's folder is on sys.path)
import numpy as np

import sb3_pwcq_envs  # noqa: F401  (registers the robot's env ids)
from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations, write_trials_csv
from sb3_pwcq.extras import require_extra
from sb3_pwcq.presets import load_preset
from sb3_pwcq.protocol import ExploitationTrials

ROBOT_ENV = "OmniRobotGoToBall-v0"
ROBOT_METHODS = ("dqn", "dqn-demos", "pwc-dqn", "pwc-dqn-demos")
CLASSIC_METHODS = ("dqn", "pwc-dqn")
DEFAULT_BINS: dict[str, list[Any]] = {"MountainCar-v0": [8, 8]}
FINAL_EPISODES = 20


def _torch_one_thread() -> None:
    import torch

    torch.set_num_threads(1)  # the machine is shared


# ----------------------------------------------------------------------------------------------- the robot
def robot_model(method: str, env: gym.Env, seed: int, demos: Any, local: bool, demo_gradient_steps: int) -> Any:
    """``method``'s model on ``make_env``'s robot env, with the recording (raw env format) if it takes one."""
    from stable_baselines3 import DQN

    from sb3_pwcq.deep import PWCDQN, add_demonstrations, convert_demonstrations, rescale_bins

    hyperparameters = {**baselines.HYPERPARAMETERS["dqn"], "seed": seed, "device": "cpu", "verbose": 0}
    if not method.startswith("pwc"):
        model = DQN("MlpPolicy", env, **hyperparameters)
        if demos is not None:
            add_demonstrations(model, convert_demonstrations(demos, env), gradient_steps=demo_gradient_steps)
        return model
    raw = env.unwrapped
    bins = rescale_bins(raw.pwcq_defaults["bins"], raw.observation_space, env.observation_space)
    extra: dict[str, Any] = {"bins": bins}
    if local:
        extra["exploration_delta"] = load_preset(ROBOT_ENV).hyperparameters_for("pwcqlb")["exploration_delta"]
    if demos is not None:  # the raw recording: PWCDQN converts it through the env's wrappers
        extra.update(demonstrations=demos, demo_gradient_steps=demo_gradient_steps)
    return PWCDQN("MlpPolicy", env, **hyperparameters, **extra)


def run_robot(
    method: str, seed: int, budget: int, budget_name: str, out_dir: Path, local: bool, demo_gradient_steps: int
) -> dict[str, Any]:
    """One run under the exploitation protocol; writes its trials CSV, returns its ``runs.json`` entry."""
    _torch_one_thread()
    start = time.perf_counter()
    env = baselines.make_env("dqn", ROBOT_ENV)  # rescaled observation, flattened actions
    env.reset(seed=seed)
    demos = None
    if method.endswith("-demos"):
        demos = record_demonstrations(
            TwoPhaseConfig(env_id=ROBOT_ENV, seed=seed, demo_episodes=baselines.DEMO_EPISODES)
        )
    demo_steps = len(demos) if demos is not None else 0
    model = robot_model(method, env, seed, demos, local, demo_gradient_steps)
    protocol = ExploitationTrials(every=5)
    learn_start = time.perf_counter()
    model.learn(total_timesteps=budget - demo_steps, callback=protocol)
    learn_wall = time.perf_counter() - learn_start
    env.close()
    name = f"{method}-{budget_name}-s{seed}"
    out_dir.mkdir(parents=True, exist_ok=True)
    write_trials_csv(protocol.trials, out_dir / f"{name}.csv")
    trial_steps = sum(t.steps for t in protocol.trials)
    segments = getattr(model, "n_segments", None)
    return {
        "name": name,
        "method": method,
        "env_id": ROBOT_ENV,
        "seed": seed,
        "budget": budget,
        "budget_name": budget_name,
        "wall_seconds": time.perf_counter() - start,
        "trials": len(protocol.trials),
        "demo_steps": demo_steps,
        "learning_steps": model.num_timesteps,
        "trial_steps": trial_steps,
        "env_steps_per_second": (model.num_timesteps + trial_steps) / learn_wall,
        "segments": segments,
        "hold_steps_mean": model.num_timesteps / segments if segments else None,
        "local_exploration": local and method.startswith("pwc"),
        "demo_gradient_steps": demo_gradient_steps if demos is not None else 0,
    }


def robot_main(args: argparse.Namespace) -> None:
    budgets = {"1x": args.budget, f"{args.budget_multiplier}x": args.budget * args.budget_multiplier}
    chosen = {"both": list(budgets), "1x": ["1x"], "multiplied": [f"{args.budget_multiplier}x"]}[args.which]
    if not args.report_only:
        for budget_name in chosen:
            for seed in args.seeds:
                for method in args.methods:
                    meta = run_robot(
                        method, seed, budgets[budget_name], budget_name, args.out, args.local, args.demo_gradient_steps
                    )
                    runs = baselines.load_runs(args.out)
                    runs[meta["name"]] = meta
                    (args.out / "runs.json").write_text(json.dumps(runs, indent=1, sort_keys=True))
                    print(f"{meta['name']}: {meta['trials']} trials, {meta['wall_seconds']:.0f} s", flush=True)
    tabular = None
    if args.tabular_results is not None:
        tabular = baselines.load_tabular(args.tabular_results, ROBOT_ENV, "pwcqlb", args.tabular_demo_steps)
    text = baselines.report(args.out, ROBOT_ENV, tabular, {k: budgets[k] for k in chosen})
    for suffix in ("md", "png", "csv"):  # baselines.report's names, renamed beside the baseline table's
        (args.out / f"baselines.{suffix}").replace(args.out / f"deep_pwc_robot.{suffix}")
    runs = [r for r in baselines.load_runs(args.out).values() if r["env_id"] == ROBOT_ENV]
    extra = [
        "",
        "| run | env steps/s (learning + trials) | segments | hold steps mean | wall s |",
        "|---|---|---|---|---|",
    ]
    for r in sorted(runs, key=lambda r: r["name"]):
        hold = f"{r['hold_steps_mean']:.2f}" if r.get("hold_steps_mean") else "–"
        segments = r.get("segments") or "–"
        extra.append(
            f"| {r['name']} | {r['env_steps_per_second']:.0f} | {segments} | {hold} | {r['wall_seconds']:.0f} |"
        )
    text += "\n".join(extra) + "\n"
    (args.out / "deep_pwc_robot.md").write_text(text)
    print(text)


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
    robot = commands.add_parser("robot", help="the robot under the exploitation protocol")
    robot.add_argument("--methods", nargs="+", choices=ROBOT_METHODS, default=list(ROBOT_METHODS))
    robot.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    robot.add_argument("--budget", type=int, default=37_645, help="the 1x budget (the deep-baseline table's)")
    robot.add_argument("--budget-multiplier", type=int, default=10)
    robot.add_argument("--which", choices=["both", "1x", "multiplied"], default="1x")
    robot.add_argument("--local", action="store_true", help="the PWC methods explore locally (the preset's delta)")
    robot.add_argument("--demo-gradient-steps", type=int, default=0, help="supervised steps on the recording")
    robot.add_argument("--out", type=Path, default=Path("results/deep_pwc/robot"))
    robot.add_argument("--tabular-results", type=Path, default=None, help="PWCQLB runs (e.g. results/figure2/runs)")
    robot.add_argument("--tabular-demo-steps", type=int, default=None)
    robot.add_argument("--report-only", action="store_true")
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
        require_extra("zoo", f"benchmarks/deep_pwc.py {args.command}", command=True)
    {"robot": robot_main, "classic": classic_main, "throughput": throughput_main}[args.command](args)


if __name__ == "__main__":
    main()
