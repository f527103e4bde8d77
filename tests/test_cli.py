"""The command line: every mistake in what the user typed is one line on stderr (``sb3-pwcq train: error:
...``, exit status 2) before any work starts; no work is lost; success is what the env says."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import KVWriter, Logger

from sb3_pwcq import QLearning, collect_demonstrations, load_model
from sb3_pwcq import cli as cli_module
from sb3_pwcq.cli import main, split_trials, success_cell
from sb3_pwcq.experiment import read_trials_csv, write_trials_csv
from sb3_pwcq.protocol import ExploitationTrial, ExploitationTrials, greedy_episode, run_episode
from tests.toy_envs import Chain

ROBOT = "OmniRobotKickoff-v0"  # the CLI's default env
CHAIN = "TestChainNoSuccess-v0"  #: an env that gives no info["is_success"]
if CHAIN not in gym.registry:
    gym.register(id=CHAIN, entry_point=Chain, max_episode_steps=10)


class ChainWithSuccess(gym.Wrapper):
    """:class:`Chain`, saying ``is_success`` at every step (True on reaching its terminal state)."""

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, reward, terminated, truncated, {**info, "is_success": terminated}


class Recorder(KVWriter):
    def __init__(self) -> None:
        self.dumps: list[dict] = []

    def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
        self.dumps.append(dict(key_values))


class Scripted:
    """A policy playing a fixed list of actions (SB3's ``predict``)."""

    def __init__(self, actions: list[int]) -> None:
        self.actions = iter(actions)

    def predict(self, observation: Any, deterministic: bool = True) -> tuple[Any, None]:
        action = next(self.actions)
        return (np.array([action]) if np.ndim(observation) else action), None


class WorkStarted(Exception):
    """Raised by the stubs that stand for the work: the command's input was accepted."""


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Stop at any recording, training, evaluation or picture (in a fresh working folder)."""
    monkeypatch.chdir(tmp_path)

    def refuse(name: str) -> Any:
        def stub(*args: Any, **kwargs: Any) -> None:
            raise WorkStarted(f"{name} started")

        return stub

    for name in ("record_demonstrations", "run_two_phase"):
        monkeypatch.setattr(f"sb3_pwcq.experiment.{name}", refuse(name))
    for name in ("run_train", "run_evaluate", "run_show"):
        monkeypatch.setattr(cli_module, name, refuse(name))
    monkeypatch.setattr("sb3_pwcq.reproduce.main", refuse("reproduce.main"))


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A QLearning model trained on FrozenLake without demonstrations (every trial ends in a hole)."""
    out = tmp_path_factory.mktemp("lake")
    options = ["--algo", "q", "--env", "FrozenLake-v1", "--demo-episodes", "0", "--episodes", "100"]
    main(["train", *options, "--exploit-every", "5", "--seed", "0", "--no-progress", "--out", str(out)])
    return out


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """Paths a user may give by mistake."""
    root = tmp_path_factory.mktemp("files")
    (root / "a_file").write_text("not a folder")
    (root / "text.zip").write_text("not a zip")
    with zipfile.ZipFile(root / "other.zip", "w") as archive:
        archive.writestr("data", "{}")
    (root / "junk.npz").write_bytes(b"\x00" * 10)
    return SimpleNamespace(
        root=root,
        file=root / "a_file",
        under_file=root / "a_file" / "out",
        text_zip=root / "text.zip",
        other_zip=root / "other.zip",
        junk_npz=root / "junk.npz",
    )


def expect_usage_error(capfd: pytest.CaptureFixture, argv: list[str], *named: str) -> str:
    """``main(argv)`` exits with status 2 and one line on stderr naming ``named``, before any work (the
    ``no_work`` fixture makes any recording, training or evaluation raise). No wall-clock bound: on a loaded
    machine the check's 1–60 ms became 1.6 s."""
    with pytest.raises(SystemExit, match=r"^2$") as exit_info:  # str(SystemExit(2)) is its code
        main(argv)
    err = capfd.readouterr().err
    prog = "sb3-pwcq " + argv[0] if argv and argv[0] in ("train", "evaluate", "show", "reproduce") else "sb3-pwcq"
    assert exit_info.value.code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith(f"{prog}: error: "), err
    assert "Traceback" not in err
    for text in named:
        assert text in err, (text, err)
    return err


# ----------------------------------------------------------------------------- one message per mistake
def train(*options: str, out: str = "unused-out") -> list[str]:
    return ["train", "--out", out, "--no-progress", *options]


TRAIN_MISTAKES = [
    pytest.param(["--env", "NoSuchEnv-v0"], ["'NoSuchEnv-v0' is not a registered gymnasium env id"], id="env-id"),
    pytest.param(["--env", "FrozenLak-v1"], ["FrozenLak-v1", "closest registered ids: FrozenLake-v1"], id="env-typo"),
    pytest.param(["--env", "FrozenLake-v0"], ["FrozenLake-v0", "FrozenLake-v1"], id="env-version"),
    pytest.param(["--env", "no_such_module:Env-v0"], ["cannot import 'no_such_module'"], id="env-module"),
    pytest.param(
        ["--set", "lerning_rate=0.1"],
        ["--set lerning_rate", "did you mean learning_rate?", "valid keys:"],
        id="set-key",
    ),
    pytest.param(["--set", "learning_rate=abc"], ["--set learning_rate=abc: expected a number"], id="set-type"),
    pytest.param(["--set", "learning_rate=-1"], ["learning_rate=-1 must be ≥ 0"], id="set-range"),
    pytest.param(["--set", "gamma=NaN"], ["--set gamma=NaN: expected a finite number"], id="set-nan"),
    pytest.param(
        ["--set", "exploration_delta=[1, 1]"], ["exploration_delta=[1, 1]", "one entry per actuator"], id="set-length"
    ),
    pytest.param(
        ["--set", "exploration_delta=true"], ["exploration_delta=true: expected an integer or a list"], id="set-bool"
    ),
    pytest.param(["--set", "seed=3"], ["--set seed: not a hyperparameter; use --seed"], id="set-seed"),
    pytest.param(["--set", "nokey"], ["argument --set: expects KEY=VALUE", "'nokey'"], id="set-syntax"),
    pytest.param(["--episodes", "0"], ["argument --episodes: 0 is out of range: use an integer ≥ 1"], id="episodes"),
    pytest.param(["--episodes", "ten"], ["argument --episodes: expects an integer ≥ 1, got 'ten'"], id="episodes-text"),
    pytest.param(["--exploit-every", "0"], ["argument --exploit-every: 0 is out of range"], id="exploit-every"),
    pytest.param(
        ["--episodes", "3", "--exploit-every", "5"],
        ["--exploit-every 5 is more than --episodes 3"],
        id="exploit-every-above-episodes",
    ),
    pytest.param(["--demo-episodes", "-1"], ["argument --demo-episodes: -1 is out of range"], id="demo-episodes"),
    pytest.param(["--seed", "-1"], ["argument --seed: -1 is out of range"], id="seed"),
    pytest.param(
        ["--seed", str(2**32)], [f"{2**32} is out of range: use an integer in [0, {2**32 - 1}]"], id="seed-big"
    ),
    pytest.param(
        ["--env", "FrozenLake-v1"],
        ["--demo-episodes 60: FrozenLake-v1 has no demonstrator", "--demo-episodes 0", ROBOT],
        id="no-demonstrator",
    ),
    pytest.param(["--env-kwargs", "{oops"], ["argument --env-kwargs: expects a JSON object", "'{oops'"], id="env-json"),
    pytest.param(
        ["--env-kwargs", '{"speed": 1}'],
        ["--env-kwargs: OmniRobotKickoff-v0 takes no 'speed'", "valid keys: render_mode"],
        id="env-kwargs-key",
    ),
    pytest.param(
        ["--env-kwargs", '{"max_speed": "fast"}'],
        ["--env-kwargs max_speed=fast: expected a number"],
        id="env-kwargs-type",
    ),
    pytest.param(
        ["--env", "FrozenLake-v1", "--demo-episodes", "0", "--env-kwargs", '{"map_name": "5x5"}'],
        ["FrozenLake-v1 with --env-kwargs", "5x5"],
        id="env-kwargs-value",
    ),
    pytest.param(
        ["--env", "Pendulum-v1", "--demo-episodes", "0"], ["Pendulum-v1", "DiscretizeAction"], id="env-spaces"
    ),
    pytest.param(["--algo", "qhat", "--env", "FrozenLake-v1", "--demo-episodes", "0"], ["q_init"], id="qhat-start"),
    pytest.param(["--algo", "sarsa"], ["argument --algo: invalid choice: 'sarsa'"], id="algo"),
    pytest.param(["--demos", "missing.npz"], ["--demos missing.npz does not exist"], id="demos-missing"),
]


@pytest.mark.parametrize(("options", "named"), TRAIN_MISTAKES)
def test_train_mistakes_are_one_line_before_any_work(capfd, no_work, options: list[str], named: list[str]) -> None:
    expect_usage_error(capfd, train(*options), *named)


class Constant:
    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        return 0, None


def test_train_refuses_a_recording_that_is_not_one_or_not_the_envs(capfd, no_work, files, tmp_path) -> None:
    expect_usage_error(capfd, train("--demos", str(files.junk_npz)), str(files.junk_npz), "not a readable .npz")
    chain = collect_demonstrations(Chain(), Constant(), 2, seed=0).save(tmp_path / "chain.npz")
    expect_usage_error(capfd, train("--demos", str(chain)), "the recording's observation_space Discrete(3)", ROBOT)


def test_train_refuses_an_unwritable_out_before_training(capfd, no_work, files) -> None:
    for out, reason in ((files.under_file, "Not a directory"), (files.file, "File exists")):
        expect_usage_error(capfd, train(out=str(out)), f"--out {out} cannot be written ({reason}")
    assert not files.under_file.exists()


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes anywhere")
def test_train_refuses_a_read_only_out(capfd, no_work, tmp_path) -> None:
    tmp_path.chmod(0o500)
    try:
        expect_usage_error(capfd, train(out=str(tmp_path / "new")), "cannot be written (Permission denied")
    finally:
        tmp_path.chmod(0o700)


def test_a_valid_train_command_reaches_the_work_and_creates_out(no_work, tmp_path) -> None:
    with pytest.raises(WorkStarted, match=r"^run_train started$"):
        main(train("--set", "learning_rate=0.2", "--set", "exploration_delta=[1, 2, 1]", out=str(tmp_path / "a/b")))
    assert (tmp_path / "a/b").is_dir() and not list((tmp_path / "a/b").iterdir())  # the probe file is gone


@pytest.mark.parametrize("command", ["evaluate", "show"])
def test_a_missing_model_is_named_without_zip_zip(capfd, no_work, command: str) -> None:
    err = expect_usage_error(capfd, [command, "missing.zip"], "model missing.zip does not exist")
    assert ".zip.zip" not in err
    expect_usage_error(capfd, [command, "missing"], "model missing does not exist")


@pytest.mark.slow  # lake: a 100-episode CLI training run
def test_evaluate_and_show_mistakes(capfd, no_work, files, lake) -> None:
    model = str(lake / "model.zip")
    expect_usage_error(capfd, ["evaluate", str(lake)], "is a folder", f"did you mean {lake / 'model.zip'}?")
    expect_usage_error(capfd, ["evaluate", str(files.text_zip)], "cannot be loaded", "is not a saved SB3 model")
    expect_usage_error(capfd, ["evaluate", str(files.other_zip)], "was not saved by sb3-pwcq (")
    expect_usage_error(capfd, ["evaluate", model, "--episodes", "0"], "--episodes: 0 is out of range")
    expect_usage_error(capfd, ["evaluate", model, "--env", "NoSuchEnv-v0"], "'NoSuchEnv-v0' is not a registered")
    expect_usage_error(capfd, ["evaluate", model, "--env", "CliffWalking-v1"], "Discrete(16)", "Discrete(48)")
    expect_usage_error(capfd, ["evaluate", model, "--env-kwargs", '{"slippery": 1}'], "takes no 'slippery'")
    expect_usage_error(capfd, ["show", model, "--out", str(files.under_file)], "--out", "cannot be written")
    expect_usage_error(capfd, ["show", model, "--video", "--env", "CartPole-v1"], "CartPole-v1")
    with pytest.raises(WorkStarted, match=r"^run_evaluate started$"):  # the model's name without .zip, as SB3 takes it
        main(["evaluate", str(lake / "model")])


REPRODUCE_MISTAKES = [
    pytest.param(["--envs", "NoSuchEnv-v0"], ["--envs 'NoSuchEnv-v0' is not a registered"], id="env-id"),
    pytest.param(["--envs", ROBOT, ROBOT], [f"--envs lists {ROBOT} more than once"], id="env-twice"),
    pytest.param(
        ["--envs", "FrozenLake-v1"], ["FrozenLake-v1 has no demonstrator", "--demo-episodes 0"], id="no-demonstrator"
    ),
    pytest.param(["--seeds", "0", "0"], ["--seeds lists 0 more than once"], id="seed-twice"),
    pytest.param(["--seeds", "-1"], ["--seeds -1 is out of range"], id="seed-negative"),
    pytest.param(["--seeds", "x"], ["argument --seeds: invalid int value: 'x'"], id="seed-text"),
    pytest.param(["--episodes", "0"], ["--episodes 0 is out of range"], id="episodes"),
    pytest.param(["--demo-episodes", "-2"], ["--demo-episodes -2 is out of range"], id="demo-episodes"),
    pytest.param(["--reference-episodes", "0"], ["--reference-episodes 0 is out of range"], id="reference-episodes"),
    pytest.param(
        ["--episodes", "4", "--exploit-every", "5"], ["--exploit-every 5 is more than --episodes 4"], id="exploit-every"
    ),
    pytest.param(["--workers", "0"], ["--workers 0 is out of range"], id="workers"),
    pytest.param(["--bootstrap-reps", "0"], ["--bootstrap-reps 0 is out of range"], id="bootstrap-reps"),
    pytest.param(["--address", "auto"], ["--address auto is for --backend ray"], id="address"),
    pytest.param(["--backend", "slurm"], ["argument --backend: invalid choice: 'slurm'"], id="backend"),
]


@pytest.mark.parametrize(("options", "named"), REPRODUCE_MISTAKES)
def test_reproduce_mistakes_are_one_line_before_any_work(capfd, no_work, options: list[str], named: list[str]) -> None:
    expect_usage_error(capfd, ["reproduce", *options, "--out", "unused-out"], *named)


def test_reproduce_refuses_an_unwritable_out(capfd, no_work, files) -> None:
    expect_usage_error(capfd, ["reproduce", "--out", str(files.under_file)], "--out", "cannot be written")


def test_reproduce_delegates_a_valid_command(no_work, tmp_path) -> None:
    with pytest.raises(WorkStarted, match=r"^reproduce\.main started$"):
        main(["reproduce", "--algos", "q", "--seeds", "0", "--no-progress", "--out", str(tmp_path / "grid")])


def test_top_level_mistakes(capfd) -> None:
    expect_usage_error(capfd, ["tran"], "invalid choice: 'tran'")
    expect_usage_error(capfd, [], "the following arguments are required: command")


def test_a_bug_still_shows_its_traceback(monkeypatch, tmp_path) -> None:
    def bug(*args: Any, **kwargs: Any) -> None:
        raise ZeroDivisionError("a bug of ours")

    monkeypatch.setattr("sb3_pwcq.experiment.run_two_phase", bug)
    with pytest.raises(ZeroDivisionError, match="a bug of ours"):
        main(
            train("--env", CHAIN, "--demo-episodes", "0", "--episodes", "2", "--exploit-every", "1", out=str(tmp_path))
        )


@pytest.mark.slow  # two fresh `python -m sb3_pwcq` processes
def test_the_installed_command_prints_one_line_and_no_traceback(tmp_path) -> None:
    for options, named in ((["--env", "NoSuchEnv-v0"], "NoSuchEnv-v0"), (["--set", "gamma=1"], "gamma=1")):
        argv = [sys.executable, "-m", "sb3_pwcq", *train(*options, out=str(tmp_path / "out"))]
        done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and len(done.stderr.splitlines()) == 1, done.stderr  # no pybullet banner
        assert done.stderr.startswith("sb3-pwcq train: error: ") and named in done.stderr
        assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- no work lost
def test_a_failed_write_after_training_keeps_the_model(capfd, monkeypatch, tmp_path) -> None:
    def disk_full(*args: Any, **kwargs: Any) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("sb3_pwcq.experiment.write_outputs", disk_full)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    argv = train(
        "--algo",
        "q",
        "--env",
        CHAIN,
        "--demo-episodes",
        "0",
        "--episodes",
        "6",
        "--exploit-every",
        "2",
        out=str(tmp_path / "out"),
    )
    with pytest.raises(SystemExit, match=r"^1$") as exit_info:
        main(argv)
    err = capfd.readouterr().err
    assert exit_info.value.code == 1 and len(err.splitlines()) == 1 and "No space left on device" in err
    (rescue,) = tmp_path.glob("sb3-pwcq-rescue-*")
    assert f"saved to {rescue} instead" in err
    assert load_model(rescue / "model.zip").num_timesteps == 12 and len(read_trials_csv(rescue / "exploit.csv")) == 3

    # the run's checkpoint stays until its outputs are written (`train --resume` would write them): a new run
    # into the same folder is refused while it is there
    shutil.rmtree(tmp_path / "out" / "checkpoint")
    monkeypatch.setattr("sb3_pwcq.experiment.write_outputs", lambda *args: 1 / 0)  # a bug: its traceback, and a rescue
    with pytest.raises(ZeroDivisionError, match="division by zero"):
        main(argv)
    assert len(list(tmp_path.glob("sb3-pwcq-rescue-*"))) == 2 and "instead" in capfd.readouterr().err


# ----------------------------------------------------------------------------- success is what the env says
@pytest.mark.slow  # lake: a 100-episode CLI training run
def test_frozen_lake_reports_no_success_where_the_return_is_zero(capsys, lake) -> None:
    trials = read_trials_csv(lake / "exploit.csv")
    assert len(trials) == 20 and all(t.success is (t.episode_return > 0) for t in trials)
    assert any(t.episode_return == 0 for t in trials)
    main(["evaluate", str(lake / "model.zip"), "--episodes", "30"])
    row = re.search(r"│\s*([\d.]+)\s*│\s*([\d.]+)\s*│\s*([\d.]+)\s*│\s*(\d+)%\s*│", capsys.readouterr().out)
    assert row is not None
    mean_return, success = float(row.group(3)), int(row.group(4))
    assert abs(success - 100 * mean_return) <= 5  # FrozenLake pays 1 on the goal, 0 elsewhere (0.1 rounding)
    if mean_return == 0:
        assert success == 0


def test_frozen_lake_success_is_the_goal_tile_not_termination() -> None:
    to_goal, to_hole = [1, 1, 2, 2, 1, 2], [1, 2]  # down down right right down right; down right
    env = gym.make("FrozenLake-v1", is_slippery=False)
    assert run_episode(Scripted(to_goal), env)[1:] == (1.0, True)
    assert run_episode(Scripted(to_hole), env)[1:] == (0.0, False)
    venv = make_vec_env("FrozenLake-v1", env_kwargs={"is_slippery": False})
    first = venv.reset()
    steps, episode_return, success, _ = greedy_episode(Scripted(to_hole), venv, first)
    assert (steps, episode_return, success) == (2, 0.0, False)
    assert greedy_episode(Scripted(to_goal), venv, venv.reset())[1:3] == (1.0, True)


def test_an_env_that_does_not_say_gets_unknown_success(capsys, tmp_path) -> None:
    main(
        train(
            "--algo",
            "q",
            "--env",
            CHAIN,
            "--demo-episodes",
            "0",
            "--episodes",
            "6",
            "--exploit-every",
            "2",
            out=str(tmp_path),
        )
    )
    out = capsys.readouterr().out
    assert "unknown" in out and "%" not in out
    assert [t.success for t in read_trials_csv(tmp_path / "exploit.csv")] == [None] * 3
    assert (tmp_path / "exploit.csv").read_text().splitlines()[1].split(",")[4] == ""  # an empty cell
    main(["evaluate", str(tmp_path / "model.zip"), "--episodes", "3"])
    assert "unknown" in capsys.readouterr().out


def test_trial_success_and_its_tensorboard_scalar_follow_is_success() -> None:
    for env, expected in ((Chain(), None), (ChainWithSuccess(Chain()), True)):
        model = QLearning(env, seed=0)
        recorder = Recorder()
        model.set_logger(Logger(folder=None, output_formats=[recorder]))
        protocol = ExploitationTrials(every=2, max_learning_episodes=6)
        model.learn(total_timesteps=1000, callback=protocol)
        assert [t.success for t in protocol.trials] == [expected] * 3
        scalars = [d.get("exploit/success") for d in recorder.dumps if "exploit/ep_len" in d]
        assert scalars == ([None] * 3 if expected is None else [1.0] * 3)


def test_the_robot_env_says_is_success_on_the_terminating_step_only() -> None:
    from sb3_pwcq_envs import ExpertController

    env = gym.make(ROBOT)
    expert = ExpertController(env)
    observation, _ = env.reset(seed=0)
    flags, terminated, truncated = [], False, False
    while not (terminated or truncated):
        observation, _, terminated, truncated, info = env.step(expert.predict(observation)[0])
        flags.append((info["is_success"], terminated))
    env.close()
    assert all(success is ended for success, ended in flags) and flags[-1] == (True, True)


def test_trials_csv_round_trip_keeps_unknown(tmp_path) -> None:
    trials = [ExploitationTrial(i + 1, 5 * i, 3, -1.0, success, 7) for i, success in enumerate((True, False, None))]
    assert read_trials_csv(write_trials_csv(trials, tmp_path / "t.csv")) == trials


def test_success_cell() -> None:
    assert success_cell([True, False]) == "50%"
    assert success_cell([None, None]) == "unknown"
    assert success_cell([True, None]) == "100% of 1"


# ----------------------------------------------------------------------------- the summary's rows
@pytest.mark.parametrize("n", range(46))
def test_the_summary_rows_never_share_a_trial(n: int) -> None:
    rows = split_trials(list(range(n)))
    chosen = [trial for _, part in rows for trial in part]
    assert len(chosen) == len(set(chosen)) and chosen == sorted(chosen)
    sizes = [len(part) for _, part in rows]
    if n >= 30:
        assert sizes == [10, 10, 10] and rows[2][1] == list(range(n - 10, n))
        assert [label for label, _ in rows] == ["first 10", "middle 10", "last 10"]
    else:
        assert chosen == list(range(n)) and max(sizes, default=0) - min(sizes, default=0) <= 1
        assert all(label.split()[1] == str(len(part)) for label, part in rows)


def test_the_summary_table_of_seven_trials(tmp_path) -> None:
    from rich.console import Console

    trials = [ExploitationTrial(i + 1, i + 1, 10 * (i + 1), 0.0, i >= 5) for i in range(7)]
    result = SimpleNamespace(
        trials=trials,
        model=SimpleNamespace(get_env=lambda: None),
        config=SimpleNamespace(env_id="X-v0", seed=0, algo="pwcqlb", deep=False, hyperparameters={"gamma": 0.9}),
        reference_steps={},
        total_env_steps=70,
        wall_seconds=1.0,
        exposure=[],
    )
    console = Console(width=120, record=True)
    console.print(cli_module.summary_table(result))
    text = console.export_text()
    assert "exposure: no on-line episode" in text
    assert "values from --set: gamma; the rest: SimpleNamespace's defaults" in " ".join(text.split())  # no preset
    assert "control period" not in text  # the env keeps none
    assert re.search(r"first 3 │\s+3 │\s+20.0 │\s+0%", text)
    assert re.search(r"middle 2 │\s+2 │\s+45.0 │\s+0%", text)
    assert re.search(r"last 2 │\s+2 │\s+65.0 │\s+100%", text)


# ----------------------------------------------------------------------------- fuzz
INTS = st.sampled_from(["0", "1", "2", "3", "-1", "abc", "", "2.5", "1e3", str(2**32), "9" * 30])
ENV_IDS = st.sampled_from(
    [
        ROBOT,
        "FrozenLake-v1",
        CHAIN,
        "NoSuchEnv-v0",
        "FrozenLake-v0",
        "CartPole-v1",
        "Pendulum-v1",
        "",
        "x:y-v0",
        "a/b/c",
    ]
)
SET_KEYS = st.sampled_from(
    [
        "learning_rate",
        "gamma",
        "lerning_rate",
        "seed",
        "q_init",
        "exploration_delta",
        "policy_kwargs",
        "circular_actions",
        "demo_replay_order",
        "verbose",
        "",
        "=",
        "tensorboard_log",
        "stats_window_size",
    ]
)
SET_VALUES = st.sampled_from(
    [
        "0.1",
        "-1",
        "2",
        "abc",
        "NaN",
        "Infinity",
        "1e400",
        "null",
        "[1, 1, 1]",
        "[1]",
        "true",
        "{}",
        '{"bins": "x"}',
        '{"bins": [4, 4]}',
        "",
        "[[]]",
        '"0.5"',
    ]
)
ENV_KWARGS = st.sampled_from(
    [
        "{}",
        '{"is_slippery": false}',
        '{"foo": 1}',
        "[1]",
        "nope",
        '{"map_name": "5x5"}',
        '{"map_name": null}',
        '{"max_speed": "a"}',
        '{"max_episode_steps": 0}',
        '{"max_episode_steps": 5}',
        '{"render_mode": 3}',
        '{"desc": 3}',
    ]
)


def paths(files: SimpleNamespace, *extra: str) -> st.SearchStrategy[str]:
    return st.sampled_from([str(files.root / "fresh"), str(files.under_file), str(files.file), "", "\x00", *extra])


def options(pairs: dict[str, st.SearchStrategy[str] | None]) -> st.SearchStrategy[list[str]]:
    """Some of the options, each with a value drawn from its strategy (None: a flag)."""
    single = [st.just([n]) if value is None else value.map(lambda v, n=n: [n, v]) for n, value in pairs.items()]
    return st.lists(st.one_of(single), max_size=5).map(lambda chunks: [token for chunk in chunks for token in chunk])


def argv_strategy(files: SimpleNamespace, lake: Path) -> st.SearchStrategy[list[str]]:
    model = str(lake / "model.zip")
    models = st.sampled_from(
        [model, str(lake / "model"), str(lake), "missing.zip", str(files.text_zip), str(files.other_zip), "", "\x00"]
    )
    train_options = {
        "--algo": st.sampled_from(["q", "qhat", "pwcqlb", "sarsa", ""]),
        "--env": ENV_IDS,
        "--demo-episodes": INTS,
        "--episodes": INTS,
        "--exploit-every": INTS,
        "--seed": INTS,
        "--set": st.builds(lambda k, v: f"{k}={v}", SET_KEYS, SET_VALUES),
        "--env-kwargs": ENV_KWARGS,
        "--demos": st.sampled_from(["missing.npz", str(files.junk_npz), ""]),
        "--out": paths(files),
        "--unknown": None,
    }
    evaluate_options = {"--episodes": INTS, "--env": ENV_IDS, "--seed": INTS, "--env-kwargs": ENV_KWARGS}
    show_options = {"--out": paths(files), "--video": None, "--env": ENV_IDS}
    reproduce_options = {
        "--algos": st.sampled_from(["q", "nope"]),
        "--envs": ENV_IDS,
        "--seeds": INTS,
        "--demo-episodes": INTS,
        "--episodes": INTS,
        "--exploit-every": INTS,
        "--reference-episodes": INTS,
        "--bootstrap-reps": INTS,
        "--backend": st.sampled_from(["local", "ray", "serial", "slurm"]),
        "--address": st.just("auto"),
        "--workers": INTS,
        "--out": paths(files),
    }
    fresh, model_or_not = str(files.root / "fresh"), st.one_of(st.just(model), models)  # mostly the good model
    deep = ["train", "--out", fresh, "--demo-episodes", "0", "--episodes", "2", "--exploit-every", "1"]
    return st.one_of(
        options(train_options).map(lambda o: ["train", "--out", fresh, *o]),  # a later --out wins
        st.tuples(ENV_IDS, SET_KEYS, SET_VALUES, ENV_KWARGS).map(  # past the parser: the env and the constructor
            lambda t: [*deep, "--env", t[0], "--set", f"{t[1]}={t[2]}", "--env-kwargs", t[3]]
        ),
        st.tuples(model_or_not, options(evaluate_options)).map(lambda t: ["evaluate", t[0], *t[1]]),
        st.tuples(model_or_not, options(show_options)).map(lambda t: ["show", t[0], *t[1]]),
        options(reproduce_options).map(lambda o: ["reproduce", "--algos", "q", "--out", fresh, *o]),
        st.lists(st.sampled_from(["train", "evaluate", "--out", "x", "--env", "-v", "reproduce", "="]), max_size=4),
    )


@pytest.mark.slow  # lake, and 200 hypothesis examples
def test_fuzz_the_command_line_finds_no_traceback(capfd, no_work, files, lake) -> None:
    @settings(max_examples=200, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(argv=argv_strategy(files, lake))
    def one(argv: list[str]) -> None:
        try:
            main(argv)
        except WorkStarted:
            return  # valid input: the command got to its work
        except SystemExit as exit_info:
            err = capfd.readouterr().err
            assert exit_info.code == 2 and len(err.splitlines()) == 1 and ": error: " in err, (argv, err)
        finally:
            capfd.readouterr()

    one()
