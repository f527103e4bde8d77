"""What a checkpoint and a run's outputs write of a model, for every learner (tabular or SB3's deep ones), in
formats that need no pickle and give the same bytes for the same model:

- :func:`save_model`: SB3's ``save`` made reproducible (the zip canonical, what describes only one ``learn()``
  call left out), so that a run resumed from a checkpoint writes the very ``model.zip`` of the run that never
  stopped;
- :func:`save_buffer` / :func:`load_buffer`: an off-policy model's replay buffer (and a recording's second
  buffer) as the arrays it holds, in a ``.npz``;
- :func:`random_states` / :func:`restore_random_states`: every random stream a learner draws from (torch's,
  numpy's and Python's global ones, the action space's, a model's own), as JSON data and arrays.
"""

from __future__ import annotations

import io
import json
import pathlib
import random
import re
import zipfile
from collections.abc import Iterable
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.save_util import open_path

#: attributes that describe one ``learn()`` call, not the model: never saved. SB3 rebuilds each of them when
#: ``learn()`` starts (the episode windows start empty after a load).
RUN_BOOKKEEPING = (
    "start_time",
    "_num_timesteps_at_start",
    "ep_info_buffer",  # Monitor's episode records carry wall-clock times
    "ep_success_buffer",
)
#: the date every entry of a saved model carries (ZIP's earliest), so that saving is reproducible
ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_ADDRESS = re.compile(r" at 0x[0-9a-f]+>")


def save_model(
    model: BaseAlgorithm,
    path: str | pathlib.Path | io.BufferedIOBase,
    exclude: Iterable[str] | None = None,
    include: Iterable[str] | None = None,
) -> None:
    """SB3's ``model.save(path)``, reproducibly: the same model gives the same bytes whenever and in whichever
    process it is saved (:func:`canonical_archive`; :data:`RUN_BOOKKEEPING` left out). The file loads with the
    model's class as SB3's own does."""
    archive = io.BytesIO()
    BaseAlgorithm.save(model, archive, exclude=[*RUN_BOOKKEEPING, *(exclude or ())], include=include)
    file = open_path(path, "w", verbose=0, suffix="zip")
    try:
        file.write(canonical_archive(archive.getvalue()))
    finally:
        if isinstance(path, str | pathlib.Path):
            file.close()


def canonical_archive(archive: bytes) -> bytes:
    """SB3's zip ``archive`` made canonical: every entry dated :data:`ZIP_DATE` (SB3 stamps some with the time
    of saving), and the ``data`` entry's JSON with sorted keys (SB3 writes the model's attributes in the order
    they were set, which a loaded model does not repeat) and without memory addresses (see
    :func:`_without_addresses`); names, order of entries and contents are kept."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(archive)) as source, zipfile.ZipFile(out, "w") as target:
        for info in source.infolist():
            content = source.read(info.filename)
            if info.filename == "data":  # SB3's own layout (indent 4), keys sorted
                content = json.dumps(_without_addresses(json.loads(content)), indent=4, sort_keys=True).encode()
            fixed = zipfile.ZipInfo(info.filename, ZIP_DATE)
            fixed.compress_type, fixed.external_attr = info.compress_type, info.external_attr
            target.writestr(fixed, content)
    return out.getvalue()


def _without_addresses(data: Any) -> Any:
    """SB3's JSON of the saved attributes without memory addresses: beside each cloudpickled object (its
    ``:serialized:`` entry, the only one SB3 reads back) it writes the ``repr`` of the object's attributes for
    a human reader, and a ``repr`` such as ``<function f at 0x7f...>`` changes from process to process."""
    if isinstance(data, dict):
        return {key: _without_addresses(value) for key, value in data.items()}
    if isinstance(data, list):
        return [_without_addresses(value) for value in data]
    return _ADDRESS.sub(">", data) if isinstance(data, str) else data


def save_learner(model: BaseAlgorithm, path: pathlib.Path) -> None:
    """``model.save(path)`` for a class that saves reproducibly itself (the tabular algorithms), else
    :func:`save_model`."""
    if getattr(model, "saves_reproducibly", False):
        model.save(path)
    else:
        save_model(model, path)


# ----------------------------------------------------------------------------------------------- buffers
def buffer_arrays(buffer: ReplayBuffer, prefix: str = "") -> dict[str, np.ndarray]:
    """Every array a replay buffer holds, its position and whether it is full; a second buffer it keeps (the
    recording of :class:`~sb3_pwcq.deep.DemoReplayBuffer`) under ``demos.``."""
    arrays = {f"{prefix}{name}": value for name, value in vars(buffer).items() if isinstance(value, np.ndarray)}
    arrays[f"{prefix}pos"] = np.array(buffer.pos)
    arrays[f"{prefix}full"] = np.array(buffer.full)
    second = getattr(buffer, "demos", None)
    if isinstance(second, ReplayBuffer):
        arrays.update(buffer_arrays(second, f"{prefix}demos."))
    return arrays


def save_buffer(buffer: ReplayBuffer, path: pathlib.Path) -> pathlib.Path:
    """The buffer's arrays (:func:`buffer_arrays`) in an uncompressed ``.npz`` (no pickle)."""
    with path.open("wb") as handle:
        np.savez(handle, **buffer_arrays(buffer))
    return path


def load_buffer(buffer: ReplayBuffer, path: pathlib.Path) -> None:
    """Put what :func:`save_buffer` wrote into ``buffer``, a buffer of the same model made afresh (the same
    sizes and spaces); the recording's part is rebuilt from its arrays."""
    with np.load(path, allow_pickle=False) as saved:
        arrays = dict(saved)
    _fill(buffer, arrays, "")


def _fill(buffer: ReplayBuffer, arrays: dict[str, np.ndarray], prefix: str) -> None:
    for name, value in vars(buffer).copy().items():
        key = prefix + name
        if isinstance(value, np.ndarray):
            if key not in arrays or arrays[key].shape != value.shape:
                raise ValueError(f"The saved buffer's {key} does not fit this model's buffer: not the same run.")
            setattr(buffer, name, arrays[key].astype(value.dtype, copy=True))
    buffer.pos, buffer.full = int(arrays[prefix + "pos"]), bool(arrays[prefix + "full"])
    if hasattr(buffer, "generator_ready"):  # a rollout buffer: its arrays are back in their collected shape
        buffer.generator_ready = False
    if f"{prefix}demos.pos" in arrays:
        size = int(arrays[f"{prefix}demos.rewards"].shape[0])
        second = ReplayBuffer(
            size,
            buffer.observation_space,
            buffer.action_space,
            buffer.device,
            n_envs=1,
            handle_timeout_termination=buffer.handle_timeout_termination,
        )
        _fill(second, arrays, f"{prefix}demos.")
        buffer.demos = second


# ----------------------------------------------------------------------------------------------- random streams
def random_states(model: BaseAlgorithm) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Every random stream a learner draws from: JSON data (Python's, the action space's, a model's own
    ``_rng`` generator) and arrays (torch's and numpy's global states)."""
    kind, keys, position, has_gauss, gauss = np.random.get_state()
    version, internal, python_gauss = random.getstate()
    own = getattr(model, "_rng", None)
    data = {
        "numpy": {"kind": kind, "position": int(position), "has_gauss": int(has_gauss), "gauss": float(gauss)},
        "python": [version, list(internal), python_gauss],
        "action_space": model.action_space.np_random.bit_generator.state,
        "model": own.bit_generator.state if isinstance(own, np.random.Generator) else None,
    }
    return data, {"torch": torch.get_rng_state().numpy(), "numpy_keys": np.asarray(keys)}


def restore_random_states(model: BaseAlgorithm, data: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Put back what :func:`random_states` took (loading a model reseeds every stream with its seed)."""
    torch.set_rng_state(torch.from_numpy(np.array(arrays["torch"], dtype=np.uint8)))
    numpy = data["numpy"]
    np.random.set_state(
        (numpy["kind"], np.asarray(arrays["numpy_keys"]), numpy["position"], numpy["has_gauss"], numpy["gauss"])
    )
    version, internal, gauss = data["python"]
    random.setstate((version, tuple(internal), gauss))
    model.action_space.np_random.bit_generator.state = data["action_space"]
    if data.get("model") is not None:
        model._rng.bit_generator.state = data["model"]
