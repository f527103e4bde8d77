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
#: the top-level keys and tables a preset file may have
PRESET_TABLES = (
    "env_ids",
    "tuned_from",
    "demonstrations",
    "reference_controllers",
    "references",
    "hyperparameters",
    "env_hyperparameters",
    "tune",
)


@dataclass(frozen=True)
class Preset:
    """What the CLI uses for an env unless told otherwise."""

    hyperparameters: dict[str, Any] = field(default_factory=dict)  #: for every algorithm
    per_algorithm: dict[str, dict[str, Any]] = field(default_factory=dict)  #: keyed by the CLI's algo name
    demonstration_controller: str | None = None
    demonstration_reset_options: dict[str, Any] | None = None
    reference_controllers: dict[str, str] = field(default_factory=dict)
    source: Path | None = None
    #: reference controllers' mean steps known beforehand (``[references]``), measured by none
    references: dict[str, float] = field(default_factory=dict)
    #: the shipped id whose tuned deep values a deep learner starts from (its spaces must be this id's)
    tuned_from: str | None = None
    tune_space: dict[str, Any] | None = None  #: the ``[tune.space]`` table, if any
    given: bool = False  #: given for the run (``--preset``), not shipped

    def hyperparameters_for(self, algo: str) -> dict[str, Any]:
        return {**self.hyperparameters, **self.per_algorithm.get(algo, {})}


#: the reference label of a preset's demonstrator, measured when the preset names no reference controller
DEMONSTRATOR = "demonstrator"
#: presets given for one id each (``sb3-pwcq train --preset FILE``, a run's recorded preset), by id
GIVEN: dict[str, tuple[dict[str, Any], str]] = {}


def bare_id(env_id: str) -> str:
    """``Id`` of ``module:Id`` (a preset is the id's, wherever its module is named)."""
    return env_id.rpartition(":")[2]


def read_preset_file(path: Path) -> dict[str, Any]:
    """A preset file's tables (the shipped presets' layout; no ``env_ids`` needed).

    :raises ValueError: if it is not TOML, or a table is not one a preset has
    """
    try:
        data = tomllib.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ValueError(f"{path} is not a readable TOML file ({error}).") from None
    unknown = sorted(set(data) - set(PRESET_TABLES))
    if unknown:
        raise ValueError(f"{path}: {unknown} is not a preset table; a preset has {', '.join(PRESET_TABLES)}.")
    return data


def register_preset(env_id: str, data: dict[str, Any], source: str) -> None:
    """Make ``data`` (:func:`read_preset_file`'s) ``env_id``'s preset in this process, before the shipped ones.

    :param source: where it came from (the file's path as given), named by ``train``'s summary
    """
    preset_from(data, env_id, source)  # refuse a malformed one now
    GIVEN[bare_id(env_id)] = (data, source)


def use_preset_file(path: Path, env_id: str) -> dict[str, Any]:
    """``--preset FILE`` of ``train``, ``tune`` and ``reproduce``: its tables, made ``env_id``'s preset here.

    :raises ValueError: if it cannot be read or is not a preset
    """
    data = read_preset_file(path)
    register_preset(env_id, data, str(path))
    return data


def load_preset(env_id: str) -> Preset:
    """The preset given for ``env_id`` (:func:`register_preset`), else the shipped one whose ``env_ids`` lists
    it, else an empty one (the algorithms' own defaults).

    A family's file may give some of its ids values of their own: a table ``[env_hyperparameters."<id>"]``
    replaces those keys of ``[hyperparameters]`` for that id, for every algorithm (an algorithm's own section
    still comes last).
    """
    env_id = bare_id(env_id)
    if env_id in GIVEN:
        data, source = GIVEN[env_id]
        return preset_from(data, env_id, source, given=True)
    for path in sorted(PRESET_DIR.glob("*.toml")):
        data = tomllib.loads(path.read_text())
        if env_id in data.get("env_ids", []):
            return preset_from(data, env_id, path)
    return Preset()


def preset_from(data: dict[str, Any], env_id: str, source: Path | str, given: bool = False) -> Preset:
    """``env_id``'s :class:`Preset` from a preset file's tables."""
    for_env = data.get("env_hyperparameters", {})
    unknown = sorted(set(for_env) - {*data.get("env_ids", []), env_id})
    if unknown:
        raise ValueError(f"{source}: [env_hyperparameters] names {unknown}, which its env_ids do not list.")
    hyper = {**data.get("hyperparameters", {}), **for_env.get(env_id, {})}
    # a table under [hyperparameters] is one algorithm's section, except the policy's keyword arguments
    sections = [key for key, value in hyper.items() if isinstance(value, dict) and key != "policy_kwargs"]
    per_algorithm = {key: hyper.pop(key) for key in sections}
    demos = data.get("demonstrations", {})
    references = data.get("references", {})
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in references.values()):
        raise ValueError(f"{source}: [references] gives each reference's mean steps as a number.")
    return Preset(
        hyperparameters=hyper,
        per_algorithm=per_algorithm,
        demonstration_controller=demos.get("controller"),
        demonstration_reset_options=demos.get("reset_options"),
        reference_controllers=dict(data.get("reference_controllers", {})),
        source=Path(source),
        references={label: float(v) for label, v in references.items()},
        tuned_from=data.get("tuned_from"),
        tune_space=data["tune"].get("space") if isinstance(data.get("tune"), dict) else None,
        given=given,
    )
