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
  ``episode-000NN-stopped``, keeps everything learned up to the stop. The resumed run starts a fresh episode
  from the robot's reset, and learning goes on from the same table and schedules.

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
import json
import os
import shutil
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback

from sb3_pwcq.algorithms import load_model
from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.protocol import ExploitationTrial, ExploitationTrials
from sb3_pwcq.scaleout import replacing
from sb3_pwcq.stopping import OperatorStop
from sb3_pwcq.tabular import TabularAlgorithm

FORMAT = "sb3-pwcq-checkpoint/1"
RUN_FILE, DEMONSTRATIONS_FILE, LATEST_FILE, STATE_FILE = "run.json", "demonstrations.npz", "latest", "state.json"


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
    """Writes a checkpoint when learning starts and after every learning episode's end (after the protocol's
    trial: put it after the :class:`~sb3_pwcq.protocol.ExploitationTrials` in the callback list).

    :param folder: the checkpoint folder (:func:`write_run` started it)
    :param protocol: the exploitation protocol whose counters and trials go into each checkpoint
    :param stop: an operator stop: once it is requested, no episode's checkpoint is written (the episode in
        progress was interrupted); for an env without a state, the stop's own checkpoint is (see the module)
    :param resumed: the run continues from this folder's newest checkpoint (none is written when it starts)
    """

    def __init__(
        self, folder: Path, protocol: ExploitationTrials, stop: OperatorStop | None = None, resumed: bool = False
    ) -> None:
        super().__init__()
        self.folder = Path(folder)
        self.protocol = protocol
        self.stop = stop
        self.resumed = resumed
        self.written = 0  #: checkpoints written by this callback

    def _on_training_start(self) -> None:
        if not self.resumed:
            self._write()

    def _on_step(self) -> bool:
        stopped = self.stop is not None and self.stop.requested is not None
        if self.locals["dones"][0] and not self.protocol.abandoned and not stopped:
            self._write()
        return not stopped

    def _on_training_end(self) -> None:
        if self.stop is None or self.stop.requested is None or _has_state(self.model):
            return
        self.model.truncate_open_segments()  # a real robot: keep what the interrupted episode taught
        self._write("-stopped")

    def _write(self, suffix: str = "") -> None:
        write_checkpoint(self.folder, self.model, self.protocol, suffix)
        self.written += 1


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


def write_checkpoint(folder: Path, model: TabularAlgorithm, protocol: ExploitationTrials, suffix: str = "") -> Path:
    """Write one checkpoint of ``model`` and make it the newest; returns its folder.

    :param suffix: added to the name (``-stopped``: an operator's stop on an env without a state)
    """
    name = checkpoint_name(protocol) + suffix
    final = folder / name
    partial = folder / f".{name}.{os.getpid()}.partial"
    for stray in folder.glob(".episode-*.partial"):  # left by a process that died while writing
        shutil.rmtree(stray, ignore_errors=True)
    partial.mkdir(parents=True)
    model.save(partial / "model.zip")
    state = {
        "format": FORMAT,
        "learning_episodes": protocol.learning_episodes,
        "trials": [trial.as_row() for trial in protocol.trials],
        # what watches the trials too (the exposure counts), so that a resumed run goes on with its rows
        "observers": [observer.state() for observer in protocol.observers if hasattr(observer, "state")],
        "env": _env_state(model),
    }
    (partial / STATE_FILE).write_text(json.dumps(state, indent=1, sort_keys=True) + "\n")
    for path in (partial / "model.zip", partial / STATE_FILE, partial):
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


def _has_state(model: TabularAlgorithm) -> bool:
    """Whether the learning env can be put back (``checkpoint_state``/``restore_checkpoint_state``)."""
    return model.get_env().has_attr("checkpoint_state")


def _env_state(model: TabularAlgorithm) -> Any:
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
def restore_checkpoint(folder: Path, env: gym.Env, protocol: ExploitationTrials) -> TabularAlgorithm:
    """The model of the newest checkpoint in ``folder``, on ``env`` (a fresh env of the run's id), with the env
    and ``protocol`` put back to where they were: ``model.learn(..., reset_num_timesteps=False)`` then goes on
    as the run would have.

    :raises CheckpointError: if there is no complete checkpoint
    """
    name = latest_name(folder)
    if name is None:
        raise CheckpointError(f"{folder} has no complete checkpoint yet: the run stopped before learning began.")
    state = json.loads((folder / name / STATE_FILE).read_text())
    model = load_model(folder / name / "model.zip", env=env, force_reset=False)
    venv = model.get_env()
    first_observation = venv.reset()  # the wrappers (time limit, monitor) must see a reset before a step
    if state["env"] is None:  # a real robot: the resumed run starts a fresh episode from the robot's reset
        model._last_obs = first_observation
    else:
        venv.env_method("restore_checkpoint_state", state["env"], indices=[0])
    protocol.learning_episodes = state["learning_episodes"]
    protocol.trials = [ExploitationTrial(**row) for row in state["trials"]]
    stateful = [observer for observer in protocol.observers if hasattr(observer, "restore")]
    for observer, observer_state in zip(stateful, state.get("observers", []), strict=False):
        observer.restore(observer_state)
    return model


def remove_checkpoints(folder: Path) -> None:
    """Remove a finished run's checkpoint folder (its outputs supersede it)."""
    shutil.rmtree(folder, ignore_errors=True)
