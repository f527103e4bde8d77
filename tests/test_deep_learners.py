"""Every learner through one door (issue 35): SB3's deep learners of the fair fight trained by ``sb3-pwcq
train``'s runner, stopped and resumed bit for bit from :mod:`sb3_pwcq.checkpoints`, exported to a numpy-only
policy that equals the model's deterministic action, and compared with ``sb3-pwcq compare``. Tiny networks:
nothing here learns anything."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
from sb3_pwcq import builder, cli, fair_fight, learners, tuned
from sb3_pwcq.builder import build_learner
from sb3_pwcq.checkpoints import BUFFER_FILE, latest_name
from sb3_pwcq.deploy import load
from sb3_pwcq.experiment import (
    TwoPhaseConfig,
    resume_two_phase,
    run_two_phase,
    write_outputs,
)
from sb3_pwcq.network_policy import NetworkPolicy, export_network
from sb3_pwcq.stopping import OperatorStop

ROBOT, CONTINUOUS = learners.KICKOFF, learners.CONTINUOUS
NO_REFERENCES = {"sub_optimal": 137.9, "expert": 50.5}  # measured after learning: not the point here
SMALL = {"net_arch": [16, 16], "batch_size": 32, "learning_starts": 50}
#: each learner tiny; PPO's rollout (64 steps) is shorter than an episode, so its checkpoints fall mid-rollout
TINY: dict[str, dict[str, Any]] = {
    "sac": SMALL,
    "sac_demos": {**SMALL, "gradient_steps": 1},
    "td3": {**SMALL, "action_noise_sigma": 0.2},
    "td3_demos": SMALL,
    "ppo": {"net_arch": [16, 16], "n_steps": 64, "batch_size": 32, "n_epochs": 2},
    "dqn": {"net_arch": [16, 16], "learning_starts": 50, "train_freq": 4},
    "pwc_dqn": {"net_arch": [16, 16], "learning_starts": 50},
}


def config_of(method: str, episodes: int = 6, **changes: Any) -> TwoPhaseConfig:
    env_id = CONTINUOUS if learners.LEARNERS[method].actions == "box" else ROBOT
    demos = 2 if learners.LEARNERS[method].demonstrations else 0
    options = {"episodes": episodes, "exploit_every": 2, "hyperparameters": TINY[method], "tuned": False}
    return TwoPhaseConfig(algo=method, env_id=env_id, seed=3, demo_episodes=demos, **{**options, **changes})


def test_the_cli_and_the_tuner_name_every_learner_of_the_list() -> None:
    from sb3_pwcq import tune

    assert len(learners.LEARNERS) == 12 and (*learners.TABULAR, *learners.DEEP) == tuple(learners.LEARNERS)
    assert set(learners.DEEP) == set(TINY)
    train = next(
        a for a in cli.build_parser()._subparsers._group_actions[0].choices["train"]._actions if a.dest == "algo"
    )
    tuner = next(a for a in tune.build_parser()._actions if a.dest == "algo")
    assert list(train.choices) == list(tuner.choices) == list(learners.LEARNERS)


# ----------------------------------------------------------------------------------------------- resuming
@pytest.mark.parametrize("method", ["sac_demos", "td3", "ppo", "dqn", "pwc_dqn"])
@pytest.mark.slow  # SAC/TD3/PPO/DQN two-phase runs, three per learner
def test_a_deep_run_stopped_mid_run_resumes_bit_identical(method: str, tmp_path: Path) -> None:
    """Stopped by the e-stop in learning episode 4 at the latest, resumed from its newest checkpoint: the same trials,
    exposure rows, steps and final network as the run never stopped (PPO's from the middle of a rollout)."""
    config = config_of(method)
    whole = run_two_phase(config, references=NO_REFERENCES)
    seen: dict[str, Any] = {}
    stop = OperatorStop(e_stop=lambda: latest_name(tmp_path) is not None and latest_name(tmp_path) >= "episode-00003")
    stopped = run_two_phase(config, references=NO_REFERENCES, checkpoints=tmp_path, stop=stop)
    assert stopped.stopped == "e-stop" and stopped.learning_steps < whole.learning_steps
    if method == "ppo":  # the checkpoint holds a rollout begun and not finished
        with np.load(tmp_path / latest_name(tmp_path) / BUFFER_FILE) as buffer:
            seen["pos"] = int(buffer["pos"])
        assert 0 < seen["pos"] < TINY["ppo"]["n_steps"]
    resumed = resume_two_phase(tmp_path, references=NO_REFERENCES)
    assert resumed.resumed == 1
    assert [t.as_row() for t in resumed.trials] == [t.as_row() for t in whole.trials]
    assert [r.as_row() for r in resumed.exposure] == [r.as_row() for r in whole.exposure]
    assert resumed.learning_steps == whole.learning_steps
    assert fair_fight.parameters_sha256(resumed.model) == fair_fight.parameters_sha256(whole.model)
    for result in (whole, stopped, resumed):
        result.model.get_env().close()


@pytest.mark.slow  # three subprocess CLI SAC training runs
def test_train_sac_demos_stopped_by_sigint_then_resumed_writes_the_same_bytes(tmp_path: Path) -> None:
    """The issue's bar at a small size: exit 130 at SIGINT, then ``--resume``: model.zip, exploit.csv and
    exposure.csv byte-identical to the run never stopped, in the same folder."""
    out = tmp_path / "run"
    train = ["train", "--algo", "sac_demos", "--env", CONTINUOUS, "--demo-episodes", "2", "--episodes", "8"]
    train += ["--exploit-every", "4", "--seed", "0", "--no-progress", "--out", str(out)]
    train += ["--set", "net_arch=[16, 16]", "--set", "batch_size=32", "--set", "gradient_steps=1"]
    subprocess.run(command(*train), check=True, capture_output=True)
    whole = {name: (out / name).read_bytes() for name in ("model.zip", "exploit.csv", "exposure.csv")}
    assert len((out / "exploit.csv").read_text().splitlines()) == 1 + 2
    (out / "model.zip").rename(tmp_path / "whole.zip")
    for path in out.iterdir():
        subprocess.run(["rm", "-rf", str(path)], check=True)
    out.rmdir()
    process = subprocess.Popen(command(*train), stderr=subprocess.PIPE, text=True)
    from tests.test_stop_resume import interrupt_when

    interrupt_when(out, process, 3, signal.SIGINT)
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 130 and "stopped by SIGINT after" in stderr, stderr
    subprocess.run(command("train", "--resume", str(out), "--no-progress"), check=True, capture_output=True)
    for name, content in whole.items():
        assert (out / name).read_bytes() == content, name
    record = json.loads((out / "run.json").read_text())
    assert record["resumed"] == 1 and record["learner"] == "DemoSAC" and record["config"]["algo"] == "sac_demos"


def command(*arguments: str) -> list[str]:
    return [sys.executable, "-m", "sb3_pwcq", *arguments]


# ----------------------------------------------------------------------------------------------- exporting
@pytest.mark.parametrize("method", ["sac", "td3_demos", "ppo", "dqn", "pwc_dqn"])
def test_the_exported_policy_is_the_models_deterministic_one_on_raw_observations(method: str, tmp_path: Path) -> None:
    """10,000 raw observations of the robot: the numpy policy's actions equal the model's
    ``predict(wrapped, deterministic=True)`` (through its observation wrappers, then its action wrapper)."""
    config = config_of(method)
    model, _, _ = build_learner(config, None)
    model.learn(300)  # the networks away from their initialisation
    env = model.get_env().envs[0]
    policy = load(export_network(model, tmp_path / "policy"))
    assert isinstance(policy, NetworkPolicy) and policy.meta["learner"] == method
    rng = np.random.default_rng(1)
    raw = np.stack([rng.uniform(0, 600, 10_000), rng.uniform(-180, 180, 10_000)], axis=1).astype(np.float32)
    wrapped = np.stack([env.get_wrapper_attr("observation")(o) for o in raw])
    expected, _ = model.predict(wrapped, deterministic=True)
    if learners.LEARNERS[method].flatten:
        expected = np.stack([env.get_wrapper_attr("action")(a) for a in expected])
    actions, state = policy.predict(raw, state="kept")
    assert state == "kept" and actions.shape == expected.shape
    if expected.dtype.kind == "f":
        assert np.abs(actions - expected).max() <= 1e-5
    else:
        assert np.array_equal(actions, expected)
    assert np.array_equal(policy.predict(raw[0])[0], actions[0])  # one observation: no batch axis
    model.get_env().close()


def test_the_deep_policy_loads_and_acts_where_torch_sb3_and_gymnasium_cannot_be_imported(tmp_path: Path) -> None:
    model, _, _ = build_learner(config_of("sac"), None)
    path = export_network(model, tmp_path / "policy.npz")
    expected = load(path).predict(np.array([120.0, -30.0], np.float32))[0]
    script = f"""
import importlib.abc, sys
class Blocked(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.partition(".")[0] in ("torch", "stable_baselines3", "gymnasium"):
            raise ImportError("blocked: " + name)
sys.meta_path.insert(0, Blocked())
import numpy as np
from sb3_pwcq.deploy import load
print(load({str(path)!r}).predict(np.array([120.0, -30.0], np.float32))[0].tolist())
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert json.loads(done.stdout) == pytest.approx(expected.tolist(), abs=0)
    model.get_env().close()


# ----------------------------------------------------------------------------------------------- the CLI
@pytest.mark.parametrize(
    ("arguments", "says"),
    [
        (["--algo", "sac"], "sac learns continuous (Box) actions; OmniRobotKickoff-v0 has MultiDiscrete"),
        (["--algo", "sac"], "use its twin OmniRobotKickoffContinuous-v0"),
        (["--algo", "dqn", "--env", CONTINUOUS], "use its twin OmniRobotKickoff-v0"),
        (["--algo", "ppo", "--env", CONTINUOUS, "--demo-episodes", "5"], "ppo learns without a recording"),
        (["--algo", "sac", "--env", CONTINUOUS, "--demo-episodes", "5"], "use --algo sac_demos"),
        (["--algo", "sac", "--env", CONTINUOUS, "--set", "gamma_=0.9"], "SAC has no hyperparameter 'gamma_'"),
        (["--algo", "sac_demos", "--env", CONTINUOUS, "--set", "demo_fraction=high"], "expected a number"),
    ],
)
def test_train_refuses_a_deep_learner_s_mistakes_in_one_line(
    arguments: list[str], says: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as stopped:
        cli.main(["train", *arguments, "--out", str(tmp_path / "out")])
    error = capsys.readouterr().err
    assert stopped.value.code == 2 and error.count("\n") == 1 and says in error, error
    assert not (tmp_path / "out").exists()


def test_the_tuned_values_are_taken_on_their_id_and_sb3_s_defaults_elsewhere() -> None:
    values, source = tuned.tuned_hyperparameters("sac_demos", CONTINUOUS)
    assert values == tuned.read_tuned("sac_demos")["hyperparameters"] and "baselines_sac_demos.yml" in source
    assert tuned.tuned_hyperparameters("sac_demos", "OmniRobotGoToBallContinuous-v0")[0] == {}
    config = TwoPhaseConfig(algo="sac_demos", env_id=CONTINUOUS, hyperparameters={"gamma": 0.9})
    from sb3_pwcq.builder import deep_hyperparameters

    merged, said = deep_hyperparameters(config)
    assert merged == {**values, "gamma": 0.9} and said.endswith("with gamma=0.9")


# ----------------------------------------------------------------------------------------------- comparing
@pytest.mark.slow  # a tabular and a SAC two-phase run
def test_compare_prints_a_tabular_and_a_deep_run_side_by_side(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    tabular = TwoPhaseConfig(algo="pwcqlb", env_id=ROBOT, seed=0, demo_episodes=2, episodes=4, exploit_every=2)
    outs = []
    for name, config in (("pwcqlb", tabular), ("sac_demos", config_of("sac_demos", episodes=4))):
        result = run_two_phase(config, references=NO_REFERENCES)
        write_outputs(result, tmp_path / name)
        result.model.get_env().close()
        outs.append(str(tmp_path / name))
    cli.main(["compare", *outs, "--figure", str(tmp_path / "compare.png")])
    printed = capsys.readouterr().out
    assert "pwcqlb" in printed and "sac_demos" in printed and "hard touches" in printed
    assert (tmp_path / "compare.png").stat().st_size > 0
    from sb3_pwcq.compare import as_records, read_trained_run

    runs = [read_trained_run(Path(out)) for out in outs]
    for run, record in zip(runs, as_records(runs), strict=True):
        assert record["last10_steps"] == pytest.approx(np.mean([t.steps for t in run.trials][-10:]))
        assert record["late_trials"] == 0  # no trial after learning episode 50 in 4 episodes


def test_compare_refuses_a_folder_without_a_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stopped:
        cli.main(["compare", str(tmp_path)])
    assert stopped.value.code == 2 and "holds no finished run of sb3-pwcq train" in capsys.readouterr().err


def test_the_continuous_id_s_recording_and_references_are_its_discrete_twin_s() -> None:
    assert builder.controllers_env_id(CONTINUOUS) == ROBOT and builder.controllers_env_id(ROBOT) == ROBOT
    assert builder.action_twin(ROBOT) == CONTINUOUS and builder.action_twin("CartPole-v1") is None
    env = gym.make(CONTINUOUS)
    assert builder.fits_polar(env.observation_space) and not builder.fits_polar(
        gym.make("CartPole-v1").observation_space
    )
    env.close()


# ----------------------------------------------------------------------------------------------- under the layer
@pytest.mark.slow  # twelve short training runs
@pytest.mark.parametrize("method", list(learners.LEARNERS))
def test_every_learner_trains_under_speed_and_separation_monitoring(method: str, tmp_path: Path) -> None:
    """``sb3-pwcq train ... --env-kwargs '{"speed_separation": true}'`` for each of the twelve: the run's env has the
    layer on (run.json, and the model's env says so), and its exposure rows count the limited steps."""
    learner, out = learners.LEARNERS[method], tmp_path / method
    env_id = CONTINUOUS if learner.actions == "box" else ROBOT
    train = ["train", "--algo", method, "--env", env_id, "--episodes", "2", "--exploit-every", "2", "--seed", "0"]
    train += ["--demo-episodes", "2" if learner.demonstrations else "0", "--no-progress", "--out", str(out)]
    train += ["--env-kwargs", '{"speed_separation": true}']
    for name, value in TINY.get(method, {}).items():
        train += ["--set", f"{name}={json.dumps(value)}"]
    cli.main(train)
    assert json.loads((out / "run.json").read_text())["config"]["env_kwargs"] == {"speed_separation": True}
    header = (out / "exposure.csv").read_text().splitlines()[0].split(",")
    assert {"limited_steps", "cost", "max_wall_touch_speed_m_s"} <= set(header)
    config = TwoPhaseConfig(algo=method, env_id=env_id, env_kwargs={"speed_separation": True})
    env = builder.make_learning_env(config)  # what the run learned on, through the learner's wrappers
    assert env.unwrapped.speed_separation is True
    env.close()
