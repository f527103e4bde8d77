"""Reading the project's own ``.npz`` formats (a recording, an exported policy) without pickle.

Both hold numeric arrays and one JSON string, ``meta``, naming the format and its version; both are read with
``np.load(path, allow_pickle=False)``, so opening a file from anywhere runs nothing. numpy and the standard
library only: :mod:`sb3_pwcq.deploy` uses this on a robot without torch, SB3 or gymnasium.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def read_field(archive: Any, name: str, path: str | Path, error: type[Exception]) -> np.ndarray:
    """``archive[name]``; an object array (it would need pickle, never loaded) raises ``error``."""
    try:
        return archive[name]
    except (ValueError, OSError, EOFError) as problem:
        raise error(f"{path}: field '{name}' cannot be read without pickle ({problem}).") from problem


def read_meta(
    raw: np.ndarray, path: str | Path, format_name: str, version: int, what: str, error: type[Exception]
) -> dict[str, Any]:
    """The ``meta`` field's JSON, checked to name ``format_name`` at ``version``.

    :param what: what the format is, for the messages (``"an sb3-pwcq recording"``)
    :raises error: if it is not JSON, not this format, or another version
    """
    try:
        meta = json.loads(str(raw))
    except json.JSONDecodeError as problem:
        raise error(f"{path}: the 'meta' field is not JSON ({problem}).") from problem
    if not isinstance(meta, dict) or meta.get("format") != format_name:
        raise error(f"{path} is not {what} (format {meta!r:.80}).")
    if meta.get("version") != version:
        raise error(f"{path} has format version {meta.get('version')!r}; this sb3-pwcq reads version {version}.")
    return meta
