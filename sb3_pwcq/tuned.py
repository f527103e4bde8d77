"""The store of tuned hyperparameters: rl-zoo3 YAML files in ``sb3_pwcq/zoo_hyperparams/``, one per learner.

A tabular algorithm's file is ``<algo>.yml`` (rl-zoo3 reads it through :mod:`sb3_pwcq.zoo`); a deep learner's
is ``baselines_<name>.yml``, keyed by the id it was tuned on, with the search's record in its ``tuning`` block
(rl-zoo3 keeps its own ``sac.yml``, ...; give ours to rl-zoo3 with ``-conf``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sb3_pwcq.learners import LEARNERS, Learner
from sb3_pwcq.scaleout import write_text_atomically

HYPERPARAMS_DIR = Path(__file__).parent / "zoo_hyperparams"
TUNING_KEY = "tuning"  #: the YAML's block of the search's record (not an env id: rl-zoo3 never reads it)


def hyperparams_file(name: str) -> Path:
    """The YAML of a learner: ``<algo>.yml`` for a tabular algorithm, ``baselines_<name>.yml`` for a deep one."""
    return HYPERPARAMS_DIR / (f"{name}.yml" if LEARNERS[name].tabular else f"baselines_{name}.yml")


def read_tuned(method: str, path: Path | None = None) -> dict[str, Any] | None:
    """The search's record for ``method`` on its env (``hyperparameters``, ``study``, ``trials``, ``seeds``,
    ``best_value``, ...), or None if it was not tuned."""
    import yaml

    path = hyperparams_file(method) if path is None else Path(path)
    if not path.exists():
        return None
    data = yaml.safe_load(path.read_text()) or {}
    return (data.get(TUNING_KEY) or {}).get(LEARNERS[method].env_id)


def search_table(data: Path) -> str:
    """``baselines-search.md``: every method's search space (from the code) and, once tuned, its winner (from its
    YAML)."""
    lines = ["| method | hyperparameter | searched over | tuned value |", "|---|---|---|---|"]
    for name, method in LEARNERS.items():
        if method.tabular:
            continue
        tuned = read_tuned(name) or {}
        winners = tuned.get("hyperparameters", {})
        for key, entry in method.space.items():
            shown = (
                json.dumps(entry["choices"])
                if "choices" in entry
                else (f"[{entry['low']:g}, {entry['high']:g}]" + (", log" if entry.get("log") else ""))
            )
            value = json.dumps(winners[key]) if key in winners else "—"
            lines.append(f"| {method.label} | `{key}` | {shown} | {value} |")
        if tuned:
            lines.append(
                f"| {method.label} | *the search* | {tuned['trials']} trials ({tuned['pruned']} pruned"
                + (f", {tuned['rerun_in_full']} rerun in full" if tuned.get("rerun_in_full") else "")
                + "), seeds "
                f"{' '.join(map(str, tuned['seeds']))} | best {tuned['best_value']} (trial {tuned['best_trial']}) |"
            )
    return "\n".join(lines) + "\n"


def zoo_entry(method: Learner, hyperparameters: Mapping[str, Any], n_timesteps: int) -> dict[str, Any]:
    """rl-zoo3's entry for the method's env id: ``policy``, ``n_timesteps``, ``env_wrapper``, the hyperparameters
    with ``net_arch`` / ``log_std_init`` in a ``policy_kwargs`` string and the TD3 noise as ``noise_type`` /
    ``noise_std`` (rl-zoo3's forms)."""
    wrappers = [
        "sb3_pwcq.wrappers.PolarFeatures" if method.observation == "polar" else "sb3_pwcq.wrappers.scale_observation"
    ]
    if method.flatten:
        wrappers.append("sb3_pwcq.wrappers.FlattenMultiDiscreteAction")
    entry: dict[str, Any] = {"policy": "MlpPolicy", "n_timesteps": int(n_timesteps)}
    entry["env_wrapper"] = wrappers[0] if len(wrappers) == 1 else wrappers
    flat = {**method.fixed, **hyperparameters}
    policy_kwargs = {name: flat.pop(name) for name in ("net_arch", "log_std_init") if name in flat}
    sigma = flat.pop("action_noise_sigma", None)
    entry.update(flat)
    if sigma is not None:
        entry.update(noise_type="normal", noise_std=float(sigma))
    if policy_kwargs:
        entry["policy_kwargs"] = "dict(" + ", ".join(f"{k}={v!r}" for k, v in policy_kwargs.items()) + ")"
    return entry


def write_tuned(method: str, record: Mapping[str, Any], header: str, path: Path | None = None) -> Path:
    """Write the method's tuned YAML: ``header`` as comments, rl-zoo3's entry for its env id, and ``record`` (the
    search's: ``hyperparameters``, ``budget``, ``study``, ``trials``, ...) under :data:`TUNING_KEY`."""
    import yaml

    spec = LEARNERS[method]
    path = hyperparams_file(method) if path is None else Path(path)
    body = {
        spec.env_id: zoo_entry(spec, record["hyperparameters"], record["budget"]),
        TUNING_KEY: {spec.env_id: dict(record)},
    }
    comments = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    write_text_atomically(path, comments + yaml.safe_dump(body, sort_keys=False, default_flow_style=None, width=100))
    return path


def tuned_hyperparameters(method: str, env_id: str) -> tuple[dict[str, Any], str]:
    """The method's tuned values on the id they were tuned on (its YAML, :func:`read_tuned`), and where they
    come from; elsewhere, or before any search, none (SB3's defaults), and the line that says so."""
    record = read_tuned(method) if env_id == LEARNERS[method].env_id else None
    if record is None:
        where = f"tuned on {LEARNERS[method].env_id} only" if read_tuned(method) is not None else "not tuned yet"
        return {}, f"untuned: SB3's defaults ({method} is {where})"
    source = f"{hyperparams_file(method).name}: study {record['study']}, best of {record['trials']} trials"
    return dict(record["hyperparameters"]), source
