"""Stop and resume: checkpoints at every episode's end, the operator's stop, and a resumed run that is bit for
bit the run that was never stopped (issue 27)."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
from sb3_pwcq import PWCQ, PWCQLB, load_model
from sb3_pwcq.checkpoints import CheckpointError, latest_name, restore_checkpoint, write_run
from sb3_pwcq.experiment import TwoPhaseConfig, resume_two_phase, run_two_phase
from sb3_pwcq.protocol import ExploitationTrials
from sb3_pwcq.stopping import EStopPressed, OperatorStop, refuse_pressed_e_stop

ROBOT = "OmniRobotKickoff-v0"
NO_REFERENCES = {"demonstrator": 1.0}  # the reference controllers are measured after learning: not the point here
#: the issue's run: 150 learning episodes, stopped after 70 (a short recording keeps the test fast)
LONG = TwoPhaseConfig(env_id=ROBOT, seed=0, demo_episodes=5, episodes=150, exploit_every=5)


def e_stop_after(episodes: int) -> tuple[OperatorStop, dict]:
    """An operator stop whose e-stop is pressed in the episode after ``episodes`` learning episodes (and after
    their trials: the e-stop is polled in trials too)."""
    seen: dict = {}

    def pressed() -> bool:
        protocol = seen["protocol"]
        return protocol.learning_episodes >= episodes and len(protocol.trials) >= episodes // protocol.every

    return OperatorStop(e_stop=pressed), seen


def run_stopped(config: TwoPhaseConfig, folder: Path, episodes: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """``run_two_phase`` with checkpoints, stopped by the e-stop in the episode after ``episodes``."""
    import sb3_pwcq.experiment as experiment

    stop, seen = e_stop_after(episodes)
    make = experiment.make_protocol

    def remembered(*args, **kwargs) -> ExploitationTrials:
        seen["protocol"] = make(*args, **kwargs)
        return seen["protocol"]

    monkeypatch.setattr(experiment, "make_protocol", remembered)
    result = run_two_phase(config, references=NO_REFERENCES, checkpoints=folder, stop=stop)
    monkeypatch.undo()
    assert result.stopped == "e-stop"
    assert latest_name(folder).startswith(f"episode-{episodes:05d}")  # "-stopped" for an env without a state


def fingerprint(model: PWCQLB) -> dict:
    env = model.get_env().envs[0].unwrapped
    return {
        "q": model.q_table.tobytes(),
        "visits": model.policy.table.visits.tobytes(),
        "rng": model._rng.bit_generator.state,
        "env_rng": env.np_random.bit_generator.state,
        "timesteps": model.num_timesteps,
        "episodes": model._episode_num,
    }


@pytest.mark.slow  # the 150-episode two-phase run, twice (half in a subprocess)
def test_150_episodes_equal_70_then_a_new_process_then_80(tmp_path: Path) -> None:
    whole = run_two_phase(LONG, references=NO_REFERENCES)
    # the first 70 episodes in another process, stopped there by the e-stop; the 80 others here
    script = textwrap.dedent(
        f"""
        import pytest, sys
        sys.path.insert(0, {str(Path(__file__).parent.parent)!r})
        from tests.test_stop_resume import LONG, run_stopped
        from pathlib import Path
        monkeypatch = pytest.MonkeyPatch()
        run_stopped(LONG, Path({str(tmp_path / "checkpoint")!r}), 70, monkeypatch)
        """
    )
    subprocess.run([sys.executable, "-c", script], check=True)
    resumed = resume_two_phase(tmp_path / "checkpoint", references=NO_REFERENCES)
    assert resumed.trials == whole.trials and len(whole.trials) == 30
    assert resumed.exposure == whole.exposure and len(whole.exposure) == 150 + 30
    assert fingerprint(resumed.model) == fingerprint(whole.model)
    whole.model.save(tmp_path / "whole.zip")
    resumed.model.save(tmp_path / "resumed.zip")
    assert (tmp_path / "whole.zip").read_bytes() == (tmp_path / "resumed.zip").read_bytes()


def test_python_api_load_and_learn_on(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The same through SB3's own calls: ``load`` the checkpoint's model, ``learn(reset_num_timesteps=False)``."""
    short = TwoPhaseConfig(env_id=ROBOT, seed=1, demo_episodes=2, episodes=12, exploit_every=3)
    whole = run_two_phase(short, references=NO_REFERENCES)
    run_stopped(short, tmp_path, 5, monkeypatch)
    protocol = ExploitationTrials(short.exploit_every, short.episodes)
    model = restore_checkpoint(tmp_path, gym.make(ROBOT), protocol)
    model.learn(short.episodes * 200 - model.num_timesteps, callback=protocol, reset_num_timesteps=False)
    assert protocol.trials == whole.trials
    assert np.array_equal(model.q_table, whole.model.q_table)


def test_a_stop_in_the_first_episode_resumes_exactly(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The checkpoint written when learning starts (no step, no episode yet) is a resume point like any other,
    on the non-stationary robot too (the wheel fault counts the env's episodes)."""
    config = TwoPhaseConfig(
        env_id="OmniRobotKickoffNonStationary-v0",
        env_kwargs={"wheel_fault_after_episodes": 3},
        demo_episodes=1,
        episodes=6,
        exploit_every=2,
    )
    whole = run_two_phase(config, references=NO_REFERENCES)
    run_stopped(config, tmp_path, 0, monkeypatch)
    resumed = resume_two_phase(tmp_path, references=NO_REFERENCES)
    assert resumed.trials == whole.trials and fingerprint(resumed.model) == fingerprint(whole.model)


def test_a_run_stopped_before_its_first_checkpoint_starts_again_from_its_recording(tmp_path: Path) -> None:
    config = TwoPhaseConfig(env_id=ROBOT, seed=3, demo_episodes=2, episodes=4, exploit_every=2)
    whole = run_two_phase(config, references=NO_REFERENCES)
    write_run(tmp_path, dataclasses.asdict(config), whole.demonstrations)  # stopped during the first reset
    resumed = resume_two_phase(tmp_path, references=NO_REFERENCES)
    assert resumed.trials == whole.trials and fingerprint(resumed.model) == fingerprint(whole.model)


def test_an_env_without_state_keeps_the_interrupted_episode(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A real robot's env cannot be put back: the stop truncates the episode in progress and keeps what it
    taught in a last checkpoint; the resumed run starts from the env's reset and learns on."""
    config = TwoPhaseConfig(algo="pwcq", env_id="FrozenLake-v1", demo_episodes=0, episodes=40, exploit_every=5)
    run_stopped(config, tmp_path, 20, monkeypatch)
    state = json.loads((tmp_path / "episode-00020-stopped" / "state.json").read_text())
    assert state["env"] is None and state["learning_episodes"] == 20
    resumed = resume_two_phase(tmp_path, references={})
    assert resumed.protocol.learning_episodes == 40 and len(resumed.trials) == 8
    # the stopped episode's row is kept, and it did not count: every episode and trial of the run, plus it
    assert len(resumed.exposure) == 40 + 8 + 1
    stopped = [row for row in resumed.exposure if row.stopped]
    assert len(stopped) == 1 and stopped[0].kind == "learning" and stopped[0].episode == 20 + 4 + 1
    assert resumed.protocol.stopped_steps == stopped[0].steps > 0
    assert resumed.model._total_timesteps == 40 * 100  # the schedules' horizon: the run's, not the longer learn()


def test_a_trial_stopped_on_a_robot_runs_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An env without a state: a stop in a trial keeps the trial's row so far, and the trial runs again first
    thing on resume, so the run has all its trials."""
    import sb3_pwcq.experiment as experiment

    config = TwoPhaseConfig(algo="pwcq", env_id="FrozenLake-v1", demo_episodes=0, episodes=20, exploit_every=5)
    seen: dict = {}
    make = experiment.make_protocol

    def remembered(*args, **kwargs) -> ExploitationTrials:
        seen["protocol"] = make(*args, **kwargs)
        return seen["protocol"]

    def pressed() -> bool:  # polled before every trial step: pressed before the second trial's second step
        protocol = seen["protocol"]
        in_trial = protocol.learning_episodes == 10 and len(protocol.trials) == 1
        seen["polls"] = seen.get("polls", 0) + in_trial
        return seen["polls"] >= 2

    monkeypatch.setattr(experiment, "make_protocol", remembered)
    result = run_two_phase(config, references={}, checkpoints=tmp_path, stop=OperatorStop(e_stop=pressed))
    monkeypatch.undo()
    assert result.stopped == "e-stop" and len(result.trials) == 1
    state = json.loads((tmp_path / "episode-00010-stopped" / "state.json").read_text())
    assert state["trial_due"] is True and state["stopped_steps"] == 0
    resumed = resume_two_phase(tmp_path, references={})
    assert [t.learning_episodes for t in resumed.trials] == [5, 10, 15, 20]
    kinds = [(row.kind, row.stopped) for row in resumed.exposure]
    assert len(kinds) == 20 + 4 + 1 and kinds.count(("trial", True)) == 1 and kinds.count(("learning", True)) == 0
    assert kinds[kinds.index(("trial", True)) + 1] == ("trial", False)  # the same trial, run again at once


def test_a_resume_refuses_a_pressed_e_stop_before_it_sends_anything() -> None:
    sent: list[str] = []

    class Robot(gym.Wrapper):
        pressed = True

        def e_stop_pressed(self) -> bool:
            return self.pressed

        def reset(self, **kwargs):
            sent.append("reset")
            return super().reset(**kwargs)

    robot = Robot(gym.make("FrozenLake-v1"))
    with pytest.raises(EStopPressed, match="e-stop is pressed"):
        refuse_pressed_e_stop(robot)
    robot.pressed = False
    refuse_pressed_e_stop(robot)
    refuse_pressed_e_stop(gym.make("FrozenLake-v1"))  # an env without a button: nothing to refuse
    assert sent == []


def test_truncating_closes_the_held_action_as_a_time_limit_does() -> None:
    model = PWCQ(
        gym.make("FrozenLake-v1", is_slippery=False), seed=0, learning_rate=1.0, visit_decay=0.0, gamma=0.9,
        exploration_initial_eps=0.0, exploration_final_eps=0.0,
    )  # fmt: skip
    values = np.zeros_like(model.q_table)
    values[0, 0] = 1.0  # greedy in the start cell: left, into the wall, so the held action's cell stays the same
    model.q_table = values
    model.learn(1, callback=OperatorStop(e_stop=lambda: True))
    assert model.collector.held == [0] and model._n_updates == 0
    assert model.truncate_open_segments() == 1 and model._n_updates == 1 and model._last_obs is None
    assert model.q_table[0, 0] == 0.9  # reward 0 + γ · max Q(start cell) = 0.9 · 1: bootstrapped, not terminal
    assert model.truncate_open_segments() == 0


def test_a_stop_abandons_the_trial_in_progress_and_commands_standstill() -> None:
    class Robot(gym.Wrapper):
        stops = 0

        def stop_motion(self) -> None:
            Robot.stops += 1

    venv = DummyVecEnv([lambda: Robot(gym.make(ROBOT))])
    model = PWCQLB(venv, seed=0)
    stop = OperatorStop()
    protocol = ExploitationTrials(every=1, abandon=stop.is_requested)
    trial_steps = []

    def predict(observation, *args, **kwargs):  # the operator stops during the first trial's third step
        trial_steps.append(1)
        if len(trial_steps) == 3:
            stop.request("SIGINT")
        return PWCQLB.predict(model, observation, *args, **kwargs)

    model.predict = predict
    model.learn(2_000, callback=[stop, protocol])
    assert Robot.stops == 2 and protocol.abandoned and protocol.trials == []  # at once, and when learn() ends
    assert model._episode_num == 1  # learning ended at the first episode's end, where the trial began


def test_the_e_stop_predicate_ends_learning_after_the_step_in_progress() -> None:
    model = PWCQLB(gym.make(ROBOT), seed=0)
    stop = OperatorStop(e_stop=lambda: model.num_timesteps >= 7)
    model.learn(1_000, callback=stop)
    assert stop.requested == "e-stop" and model.num_timesteps == 7


def test_the_env_s_own_e_stop_button_is_polled() -> None:
    class Button(gym.Wrapper):
        def e_stop_pressed(self) -> bool:
            return self.get_wrapper_attr("episodes") >= 2  # pressed during the second episode

    model = PWCQLB(Button(gym.make(ROBOT)), seed=0)
    stop = OperatorStop()
    model.learn(5_000, callback=stop)
    assert stop.requested == "e-stop" and model._episode_num == 1


def test_signals_stop_learning_and_raise_outside_it() -> None:
    stop = OperatorStop()
    before = signal.getsignal(signal.SIGINT)
    with stop.catching_signals():
        with pytest.raises(KeyboardInterrupt):  # not learning: nothing to save, Python's own behaviour
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
        model = PWCQLB(gym.make(ROBOT), seed=0)
        calls = []

        class SignalAtStep5(ExploitationTrials):
            def _on_step(self) -> bool:
                calls.append(1)
                if len(calls) == 5:
                    os.kill(os.getpid(), signal.SIGTERM)
                return super()._on_step()

        model.learn(1_000, callback=[stop, SignalAtStep5()])
    assert signal.getsignal(signal.SIGINT) is before
    assert stop.requested == "SIGTERM" and stop.signal_number == signal.SIGTERM
    assert model.num_timesteps == 6  # the signal came in step 5's callbacks; step 6 was the last


def test_a_checkpoint_is_complete_or_absent(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    config = TwoPhaseConfig(env_id=ROBOT, seed=2, demo_episodes=1, episodes=6, exploit_every=2)
    run_stopped(config, tmp_path, 3, monkeypatch)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demonstrations.npz", "episode-00003", "latest", "run.json"]
    assert sorted(p.name for p in (tmp_path / "episode-00003").iterdir()) == ["model.zip", "random.npz", "state.json"]
    (tmp_path / "latest").unlink()  # lost in a power cut: the newest complete folder is taken
    assert latest_name(tmp_path) == "episode-00003"
    (tmp_path / "episode-00003" / "state.json").unlink()
    assert latest_name(tmp_path) is None
    with pytest.raises(CheckpointError, match="no complete checkpoint"):
        restore_checkpoint(tmp_path, gym.make(ROBOT), ExploitationTrials())
    (tmp_path / "run.json").unlink()
    with pytest.raises(CheckpointError, match="holds no checkpointed run"):
        resume_two_phase(tmp_path)


# ----------------------------------------------------------------------------------------------- the CLI
def cli(*arguments: str) -> list[str]:
    return [sys.executable, "-m", "sb3_pwcq", *arguments]


TRAIN = ["train", "--demo-episodes", "2", "--episodes", "30", "--exploit-every", "3", "--seed", "4", "--no-progress"]


def interrupt_when(out: Path, process: subprocess.Popen, episodes: int, number: int) -> None:
    """Send ``number`` to ``process`` once its checkpoint has ``episodes`` learning episodes."""
    deadline = time.monotonic() + 120
    while (latest_name(out / "checkpoint") or "episode-00000") < f"episode-{episodes:05d}":
        assert process.poll() is None and time.monotonic() < deadline, "the run ended before it was interrupted"
        time.sleep(0.05)
    process.send_signal(number)


def stopped_train(out: Path, number: int) -> str:
    """``train`` into ``out``, stopped by signal ``number`` after 6 learning episodes; its stderr."""
    process = subprocess.Popen(cli(*TRAIN, "--out", str(out)), stderr=subprocess.PIPE, text=True)
    interrupt_when(out, process, 6, number)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + number and stderr.count("\n") == 1, stderr
    assert f"stopped by {signal.Signals(number).name} after" in stderr and not (out / "model.zip").exists()
    assert f"sb3-pwcq train --resume {out}" in stderr
    return stderr


@pytest.mark.slow  # three subprocess CLI training runs
def test_train_stopped_by_sigint_then_resumed_writes_the_same_bytes(tmp_path: Path) -> None:
    out = tmp_path / "run"  # both runs write into the same folder (the model keeps its tensorboard path)
    subprocess.run(cli(*TRAIN, "--out", str(out)), check=True, capture_output=True)
    shutil.move(out, tmp_path / "whole")
    stopped_train(out, signal.SIGINT)
    subprocess.run(cli("train", "--resume", str(out), "--no-progress"), check=True, capture_output=True)
    for name in ("model.zip", "exploit.csv", "exposure.csv"):
        assert (out / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name
    assert not (out / "checkpoint").exists()  # the outputs supersede it


@pytest.mark.slow  # a subprocess CLI training run
def test_sigterm_stops_train_as_sigint_does(tmp_path: Path) -> None:
    stopped_train(tmp_path, signal.SIGTERM)
    assert latest_name(tmp_path / "checkpoint") >= "episode-00006"


@pytest.mark.slow  # five fresh `python -m sb3_pwcq` processes
def test_resume_refuses_what_it_cannot_continue(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def refused(*arguments: str) -> str:
        finished = subprocess.run(cli(*arguments), capture_output=True, text=True)
        assert finished.returncode == 2 and finished.stderr.count("\n") == 1, finished.stderr
        return finished.stderr

    assert "holds no stopped run" in refused("train", "--resume", str(tmp_path))
    stopped = tmp_path / "stopped"
    config = TwoPhaseConfig(env_id=ROBOT, demo_episodes=1, episodes=4, exploit_every=2)
    run_stopped(config, stopped / "checkpoint", 1, monkeypatch)
    assert "drop --seed --episodes" in refused("train", "--resume", str(stopped), "--seed", "3", "--episodes", "9")
    assert f"--resume {stopped}" in refused("train", "--out", str(stopped))  # a new run would overwrite it
    assert "--out" in refused("train")
    finished = tmp_path / "finished"
    finished.mkdir()
    (finished / "model.zip").write_bytes(b"")
    assert "finished run" in refused("train", "--resume", str(finished))


# ----------------------------------------------------------------------------------------------- the pieces
def test_the_robot_env_is_put_back_exactly() -> None:
    env = gym.make("OmniRobotKickoffNonStationary-v0", wheel_fault_after_episodes=1)
    env.reset(seed=3)
    env.step(env.action_space.sample())
    with pytest.raises(RuntimeError, match="right after a reset"):
        env.unwrapped.checkpoint_state()
    env.reset()
    env.reset()  # the wheel fault is in
    state = json.loads(json.dumps(env.unwrapped.checkpoint_state()))  # JSON, as a checkpoint keeps it
    actions = [env.action_space.sample() for _ in range(60)]
    other = gym.make("OmniRobotKickoffNonStationary-v0", wheel_fault_after_episodes=1)
    other.reset(seed=99)
    other.unwrapped.restore_checkpoint_state(state)
    for action in actions:
        assert np.array_equal(env.step(action)[0], other.step(action)[0])
    with pytest.raises(ValueError, match="not a checkpoint state"):
        other.unwrapped.restore_checkpoint_state({"format": "something else"})


SAVE = """
import sys, gymnasium as gym, sb3_pwcq_envs
from sb3_pwcq import PWCQLB, load_model
model = PWCQLB(gym.make("OmniRobotKickoff-v0"), seed=0).learn(600)
model.save(sys.argv[1])
load_model(sys.argv[1]).save(sys.argv[2])
"""


@pytest.mark.slow  # two fresh interpreters that learn and save
def test_a_model_saves_to_the_same_bytes_in_any_process(tmp_path: Path) -> None:
    for run in ("a", "b"):
        paths = [str(tmp_path / f"{run}.zip"), str(tmp_path / f"{run}-again.zip")]
        subprocess.run([sys.executable, "-c", SAVE, *paths], check=True)
    saved = {path.name: path.read_bytes() for path in tmp_path.iterdir()}
    assert len(set(saved.values())) == 1, sorted(saved)
    assert load_model(tmp_path / "a.zip").q_table.shape[1] == 1296
