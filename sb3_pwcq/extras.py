"""The optional extras (``pip install 'sb3-pwcq[tune]'``, ``[zoo]``, ``[ray]``, ``[minari]``, ...), checked before work.

A feature that needs an extra calls :func:`require_extra` before it imports anything of it. With the extra's
packages installed that costs a metadata look-up; without them, a library call raises :class:`MissingExtra` (an
``ImportError``) and a command prints one line on stderr and exits with status 2, instead of a
``ModuleNotFoundError`` traceback from deep inside an import::

    sb3-pwcq tune: error: needs the [tune] extra (optuna is not installed): pip install 'sb3-pwcq[tune]'

Which packages an extra holds is read from the installed package's own metadata (``pyproject.toml``'s
``[project.optional-dependencies]``), so this module never repeats that list.
"""

from __future__ import annotations

import sys
from importlib import metadata

from packaging.requirements import Requirement

DISTRIBUTION = "sb3-pwcq"  #: the distribution whose extras these are


class MissingExtra(ImportError):
    """A feature was used without the extra it needs installed; the message names ``pip install`` for it."""


def extra_requirements(extra: str) -> list[Requirement]:
    """The requirements that ``extra`` adds to the base install (empty if sb3-pwcq is not installed)."""
    try:
        declared = metadata.requires(DISTRIBUTION) or []
    except metadata.PackageNotFoundError:  # run from a source tree without installing: let the import speak
        return []
    requirements = [Requirement(text) for text in declared]
    return [
        requirement
        for requirement in requirements
        if requirement.marker is not None
        and requirement.marker.evaluate({"extra": extra})
        and not requirement.marker.evaluate({"extra": ""})
    ]


def missing_requirements(extra: str) -> list[str]:
    """What of ``extra`` is not installed, or installed at a version it excludes, in words."""
    missing = []
    for requirement in extra_requirements(extra):
        try:
            installed = metadata.version(requirement.name)
        except metadata.PackageNotFoundError:
            missing.append(f"{requirement.name} is not installed")
            continue
        if not requirement.specifier.contains(installed, prereleases=True):
            missing.append(f"{requirement.name} {installed} is installed, it needs {requirement.specifier}")
    return missing


def missing_extra_message(extra: str) -> str | None:
    """One line naming the extra and how to install it, or None if it is installed."""
    missing = missing_requirements(extra)
    if not missing:
        return None
    return f"needs the [{extra}] extra ({'; '.join(missing)}): pip install '{DISTRIBUTION}[{extra}]'"


def require_extra(extra: str, what: str, *, command: bool = False) -> None:
    """Check that ``extra`` is installed before ``what`` (a feature or a command's name) imports it.

    :param extra: the extra's name in ``pyproject.toml`` (``"tune"``, ``"zoo"``, ``"ray"``, ``"minari"``, ...)
    :param what: what needs it, as the user knows it: ``"sb3-pwcq tune"``, ``"Demonstrations.to_minari"``
    :param command: True for a command's entry point: print ``<what>: error: ...`` on stderr and exit with
        status 2; False (a library call): raise :class:`MissingExtra`
    :raises MissingExtra: if the extra is missing and ``command`` is False
    """
    message = missing_extra_message(extra)
    if message is None:
        return
    if command:
        sys.stderr.write(f"{what}: error: {message}\n")
        raise SystemExit(2)
    raise MissingExtra(f"{what} {message}")


def require_extra_at_import(extra: str, name: str, module: str) -> None:
    """:func:`require_extra` at the top of ``module``, whose ``__name__`` is ``name``: run as ``python -m module``
    it is a command (one line, exit status 2), imported it raises :class:`MissingExtra`."""
    as_command = name == "__main__"
    require_extra(extra, f"python -m {module}" if as_command else module, command=as_command)
