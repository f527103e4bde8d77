"""A greedy policy without torch: export a trained model to ``.npz``, run it with numpy alone. This module
holds the tables' format; a deep learner's (its network, :mod:`sb3_pwcq.network_policy`) is read by the same
:func:`load`.

On the machine that trained the model (torch, Stable-Baselines3, gymnasium)::

    model.export_policy("policy.npz")  # or: sb3-pwcq export results/pwcqlb-s0/model.zip

On the robot, where numpy is all there is::

    from sb3_pwcq.deploy import load

    policy = load("policy.npz")
    action, _ = policy.predict(observation)  # what model.predict(observation, deterministic=True) returned

Importing this module imports neither torch nor Stable-Baselines3 nor gymnasium (nor ``sb3_pwcq_envs``); the
cells come from :mod:`sb3_pwcq.cells`, the very code the model's grid runs. ``predict`` returns what the
model's ``predict(observation, deterministic=True)`` returns, action for action: the same dtype (int64),
the same shape for one observation (no batch axis; 0-d for a ``Discrete`` action space) and for a batch,
the same ``ValueError`` for an observation of the wrong shape or a NaN/inf one, the same ``IndexError`` for
a ``Discrete`` observation beyond the table.

A ``model.zip`` is SB3's format, which unpickles (cloudpickle) parts of the model when loaded: a file from
an untrusted source can run code. The policy file holds numeric and string arrays only and is read with
``np.load(path, allow_pickle=False)``: loading it runs nothing.

File format (``.npz``, written with ``np.savez``):

- ``meta``: a JSON string, ``{"format": "sb3-pwcq-policy", "version": 1, "algorithm": ..., "env_id": ...,
  "sb3_pwcq_version": ..., "observation_space": ..., "action_space": ..., "cell_kind": ..., "greedy_rule":
  ...}``, the spaces described as plain JSON, ``cell_kind`` one of :data:`sb3_pwcq.cells.CELL_KINDS`,
  ``greedy_rule`` the policy's tie-break settings (for reading only: ``greedy_index`` applies them);
- ``observation_shape`` (int64): the shape of one observation, which tells one observation from a batch as
  SB3 does;
- ``grid_shape`` (int64): the number of cells per dimension; ``grid_offset`` (int64): each dimension's start
  (discrete observations; empty for a Box); ``grid_edges`` (float64): a Box grid's edges, dimension after
  dimension, ``grid_shape[d] + 1`` each (empty for discrete observations);
- ``action_nvec``, ``action_start`` (int64): the action codec, one entry per actuator (one for ``Discrete``):
  a table index is the C-order ravel of the actuators' indices, the env action those indices plus
  ``action_start``;
- ``greedy_index`` (int64, one per cell): the table action index the model's greedy policy takes in that
  cell. It is the tie rule's data, precomputed: ``tie_break``, ``tie_tolerance``, ``uninformed_action`` and
  ``greedy_pessimism`` depend on the cell alone (its Q-values, visit counts, demonstrated actions), so their
  result per cell is the whole of what ``predict(deterministic=True)`` consults;
- ``q_table`` (float64, cells × actions): the Q-table, for inspection (``predict`` does not read it).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sb3_pwcq.cells import BOX, CELL_KINDS, INDEX, CellMap
from sb3_pwcq.network_policy import FORMAT_NAME as NETWORK_FORMAT
from sb3_pwcq.network_policy import FORMAT_VERSION as NETWORK_VERSION
from sb3_pwcq.network_policy import NetworkPolicy, from_arrays
from sb3_pwcq.npz_files import read_field, read_meta

FORMAT_NAME, FORMAT_VERSION = "sb3-pwcq-policy", 1
INT_FIELDS = ("observation_shape", "grid_shape", "grid_offset", "action_nvec", "action_start", "greedy_index")
FLOAT_FIELDS = ("grid_edges", "q_table")
FIELDS = ("meta", *INT_FIELDS, *FLOAT_FIELDS)
#: the policy's settings that decide its greedy choice (recorded in ``meta``; ``greedy_index`` applies them)
GREEDY_RULE = (
    "tie_break",
    "tie_tolerance",
    "uninformed_action",
    "uninformed_margin",
    "uninformed_min_updates",
    "greedy_pessimism",
)


class PolicyFormatError(ValueError):
    """A policy file is not an exported sb3-pwcq policy, or is damaged."""


class GreedyPolicy:
    """An exported greedy policy: observation → cell → the action the model took there.

    :param cell_map: the observation → cell map of the model's grid
    :param observation_shape: the shape of one observation
    :param greedy_index: per cell, the table action index the greedy policy takes
    :param action_nvec: the number of values of each actuator (one entry for a ``Discrete`` action space)
    :param action_start: each actuator's first value
    :param multi: whether an action is an array of actuators (``MultiDiscrete``, ``MultiBinary``) rather than
        one integer (``Discrete``)
    :param q_table: the Q-table (for inspection)
    :param meta: the file's metadata (algorithm, env id, spaces, tie rule)
    """

    def __init__(
        self,
        cell_map: CellMap,
        observation_shape: tuple[int, ...],
        greedy_index: np.ndarray,
        action_nvec: np.ndarray,
        action_start: np.ndarray,
        multi: bool,
        q_table: np.ndarray | None = None,
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        self.cell_map = cell_map
        self.observation_shape = tuple(int(n) for n in observation_shape)
        self.greedy_index = np.asarray(greedy_index, dtype=np.int64)
        self.q_table = q_table
        self.meta = dict(meta or {})
        # The codec's decoding (sb3_pwcq.grid.ActionCodec.to_env), done once per cell: predict is then one lookup.
        actuators = np.stack(np.unravel_index(self.greedy_index, np.asarray(action_nvec, dtype=np.int64)), axis=1)
        env_actions = (actuators + np.asarray(action_start, dtype=np.int64)).astype(np.int64, copy=False)
        self._greedy_actions = env_actions if multi else env_actions[:, 0]

    @property
    def n_states(self) -> int:
        """The number of cells of the grid."""
        return len(self.greedy_index)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The greedy action(s), as the model's ``predict(observation, deterministic=True)`` returns them.

        :param observation: one observation, or a batch of them (a first axis more)
        :param state: returned as given (SB3's recurrent-policy argument; a table has no state)
        :param episode_start: ignored (SB3's signature)
        :param deterministic: must be True: the file holds the greedy policy, not the exploration
        :return: the action(s) in the env's format (int64; no batch axis for one observation) and ``state``
        :raises ValueError: on an observation of the wrong shape, a NaN/inf Box observation, a ``MultiDiscrete`` or
            ``MultiBinary`` one outside its space, or ``deterministic=False``
        :raises IndexError: on a ``Discrete`` observation beyond the table (as the model's ``predict``)
        """
        if not deterministic:
            raise ValueError(
                "An exported policy is the greedy one only: call predict(observation) (deterministic=True); "
                "exploration belongs to the model that learns."
            )
        cells, vectorized = self._cells(observation)
        actions = self._greedy_actions[cells]
        return (actions if vectorized else actions.squeeze(axis=0)), state

    def __call__(self, observation: Any) -> np.ndarray:
        """``predict(observation)[0]``: the greedy action(s) alone."""
        return self.predict(observation)[0]

    def _cells(self, observation: Any) -> tuple[np.ndarray, bool]:
        """Cells of a single or batched observation, and whether it was batched (SB3's shape rules)."""
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise ValueError(  # the check SB3's predict makes, for the same mistake
                "predict() was given a tuple (observation, info), as gymnasium's env.reset() returns: pass the "
                "observation alone, `obs, info = env.reset()`."
            )
        obs = np.asarray(observation)
        vectorized = _is_batch(obs.shape, self.observation_shape)
        return self.cell_map.cells(obs if vectorized else obs[None]), vectorized


def _is_batch(shape: tuple[int, ...], single: tuple[int, ...]) -> bool:
    """Whether an observation of ``shape`` is a batch of observations of shape ``single``, as SB3's
    ``is_vectorized_observation`` decides for the spaces a table holds.

    :raises ValueError: if it is neither one observation nor a batch of them
    """
    if shape == single:
        return False
    if len(shape) == len(single) + 1 and shape[1:] == single:
        return True
    batch = "(n_env" + "".join(f", {n}" for n in single) + ")"
    raise ValueError(
        f"Error: Unexpected observation shape {shape} for this policy, please use {single} or {batch} for the "
        "observation shape."
    )


# ----------------------------------------------------------------------------- writing
def export_policy(model: Any, path: str | Path) -> Path:
    """Write ``model``'s greedy policy as a numpy-only ``.npz`` (the module's format).

    :param model: a trained :class:`~sb3_pwcq.tabular.TabularAlgorithm` (any of the five)
    :param path: the file to write; ``.npz`` is appended if the name lacks it, as ``np.savez`` does
    :return: the path written
    """
    import sb3_pwcq

    policy = model.policy
    cell_map, codec = policy.grid.cell_map, policy.codec
    greedy_index = policy.greedy_indices(np.arange(policy.grid.n_states, dtype=np.int64))
    meta = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "algorithm": type(model).__name__,
        "env_id": model.env_id,
        "sb3_pwcq_version": sb3_pwcq.__version__,
        "observation_space": _space_description(model.observation_space),
        "action_space": _space_description(model.action_space),
        "cell_kind": cell_map.kind,
        "greedy_rule": {name: getattr(policy, name) for name in GREEDY_RULE},
    }
    path = Path(path)
    np.savez(
        path,
        meta=np.array(json.dumps(meta)),
        observation_shape=np.array(model.observation_space.shape, dtype=np.int64),
        grid_shape=np.array(cell_map.shape, dtype=np.int64),
        grid_offset=cell_map.offset.reshape(-1),
        grid_edges=np.concatenate([np.zeros(0), *cell_map.edges]),
        action_nvec=codec.nvec.astype(np.int64),
        action_start=codec.start.astype(np.int64),
        greedy_index=greedy_index,
        q_table=np.array(policy.q_values, dtype=np.float64),
    )
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def _space_description(space: Any) -> dict[str, Any]:
    """A plain-JSON description of a space (the demonstrations' one, and ``MultiBinary``)."""
    from gymnasium import spaces

    from sb3_pwcq.demonstrations import space_to_json

    if isinstance(space, spaces.MultiBinary):
        return {"type": "MultiBinary", "n": np.asarray(space.n).tolist()}
    return space_to_json(space)


# ----------------------------------------------------------------------------- reading
def load(path: str | Path) -> GreedyPolicy | NetworkPolicy:
    """Read a policy file written by ``sb3-pwcq export``: a table's (:func:`export_policy`, this module's
    format) or a deep learner's (:func:`sb3_pwcq.network_policy.export_network`).

    :param path: the ``.npz`` file
    :return: the greedy policy, or the deep learner's deterministic one
    :raises PolicyFormatError: if the file is not an exported sb3-pwcq policy of this format version, or is damaged
    """
    network = _network_meta(path)
    if network is not None:
        arrays = _read_arrays(path, everything=True)
        meta = read_meta(
            arrays.pop("meta"), path, NETWORK_FORMAT, NETWORK_VERSION, "an exported policy", PolicyFormatError
        )
        try:
            return from_arrays(meta, arrays, path)
        except ValueError as error:
            raise PolicyFormatError(str(error)) from None
    arrays = _read_arrays(path)
    meta = _read_meta(arrays.pop("meta"), path)
    _check_consistent(meta, arrays, path)
    kind = meta["cell_kind"]
    sizes = arrays["grid_shape"].tolist()
    edges = np.split(arrays["grid_edges"], np.cumsum([n + 1 for n in sizes])[:-1]) if kind == BOX else None
    cell_map = CellMap(kind, sizes, offset=arrays["grid_offset"], edges=edges)
    return GreedyPolicy(
        cell_map,
        tuple(arrays["observation_shape"].tolist()),
        arrays["greedy_index"],
        arrays["action_nvec"],
        arrays["action_start"],
        multi=meta["action_space"].get("type") != "Discrete",
        q_table=arrays["q_table"],
        meta=meta,
    )


def _network_meta(path: str | Path) -> str | None:
    """The format a deep learner's file names in its ``meta`` (None for any other file)."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            meta = json.loads(str(archive["meta"]))
    except Exception:  # not ours, or damaged: the table format's reading says what is wrong
        return None
    return meta.get("format") if isinstance(meta, dict) and meta.get("format") == NETWORK_FORMAT else None


def _read_arrays(path: str | Path, everything: bool = False) -> dict[str, np.ndarray]:
    """Every field of the file (the table format's, or all with ``everything``), read without pickle."""
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as error:
        raise PolicyFormatError(f"{path} is not a readable .npz file: {error}") from error
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise PolicyFormatError(f"{path} holds a single array, not an exported sb3-pwcq policy (.npz).")
    with archive:
        names = archive.files if everything else FIELDS
        missing = [name for name in names if name not in archive.files]
        if missing:
            raise PolicyFormatError(f"{path} lacks the field(s) {missing}; is it an exported sb3-pwcq policy?")
        return {name: read_field(archive, name, path, PolicyFormatError) for name in names}


def _read_meta(raw: np.ndarray, path: str | Path) -> dict[str, Any]:
    meta = read_meta(raw, path, FORMAT_NAME, FORMAT_VERSION, "an exported sb3-pwcq policy", PolicyFormatError)
    if meta.get("cell_kind") not in CELL_KINDS or not isinstance(meta.get("action_space"), dict):
        raise PolicyFormatError(f"{path}: damaged metadata (cell_kind, action_space): {meta!r:.120}")
    return meta


def _check_consistent(meta: dict[str, Any], arrays: dict[str, np.ndarray], path: str | Path) -> None:
    """The fields' dtypes and shapes agree with each other (a damaged or hand-edited file is refused here,
    not by a confusing error in ``predict``)."""

    def require(ok: bool, problem: str) -> None:
        if not ok:
            raise PolicyFormatError(f"{path}: {problem}.")

    for name in INT_FIELDS:
        require(arrays[name].dtype.kind in "iu", f"field '{name}' has dtype {arrays[name].dtype}, expected integers")
    for name in FLOAT_FIELDS:
        require(arrays[name].dtype.kind == "f", f"field '{name}' has dtype {arrays[name].dtype}, expected floats")
    for name in (*INT_FIELDS, "grid_edges"):
        require(arrays[name].ndim == 1, f"field '{name}' has shape {arrays[name].shape}, expected one axis")
    sizes, nvec = arrays["grid_shape"], arrays["action_nvec"]
    require(len(sizes) > 0 and bool(np.all(sizes >= 1)), f"grid_shape {sizes.tolist()} must be positive sizes")
    require(len(nvec) > 0 and bool(np.all(nvec >= 1)), f"action_nvec {nvec.tolist()} must be positive sizes")
    require(len(arrays["action_start"]) == len(nvec), "action_start and action_nvec differ in length")
    n_states, n_actions = math.prod(sizes.tolist()), math.prod(nvec.tolist())
    greedy, q_table = arrays["greedy_index"], arrays["q_table"]
    require(greedy.shape == (n_states,), f"greedy_index has {len(greedy)} entries for a grid of {n_states} cells")
    require(bool(np.all((greedy >= 0) & (greedy < n_actions))), f"greedy_index lies outside the {n_actions} actions")
    expected = (n_states, n_actions)
    require(q_table.shape == expected, f"q_table has shape {q_table.shape}, expected {expected}")
    if meta["action_space"].get("type") == "Discrete":
        require(len(nvec) == 1, f"a Discrete action space has one actuator, action_nvec has {len(nvec)}")
    _check_grid(meta["cell_kind"], arrays, require)


def _check_grid(kind: str, arrays: dict[str, np.ndarray], require: Any) -> None:
    """The grid's fields agree with its kind and with the shape of one observation."""
    sizes, offset, edges = arrays["grid_shape"].tolist(), arrays["grid_offset"], arrays["grid_edges"]
    single = tuple(arrays["observation_shape"].tolist())
    if kind == BOX:
        require(single == (len(sizes),), f"a Box grid of {len(sizes)} dimensions takes observations of that shape")
        require(len(edges) == sum(n + 1 for n in sizes), f"grid_edges holds {len(edges)} edges for cells {sizes}")
        per_dimension = np.split(edges, np.cumsum([n + 1 for n in sizes])[:-1])
        require(
            bool(np.isfinite(edges).all()) and all(bool(np.all(np.diff(e) > 0)) for e in per_dimension),
            "grid_edges must be finite and strictly increasing in each dimension",
        )
        return
    require(len(edges) == 0, "a discrete grid has no grid_edges")
    if kind == INDEX:
        require(single == () and len(sizes) == 1 and len(offset) == 1, "a Discrete grid is one dimension, one start")
    else:
        require(len(offset) == len(sizes), "grid_offset and grid_shape differ in length")
        require(math.prod(single) == len(sizes), f"observations of shape {single} do not fill a grid of {sizes}")
