"""Per-env hyperparameter presets (one TOML file per env family, as rl-zoo3 keeps one YAML per env)."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PRESET_DIR = Path(__file__).parent


@dataclass(frozen=True)
class Preset:
    """What the CLI uses for an env unless told otherwise."""

    hyperparameters: dict[str, Any] = field(default_factory=dict)  #: for every algorithm
    per_algorithm: dict[str, dict[str, Any]] = field(default_factory=dict)  #: keyed by the CLI's algo name
    demonstration_controller: str | None = None
    demonstration_reset_options: dict[str, Any] | None = None
    reference_controllers: dict[str, str] = field(default_factory=dict)
    source: Path | None = None

    def hyperparameters_for(self, algo: str) -> dict[str, Any]:
        return {**self.hyperparameters, **self.per_algorithm.get(algo, {})}


def load_preset(env_id: str) -> Preset:
    """The preset whose ``env_ids`` lists ``env_id``, or an empty one (the algorithms' own defaults).

    A family's file may give some of its ids values of their own: a table ``[env_hyperparameters."<id>"]``
    replaces those keys of ``[hyperparameters]`` for that id, for every algorithm (an algorithm's own section
    still comes last).
    """
    for path in sorted(PRESET_DIR.glob("*.toml")):
        data = tomllib.loads(path.read_text())
        if env_id in data.get("env_ids", []):
            for_env = data.get("env_hyperparameters", {})
            unknown = sorted(set(for_env) - set(data["env_ids"]))
            if unknown:
                raise ValueError(f"{path}: [env_hyperparameters] names {unknown}, which its env_ids do not list.")
            hyper = {**data.get("hyperparameters", {}), **for_env.get(env_id, {})}
            # a table under [hyperparameters] is one algorithm's section, except the policy's keyword arguments
            sections = [key for key, value in hyper.items() if isinstance(value, dict) and key != "policy_kwargs"]
            per_algorithm = {key: hyper.pop(key) for key in sections}
            demos = data.get("demonstrations", {})
            return Preset(
                hyperparameters=hyper,
                per_algorithm=per_algorithm,
                demonstration_controller=demos.get("controller"),
                demonstration_reset_options=demos.get("reset_options"),
                reference_controllers=dict(data.get("reference_controllers", {})),
                source=path,
            )
    return Preset()
