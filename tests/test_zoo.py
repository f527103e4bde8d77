"""rl-zoo3 with our algorithms (``python -m sb3_pwcq.zoo``): train with ``-n``, ``-params``, ``--eval-freq``,
``--save-freq`` and tensorboard; ``enjoy`` and ``record_video`` on the saved model; a 2-trial ``-optimize``
study with our samplers and ``--trial-id``; rl-zoo3's plotting scripts on the logs; our YAML agrees with the
robot's preset.

Skipped without the ``zoo`` extra. rl-zoo3 patches gymnasium when imported (its ``TimeLimit``), so the
commands run in subprocesses and this module never imports rl-zoo3 itself: the availability check is
``importlib.util.find_spec`` (what ``pytest.importorskip`` would do, minus the import's side effects on the
other tests of the session).
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import sb3_pwcq
from sb3_pwcq import load_model
from sb3_pwcq.learners import TABULAR
from sb3_pwcq.presets import load_preset
from sb3_pwcq.tune import read_space

ROBOTS = ("OmniRobotGoToBall-v0", "OmniRobotGoToBallNonStationary-v0")
CLASSIC = ("FrozenLake-v1", "Taxi-v4", "CliffWalking-v1")
HYPERPARAMS_DIR = Path(sb3_pwcq.__file__).parent / "zoo_hyperparams"
#: keys of our YAML that are rl-zoo3's or sb3_pwcq.zoo's, not the constructor's
NOT_CONSTRUCTOR = {"policy", "n_timesteps", "monitor_kwargs", "env_wrapper", "demo_episodes"}
needs_zoo = pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None, reason="needs the zoo extra (rl_zoo3)")


def zoo(command: str, cwd: Path, timeout: float = 300) -> str:
    """Run ``python -m sb3_pwcq.zoo COMMAND`` in ``cwd``; its stdout (fails the test with the output if it fails)."""
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "ignore"}
    argv = [sys.executable, "-m", "sb3_pwcq.zoo", *shlex.split(command)]
    done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    if done.returncode != 0:
        pytest.fail(f"{' '.join(argv)} exited {done.returncode}\n{done.stdout[-3000:]}\n{done.stderr[-5000:]}")
    return done.stdout


def read_yaml(algo: str) -> dict[str, Any]:
    yaml = pytest.importorskip("yaml")
    return yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text())


@pytest.fixture(scope="module")
def frozenlake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One short FrozenLake run with every output rl-zoo3 can write: evaluations, checkpoints, tensorboard."""
    if importlib.util.find_spec("rl_zoo3") is None:
        pytest.skip("needs the zoo extra (rl_zoo3)")
    root = tmp_path_factory.mktemp("zoo_frozenlake")
    zoo(
        "train --algo q --env FrozenLake-v1 -n 2000 --seed 0 -f logs --eval-freq 500 --eval-episodes 5 "
        "--save-freq 1000 -tb tb -params learning_rate:0.5 exploration_fraction:0.3",
        cwd=root,
    )
    return root


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny robot run: our YAML, with a 2-episode supervised phase instead of 60."""
    if importlib.util.find_spec("rl_zoo3") is None:
        pytest.skip("needs the zoo extra (rl_zoo3)")
    root = tmp_path_factory.mktemp("zoo_robot")
    out = zoo(
        f"train --algo pwcqlb --env {ROBOTS[0]} -n 400 --seed 0 -f logs --eval-freq -1 -params demo_episodes:2", root
    )
    (root / "train.out").write_text(out)
    return root


# ----------------------------------------------------------------------------- train
@needs_zoo
@pytest.mark.slow  # the module's rl-zoo3 training run (a subprocess)
def test_train_writes_what_rl_zoo3_writes(frozenlake: Path) -> None:
    run = frozenlake / "logs" / "q" / "FrozenLake-v1_1"
    for name in ("FrozenLake-v1.zip", "best_model.zip", "rl_model_1000_steps.zip", "rl_model_2000_steps.zip"):
        assert (run / name).is_file(), name
    assert (run / "0.monitor.csv").read_text().count("\n") > 10  # one line per episode
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [500, 1000, 1500, 2000]
    assert evaluations["results"].shape == (4, 5)
    yaml = pytest.importorskip("yaml")
    config = dict(yaml.load((run / "FrozenLake-v1" / "config.yml").read_text(), Loader=yaml.UnsafeLoader))
    assert config["learning_rate"] == 0.5 and config["visit_decay"] == 0.8  # -params over our YAML's 1.0
    assert (run / "FrozenLake-v1" / "args.yml").is_file()
    events = list((frozenlake / "tb" / "FrozenLake-v1").glob("QLearning_1/events.out.tfevents.*"))
    assert events and events[0].stat().st_size > 0


@needs_zoo
@pytest.mark.slow  # the module's rl-zoo3 training run (a subprocess)
def test_saved_model_is_an_ordinary_sb3_pwcq_model(frozenlake: Path) -> None:
    """rl-zoo3 handed the constructor ConstantSchedule(0.5): the model holds the float, and loads without
    rl-zoo3 (this process never imported it)."""
    model = load_model(frozenlake / "logs" / "q" / "FrozenLake-v1_1" / "FrozenLake-v1.zip")
    assert type(model).__name__ == "QLearning"
    assert model.learning_rate == 0.5 and isinstance(model.learning_rate, float)
    assert model.exploration_fraction == 0.3 and model.visit_decay == 0.8  # -params, then our YAML
    assert model.num_timesteps == 2000
    assert "rl_zoo3" not in sys.modules


@needs_zoo
@pytest.mark.slow  # the module's rl-zoo3 training run (a subprocess)
def test_robot_run_uses_the_yaml_and_the_supervised_phase(robot: Path) -> None:
    out = (robot / "train.out").read_text()
    assert "zoo_hyperparams/pwcqlb.yml" in out
    assert "pretrain/" in out  # the 2 recorded episodes were replayed before the first step
    model = load_model(robot / "logs" / "pwcqlb" / f"{ROBOTS[0]}_1" / f"{ROBOTS[0]}.zip")
    assert type(model).__name__ == "PWCQLB"
    assert model.exploration_delta == [2, 1, 2] and model.q_init == -100.0
    assert model.policy_kwargs["tie_break"] == "most_visited"
    replayed = int(re.search(r"pretrain/.*?\|\s+n_updates\s+\|\s+(\d+)", out, re.S).group(1))
    assert replayed > 0 and int(model.policy.visits.sum()) > replayed  # the demonstrations', then on-line updates
    header = (robot / "logs" / "pwcqlb" / f"{ROBOTS[0]}_1" / "0.monitor.csv").read_text().splitlines()[1]
    assert header.split(",")[-1] == "is_success"  # monitor_kwargs: plot_train -y success works


# ----------------------------------------------------------------------------- enjoy and record_video
@needs_zoo
@pytest.mark.slow  # rl-zoo3 train and enjoy in subprocesses
def test_enjoy_frozenlake(frozenlake: Path) -> None:
    out = zoo("enjoy --algo q --env FrozenLake-v1 -f logs -n 300 --no-render", frozenlake)
    assert "Mean reward:" in out


@needs_zoo
@pytest.mark.slow  # rl-zoo3 train and enjoy in subprocesses
def test_enjoy_robot_adds_no_render(robot: Path) -> None:
    out = zoo(f"enjoy --algo pwcqlb --env {ROBOTS[0]} -f logs -n 250", robot)
    assert "adding --no-render" in out
    assert "Mean episode length:" in out


@needs_zoo
@pytest.mark.slow  # rl-zoo3 train and record_video in subprocesses
def test_record_video_robot(robot: Path) -> None:
    zoo(f"record_video --algo pwcqlb --env {ROBOTS[0]} -f logs -n 20 -o videos", robot)
    videos = list((robot / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


# ----------------------------------------------------------------------------- -optimize
@needs_zoo
@pytest.mark.slow  # rl-zoo3's optimizer in a subprocess
def test_optimize_two_trials_with_our_sampler(tmp_path: Path) -> None:
    """The robot's search space is its preset's [tune.space]; list choices round-trip through the study, and
    ``--trial-id`` trains with a trial's hyperparameters (rl-zoo3 ignores trial 0: it tests ``if trial_id``)."""
    optuna = pytest.importorskip("optuna")
    zoo(
        f"train --algo pwcqlb --env {ROBOTS[0]} -optimize --n-trials 2 --n-jobs 1 -n 1000 --no-optim-plots "
        "--storage study.log --study-name tiny --seed 0 -f logs -params demo_episodes:2",
        tmp_path,
    )
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(tmp_path / "study.log")))
    trials = optuna.load_study(study_name="tiny", storage=storage).trials
    assert [t.state.name for t in trials] == ["COMPLETE", "COMPLETE"]
    assert set(trials[1].params) == {dimension.name for dimension in read_space(ROBOTS[0], None)[0]}
    assert list(tmp_path.glob("logs/pwcqlb/report_*.csv"))
    zoo(
        f"train --algo pwcqlb --env {ROBOTS[0]} -n 200 --eval-freq -1 --storage study.log --study-name tiny "
        "--trial-id 1 --seed 0 -f logs -params demo_episodes:0",
        tmp_path,
    )
    model = load_model(next(tmp_path.glob(f"logs/pwcqlb/{ROBOTS[0]}_*/{ROBOTS[0]}.zip")))
    assert model.exploration_delta == json.loads(trials[1].params["exploration_delta"])
    assert model.learning_rate == pytest.approx(trials[1].params["learning_rate"])


# ----------------------------------------------------------------------------- plots
@needs_zoo
@pytest.mark.slow  # rl-zoo3 train and plots in subprocesses
def test_rl_zoo3_plots_on_our_logs(frozenlake: Path) -> None:
    zoo("plot_train -a q -e FrozenLake-v1 -f logs -w 10 --figures-dir figures", frozenlake)
    zoo("all_plots -a q -e FrozenLake-v1 -f logs --no-million --no-display --figures-dir figures", frozenlake)
    figures = {path.name: path.stat().st_size for path in (frozenlake / "figures").glob("*.png")}
    assert set(figures) == {"Training_Episodic_Reward.png", "Results_FrozenLake-v1.png"}
    assert min(figures.values()) > 5000  # drawn, not blank


# ----------------------------------------------------------------------------- the adapter, the YAML
@needs_zoo
@pytest.mark.slow  # learns in a fresh interpreter that imports rl-zoo3
def test_adapter_in_a_fresh_process(tmp_path: Path) -> None:
    """Registration, the learning-rate conversions, the samplers' round trip, and every YAML entry builds a
    model that learns a few steps (in a subprocess: rl-zoo3 patches gymnasium on import)."""
    code = f"""
import gymnasium as gym, yaml
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule
import rl_zoo3.utils, rl_zoo3.hyperparams_opt
from rl_zoo3.utils import SimpleLinearSchedule, get_wrapper_class
from sb3_pwcq import zoo
zoo.register("{ROBOTS[0]}")
assert {{"q", "qhat", "qlb", "pwcq", "pwcqlb"}} <= set(rl_zoo3.utils.ALGOS)
assert rl_zoo3.utils.ALGOS["pwcqlb"].__name__ == "PWCQLB"
assert zoo.plain_learning_rate(ConstantSchedule(0.3)) == 0.3
assert zoo.plain_learning_rate(FloatSchedule(0.3)) == 0.3
linear = zoo.plain_learning_rate(SimpleLinearSchedule(0.4))
assert isinstance(linear, LinearSchedule)
assert [round(linear(p), 12) for p in (1.0, 0.25, 0.0)] == [0.4, 0.1, 0.0]  # p * 0.4, as lin_0.4
converted = rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER["pwcqlb"]({{"exploration_delta": "[1, 1, 2]", "gamma": 0.9}})
assert converted == {{"exploration_delta": [1, 1, 2], "gamma": 0.9}}
assert "learning_rate" not in {{d.name for d in rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER["qhat"].dimensions}}
assert [d.name for d in zoo.search_space("FrozenLake-v1")] == list(zoo.GENERIC_SPACE)
space = {{d.name for d in zoo.search_space("{ROBOTS[0]}")}}
assert {{"learning_rate", "exploration_delta"}} <= space and "demo_episodes" not in space
open("space.toml", "w").write("[tune.space]\\ngamma = {{ choices = [0.9, 0.99] }}\\n")
assert [d.name for d in zoo.search_space("{ROBOTS[0]}", "space.toml")] == ["gamma"]
for algo in zoo.TABULAR:
    for env_id, hp in yaml.safe_load(zoo.hyperparams_file(algo).read_text()).items():
        if env_id == "default" or env_id not in gym.registry:
            continue
        wrap = get_wrapper_class(hp) or (lambda env: env)
        kwargs = {{k: v for k, v in hp.items() if k not in ("n_timesteps", "env_wrapper", "monitor_kwargs")}}
        kwargs["demo_episodes"] = 0
        kwargs["learning_rate"] = ConstantSchedule(kwargs["learning_rate"]) if "learning_rate" in kwargs else 0.5
        model = rl_zoo3.utils.ALGOS[algo](env=wrap(gym.make(env_id)), seed=0, **kwargs)
        assert type(model) is zoo.LEARNERS[algo].algorithm_class(), (algo, env_id)
        assert isinstance(model.learning_rate, float), (algo, env_id)
        model.learn(50 if "Omni" in env_id else 300)
print("ok")
"""
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stderr[-4000:]


@needs_zoo
@pytest.mark.slow  # rl-zoo3 in a subprocess
def test_a_bad_search_space_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "space.toml").write_text("[tune.space]\nlearning_rat = { low = 0.1, high = 0.5 }\n")
    argv = [sys.executable, "-m", "sb3_pwcq.zoo", *shlex.split("train --algo q --env FrozenLake-v1 --space space.toml")]
    done = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1 and "learning_rat: not hyperparameters" in done.stderr


def test_yaml_covers_every_algorithm_and_env() -> None:
    for algo in TABULAR:
        entries = read_yaml(algo)
        assert set(ROBOTS) | set(CLASSIC) <= set(entries), algo
        for env_id, hp in entries.items():
            assert hp["policy"] == "TabularPolicy" and hp["n_timesteps"] > 0, (algo, env_id)
        for env_id in ROBOTS:
            assert entries[env_id]["n_timesteps"] == 30_000  # 150 episodes x 200 steps
            assert entries[env_id]["demo_episodes"] == 60  # the paper's supervised phase


@pytest.mark.parametrize("algo", sorted(TABULAR))
def test_robot_yaml_leaves_the_hyperparameters_to_the_preset(algo: str) -> None:
    """The robot's YAML sets no hyperparameter: the constructor fills them from the preset, the one source the
    CLI and the Python constructor read too (and QHat's own q_init)."""
    for env_id in ROBOTS:
        hp = read_yaml(algo)[env_id]
        assert set(hp) <= NOT_CONSTRUCTOR, (algo, env_id, set(hp) - NOT_CONSTRUCTOR)
        assert load_preset(env_id).hyperparameters_for(algo)  # ... and the preset has them


def test_the_package_does_not_need_rl_zoo3() -> None:
    code = "import sys, sb3_pwcq, sb3_pwcq.cli; assert 'rl_zoo3' not in sys.modules; print('ok')"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]
