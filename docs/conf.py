"""Sphinx configuration: API documentation from the docstrings (reST field lists), the robot, the method,
the command line and the results. Build: ``python -m sphinx -W -b html docs docs/_build/html``."""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
# the sources themselves, so a build documents this checkout even without the editable install
sys.path[:0] = [str(ROOT), str(ROOT / "envs"), str(ROOT / "docs")]

import sb3_pwcq  # noqa: E402

project = "sb3-pwcq"
author = "the sb3-pwcq authors"
copyright = "the sb3-pwcq authors, MIT License"
release = version = sb3_pwcq.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.viewcode",
    "sphinxarg.ext",  # sphinx-argparse: the CLI's pages come from its parsers
    "myst_parser",  # the README (Markdown) is rendered as one of the pages, and the results link into it
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "results", "_include"]  # generated tables and page parts: included, not pages
root_doc = "index"

# -- autodoc: the docstrings are reST with ``:param x:`` field lists (no napoleon needed)
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "description"  # long signatures (TabularAlgorithm has 25 parameters) stay readable
autodoc_typehints_description_target = "documented"
autodoc_preserve_defaults = True  # show ``learning_rate=0.5``, not the evaluated default of a constant
add_module_names = False
smartquotes = False  # ``--set``, JSON and "quoted" values stay as typed

# -- MyST: heading anchors, so that pages can link into the README's sections (``readme.md#...``)
myst_heading_anchors = 4

# -- HTML
html_theme = "furo"
html_title = f"sb3-pwcq {release}"
html_static_path: list[str] = []


# -- Docstrings in this codebase's plain-text conventions, read as reST ---------------------------------
#
# Two conventions of the docstrings are plain text rather than reST: an example is a block indented by
# four more spaces after a blank line (no ``::`` before it), and a bullet list may follow its
# introducing line without a blank line. Both are turned into what reST means by them (a literal block,
# a list) as autodoc reads each docstring; everything else is left as written.

_BULLET = re.compile(r"[-*+] ")
_OPAQUE_START = re.compile(r"(.*::\s*$)|(\s*\.\. )")  # a literal block or a directive follows


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def plain_text_as_rest(lines: list[str]) -> list[str]:
    """``lines`` of one docstring with its implicit literal blocks and lists made explicit reST."""
    out: list[str] = []
    opaque: int | None = None  # indentation of the line that opened a literal block or a directive
    previous: str | None = None  # the last non-blank line
    for line in lines:
        if not line.strip():
            out.append(line)
            continue
        indent = _indent(line)
        if opaque is not None and indent > opaque:
            out.append(line)
            continue
        opaque = None
        blank_before = bool(out) and not out[-1].strip()
        code = blank_before and previous is not None and indent >= _indent(previous) + 4
        if code and not _BULLET.match(line.lstrip()) and not line.lstrip().startswith(":"):
            out[-1:] = ["", " " * _indent(previous) + "::", ""]  # the block below is literal
            opaque = _indent(previous)
            out.append(line)
            previous = line
            continue
        if (
            previous is not None
            and not blank_before
            and _BULLET.match(line.lstrip())
            and indent == _indent(previous)
            and not _BULLET.match(previous.lstrip())
        ):
            out.append("")  # a list needs a blank line before it
        out.append(line)
        previous = line
        if _OPAQUE_START.match(line):
            opaque = indent
    return out


def _read_plain_text_as_rest(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    own = obj.__name__ if what == "module" else getattr(obj, "__module__", None)
    if isinstance(getattr(obj, "__doc__", None), str) and str(own).startswith(("sb3_pwcq", "sb3_pwcq_envs")):
        lines[:] = plain_text_as_rest(lines)  # not a docstring inherited from gymnasium or SB3


# -- The README, included as a page: its paths are relative to the repository's root, not to docs/ ------
_IMAGE = re.compile(r"(!\[[^\]]*\]\()(?![a-zA-Z][a-zA-Z0-9+.-]*:|#|/)")
_LINK = re.compile(r"((?<!!)\[[^\]]*\]\()(?![a-zA-Z][a-zA-Z0-9+.-]*:|#|/)")


def readme_paths_from_docs(text: str) -> str:
    """The README's relative image and link targets, as seen from ``docs/``: an image stays an image,
    a link to a page of these docs (``docs/...``) stays a link, a link to another file of the repository
    (a script, a results file) becomes a download of that file."""
    text = _IMAGE.sub(r"\1../", text)
    return _LINK.sub(lambda m: m.group(1) + ("../" if text[m.end() :].startswith("docs/") else "path:../"), text)


def _readme_links_from_docs(app: Any, relative_path: Path, parent_docname: str, content: list[str]) -> None:
    if relative_path.name == "README.md" and relative_path.parent.name == "..":
        content[0] = readme_paths_from_docs(content[0])


# -- Members without a docstring of their own: SB3's documentation is kept (``save``, ``set_env``); torch's and
# gymnasium's (``forward``, ``step``: generic, Google style) are left to those projects' documentation.
_INHERITED_DOCS_KEPT = ("sb3_pwcq", "stable_baselines3")


def _defining_class(function: Any) -> type | None:
    owner: Any = sys.modules.get(getattr(function, "__module__", None) or "")
    for part in getattr(function, "__qualname__", "").split(".")[:-1]:
        owner = getattr(owner, part, None)
    return owner if isinstance(owner, type) else None


def _skip_foreign_inherited_docs(app: Any, what: str, name: str, obj: Any, skip: bool, options: Any) -> bool | None:
    function = getattr(obj, "fget", obj)
    function = getattr(function, "__func__", function)
    if skip or what != "class" or not callable(function) or function.__doc__ is not None:
        return None
    owner = _defining_class(function)
    for base in owner.__mro__[1:] if owner is not None else ():
        documented = base.__dict__.get(name)
        if documented is not None and getattr(documented, "__doc__", None):
            return None if base.__module__.startswith(_INHERITED_DOCS_KEPT) else True
    return None


def setup(app: Any) -> None:
    app.connect("autodoc-process-docstring", _read_plain_text_as_rest)
    app.connect("autodoc-skip-member", _skip_foreign_inherited_docs)
    app.connect("include-read", _readme_links_from_docs)
