"""A deep learner's deterministic policy without torch: SB3's actor (SAC, TD3 and ours built on them), PPO's
mean action or DQN's greedy action, exported to ``.npz`` with the observation wrappers it learned through, and
run with numpy alone (:func:`sb3_pwcq.deploy.load` reads it as it reads a table's file).

``predict`` takes the env's **raw** observation (the robot's ``[distance cm, angle deg]``), puts it through the
wrappers the model learned on (:class:`~sb3_pwcq.wrappers.PolarFeatures`, or the rescaling PWC-DQN sees), runs
the network, and returns SB3's ``(action, state)`` in the env's raw action space: what
``model.predict(wrapped_observation, deterministic=True)`` returns, then put through the env's action wrapper
(DQN's flattened actions back to the robot's ``MultiDiscrete`` ones).

File format (``.npz``, ``np.savez``, numeric arrays and one JSON string; read with ``allow_pickle=False``):

- ``meta``: JSON, ``{"format": "sb3-pwcq-network", "version": 1, "algorithm": ..., "learner": ..., "env_id":
  ..., "observation_space": ..., "action_space": ... (the raw env's), "observation": [...], "layers": [...],
  "head": ..., "action": {...}}``:

  - ``observation``: the wrappers from the raw observation in, each ``{"kind": "polar", "distance_low": ...,
    "distance_scale": ...}`` (``[clip((d - low) · scale - 1, -1, 1), cos a, sin a]``, computed in float64, then
    float32, as the wrapper does) or ``{"kind": "affine"}`` (``gradient · x + intercept`` in float32, the arrays
    ``observation_<i>_gradient`` and ``observation_<i>_intercept``);
  - ``layers``: the network, in order, each ``"linear"`` (arrays ``layer_<i>_weight`` of shape (out, in) and
    ``layer_<i>_bias``), ``"relu"`` or ``"tanh"``;
  - ``head``: what turns the network's output into the model's action: ``"tanh"`` (SAC's squashed mean),
    ``"identity"`` (TD3's actor ends in tanh already; PPO's mean), ``"argmax"`` (DQN's Q-values, PPO's
    logits), ``"argmax_split"`` (PPO's ``MultiDiscrete`` logits, one block per actuator, ``action["nvec"]``);
  - ``action``: ``{"kind": "box", "low": [...], "high": [...], "rescale": bool}`` (SB3 rescales a squashed
    action from [-1, 1] to the bounds, else clips to them), ``{"kind": "discrete"}``, or ``{"kind":
    "multi_discrete", "nvec": [...]}``; and ``"flatten": [...]``, the nvec of DQN's flattened actions, turned
    back into the env's (C order) where the env's action wrapper does that.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

FORMAT_NAME, FORMAT_VERSION = "sb3-pwcq-network", 1


class NetworkPolicy:
    """An exported deep policy: raw observation → wrappers → network → head → raw action.

    :param meta: the file's metadata (see the module)
    :param arrays: the file's arrays (weights, biases, wrapper constants)
    """

    def __init__(self, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> None:
        self.meta = dict(meta)
        self._arrays = {name: np.asarray(value) for name, value in arrays.items()}
        space = self.meta["observation_space"]
        self.observation_shape = np.shape(space["low"]) if space.get("type") == "Box" else ()

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """The model's deterministic action(s) for raw observation(s), in the env's raw action space.

        :param observation: one raw observation, or a batch of them (a first axis more)
        :param state: returned as given (SB3's recurrent-policy argument)
        :param episode_start: ignored (SB3's signature)
        :param deterministic: must be True: the file holds the deterministic policy only
        :raises ValueError: on an observation of another shape, a NaN/inf one, or ``deterministic=False``
        """
        if not deterministic:
            raise ValueError("An exported policy is the deterministic one only: call predict(observation).")
        raw = np.asarray(observation, dtype=np.float64)
        batched = raw.shape != self.observation_shape
        if batched and raw.shape[1:] != self.observation_shape:
            raise ValueError(
                f"observation of shape {raw.shape}; this policy takes {self.observation_shape} or a batch."
            )
        raw = raw.reshape(-1, *self.observation_shape)
        if not np.isfinite(raw).all():
            raise ValueError("observation holds NaN or inf.")
        actions = self._action(self._network(self._features(raw)))
        return (actions if batched else actions[0]), state

    def __call__(self, observation: Any) -> np.ndarray:
        return self.predict(observation)[0]

    def _features(self, raw: np.ndarray) -> np.ndarray:
        x = raw
        for index, wrapper in enumerate(self.meta["observation"]):
            if wrapper["kind"] == "polar":
                scaled = np.clip((x[:, 0] - wrapper["distance_low"]) * wrapper["distance_scale"] - 1.0, -1.0, 1.0)
                radians = np.radians(x[:, 1])
                x = np.stack([scaled, np.cos(radians), np.sin(radians)], axis=1).astype(np.float32)
            else:  # affine, as gymnasium's RescaleObservation: in the observation's float32
                gradient = self._arrays[f"observation_{index}_gradient"]
                x = gradient * x.astype(gradient.dtype) + self._arrays[f"observation_{index}_intercept"]
        return np.asarray(x, dtype=np.float32).reshape(len(raw), -1)

    def _network(self, x: np.ndarray) -> np.ndarray:
        out = x.astype(np.float64)
        for index, layer in enumerate(self.meta["layers"]):
            if layer == "linear":
                weight = self._arrays[f"layer_{index}_weight"].astype(np.float64)
                out = out @ weight.T + self._arrays[f"layer_{index}_bias"].astype(np.float64)
            elif layer == "relu":
                out = np.maximum(out, 0.0)
            else:
                out = np.tanh(out)
        return out

    def _action(self, out: np.ndarray) -> np.ndarray:
        head, action = self.meta["head"], self.meta["action"]
        if head == "tanh":
            out = np.tanh(out)
        if head == "argmax":
            chosen = np.argmax(out, axis=1).astype(np.int64)
        elif head == "argmax_split":
            blocks = np.split(out, np.cumsum(action["nvec"])[:-1], axis=1)
            chosen = np.stack([np.argmax(block, axis=1) for block in blocks], axis=1).astype(np.int64)
        else:
            low, high = np.asarray(action["low"], np.float32), np.asarray(action["high"], np.float32)
            box = out.astype(np.float32)
            return low + 0.5 * (box + 1.0) * (high - low) if action["rescale"] else np.clip(box, low, high)
        if action.get("flatten") is not None:  # DQN's flat index → the env's actuators (C order)
            return np.stack(np.unravel_index(chosen, action["flatten"]), axis=1).astype(np.int64)
        return chosen


# ----------------------------------------------------------------------------------------------- writing
def export_network(model: Any, path: str | Path) -> Path:
    """Write a deep model's deterministic policy (the module's format).

    :param model: a model built by ``sb3-pwcq train`` (or :func:`sb3_pwcq.builder.build_model`), which knows
        its wrappers (``sb3_pwcq_wrappers``): SAC, TD3, their ``*_demos``, PPO, DQN, PWC-DQN
    :raises ValueError: for a model without them, or a network of layers this format does not hold
    """
    import sb3_pwcq

    wrappers = getattr(model, "sb3_pwcq_wrappers", None)
    if wrappers is None:
        raise ValueError("This model does not know the wrappers it learned through: export a model sb3-pwcq built.")
    layers, arrays, head, action = _network_of(model)
    for index, wrapper in enumerate(wrappers["observation"]):
        if wrapper["kind"] == "affine":
            arrays[f"observation_{index}_gradient"] = np.asarray(wrapper["gradient"], dtype=np.float32)
            arrays[f"observation_{index}_intercept"] = np.asarray(wrapper["intercept"], dtype=np.float32)
    action["flatten"] = wrappers.get("flatten")
    meta = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "algorithm": type(model).__name__,
        "learner": getattr(model, "sb3_pwcq_learner", None),
        "env_id": wrappers.get("env_id"),
        "sb3_pwcq_version": sb3_pwcq.__version__,
        "observation_space": wrappers["observation_space"],
        "action_space": wrappers["action_space"],
        "observation": [
            {k: v for k, v in w.items() if k not in ("gradient", "intercept")} for w in wrappers["observation"]
        ],
        "layers": layers,
        "head": head,
        "action": action,
    }
    path = Path(path)
    np.savez(path, meta=np.array(json.dumps(meta)), **arrays)
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def _network_of(model: Any) -> tuple[list[str], dict[str, np.ndarray], str, dict[str, Any]]:
    """The deterministic policy's layers, their arrays, its head and its action's description."""
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.dqn.policies import DQNPolicy
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    policy, space = model.policy, model.action_space
    if isinstance(policy, SACPolicy):
        modules, head = [policy.actor.latent_pi, policy.actor.mu], "tanh"
    elif isinstance(policy, TD3Policy):
        modules, head = [policy.actor.mu], "identity"
    elif isinstance(policy, DQNPolicy):
        modules, head = [policy.q_net.q_net], "argmax"
    elif isinstance(policy, ActorCriticPolicy):
        modules = [policy.mlp_extractor.policy_net, policy.action_net]
        head = {spaces.Box: "identity", spaces.Discrete: "argmax", spaces.MultiDiscrete: "argmax_split"}.get(
            type(space)
        )
        if head is None:
            raise ValueError(f"PPO's {type(space).__name__} actions are not exported; Box and discrete ones are.")
    else:
        raise ValueError(f"{type(policy).__name__} is not a policy this format holds (SAC, TD3, PPO, DQN).")
    layers, arrays = _layers(modules)
    if isinstance(space, spaces.Box):
        action = {
            "kind": "box",
            "low": space.low.tolist(),
            "high": space.high.tolist(),
            "rescale": policy.squash_output,
        }
    elif isinstance(space, spaces.MultiDiscrete):
        action = {"kind": "multi_discrete", "nvec": space.nvec.tolist()}
    else:
        action = {"kind": "discrete"}
    return layers, arrays, head, action


def _layers(modules: list[Any]) -> tuple[list[str], dict[str, np.ndarray]]:
    import torch.nn as nn

    layers: list[str] = []
    arrays: dict[str, np.ndarray] = {}
    flat: list[Any] = []
    for module in modules:
        flat += list(module) if isinstance(module, nn.Sequential) else [module]
    for module in flat:
        if isinstance(module, nn.Linear):
            arrays[f"layer_{len(layers)}_weight"] = module.weight.detach().cpu().numpy().astype(np.float32)
            arrays[f"layer_{len(layers)}_bias"] = module.bias.detach().cpu().numpy().astype(np.float32)
            layers.append("linear")
        elif isinstance(module, nn.ReLU | nn.Tanh):
            layers.append("relu" if isinstance(module, nn.ReLU) else "tanh")
        elif not isinstance(module, nn.Identity | nn.Flatten):
            raise ValueError(f"a {type(module).__name__} layer is not exported (Linear, ReLU and Tanh are).")
    return layers, arrays


# ----------------------------------------------------------------------------------------------- reading
def from_arrays(meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray], path: str | Path) -> NetworkPolicy:
    """The policy of a file of this format (``meta`` already read), its layers checked against its arrays.

    :raises ValueError: (the caller's format error) if a layer's arrays are missing or of other shapes
    """
    for index, layer in enumerate(meta.get("layers", [])):
        if layer == "linear" and (f"layer_{index}_weight" not in arrays or f"layer_{index}_bias" not in arrays):
            raise ValueError(f"{path}: layer {index} lacks its weight or bias.")
        if layer not in ("linear", "relu", "tanh"):
            raise ValueError(f"{path}: layer {index} is {layer!r}, not linear, relu or tanh.")
    return NetworkPolicy(meta, arrays)
