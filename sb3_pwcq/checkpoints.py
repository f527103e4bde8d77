"""Checkpoints of a learning run, written at every episode's end, and an exact resume from the last one.

A learning run on a robot takes hours and can be stopped at any moment (a battery swap, the operator's stop
of :mod:`sb3_pwcq.stopping`, a crash). :class:`Checkpointer` is an SB3 callback that writes, when learning
starts and after every learning episode (and its exploitation trial), everything the rest of the run depends
on:

- ``model.zip``: the table and visit counts, the ε and α schedules' progress, the learner's random stream,
  the step and episode counters, the observation the next episode starts from (a reproducible save:
  :meth:`~sb3_pwcq.tabular.TabularAlgorithm.save`);
- ``state.json``: the exploitation protocol's counters and trials, and the env's own state between two
  episodes where the env offers one (``checkpoint_state()``/``restore_checkpoint_state()``, as the simulated
  robot does: its random generator, episode count, battery and grips, and the next episode's start).

What happens to the episode in progress when an operator stops the run (:mod:`sb3_pwcq.stopping`) depends on
whether the env can be put back:

- **An env with a state** (the simulated robot): the interrupted episode is not learned from, and a resumed
  run starts again at the episode that was in progress (after a stop during an exploitation trial, at the
  episode before that trial). In exchange a run resumed in a new process is bit for bit the run that was
  never stopped (the same table, trials and random state): nothing is lost, it is done again exactly.
- **An env without one** (a real robot: the world moved on): the episode in progress ends as truncated (the
  held action's segment bootstraps from the cell it reached, as at a time limit) and a last checkpoint,
  ``episode-000NN-stopped``, keeps everything learned up to the stop, with the episode's exposure row
  (``stopped`` True). The stopped episode counts toward no episode total (its steps come on top of the run's,
  the schedules' horizon stays), and a stopped trial runs again first thing. The resumed run starts a fresh
  episode from the robot's reset, and learning goes on from the same table and schedules.

Layout (``folder`` is ``OUT/checkpoint`` for ``sb3-pwcq train``)::

    run.json            what the run is (written once, before learning starts; see sb3_pwcq.experiment)
    demonstrations.npz  its recording, if any (once)
    latest              the name of the newest complete checkpoint, replaced atomically
    episode-00070/      model.zip, state.json: the newest complete checkpoint (older ones are removed)

A checkpoint folder is complete before it gets its name (written under a temporary name, synced to disk, then
renamed), and ``latest`` names it only after that (synced too), so a power cut at any moment leaves the
previous or the new checkpoint, never a half-written one; should ``latest`` itself be lost, the newest
complete folder is taken.
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFrequencyUnit

from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.learners import load_learner
from sb3_pwcq.protocol import ExploitationTrials
from sb3_pwcq.saving import load_buffer, random_states, restore_random_states, save_buffer, save_learner
from sb3_pwcq.scaleout import replacing
from sb3_pwcq.stopping import OperatorStop
from sb3_pwcq.tabular import TabularAlgorithm

FORMAT = "sb3-pwcq-checkpoint/1"
RUN_FILE, DEMONSTRATIONS_FILE, LATEST_FILE, STATE_FILE = "run.json", "demonstrations.npz", "latest", "state.json"
MODEL_FILE, BUFFER_FILE, RANDOM_FILE = "model.zip", "buffer.npz", "random.npz"


class CheckpointError(ValueError):
    """A checkpoint folder that cannot be resumed (missing, incomplete, or not one of ours)."""


# ----------------------------------------------------------------------------------------------- the run
def write_run(folder: Path, run: dict[str, Any], demonstrations: Demonstrations | None) -> None:
    """Start a checkpoint folder: what the run is (JSON data) and its recording.

    :raises TypeError: if ``run`` is not JSON data (a hyperparameter that is a function, say): a run that
        cannot be written down cannot be resumed
    """
    text = run_text(run)
    folder.mkdir(parents=True, exist_ok=True)
    if demonstrations is not None:
        _sync(demonstrations.save(folder / DEMONSTRATIONS_FILE))  # on disk before the run that names it
    _write_durably(folder / RUN_FILE, text)


def run_text(run: dict[str, Any]) -> str:
    """``run.json``'s text (``TypeError`` if ``run`` is not JSON data: check it before any work)."""
    return json.dumps({"format": FORMAT, "run": run}, indent=1, sort_keys=True) + "\n"


def read_run(folder: Path) -> tuple[dict[str, Any], Demonstrations | None]:
    """What :func:`write_run` wrote.

    :raises CheckpointError: if ``folder`` holds no run of ours
    """
    try:
        record = json.loads((folder / RUN_FILE).read_text())
    except (OSError, ValueError) as error:
        raise CheckpointError(f"{folder} holds no checkpointed run ({error}).") from None
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise CheckpointError(f"{folder / RUN_FILE} is not an sb3-pwcq checkpoint ({FORMAT}).")
    recording = folder / DEMONSTRATIONS_FILE
    return record["run"], Demonstrations.load(recording) if recording.exists() else None


# ----------------------------------------------------------------------------------------------- writing
class Checkpointer(BaseCallback):
    """Writes a checkpoint when learning starts and at learning episodes' ends (after the protocol's trial: put
    it after the :class:`~sb3_pwcq.protocol.ExploitationTrials` in the callback list).

    Where in the episode's end depends on the learner. A tabular one writes at the episode's last step. An
    off-policy deep one (SB3's DQN, SAC, TD3, ours built on them) writes at the end of a rollout whose last step
    ended an episode: the transition is stored and the next observation set then, and what is left of that
    rollout (its gradient steps) is done by :func:`restore_checkpoint`. An on-policy one (PPO) writes at the
    episode's last step with the rollout collected so far and that step in it (:func:`_rollout_with_step`);
    the resumed run collects the rest of that rollout (:func:`_continue_rollout`).

    :param folder: the checkpoint folder (:func:`write_run` started it)
    :param protocol: the exploitation protocol whose counters and trials go into each checkpoint
    :param stop: an operator stop: once it is requested, no episode's checkpoint is written (the episode in
        progress was interrupted); for an env without a state, the stop's own checkpoint is (see the module)
    :param resumed: the run continues from this folder's newest checkpoint (none is written when it starts)
    :param every_steps: learning env steps between two checkpoints at least (0: at every episode end it can)
    :param clock: what the run has spent so far (``{"wall_seconds": ..., "resumed": ...}``), kept in each
        checkpoint's state for the resumed run's summary
    """

    def __init__(
        self,
        folder: Path,
        protocol: ExploitationTrials,
        stop: OperatorStop | None = None,
        resumed: bool = False,
        every_steps: int = 0,
        clock: Callable[[], dict[str, Any]] | None = None,
    ) -> None:
        super().__init__()
        self.folder = Path(folder)
        self.protocol = protocol
        self.stop = stop
        self.resumed = resumed
        self.every_steps = every_steps
        self.clock = clock
        self.written = 0  #: checkpoints written by this callback
        self.last_steps = 0  #: the learner's env steps at the last checkpoint

    def _on_training_start(self) -> None:
        self.last_steps = self.model.num_timesteps
        if not self.resumed:
            self._write()

    def _stopped(self) -> bool:
        return self.stop is not None and self.stop.requested is not None

    def _due(self) -> bool:
        ended = bool(self.locals["dones"][0]) and not self.protocol.abandoned and not self._stopped()
        return ended and self.model.num_timesteps - self.last_steps >= self.every_steps

    def _on_step(self) -> bool:
        if not isinstance(self.model, OffPolicyAlgorithm) and self._due():
            if not isinstance(self.model, OnPolicyAlgorithm):
                self._write()
            elif self.model.rollout_buffer.pos + 1 < self.model.rollout_buffer.buffer_size:
                self._write(step_under_way=self.locals)
            # else the step completes the rollout: its checkpoint comes at the rollout's end
        return not self._stopped()

    def _on_rollout_end(self) -> None:
        if isinstance(self.model, OffPolicyAlgorithm | OnPolicyAlgorithm) and self._due():
            self._write(pending_train=True)

    def _on_training_end(self) -> None:
        if not self._stopped() or _has_state(self.model):
            return
        if isinstance(self.model, TabularAlgorithm):
            self.model.truncate_open_segments()  # a real robot: keep what the interrupted episode taught
        self.protocol.keep_stopped_episode()  # its exposure row; a stopped trial runs again on resume
        self._write("-stopped")

    def _write(
        self, suffix: str = "", pending_train: bool = False, step_under_way: dict[str, Any] | None = None
    ) -> None:
        elapsed = self.clock() if self.clock is not None else {}
        write_checkpoint(self.folder, self.model, self.protocol, suffix, pending_train, elapsed, step_under_way)
        self.written += 1
        self.last_steps = self.model.num_timesteps


def _rollout_with_step(model: OnPolicyAlgorithm, step: dict[str, Any]) -> RolloutBuffer:
    """A copy of an on-policy model's rollout buffer with the step under way added, as SB3's
    ``collect_rollouts`` adds it once the callbacks' ``on_step`` returns (SB3 2.x: discrete actions as a column,
    a time-limit end bootstrapped with the value of its last observation); ``step`` is ``on_step``'s locals."""
    buffer = copy.deepcopy(model.rollout_buffer)
    actions, rewards = step["actions"], np.array(step["rewards"], copy=True)
    if isinstance(model.action_space, spaces.Discrete):
        actions = actions.reshape(-1, 1)
    for index, done in enumerate(step["dones"]):
        info = step["infos"][index]
        if done and info.get("terminal_observation") is not None and info.get("TimeLimit.truncated", False):
            terminal = model.policy.obs_to_tensor(info["terminal_observation"])[0]
            with th.no_grad():
                rewards[index] += model.gamma * model.policy.predict_values(terminal)[0]
    buffer.add(model._last_obs, actions, rewards, model._last_episode_starts, step["values"], step["log_probs"])
    return buffer


def _continue_rollout(model: OnPolicyAlgorithm) -> None:
    """Make the next ``collect_rollouts`` of a resumed on-policy model fill the rest of the rollout its
    checkpoint held (instead of starting a new one), then collect as SB3 does."""
    start = model.rollout_buffer.pos

    def rest_of_rollout(env: Any, callback: BaseCallback, rollout_buffer: RolloutBuffer, n_rollout_steps: int) -> bool:
        del model.collect_rollouts  # once: from the next rollout on, SB3's own
        rollout_buffer.reset = lambda: None  # keep what the checkpoint held
        try:
            return type(model).collect_rollouts(model, env, callback, rollout_buffer, n_rollout_steps - start)
        finally:
            del rollout_buffer.reset

    model.collect_rollouts = rest_of_rollout


def checkpoint_name(protocol: ExploitationTrials) -> str:
    return f"episode-{protocol.learning_episodes:05d}"


def latest_name(folder: Path) -> str | None:
    """The newest complete checkpoint's name (``latest``; if that was lost, the newest complete folder), or None."""
    with contextlib.suppress(OSError):
        name = (folder / LATEST_FILE).read_text().strip()
        if name and (folder / name / STATE_FILE).is_file():
            return name
    complete = sorted(path.name for path in folder.glob("episode-*") if (path / STATE_FILE).is_file())
    return complete[-1] if complete else None


def write_checkpoint(
    folder: Path,
    model: BaseAlgorithm,
    protocol: ExploitationTrials,
    suffix: str = "",
    pending_train: bool = False,
    elapsed: dict[str, Any] | None = None,
    step_under_way: dict[str, Any] | None = None,
) -> Path:
    """Write one checkpoint of ``model`` and make it the newest; returns its folder.

    :param suffix: added to the name (``-stopped``: an operator's stop on an env without a state)
    :param pending_train: the rollout the checkpoint ends still has its gradient steps to take (SB3's
        off-policy learners: :func:`restore_checkpoint` takes them)
    :param elapsed: what the run has spent so far (JSON data), for the resumed run's summary
    :param step_under_way: an on-policy model's ``on_step`` locals at an episode's end: the checkpoint holds the
        rollout with that step in it, and the observation after it
    """
    name = checkpoint_name(protocol) + suffix
    final = folder / name
    partial = folder / f".{name}.{os.getpid()}.partial"
    for stray in folder.glob(".episode-*.partial"):  # left by a process that died while writing
        shutil.rmtree(stray, ignore_errors=True)
    partial.mkdir(parents=True)
    if step_under_way is None:
        save_learner(model, partial / MODEL_FILE)
    else:  # the model as SB3 leaves it once the step is stored: its next observation is the step's
        before = model._last_obs, model._last_episode_starts
        buffer = _rollout_with_step(model, step_under_way)
        model._last_obs, model._last_episode_starts = step_under_way["new_obs"], step_under_way["dones"]
        try:
            save_learner(model, partial / MODEL_FILE)
        finally:
            model._last_obs, model._last_episode_starts = before
    files = [partial / MODEL_FILE]
    if isinstance(model, OffPolicyAlgorithm):
        files.append(save_buffer(model.replay_buffer, partial / BUFFER_FILE))
    if isinstance(model, OnPolicyAlgorithm):
        files.append(save_buffer(model.rollout_buffer if step_under_way is None else buffer, partial / BUFFER_FILE))
    random_data, random_arrays = random_states(model)
    np.savez(partial / RANDOM_FILE, **random_arrays)
    files.append(partial / RANDOM_FILE)
    state = {
        "format": FORMAT,
        **protocol.state(),
        # what watches the trials too (the exposure counts), so that a resumed run goes on with its rows
        "observers": [observer.state() for observer in protocol.observers if hasattr(observer, "state")],
        "env": _env_state(model),
        "random": random_data,
        "pending_train": pending_train,
        "num_timesteps": int(model.num_timesteps),
        "elapsed": elapsed or {},
    }
    (partial / STATE_FILE).write_text(json.dumps(state, indent=1, sort_keys=True) + "\n")
    for path in (*files, partial / STATE_FILE, partial):
        _sync(path)
    if final.exists():  # left by a crash between the rename and `latest`: `latest` does not name it
        shutil.rmtree(final)
    partial.rename(final)
    _sync(folder)
    _write_durably(folder / LATEST_FILE, name + "\n")
    for old in folder.glob("episode-*"):
        if old.name != name:
            shutil.rmtree(old, ignore_errors=True)
    return final


def _has_state(model: BaseAlgorithm) -> bool:
    """Whether the learning env can be put back (``checkpoint_state``/``restore_checkpoint_state``)."""
    return model.get_env().has_attr("checkpoint_state")


def _env_state(model: BaseAlgorithm) -> Any:
    """The learning env's ``checkpoint_state()``, or None for an env that has none."""
    return model.get_env().env_method("checkpoint_state", indices=[0])[0] if _has_state(model) else None


def _write_durably(path: Path, text: str) -> None:
    """:func:`~sb3_pwcq.scaleout.write_text_atomically`, with the new file and its folder synced to disk."""
    with replacing(path) as temporary:
        temporary.write_text(text)
        _sync(temporary)
    _sync(path.parent)


def _sync(path: Path) -> None:
    """Flush a file or folder to the disk (a power cut after a rename must not leave an empty file)."""
    descriptor = os.open(path, os.O_RDONLY)
    try:
        with contextlib.suppress(OSError):  # some filesystems cannot sync a folder
            os.fsync(descriptor)
    finally:
        os.close(descriptor)


# ----------------------------------------------------------------------------------------------- resuming
def restore_checkpoint(
    folder: Path,
    env: gym.Env,
    protocol: ExploitationTrials,
    load: Callable[..., BaseAlgorithm] = load_learner,
) -> BaseAlgorithm:
    """The model of the newest checkpoint in ``folder``, on ``env`` (a fresh env of the run's, with its
    wrappers), with its buffer, every random stream, the env and ``protocol`` put back to where they were:
    ``model.learn(..., reset_num_timesteps=False)`` then goes on as the run would have.

    :param load: loads the checkpoint's ``model.zip`` on ``env`` (``load(path, env=env, force_reset=False)``;
        default: any learner's :func:`~sb3_pwcq.learners.load_learner`)
    :raises CheckpointError: if there is no complete checkpoint
    """
    name = latest_name(folder)
    if name is None:
        raise CheckpointError(f"{folder} has no complete checkpoint yet: the run stopped before learning began.")
    saved = folder / name
    state = json.loads((saved / STATE_FILE).read_text())
    model = load(saved / MODEL_FILE, env=env, force_reset=False)
    if (saved / BUFFER_FILE).exists():
        on_policy = isinstance(model, OnPolicyAlgorithm)
        load_buffer(model.rollout_buffer if on_policy else model.replay_buffer, saved / BUFFER_FILE)
    venv = model.get_env()
    first_observation = venv.reset()  # the wrappers (time limit, monitor) must see a reset before a step
    if state["env"] is None:  # a real robot: the resumed run starts a fresh episode from the robot's reset
        model._last_obs = first_observation
        if hasattr(model, "_last_episode_starts"):
            model._last_episode_starts = np.ones((venv.num_envs,), dtype=bool)
    else:
        venv.env_method("restore_checkpoint_state", state["env"], indices=[0])
    protocol.restore(state)
    stateful = [observer for observer in protocol.observers if hasattr(observer, "restore")]
    for observer, observer_state in zip(stateful, state.get("observers", []), strict=False):
        observer.restore(observer_state)
    if "random" in state:  # loading reseeded every stream with the model's seed
        with np.load(saved / RANDOM_FILE, allow_pickle=False) as arrays:
            restore_random_states(model, state["random"], dict(arrays))
    if state.get("pending_train"):
        finish_rollout(model)
    elif isinstance(model, OnPolicyAlgorithm) and model.rollout_buffer.pos > 0:
        _continue_rollout(model)
    return model


def checkpoint_elapsed(folder: Path) -> dict[str, Any]:
    """What the run had spent at its newest checkpoint (``Checkpointer``'s ``clock``), or nothing."""
    name = latest_name(folder)
    if name is None:
        return {}
    return json.loads((folder / name / STATE_FILE).read_text()).get("elapsed", {})


def finish_rollout(model: BaseAlgorithm) -> None:
    """What SB3's ``learn`` does after the rollout a checkpoint ended, before it collects the next one: the
    off-policy learners' gradient steps (as in its loop), PPO's update of the rollout it holds."""
    logger, model._logger = getattr(model, "_logger", None), Logger(folder=None, output_formats=[])
    try:  # train() logs; learn() sets the run's own logger up again
        if isinstance(model, OnPolicyAlgorithm):
            model.train()
            return
        if model.train_freq.unit != TrainFrequencyUnit.STEP:
            raise CheckpointError("A checkpointed off-policy run needs train_freq in steps.")
        if model.num_timesteps > 0 and model.num_timesteps > model.learning_starts:
            gradient_steps = model.gradient_steps if model.gradient_steps >= 0 else model.train_freq.frequency
            if gradient_steps > 0:
                model.train(batch_size=model.batch_size, gradient_steps=gradient_steps)
    finally:
        if logger is not None:
            model._logger = logger


def remove_checkpoints(folder: Path) -> None:
    """Remove a finished run's checkpoint folder (its outputs supersede it)."""
    shutil.rmtree(folder, ignore_errors=True)
